// The scene file (versioned JSON): validating load, exact round-trip save. The format is
// documented key by key in docs/scene-format.md.
#pragma once
#include <nlohmann/json_fwd.hpp>
#include <string>

#include "document/scene.h"

namespace leman::model {

/// Parses scene JSON text. `name` (usually the path) prefixes every error; `directory` resolves
/// relative paths. Sculpted muscles are read from their .vdb sidecars unless `read_sidecars` is
/// false (then only the file names are kept). Throws Error "<name>: <json path>: <what was
/// expected>" on any problem; nothing is returned half-built.
Scene parse_scene(const std::string& text, const std::string& name, const std::string& directory,
                  bool read_sidecars = true);

/// The same for a parsed document (document/json_node.h parse_json): what the command layer
/// uses to check an edited scene exactly as a file is checked.
Scene parse_scene_json(const nlohmann::json& doc, const std::string& name, const std::string& directory,
                       bool read_sidecars = true);

/// Reads and parses a scene file (at most 256 MiB, a regular file; Scene::file is set to `path`).
/// Throws Error.
Scene load_scene(const std::string& path);

/// The scene as JSON text, every key written (defaults included), stable key order, doubles
/// written so they parse back to the same value.
std::string scene_to_json(const Scene& scene);

/// Writes the scene atomically; sculpted muscles go to the sidecar "<scene stem>.sculpt.vdb" beside
/// it, skin layers to "<scene stem>.skin.ply" (every file staged first, the sidecars renamed into
/// place before the scene). `path` must be a file that may be written (core/files.h
/// check_write_target); on failure nothing is changed and nothing new stays behind. Throws Error.
void save_scene(const std::string& path, const Scene& scene);

/// Removes what save_scene(path, ...) writes: the scene file, its .bak, and its sidecars
/// ("<scene stem>.sculpt.vdb", "<scene stem>.skin.ply"). Files that are not there are skipped.
/// Used for the modeler's recovery file, whose sidecars must go with it.
void remove_saved_scene(const std::string& path);

/// Validates `value` (JSON text) as the scene section `section` ("simulation", "fat", "tissue",
/// "skin", "implicit") merged over the scene's current one and stores it. Used by the command
/// layer so commands and files share one validator. Throws Error naming `origin` and the key.
void set_section(Scene& scene, const std::string& section, const std::string& json_object,
                 const std::string& origin);

/// Validates the cross references of a whole scene (links, pins, keys against the skeleton).
void validate_scene(const Scene& scene, const std::string& name);

}  // namespace leman::model

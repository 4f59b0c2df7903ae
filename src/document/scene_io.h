// The scene file (versioned JSON): validating load, exact round-trip save. The format is
// documented key by key in docs/scene-format.md.
#pragma once
#include <string>

#include "document/scene.h"

namespace leman::model {

/// Parses scene JSON text. `name` (usually the path) prefixes every error; `directory` resolves
/// relative paths. Sculpted muscles are read from their .vdb sidecars unless `read_sidecars` is
/// false (then only the file names are kept). Throws Error "<name>: <json path>: <what was
/// expected>" on any problem; nothing is returned half-built.
Scene parse_scene(const std::string& text, const std::string& name, const std::string& directory,
                  bool read_sidecars = true);

/// Reads and parses a scene file. Throws Error.
Scene load_scene(const std::string& path);

/// The scene as JSON text, every key written (defaults included), stable key order, doubles
/// written so they parse back to the same value.
std::string scene_to_json(const Scene& scene);

/// Writes the scene atomically; sculpted muscles go to the sidecar "<scene stem>.sculpt.vdb" beside
/// it (written first, also atomically). Throws Error.
void save_scene(const std::string& path, const Scene& scene);

/// Validates `value` (JSON text) as the scene section `section` ("simulation", "fat", "tissue",
/// "skin", "implicit") merged over the scene's current one and stores it. Used by the command
/// layer so commands and files share one validator. Throws Error naming `origin` and the key.
void set_section(Scene& scene, const std::string& section, const std::string& json_object,
                 const std::string& origin);

/// Validates the cross references of a whole scene (links, pins, keys against the skeleton).
void validate_scene(const Scene& scene, const std::string& name);

}  // namespace leman::model

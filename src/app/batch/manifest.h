// app/batch/: many shots baked at once, on this machine or as a Slurm job array, each shot one
// ordinary `leman bake` into its own folder. This header: the batch manifest (versioned JSON,
// documented key by key in docs/batch.md) - read with every shot's defaults folded in and its
// paths made absolute, and written back in that resolved form into the batch folder.
#pragma once
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace leman::app {

constexpr int kBatchVersion = 1;

/// Motion capture driving a shot: a BVH retargeted by a joint-name map (formats/bvh.h).
struct ShotMotion {
  std::string bvh;     ///< absolute path
  nlohmann::json map;  ///< the map itself: {"joints": {...}, "scale": S, "every": N}
};

/// A finer skin before the bake (document/refine.h): exactly one of factor and edge_length.
struct ShotRefine {
  double factor = 0;
  double edge_length = 0;  ///< m
  bool loop = false;
};

struct Shot {
  std::string name;                  ///< unique; also the shot's folder DIR/<name>/
  std::string scene;                 ///< absolute path of the scene file
  std::optional<ShotMotion> motion;  ///< none: the scene's own key postures
  int first = 0;                     ///< the motion's frame (at fps) that is the shot's frame 0
  int frames = 0;                    ///< frame count; 0: to the end of the animation
  double fps = 0;                    ///< 0: the scene's simulation.fps
  int substeps = 0;                  ///< 0: the scene's simulation.substeps
  std::optional<ShotRefine> refine;
  std::vector<std::string> formats{"obj"};  ///< of obj, ply, glb, pc2
  bool compress = false;                    ///< glb with quantised morph targets (bake --compress)
  /// The format list as `leman bake --format` takes it.
  std::string format_list() const;
};

/// What each Slurm array task asks for (unset: the cluster's defaults).
struct SlurmOptions {
  std::string partition;
  std::string time;                         ///< a Slurm time limit: "MM", "HH:MM:SS", "D-HH:MM" ...
  int cpus_per_task = 0;                    ///< also the bake's thread count
  std::string mem_per_task;                 ///< "4G", "500M", "2048" (MB) ...
  int throttle = 0;                         ///< at most this many tasks at once (the array's "%N")
  std::vector<std::string> sbatch_options;  ///< further "--option=value" lines for the script
};

struct Manifest {
  std::string path;  ///< the file it was read from
  std::vector<Shot> shots;
  SlurmOptions slurm;
};

/// Parses manifest JSON text; `name` (the file) prefixes every error, relative paths resolve
/// against `dir`. Checks every key's type and range (not the files the shots name: see
/// check_shots). Throws Error "<file>: shot '<name>': <json path>: <what was expected>".
Manifest parse_manifest(const std::string& text, const std::string& name, const std::string& dir);
/// Reads and parses a manifest file. Throws Error.
Manifest read_manifest(const std::string& path);

/// A shot in resolved form: every key explicit, absolute paths, the map inline.
nlohmann::ordered_json shot_to_json(const Shot& shot);
/// The whole manifest in resolved form (what a batch folder keeps as manifest.json); it parses
/// back to the same shots.
std::string manifest_to_json(const Manifest& manifest);

enum class SlurmValue { partition, time, memory };
/// Whether `value` is a valid Slurm partition list, time limit or memory size.
bool valid_slurm_value(SlurmValue kind, const std::string& value);
/// What a valid value of that kind looks like, for messages.
const char* slurm_value_expected(SlurmValue kind);

}  // namespace leman::app

// A batch folder DIR: DIR/manifest.json (the manifest in resolved form), DIR/batch.json (how the
// batch was started: the leman binary its tasks run, local or Slurm, the job id, each shot's frame
// count and fingerprint) and per shot DIR/<shot>/ with its log, scene.json, frames, bake.json and
// status.json (the task's own account: state, attempts, host, times, exit code, error).
#pragma once
#include <optional>
#include <string>
#include <vector>

#include "app/batch/manifest.h"

namespace leman::app {

struct BatchShot {
  std::string name;
  int frames = 0;    ///< frame count of the shot's bake
  double fps = 0;    ///< its frame rate
  std::string spec;  ///< fingerprint of the shot's resolved settings
};

struct BatchRecord {
  std::string dir;       ///< absolute
  std::string manifest;  ///< the manifest the batch was started from
  std::string leman;     ///< absolute path of the leman binary the tasks run
  std::string mode;      ///< "local" or "slurm"
  std::string job_id;    ///< the Slurm array job; empty for a local batch
  double created = 0;    ///< unix time
  std::vector<BatchShot> shots;
};

/// DIR/<name>.
std::string shot_folder(const std::string& dir, const std::string& name);
/// A fingerprint of the shot's resolved settings and of the files they name (the scene, its skin
/// mesh, the BVH): a shot folder whose status.json carries the same one was baked from these.
std::string shot_spec(const Shot& shot);

/// Writes DIR/batch.json and DIR/manifest.json (atomically). Throws Error.
void write_batch(const BatchRecord& record, const Manifest& manifest);
/// Reads DIR/batch.json. Throws Error naming the file when DIR is not a batch folder.
BatchRecord read_batch_record(const std::string& dir);
/// Reads DIR/manifest.json. Throws Error.
Manifest read_batch_manifest(const std::string& dir);

/// DIR/<shot>/status.json.
struct ShotRecord {
  std::string state;     ///< "running", "done", "failed" or "interrupted" (will resume)
  int attempts = 0;      ///< runs so far, this one included
  std::string host;      ///< where the last attempt ran
  long pid = 0;          ///< its task's process id there
  std::string job;       ///< Slurm "<array job>_<task>", empty locally
  double started = 0;    ///< unix time the last attempt started
  double finished = 0;   ///< unix time it ended (0 while running)
  double seconds = 0;    ///< wall time of the attempts that ended
  int exit_code = 0;     ///< of the bake (or of the task when preparing failed)
  std::string error;     ///< the last error line of the log, for a failed shot
  std::string spec;      ///< shot_spec the attempt ran with
  bool resumed = false;  ///< the last attempt continued from resume.bin
};

std::optional<ShotRecord> read_shot_record(const std::string& shot_dir);
void write_shot_record(const std::string& shot_dir, const ShotRecord& record);

/// The frames of a bake on disk: skin_0000 .. skin_<n-1> as .obj or .ply, counted up to `limit`.
int frames_on_disk(const std::string& shot_dir, int limit);
/// The current time as a unix time with fractions of a second.
double unix_now();

}  // namespace leman::app

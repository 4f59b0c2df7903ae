// File helpers: whole-file reads and atomic writes (temporary file, fsync, rename).
#pragma once
#include <cstdint>
#include <string>

namespace leman {

/// Largest file read_file takes into memory (4 GiB).
constexpr uint64_t kMaxReadBytes = uint64_t(4) << 30;

/// Reads a whole file; throws Error naming the path when it cannot be read or is larger than
/// kMaxReadBytes (checked before any memory is taken).
std::string read_file(const std::string& path);

/// Writes `data` to `path` atomically: a temporary file beside it is written, flushed to disk and
/// renamed over `path`, so a crash leaves either the old file or the new one. With `keep_backup`
/// the file it replaces stays as "<path>.bak". Throws Error.
void write_file_atomic(const std::string& path, const std::string& data, bool keep_backup = false);

/// "fnv1a64:<16 hex digits>:<byte count>" of `bytes`: what a scene records of a sidecar it wrote,
/// to recognise the file when it reads it back.
std::string content_digest(const std::string& bytes);

/// Directory part of a path ("" for a bare file name).
std::string parent_dir(const std::string& path);

/// Joins `rel` to `dir` unless `rel` is absolute.
std::string join_path(const std::string& dir, const std::string& rel);

/// Where a file a scene names (`rel`, relative, already checked to stay below its folder) is
/// read from: the scene's folder `scene_dir` if it is there, else the first folder of the
/// environment's LEMAN_ASSET_PATH (':'-separated) that holds it, else the scene's folder (whose
/// path the "missing file" error then names). Files are only ever written to the scene's folder.
std::string find_asset(const std::string& scene_dir, const std::string& rel);

}  // namespace leman

// Files: the one way LEMAN reads an input file (a regular file only, its size checked before
// reading) and the one way it writes (a temporary file made beside the target with mkstemp,
// flushed, renamed over it), and where files a scene names are looked for (inside its folder).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace leman {

/// Largest file read_file takes into memory (4 GiB).
constexpr uint64_t kMaxReadBytes = uint64_t(4) << 30;

/// Reads a whole file. `path` is resolved first (a symbolic link the caller names is followed),
/// then the file itself is opened without following links and without blocking, and refused
/// unless it is a regular file: a folder, a FIFO, a device or a socket is an error, never a read
/// without end. Throws Error naming the path when it cannot be read, or when it is larger than
/// `max_bytes` or the memory budget (checked before any memory is taken).
std::string read_file(const std::string& path, uint64_t max_bytes = kMaxReadBytes);

/// Throws Error (the same message as read_file's) unless `path` names a regular file, for
/// readers that open the file themselves (a library's own reader).
void check_regular_file(const std::string& path);

/// Checks that `path` may be written as a file: a name is given, its folder exists, and it is not
/// a folder, a socket, a FIFO or a device (a symbolic link is replaced, never written through).
/// Throws Error naming the path.
void check_write_target(const std::string& path);

/// Writes `data` to `path` atomically: a temporary file beside it (mkstemp: a fresh name,
/// created exclusively, so no planted link redirects it) is written, flushed to disk and renamed
/// over `path`, so a crash leaves either the old file or the new one. With `keep_backup` the
/// file it replaces stays as "<path>.bak". On failure nothing new is left behind. Throws Error.
void write_file_atomic(const std::string& path, const std::string& data, bool keep_backup = false);

/// Several files written as one: add() stages each into a flushed temporary file beside it;
/// commit() renames them over their targets in the order they were added (so sidecars go before
/// the scene that names them). A FileSet destroyed before commit() removes what it staged:
/// a failure on the way leaves every target as it was and no temporary file behind.
class FileSet {
 public:
  FileSet() = default;
  FileSet(const FileSet&) = delete;
  FileSet& operator=(const FileSet&) = delete;
  ~FileSet();
  /// Stages `data` for `path` (checked with check_write_target). Throws Error.
  void add(const std::string& path, const std::string& data, bool keep_backup = false);
  /// Renames every staged file into place. Throws Error (the files not yet renamed are removed).
  void commit();

 private:
  struct Staged {
    std::string path, temp;
    bool keep_backup;
  };
  std::vector<Staged> staged_;
};

/// True when `a` and `b` name the same existing file (same device and inode).
bool same_file(const std::string& a, const std::string& b);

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
/// path the "missing file" error then names). The file found must resolve (symbolic links
/// followed) to a file inside the folder it was found in: one that leads out of it is refused
/// (Error) before anything of it is read. Files are only ever written to the scene's folder.
std::string find_asset(const std::string& scene_dir, const std::string& rel);

}  // namespace leman

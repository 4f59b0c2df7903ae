#include "core/files.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>

#include "core/error.h"
#include "core/memory.h"

namespace leman {
namespace {

std::string why() { return std::strerror(errno); }

const char* kind_of(mode_t m) {
  if (S_ISDIR(m)) return "a folder";
  if (S_ISFIFO(m)) return "a FIFO (named pipe)";
  if (S_ISCHR(m)) return "a character device";
  if (S_ISBLK(m)) return "a block device";
  if (S_ISSOCK(m)) return "a socket";
  if (S_ISLNK(m)) return "a symbolic link";
  return "not a regular file";
}

// The resolved path (every symbolic link followed), or "" with errno set.
std::string real_path(const std::string& path) {
  char* r = ::realpath(path.c_str(), nullptr);
  if (!r) return "";
  std::string out = r;
  std::free(r);
  return out;
}

// The process's file-mode mask, read without changing it (umask() would, for every thread).
mode_t current_umask() {
  static const mode_t mask = [] {
    std::ifstream in("/proc/self/status");
    std::string key;
    while (in >> key)
      if (key == "Umask:") {
        std::string v;
        in >> v;
        return mode_t(std::strtol(v.c_str(), nullptr, 8));
      }
    return mode_t(022);
  }();
  return mask;
}

// Writes all of `data` to `fd`; false (errno set) on failure.
bool write_all(int fd, const std::string& data) {
  size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      if (n == 0) errno = EIO;
      return false;
    }
    done += size_t(n);
  }
  return true;
}

// A new, exclusively created temporary file "<path><suffix>XXXXXX" holding `data`, flushed to
// disk. Returns its name; throws Error (removing it) on failure.
std::string write_temp(const std::string& path, const std::string& suffix, const std::string& data) {
  std::string name = path + suffix + "XXXXXX";
  const int fd = ::mkstemp(name.data());
  check(fd >= 0, path + ": cannot create a temporary file beside it (" + why() + ")");
  ::fchmod(fd, 0644 & ~current_umask());  // mkstemp makes it private; a saved file is not
  if (!write_all(fd, data) || ::fsync(fd) != 0) {
    const std::string w = why();
    ::close(fd);
    ::unlink(name.c_str());
    throw Error(path + ": write failed (" + w + ")");
  }
  if (::close(fd) != 0) {
    const std::string w = why();
    ::unlink(name.c_str());
    throw Error(path + ": flush failed (" + w + ")");
  }
  return name;
}

void sync_folder(const std::string& path) {
  const std::string dir = parent_dir(path).empty() ? "." : parent_dir(path);
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

// The previous version of `path` as a temporary name beside it (a hard link, else a copy), to
// become <path>.bak once the new file is in place; "" when there is no previous version.
std::string stage_backup(const std::string& path) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return "";
  for (int attempt = 0; attempt < 100; ++attempt) {
    std::string name = path + ".bak.tmp.XXXXXX";
    const int fd = ::mkstemp(name.data());  // a fresh name; the link takes its place
    check(fd >= 0, path + ": cannot keep the backup (" + why() + ")");
    ::close(fd);
    ::unlink(name.c_str());
    if (::link(path.c_str(), name.c_str()) == 0) return name;
    if (errno == EEXIST) continue;
    break;  // the file system has no hard links: copy
  }
  return write_temp(path, ".bak.tmp.", read_file(path));
}

}  // namespace

void check_regular_file(const std::string& path) {
  check(!path.empty(), "an empty file name: nothing to read");
  struct stat st {};
  check(::stat(path.c_str(), &st) == 0, path + ": cannot open for reading (" + why() + ")");
  if (!S_ISREG(st.st_mode))
    throw Error(path + ": is " + kind_of(st.st_mode) + ", not a regular file; LEMAN reads only regular files");
}

std::string read_file(const std::string& path, uint64_t max_bytes) {
  check(!path.empty(), "an empty file name: nothing to read");
  const std::string real = real_path(path);
  check(!real.empty(), path + ": cannot open for reading (" + why() + ")");
  // Opened without following a link (a link swapped in since realpath is refused) and without
  // blocking (a FIFO would wait for a writer forever); then only a regular file is read.
  const int fd = ::open(real.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
  check(fd >= 0, path + ": cannot open for reading (" + why() + ")");
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    const std::string kind = ::fstat(fd, &st) == 0 ? kind_of(st.st_mode) : why();
    ::close(fd);
    throw Error(path + ": is " + kind + ", not a regular file; LEMAN reads only regular files");
  }
  const uint64_t size = uint64_t(st.st_size);
  try {
    check(size <= max_bytes, path + ": " + std::to_string(size >> 20) + " MiB is larger than the " +
                                 std::to_string(max_bytes >> 20) + " MiB LEMAN reads of such a file; refusing it");
    check_memory(double(size), path + ": reading it", "the file is too large for this machine's budget");
  } catch (const Error&) {
    ::close(fd);
    throw;
  }
  std::string data(size, '\0');
  size_t done = 0;
  while (done < size) {
    const ssize_t n = ::read(fd, data.data() + done, size - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const std::string w = why();
      ::close(fd);
      throw Error(path + ": read error (" + w + ")");
    }
    if (n == 0) break;  // the file shrank while being read: what is there
    done += size_t(n);
  }
  ::close(fd);
  data.resize(done);
  return data;
}

void check_write_target(const std::string& path) {
  check(!path.empty(), "an empty file name: nothing to write");
  check(path.back() != '/', path + ": names a folder; a file name is needed");
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0) {
    if (S_ISLNK(st.st_mode)) {
      // The link itself is replaced; a link to something that is not a file is refused, as
      // the target itself would be.
      struct stat target {};
      if (::stat(path.c_str(), &target) == 0 && !S_ISREG(target.st_mode))
        throw Error(path + ": is a link to " + kind_of(target.st_mode) + "; refusing to replace it");
    } else if (!S_ISREG(st.st_mode)) {
      throw Error(path + ": is " + std::string(kind_of(st.st_mode)) + "; refusing to write over it");
    }
  }
  const std::string dir = parent_dir(path).empty() ? "." : parent_dir(path);
  if (::stat(dir.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
    throw Error(path + ": cannot write it: its folder " + dir + " does not exist");
}

FileSet::~FileSet() {
  for (const auto& s : staged_) ::unlink(s.temp.c_str());
}

void FileSet::add(const std::string& path, const std::string& data, bool keep_backup) {
  check_write_target(path);
  for (const auto& s : staged_) check(s.path != path, path + ": written twice in one save");
  staged_.push_back({path, write_temp(path, ".tmp.", data), keep_backup});
}

void FileSet::commit() {
  while (!staged_.empty()) {
    const Staged s = staged_.front();
    std::string backup;
    try {
      if (s.keep_backup) backup = stage_backup(s.path);
    } catch (const Error&) {
      throw Error(s.path + ": cannot keep the backup " + s.path + ".bak");  // the destructor cleans up
    }
    if (::rename(s.temp.c_str(), s.path.c_str()) != 0) {
      const std::string w = why();
      if (!backup.empty()) ::unlink(backup.c_str());
      throw Error(s.path + ": rename failed (" + w + ")");
    }
    staged_.erase(staged_.begin());
    // The previous version becomes <path>.bak only now that the new one is in place.
    if (!backup.empty() && ::rename(backup.c_str(), (s.path + ".bak").c_str()) != 0) ::unlink(backup.c_str());
    sync_folder(s.path);  // the rename itself reaches the disk with the folder
  }
}

void write_file_atomic(const std::string& path, const std::string& data, bool keep_backup) {
  FileSet files;
  files.add(path, data, keep_backup);
  files.commit();
}

bool same_file(const std::string& a, const std::string& b) {
  struct stat sa {}, sb {};
  return ::stat(a.c_str(), &sa) == 0 && ::stat(b.c_str(), &sb) == 0 && sa.st_dev == sb.st_dev &&
         sa.st_ino == sb.st_ino;
}

std::string parent_dir(const std::string& path) {
  const auto slash = path.find_last_of('/');
  if (slash == std::string::npos) return "";
  return path.substr(0, slash == 0 ? 1 : slash);
}

std::string join_path(const std::string& dir, const std::string& rel) {
  if (rel.empty() || rel[0] == '/' || dir.empty()) return rel;
  return dir.back() == '/' ? dir + rel : dir + "/" + rel;
}

std::string content_digest(const std::string& bytes) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ull;
  char out[64];
  std::snprintf(out, sizeof out, "fnv1a64:%016llx:%zu", static_cast<unsigned long long>(h), bytes.size());
  return out;
}

namespace {

// `candidate` (found under `base`) resolved; Error when it leads outside `base`.
void check_inside(const std::string& base, const std::string& candidate, const char* folder) {
  const std::string root = real_path(base.empty() ? "." : base);
  const std::string real = real_path(candidate);
  if (root.empty() || real.empty()) return;  // the read names the problem
  const bool inside = real.size() > root.size() &&
                      real.compare(0, root.size(), root) == 0 &&
                      (root.back() == '/' || real[root.size()] == '/');
  if (!inside)
    throw Error(candidate + ": leads outside " + folder + " (through a symbolic link); refusing to read it");
}

}  // namespace

std::string find_asset(const std::string& scene_dir, const std::string& rel) {
  const std::string local = join_path(scene_dir, rel);
  struct stat st;
  if (rel.empty() || rel[0] == '/') return local;
  if (::lstat(local.c_str(), &st) == 0) {
    check_inside(scene_dir, local, "the scene's folder");
    return local;
  }
  const char* env = std::getenv("LEMAN_ASSET_PATH");
  const std::string list = env ? env : "";
  size_t start = 0;
  while (start < list.size()) {
    const size_t colon = std::min(list.find(':', start), list.size());
    const std::string dir = list.substr(start, colon - start);
    start = colon + 1;
    if (dir.empty()) continue;
    const std::string candidate = join_path(dir, rel);
    if (::stat(candidate.c_str(), &st) == 0 && S_ISREG(st.st_mode)) {
      check_inside(dir, candidate, "its asset folder");
      return candidate;
    }
  }
  return local;
}

}  // namespace leman

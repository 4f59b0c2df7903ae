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
#include <sstream>

#include "core/error.h"

namespace leman {

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  check(bool(in), path + ": cannot open for reading (" + std::strerror(errno) + ")");
  struct stat st;
  if (::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode))
    check(uint64_t(st.st_size) <= kMaxReadBytes,
          path + ": " + std::to_string(uint64_t(st.st_size) >> 20) + " MiB is larger than the " +
              std::to_string(kMaxReadBytes >> 20) + " MiB LEMAN reads into memory; refusing it");
  std::ostringstream ss;
  ss << in.rdbuf();
  check(!in.bad(), path + ": read error");
  return ss.str();
}

void write_file_atomic(const std::string& path, const std::string& data, bool keep_backup) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  check(fd >= 0, path + ": cannot create temporary file (" + std::strerror(errno) + ")");
  size_t done = 0;
  while (done < data.size()) {
    ssize_t n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      throw Error(path + ": write failed (" + why + ")");
    }
    done += size_t(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw Error(path + ": flush failed (" + why + ")");
  }
  if (keep_backup && ::access(path.c_str(), F_OK) == 0) {
    // The previous version stays as <path>.bak: a hard link to it, made before the rename, so
    // there is no moment without a complete file under `path`.
    const std::string bak = path + ".bak";
    ::unlink(bak.c_str());
    if (::link(path.c_str(), bak.c_str()) != 0) {
      try {
        const std::string old = read_file(path);
        write_file_atomic(bak, old, false);
      } catch (const Error&) {
        ::unlink(tmp.c_str());
        throw Error(path + ": cannot keep the backup " + bak);
      }
    }
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw Error(path + ": rename failed (" + why + ")");
  }
  // The rename itself reaches the disk with the directory.
  const std::string dir = parent_dir(path).empty() ? "." : parent_dir(path);
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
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

std::string find_asset(const std::string& scene_dir, const std::string& rel) {
  const std::string local = join_path(scene_dir, rel);
  struct stat st;
  if (rel.empty() || rel[0] == '/' || ::stat(local.c_str(), &st) == 0) return local;
  const char* env = std::getenv("LEMAN_ASSET_PATH");
  const std::string list = env ? env : "";
  size_t start = 0;
  while (start < list.size()) {
    const size_t colon = std::min(list.find(':', start), list.size());
    const std::string dir = list.substr(start, colon - start);
    start = colon + 1;
    if (dir.empty()) continue;
    const std::string candidate = join_path(dir, rel);
    if (::stat(candidate.c_str(), &st) == 0 && S_ISREG(st.st_mode)) return candidate;
  }
  return local;
}

}  // namespace leman

// Shared by the libFuzzer targets: the input as text, and the one exception a parser may throw.
// Anything else escaping a parser (another exception type, a crash, a sanitizer report, a hang)
// is a defect the fuzzer reports.
#pragma once
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <sys/stat.h>
#include <unistd.h>

#include "core/error.h"

namespace leman::fuzz {

inline std::string text(const uint8_t* data, size_t size) {
  return std::string(reinterpret_cast<const char*>(data), size);
}

/// Runs `parse`; a leman::Error (a clear message for bad input) is the expected failure.
template <typename F>
void expect_clean(F&& parse) {
  try {
    parse();
  } catch (const leman::Error&) {
  }
}

/// Aborts (a finding) with `what` when `ok` is false: for properties a parsed input must keep.
inline void require(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz property violated: %s\n", what);
    std::abort();
  }
}

/// A scratch file of this process, for parsers that read from a path.
inline std::string scratch_path(const char* ext) {
  static const std::string base = "/tmp/leman-fuzz-" + std::to_string(::getpid());
  return base + ext;
}

/// Writes bytes to `path` (plain write: the file is scratch).
inline void write_scratch(const std::string& path, const uint8_t* data, size_t size) {
  FILE* f = std::fopen(path.c_str(), "wb");
  require(f != nullptr, "cannot write the scratch file");
  if (size) std::fwrite(data, 1, size, f);
  std::fclose(f);
}

}  // namespace leman::fuzz

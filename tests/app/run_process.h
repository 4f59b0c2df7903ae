// Running a shell command from a test: its exit code and its output (stdout and stderr).
#pragma once
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <string>

namespace leman::test {

struct ProcessRun {
  int code;         ///< exit status, -1 when the process did not exit normally
  std::string out;  ///< stdout and stderr together
};

inline ProcessRun run_shell(const std::string& command) {
  const std::string cmd = command + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  std::array<char, 4096> buf;
  size_t n;
  while (p && (n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int status = p ? pclose(p) : -1;
  return {status >= 0 && WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

/// `command` (a shell word list) prefixed to run against a private Xvfb server of its own: the
/// modeler's tests' display, free of the races of `xvfb-run -a` between concurrent tests.
inline std::string headless(const std::string& command) {
  return "sh " + std::string(LEMAN_SOURCE_DIR) + "/tests/tools/headless.sh " + command;
}

/// An empty folder /tmp/<prefix><name>.
inline std::string fresh_folder(const std::string& prefix, const std::string& name) {
  const std::string d = "/tmp/" + prefix + name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

}  // namespace leman::test

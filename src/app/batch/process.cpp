#include "app/batch/process.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <filesystem>

#include "app/args.h"
#include "core/error.h"

extern char** environ;

namespace leman::app {
namespace {

// argv as the char* array exec wants; the strings stay owned by `args`.
std::vector<char*> c_strings(const std::vector<std::string>& args) {
  std::vector<char*> out;
  for (const auto& a : args) out.push_back(const_cast<char*>(a.c_str()));
  out.push_back(nullptr);
  return out;
}

// The environment with `extra` ("K=V") replacing entries of the same name.
std::vector<std::string> merged_environment(const std::vector<std::string>& extra) {
  std::vector<std::string> env;
  for (char** e = environ; e && *e; ++e) {
    const std::string entry = *e;
    const std::string key = entry.substr(0, entry.find('='));
    bool replaced = false;
    for (const auto& x : extra) replaced = replaced || x.substr(0, x.find('=')) == key;
    if (!replaced) env.push_back(entry);
  }
  env.insert(env.end(), extra.begin(), extra.end());
  return env;
}

int exit_code(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

}  // namespace

// One flag for the whole program (app/args.h): the batch runner and the command line's exit status
// read the same signal.
void catch_stop_signals() { stop_on_signals(); }

bool stop_requested() { return stop_signal() != 0; }

pid_t spawn(const std::vector<std::string>& argv, const std::string& log,
            const std::vector<std::string>& env, bool own_group) {
  check(!argv.empty() && !argv[0].empty() && argv[0][0] == '/',
        "spawn: the program needs an absolute path");
  // Everything the child needs is built before fork: between fork and exec only system calls.
  const std::vector<std::string> env_strings = merged_environment(env);
  std::vector<char*> c_argv = c_strings(argv), c_env = c_strings(env_strings);
  int fd = -1;
  if (!log.empty()) {
    fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    check(fd >= 0, log + ": cannot open the log (" + std::strerror(errno) + ")");
  }
  const pid_t pid = ::fork();
  if (pid < 0) {
    if (fd >= 0) ::close(fd);
    throw Error("cannot start " + argv[0] + " (" + std::strerror(errno) + ")");
  }
  if (pid == 0) {
    if (own_group) ::setpgid(0, 0);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
    }
    sigset_t none;
    sigemptyset(&none);
    ::sigprocmask(SIG_SETMASK, &none, nullptr);
    ::execve(c_argv[0], c_argv.data(), c_env.data());
    const char msg[] = "leman: cannot execute the child program\n";
    (void)!::write(2, msg, sizeof msg - 1);
    ::_exit(127);
  }
  if (fd >= 0) ::close(fd);
  return pid;
}

std::optional<int> poll_child(pid_t pid) {
  int status = 0;
  const pid_t r = ::waitpid(pid, &status, WNOHANG);
  if (r == 0) return std::nullopt;
  if (r < 0) return errno == EINTR ? std::nullopt : std::optional<int>(-1);
  return exit_code(status);
}

int wait_child(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return exit_code(status);
}

Captured run_capture(const std::vector<std::string>& argv) {
  Captured c;
  int fds[2];
  if (argv.empty() || ::pipe2(fds, O_CLOEXEC) != 0) return c;
  std::vector<char*> c_argv = c_strings(argv);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    return c;
  }
  if (pid == 0) {
    ::dup2(fds[1], 1);
    ::dup2(fds[1], 2);
    ::execvp(c_argv[0], c_argv.data());
    ::_exit(127);
  }
  ::close(fds[1]);
  std::array<char, 4096> buf;
  for (;;) {
    const ssize_t n = ::read(fds[0], buf.data(), buf.size());
    if (n > 0)
      c.out.append(buf.data(), size_t(n));
    else if (n == 0 || errno != EINTR)
      break;
  }
  ::close(fds[0]);
  c.code = wait_child(pid);
  return c;
}

bool on_path(const std::string& name) {
  const char* path = std::getenv("PATH");
  if (!path) return false;
  const std::string p = path;
  size_t start = 0;
  while (start <= p.size()) {
    const size_t colon = std::min(p.find(':', start), p.size());
    const std::string dir = p.substr(start, colon - start);
    if (!dir.empty() && ::access((dir + "/" + name).c_str(), X_OK) == 0) return true;
    start = colon + 1;
  }
  return false;
}

std::string self_path() {
  std::array<char, 4096> buf;
  const ssize_t n = ::readlink("/proc/self/exe", buf.data(), buf.size() - 1);
  check(n > 0, "cannot find the running executable (/proc/self/exe)");
  return std::string(buf.data(), size_t(n));
}

std::string absolute_path(const std::string& path) {
  std::string p =
      std::filesystem::absolute(std::filesystem::path(path)).lexically_normal().string();
  while (p.size() > 1 && p.back() == '/') p.pop_back();
  return p;
}

std::string host_name() {
  std::array<char, 256> buf{};
  if (::gethostname(buf.data(), buf.size() - 1) != 0) return "unknown";
  return buf.data();
}

}  // namespace leman::app

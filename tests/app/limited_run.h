// Running `leman` as a hostile input's victim: in its own process group, under an address-space
// limit (RLIMIT_AS) and a wall-clock bound, its output kept; what a test needs to say "exit 1 or
// 2 with a clear message, within seconds, under 1 GB".
#pragma once
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <string>

namespace leman::test {

struct LimitedRun {
  int code = -1;           ///< exit status, -1 when it did not exit normally
  int signal = 0;          ///< the signal that ended it, if one did
  bool timed_out = false;  ///< killed at the time bound
  double seconds = 0;
  std::string out;         ///< stdout and stderr together
};

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAddressSanitizer = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kAddressSanitizer = true;
#else
constexpr bool kAddressSanitizer = false;
#endif
#else
constexpr bool kAddressSanitizer = false;
#endif

/// Runs `command` (through /bin/sh) in `dir` with stdin from /dev/null, at most `address_space`
/// bytes of address space and `seconds` of wall-clock time (then its whole process group is
/// killed).
inline LimitedRun run_limited(const std::string& dir, const std::string& command, double seconds = 60,
                              uint64_t address_space = uint64_t(1) << 30) {
  LimitedRun r;
  int pipefd[2];
  if (::pipe(pipefd) != 0) return r;
  const auto t0 = std::chrono::steady_clock::now();
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::setpgid(0, 0);
    // AddressSanitizer reserves terabytes of address space for its shadow memory at start: in
    // that build the limit would stop every run, so only the plain build bounds the memory.
    if (!kAddressSanitizer) {
      rlimit as{address_space, address_space};
      ::setrlimit(RLIMIT_AS, &as);
    }
    const int null = ::open("/dev/null", O_RDONLY);
    ::dup2(null, 0);
    ::dup2(pipefd[1], 1);
    ::dup2(pipefd[1], 2);
    ::close(pipefd[0]);
    ::close(pipefd[1]);  // only 1 and 2 hold the pipe: a server left running cannot keep it open
    if (::chdir(dir.c_str()) != 0) ::_exit(126);
    ::execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::close(pipefd[1]);
  ::setpgid(pid, pid);
  char buf[65536];
  bool open = true;
  while (open) {
    const double left = seconds - std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (left <= 0) {
      r.timed_out = true;
      ::kill(-pid, SIGKILL);
      break;
    }
    pollfd p{pipefd[0], POLLIN, 0};
    if (::poll(&p, 1, int(std::min(left, 0.2) * 1000) + 1) <= 0) continue;
    const ssize_t n = ::read(pipefd[0], buf, sizeof buf);
    if (n <= 0) open = false;
    else if (r.out.size() < (size_t(16) << 20)) r.out.append(buf, size_t(n));
  }
  ::close(pipefd[0]);
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (r.timed_out) ::kill(-pid, SIGKILL);  // anything it left running
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (WIFEXITED(status)) r.code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
  return r;
}

}  // namespace leman::test

#include "formats/sandbox.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <new>
#include <thread>

#include "core/error.h"

#if defined(__SANITIZE_ADDRESS__)
#define LEMAN_SANDBOX_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define LEMAN_SANDBOX_ASAN 1
#endif
#endif

namespace leman::model {
namespace {

using Clock = std::chrono::steady_clock;

// Address space this process holds now (bytes), from /proc/self/statm.
uint64_t address_space_now() {
  FILE* f = std::fopen("/proc/self/statm", "r");
  unsigned long pages = 0;
  if (f) {
    if (std::fscanf(f, "%lu", &pages) != 1) pages = 0;
    std::fclose(f);
  }
  return uint64_t(pages) * uint64_t(sysconf(_SC_PAGESIZE));
}

bool write_all(int fd, const char* p, size_t n) {
  while (n > 0) {
    const ssize_t k = ::write(fd, p, n);
    if (k < 0 && errno == EINTR) continue;
    if (k <= 0) return false;
    p += k;
    n -= size_t(k);
  }
  return true;
}

// The child: limits, the work, one status byte and the payload (or the error message), exit.
[[noreturn]] void child_main(int out, const std::function<std::string()>& work, const SandboxLimits& lim) {
  // A library's chatter on stdout must not mix with the command's own output.
  const int null = ::open("/dev/null", O_WRONLY);
  if (null >= 0) {
    dup2(null, STDOUT_FILENO);
    ::close(null);
  }
  const rlimit no_core{0, 0};
  setrlimit(RLIMIT_CORE, &no_core);
  // The soft limit sends SIGXCPU; the hard one, a second later, SIGKILL.
  const rlim_t cpu = rlim_t(std::ceil(lim.cpu_seconds));
  const rlimit cpu_limit{cpu, cpu + 1};
  setrlimit(RLIMIT_CPU, &cpu_limit);
  if (sandbox_limits_memory()) {
    const rlim_t as = rlim_t(address_space_now() + lim.memory_bytes);
    const rlimit as_limit{as, as};
    setrlimit(RLIMIT_AS, &as_limit);
  }
  char status = 'E';
  std::string payload;
  try {
    payload = work();
    status = 'K';
  } catch (const std::bad_alloc&) {
    status = 'M';
    payload.clear();
  } catch (const std::exception& e) {
    payload = e.what();
  } catch (...) {
    payload = "an unknown error";
  }
  const bool ok = write_all(out, &status, 1) && write_all(out, payload.data(), payload.size());
  ::_exit(ok ? 0 : 3);
}

std::string seconds(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g s", s);
  return buf;
}

// Reads the child's pipe until it closes, the deadline passes or the output is too large.
// Returns false when the child had to be stopped; `why` then says what happened.
bool read_child(int fd, pid_t pid, Clock::time_point deadline, const SandboxLimits& lim,
                std::string& data, std::string& why) {
  char buf[1 << 16];
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (left <= 0) {
      why = "did not finish within " + seconds(lim.wall_seconds) + " (stopped)";
      return false;
    }
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, int(std::min<long long>(left, 1000)));
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) {
      why = std::string("could not be read (") + std::strerror(errno) + ")";
      return false;
    }
    if (r == 0) continue;
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return true;  // closed: the child is done (or dead)
    if (data.size() + size_t(n) > lim.output_bytes + 1) {
      why = "returned more than " + std::to_string(lim.output_bytes) + " bytes (stopped)";
      return false;
    }
    data.append(buf, size_t(n));
  }
  (void)pid;
}

// Waits for the child until the deadline, then kills it. Returns its wait status.
int reap(pid_t pid, Clock::time_point deadline) {
  int status = 0;
  for (;;) {
    const pid_t r = ::waitpid(pid, &status, WNOHANG);
    if (r == pid) return status;
    if (r < 0 && errno != EINTR) return 0;
    if (Clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
      }
      return status;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

std::string signal_name(int sig) {
  const char* d = strsignal(sig);
  return std::string("signal ") + std::to_string(sig) + (d ? std::string(", ") + d : "");
}

}  // namespace

bool sandbox_limits_memory() {
#ifdef LEMAN_SANDBOX_ASAN
  return false;
#else
  return true;
#endif
}

std::string run_sandboxed(const std::function<std::string()>& work, const SandboxLimits& lim,
                          const std::string& what) {
  check(lim.cpu_seconds > 0 && lim.cpu_seconds < 1e6 && lim.wall_seconds > 0 && lim.wall_seconds < 1e6,
        what + ": the import's time limits must be positive and below 1e6 s");
  check(lim.memory_bytes > 0 && lim.output_bytes > 0, what + ": the import's memory limits must be positive");
  int fd[2];
  if (::pipe2(fd, O_CLOEXEC) != 0)
    throw Error(what + ": cannot start the reading process (" + std::strerror(errno) + ")");
  std::fflush(nullptr);  // nothing buffered is written twice
  const pid_t pid = ::fork();
  if (pid < 0) {
    const int e = errno;
    ::close(fd[0]);
    ::close(fd[1]);
    throw Error(what + ": cannot start the reading process (" + std::strerror(e) + ")");
  }
  if (pid == 0) {
    ::close(fd[0]);
    child_main(fd[1], work, lim);
  }
  ::close(fd[1]);
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(lim.wall_seconds));
  std::string data, why;
  const bool finished = read_child(fd[0], pid, deadline, lim, data, why);
  ::close(fd[0]);
  if (!finished) ::kill(pid, SIGKILL);
  const int status = reap(pid, finished ? deadline + std::chrono::seconds(2) : Clock::now());
  if (!finished) throw Error(what + ": the reader " + why);
  if (WIFSIGNALED(status)) {
    const int sig = WTERMSIG(status);
    if (sig == SIGXCPU || (sig == SIGKILL && data.empty()))
      throw Error(what + ": the reader used more than " + seconds(lim.cpu_seconds) +
                  " of CPU time, or was killed (" + signal_name(sig) + ")");
    throw Error(what + ": the reader crashed (" + signal_name(sig) +
                "); the file is damaged or not supported");
  }
  if (data.empty() || !WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw Error(what + ": the reader stopped without an answer (exit status " +
                std::to_string(WIFEXITED(status) ? WEXITSTATUS(status) : -1) + ")");
  const char tag = data[0];
  data.erase(0, 1);
  if (tag == 'K') return data;
  if (tag == 'M')
    throw Error(what + ": the reader ran out of its memory budget (" +
                std::to_string(lim.memory_bytes >> 20) + " MiB)");
  throw Error(what + ": " + data.substr(0, 400));
}

}  // namespace leman::model

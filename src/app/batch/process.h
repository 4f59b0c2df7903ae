// Child processes for the batch runner: start one with its output appended to a log, see whether
// it has ended without blocking, run one to completion with its output captured; and SIGINT /
// SIGTERM noted as a request to stop, for the caller to pass on.
#pragma once
#include <sys/types.h>

#include <optional>
#include <string>
#include <vector>

namespace leman::app {

/// From now on SIGINT and SIGTERM only set the flag stop_requested() reads (the process goes on
/// and decides how to stop; a batch passes the signal to its bakes, which stop after a frame).
void catch_stop_signals();
/// Whether SIGINT or SIGTERM arrived since catch_stop_signals().
bool stop_requested();

/// Starts argv[0] (an absolute path) with arguments argv, the environment plus `env` ("K=V"
/// entries, replacing those of the same name), stdout and stderr appended to the file `log` (or
/// inherited when `log` is empty); in a process group of its own when `own_group` (a Ctrl-C on
/// the terminal then reaches only the caller, which decides what to pass on). Returns its pid.
/// Throws Error when it cannot start.
pid_t spawn(const std::vector<std::string>& argv, const std::string& log,
            const std::vector<std::string>& env = {}, bool own_group = false);

/// The exit code of child `pid` once it has ended (128 + the signal's number when a signal
/// ended it), std::nullopt while it runs. Does not block.
std::optional<int> poll_child(pid_t pid);
/// Waits for child `pid` and returns its exit code as poll_child does.
int wait_child(pid_t pid);

struct Captured {
  int code = 127;   ///< exit code; 127 when the program could not be started
  std::string out;  ///< stdout and stderr together
};
/// Runs argv (argv[0] looked up on PATH) to completion with its output captured.
Captured run_capture(const std::vector<std::string>& argv);

/// Whether an executable `name` is on PATH.
bool on_path(const std::string& name);
/// The absolute path of the running executable (/proc/self/exe).
std::string self_path();
/// `path` made absolute against the working directory (lexically: "." and ".." resolved).
std::string absolute_path(const std::string& path);
/// This machine's host name.
std::string host_name();

}  // namespace leman::app

// formats/: other tools' files (BVH, glTF, point caches, assimp import); uses document.
// Running untrusted parsing in a child process: a crash, a hang or an allocation storm there
// becomes an Error here, and the caller gets plain bytes to validate.
#pragma once
#include <cstdint>
#include <functional>
#include <string>

namespace leman::model {

struct SandboxLimits {
  double cpu_seconds = 60;    ///< CPU time of the child (RLIMIT_CPU)
  double wall_seconds = 120;  ///< real time before the child is killed
  /// Address space the child may take beyond what it inherits at the fork (RLIMIT_AS). Not
  /// applied in an AddressSanitizer build, whose shadow memory needs terabytes of address space.
  uint64_t memory_bytes = uint64_t(2) << 30;
  uint64_t output_bytes = uint64_t(1) << 30;  ///< most bytes the child may send back
};

/// Runs `work` in a forked child under `limits` and returns the bytes it returned. The child
/// starts with one thread (the caller's) and a copy of the caller's memory; it must not rely on
/// other threads. Throws Error "<what>: <why>" when the work throws (its message), runs out of
/// memory, crashes (the signal is named), passes its CPU or wall-clock time (the child is then
/// killed), or returns more than output_bytes.
std::string run_sandboxed(const std::function<std::string()>& work, const SandboxLimits& limits,
                          const std::string& what);

/// Whether address-space limits apply in this build (false under AddressSanitizer).
bool sandbox_limits_memory();

}  // namespace leman::model

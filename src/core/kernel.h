// Attributes for the innermost loops, and the processor checks that choose their versions.
#pragma once

/// Always inlined: a kernel's helpers, so each compiled version of the kernel has its own copy.
#define LEMAN_INLINE inline __attribute__((always_inline))

/// A kernel compiled twice, for the x86-64 baseline and for AVX2 (which also brings SSE4.1's
/// one-instruction floor), the version chosen once at load time for the processor it runs on.
/// Neither version contracts multiplies and adds, so both give the same results bit for bit.
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define LEMAN_WIDE __attribute__((target_clones("avx2", "default")))
#else
#define LEMAN_WIDE
#endif

namespace leman {

/// Whether the processor has AVX2 (and, for the second, fused multiply-adds too): asked once.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
inline bool processor_has_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
}
inline bool processor_has_avx2_fma() {
  static const bool yes = processor_has_avx2() && __builtin_cpu_supports("fma");
  return yes;
}
#else
inline bool processor_has_avx2() { return false; }
inline bool processor_has_avx2_fma() { return false; }
#endif

}  // namespace leman

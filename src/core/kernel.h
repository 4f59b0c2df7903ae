// Attributes for the innermost loops (the union queries).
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

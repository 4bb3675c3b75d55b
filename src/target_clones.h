#pragma once
// KDEREG_TARGET_CLONES before a function definition compiles it three times, for baseline x86-64
// (SSE2), x86-64-v3 (AVX2 + FMA) and x86-64-v4 (AVX-512), and the loader picks the best the CPU has
// (GCC on x86-64 Linux; elsewhere it expands to nothing). For the few loops whose vector width pays:
// the exact density's kernel rows (gaussian_kernel.cpp) and the consensus start's residuals
// (robust_start.cpp). Measured on the development VM (AMD EPYC with AVX-512): exact density at
// n = 250 0.066 ms (v3) → 0.040 ms (v4); see docs/BENCHMARKS.md. Private to src/.
//
// Files with clones are compiled with -ffp-contract=off where their values must not depend on the
// machine (robust_start.cpp): without it GCC fuses a·b + c into an FMA in the v3/v4 clones only.
// The kernel rows keep their FMAs (gaussian_kernel.h says what that changes).
//
// No clones under ThreadSanitizer: the clones' ifunc resolver runs during relocation, before the
// TSan runtime is up, and its instrumented entry crashes the program (seen: SEGV at start-up).
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    !defined(__SANITIZE_THREAD__)
#define KDEREG_TARGET_CLONES \
  __attribute__((target_clones("default", "arch=x86-64-v3", "arch=x86-64-v4")))
#else
#define KDEREG_TARGET_CLONES
#endif

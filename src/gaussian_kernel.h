// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The Gaussian kernel exp(−q/2) of a squared scaled distance q ≥ 0, and the row of kernel values
// that the exact evaluator's O(n²) sums are made of (the binned evaluator's scalar exact path for
// far residuals keeps libm's exp, which is faster in a scalar loop). Private to src/.
//
// gaussianKernel() is written so that a loop over it vectorises: no call, no integer conversion
// instruction (SSE2 has none for 64 bits), selects instead of branches. Method (as fdlibm's exp):
// y = −q/2 = k·ln2 + r with k = round(y / ln2) and |r| ≤ ln2/2; k is obtained by adding 1.5·2⁵²
// (the "shifter"), which leaves k in the low bits of the sum; exp(r) by its Taylor series to r¹²
// (truncation below 2·10⁻¹⁶ relative on |r| ≤ ln2/2); 2^k is built from k's bits. Within 3 ulp
// of glibc's exp on q in [0, 1416) (tests/core/test_fast_density.cpp, FastDensity.KernelIsWithinAFewUlpOfLibmExp). For q ≥ 1416
// exp(−q/2) is below the smallest normal double, and the kernel returns 0 there (also for
// q = +inf); q must not be NaN.
//
// gaussianKernelRowSum() (gaussian_kernel.cpp) is the vectorised loop. It is compiled for
// baseline x86-64 (SSE2: 2 lanes) and, with GCC on x86-64 Linux, for x86-64-v3 (AVX2 + FMA: 4
// lanes, the polynomial in fused multiply-adds) and x86-64-v4 (AVX-512: 8 lanes, the same
// operations per value), picked at load time (target_clones.h). Measured at n = 250
// (BM_DensityExact): libm's exp 0.15 ms, SSE2-only machine not measured, AVX2 without FMA
// 0.115 ms, AVX2 + FMA 0.059–0.067 ms, AVX-512 0.040 ms. With FMA the kernel values can differ in
// the last bit between a machine with AVX2 and one without: results are the same for every run
// and thread count on one machine, not bitwise across machines (each value stays within 3 ulp of
// exp). The v3 and v4 clones give the same values (accuracy study rerun: every result identical).
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace kdereg {
namespace detail {

// std::bit_cast of C++20; GCC and Clang vectorise the builtin, not a memcpy into a local.
template <class To, class From>
inline To bitCast(const From& from) {
  static_assert(sizeof(To) == sizeof(From), "bitCast needs equal sizes");
#if defined(__GNUC__) || defined(__clang__)
  return __builtin_bit_cast(To, from);
#else
  To to;
  std::memcpy(&to, &from, sizeof to);
  return to;
#endif
}

inline double gaussianKernel(double q) {
  constexpr double kLog2e = 1.4426950408889634074;
  constexpr double kLn2Hi = 6.93147180369123816490e-01;  // 32 significant bits: k·kLn2Hi is exact
  constexpr double kLn2Lo = 1.90821492927058770002e-10;
  constexpr double kShifter = 6755399441055744.0;  // 1.5 · 2⁵²
  constexpr std::uint64_t kShifterBits = 0x4338000000000000ull;
  constexpr double kMaxQ = 1416.0;
  const double y = -0.5 * (q < kMaxQ ? q : kMaxQ);  // in [−708, 0]
  const double t = y * kLog2e + kShifter;
  const double k = t - kShifter;  // round(y / ln2), exactly an integer in [−1022, 0]
  const double r = (y - k * kLn2Hi) - k * kLn2Lo;
  double p = 2.08767569878680989792e-09;  // 1/12!
  p = p * r + 2.50521083854417187751e-08;  // 1/11!
  p = p * r + 2.75573192239858906526e-07;  // 1/10!
  p = p * r + 2.75573192239858906526e-06;  // 1/9!
  p = p * r + 2.48015873015873015873e-05;  // 1/8!
  p = p * r + 1.98412698412698412698e-04;  // 1/7!
  p = p * r + 1.38888888888888888889e-03;  // 1/6!
  p = p * r + 8.33333333333333333333e-03;  // 1/5!
  p = p * r + 4.16666666666666666667e-02;  // 1/4!
  p = p * r + 1.66666666666666666667e-01;  // 1/3!
  p = p * r + 0.5;
  p = p * r + 1.0;
  p = p * r + 1.0;
  // k + 1023 in [1, 1023]: a normal double's exponent field; the subtraction wraps for k < 0.
  const std::uint64_t bits = (bitCast<std::uint64_t>(t) - kShifterBits + 1023u) << 52;
  const double scale = bitCast<double>(bits);
  return q < kMaxQ ? p * scale : 0.0;
}

// Padding of gaussianKernelRowSum()'s arrays: the widest vector (AVX-512, 8 doubles).
inline constexpr std::ptrdiff_t kKernelPad = 8;

// out[j] = gaussianKernel(‖(x[j], y[j], z[j]) − (xi, yi, zi)‖²) for j < count, and add_to[j] +=
// out[j] unless add_to is null; returns Σ out[j] in a fixed order (four interleaved partial sums,
// then pairwise), the same for every thread count. out and add_to must not overlap the inputs.
// x, y, z must be readable (finite values) and out writable up to count rounded up to a multiple
// of kKernelPad: the kernel loop runs in whole vectors and leaves junk in out[count..].
double gaussianKernelRowSum(const double* x, const double* y, const double* z, std::ptrdiff_t count,
                            double xi, double yi, double zi, double* out, double* add_to);

}  // namespace detail
}  // namespace kdereg

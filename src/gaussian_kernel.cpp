// SPDX-License-Identifier: BSD-3-Clause
#include "gaussian_kernel.h"

// Compiled with -fno-trapping-math (GCC does not vectorise the kernel's selects otherwise; no
// value changes), see CMakeLists.txt.
#include "target_clones.h"

namespace kdereg {
namespace detail {

KDEREG_TARGET_CLONES
double gaussianKernelRowSum(const double* __restrict x, const double* __restrict y,
                            const double* __restrict z, std::ptrdiff_t count, double xi, double yi,
                            double zi, double* __restrict out, double* __restrict add_to) {
  // Whole vectors of kKernelPad values up to count rounded up (the caller pads the inputs and out):
  // no scalar remainder, whose kernels each wait on a serial chain of 13 multiply-adds (rows of 75
  // values on average at n = 150 left 3.5 of them per row). Values at j >= count are not used.
  const std::ptrdiff_t padded = (count + kKernelPad - 1) / kKernelPad * kKernelPad;
  for (std::ptrdiff_t b = 0; b < padded; b += kKernelPad) {
    for (std::ptrdiff_t l = 0; l < kKernelPad; ++l) {
      const std::ptrdiff_t j = b + l;
      const double dx = x[j] - xi, dy = y[j] - yi, dz = z[j] - zi;
      out[j] = gaussianKernel(dx * dx + dy * dy + dz * dz);
    }
  }
  if (add_to != nullptr) {
    for (std::ptrdiff_t j = 0; j < count; ++j) add_to[j] += out[j];
  }
  // Σ out[j] in a fixed order: four interleaved partial sums, then pairwise.
  double s[4] = {0.0, 0.0, 0.0, 0.0};
  std::ptrdiff_t j = 0;
  for (; j + 4 <= count; j += 4) {
    s[0] += out[j];
    s[1] += out[j + 1];
    s[2] += out[j + 2];
    s[3] += out[j + 3];
  }
  for (int k = 0; j < count; ++j, ++k) s[k] += out[j];
  return (s[0] + s[1]) + (s[2] + s[3]);
}

}  // namespace detail
}  // namespace kdereg

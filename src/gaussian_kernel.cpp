#include "gaussian_kernel.h"

// Compiled with -fno-trapping-math (GCC does not vectorise the kernel's selects otherwise; no
// value changes), see CMakeLists.txt.
// No clones under ThreadSanitizer: the clones' ifunc resolver runs during relocation, before the
// TSan runtime is up, and its instrumented entry crashes the program (seen: SEGV at start-up).
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    !defined(__SANITIZE_THREAD__)
#define KDEREG_KERNEL_CLONES __attribute__((target_clones("default", "arch=x86-64-v3")))
#else
#define KDEREG_KERNEL_CLONES
#endif

namespace kdereg {
namespace detail {

KDEREG_KERNEL_CLONES
void gaussianKernelRow(const double* __restrict x, const double* __restrict y,
                       const double* __restrict z, std::ptrdiff_t count, double xi, double yi,
                       double zi, double* __restrict out) {
  for (std::ptrdiff_t j = 0; j < count; ++j) {
    const double dx = x[j] - xi, dy = y[j] - yi, dz = z[j] - zi;
    out[j] = gaussianKernel(dx * dx + dy * dy + dz * dz);
  }
}

double sumInFixedOrder(const double* v, std::ptrdiff_t count) {
  double s[4] = {0.0, 0.0, 0.0, 0.0};
  std::ptrdiff_t j = 0;
  for (; j + 4 <= count; j += 4) {
    s[0] += v[j];
    s[1] += v[j + 1];
    s[2] += v[j + 2];
    s[3] += v[j + 3];
  }
  for (int k = 0; j < count; ++j, ++k) s[k] += v[j];
  return (s[0] + s[1]) + (s[2] + s[3]);
}

}  // namespace detail
}  // namespace kdereg

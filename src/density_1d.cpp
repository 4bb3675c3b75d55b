// SPDX-License-Identifier: BSD-3-Clause
// The kernel density of scalar residuals (density_1d.h).
#include "density_1d.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace kdereg::detail {

void density1dExact(const double* r, Eigen::Index n, double h, bool leave_one_out, double* out) {
  std::vector<Eigen::Index> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), Eigen::Index(0));
  std::stable_sort(order.begin(), order.end(),
                   [&](Eigen::Index a, Eigen::Index b) { return r[a] < r[b]; });
  std::vector<double> sorted(static_cast<std::size_t>(n));
  for (Eigen::Index k = 0; k < n; ++k) sorted[static_cast<std::size_t>(k)] = r[order[static_cast<std::size_t>(k)]];
  const double reach = kDensity1dCut * h, inv = 1.0 / h;
  std::size_t lo = 0, hi = 0;
  for (std::size_t k = 0; k < sorted.size(); ++k) {
    const double x = sorted[k];
    while (sorted[lo] < x - reach) ++lo;
    while (hi < sorted.size() && sorted[hi] <= x + reach) ++hi;
    double sum = 0.0;
    for (std::size_t j = lo; j < hi; ++j) {
      const double u = (sorted[j] - x) * inv;
      sum += std::exp(-0.5 * u * u);
    }
    out[order[k]] = leave_one_out ? sum - 1.0 : sum;
  }
}

void density1dBinned(const double* r, Eigen::Index n, double h, bool leave_one_out, double lo,
                     double hi, double* out) {
  const double step = h / kDensity1dNodesPerBandwidth, inv = 1.0 / step;
  const auto nodes = static_cast<Eigen::Index>(std::ceil((hi - lo) * inv)) + 2;
  const auto half = static_cast<Eigen::Index>(std::ceil(kDensity1dCut * kDensity1dNodesPerBandwidth));
  std::vector<double> mass(static_cast<std::size_t>(nodes), 0.0);
  const double top = static_cast<double>(nodes - 1);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double x = (r[i] - lo) * inv;
    if (!(x >= 0.0 && x < top)) continue;
    const auto c = static_cast<std::size_t>(x);
    const double f = x - static_cast<double>(c);
    mass[c] += 1.0 - f;
    mass[c + 1] += f;
  }
  std::vector<double> taps(static_cast<std::size_t>(half + 1));
  for (Eigen::Index k = 0; k <= half; ++k) {
    const double u = static_cast<double>(k) / kDensity1dNodesPerBandwidth;
    taps[static_cast<std::size_t>(k)] = std::exp(-0.5 * u * u);
  }
  // Convolution over the non-zero nodes only (a gross error's node touches 2 · half + 1 nodes).
  std::vector<double> value(static_cast<std::size_t>(nodes), 0.0);
  for (Eigen::Index c = 0; c < nodes; ++c) {
    const double m = mass[static_cast<std::size_t>(c)];
    if (m == 0.0) continue;
    const Eigen::Index a = std::max<Eigen::Index>(0, c - half);
    const Eigen::Index b = std::min<Eigen::Index>(nodes - 1, c + half);
    for (Eigen::Index j = a; j <= b; ++j) {
      value[static_cast<std::size_t>(j)] += m * taps[static_cast<std::size_t>(std::abs(j - c))];
    }
  }
  const double t0 = taps[0], t1 = taps[1];
  for (Eigen::Index i = 0; i < n; ++i) {
    const double x = (r[i] - lo) * inv;
    if (!(x >= 0.0 && x < top)) {
      out[i] = leave_one_out ? 0.0 : 1.0;
      continue;
    }
    const auto c = static_cast<std::size_t>(x);
    const double f = x - static_cast<double>(c);
    const double at = (1.0 - f) * value[c] + f * value[c + 1];
    // Its own binned kernel, interpolated at itself.
    const double self = t0 * ((1.0 - f) * (1.0 - f) + f * f) + 2.0 * f * (1.0 - f) * t1;
    out[i] = leave_one_out ? std::max(at - self, 0.0) : at - self + 1.0;
  }
}

}  // namespace kdereg::detail

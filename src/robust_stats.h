// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The robust statistics of the core, one definition each: the MAD's consistency constant, the
// median (two variants, named for what they return at an even count), an order statistic by rank
// and a quantile by rank ⌊q (n − 1)⌋. Each call site keeps the variant its results were measured
// with: the estimator's bandwidth rule and the hand-eye solvers average the two middle values;
// the density grids' boxes, the weight cap and the adaptive final loss take the upper one (one
// selection instead of two). Private to src/.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>
#include <vector>

#include "kdereg/errors.h"

namespace kdereg::detail {

/// 1 / Φ⁻¹(3/4): 1.4826 · MAD is the standard deviation of Gaussian values.
inline constexpr double kMadToSigma = 1.482602218505602;
/// The same constant to four decimals, as the hand-eye report's outlier rule states it
/// (outlierThreshold(), "median(r) + 3 * 1.4826 * MAD(r)"): its users compare against that text.
inline constexpr double kMadToSigmaStated = 1.4826;

/// The value of rank r (0-based) of v, by partial sort (v is reordered). InvalidInput naming
/// `what` when v is empty; r must be below v.size().
inline double valueOfRank(std::vector<double>& v, std::size_t r, const char* what) {
  if (v.empty()) throw InvalidInput(std::string(what) + ": the median or quantile of no values");
  const auto at = v.begin() + static_cast<std::ptrdiff_t>(r);
  std::nth_element(v.begin(), at, v.end());
  return *at;
}

/// The value of rank r of v after valueOfRank(v, mid, ...) partitioned it about rank mid: the
/// selection runs on the side of mid that holds rank r only (the same value, less work).
inline double valueOfRankBeside(std::vector<double>& v, std::size_t r, std::size_t mid) {
  const auto b = v.begin();
  if (r < mid) {
    std::nth_element(b, b + static_cast<std::ptrdiff_t>(r), b + static_cast<std::ptrdiff_t>(mid));
  } else if (r > mid) {
    std::nth_element(b + static_cast<std::ptrdiff_t>(mid) + 1, b + static_cast<std::ptrdiff_t>(r),
                     v.end());
  }
  return v[r];
}

/// The rank ⌊q (n − 1)⌋ of lowerQuantile(), q in [0, 1].
inline std::size_t lowerQuantileRank(std::size_t n, double q) {
  return static_cast<std::size_t>(std::floor(q * (n == 0 ? 0.0 : static_cast<double>(n - 1))));
}

/// The upper median: the value of rank ⌊n / 2⌋ (the middle one for odd n, the larger of the two
/// middle ones for even n). v is reordered.
inline double upperMedian(std::vector<double>& v, const char* what) {
  return valueOfRank(v, v.size() / 2, what);
}

/// The median: the middle value for odd n, the mean of the two middle values for even n. v is
/// reordered.
inline double median(std::vector<double>& v, const char* what) {
  const double upper = upperMedian(v, what);
  if (v.size() % 2 == 1) return upper;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  return 0.5 * (*std::max_element(v.begin(), mid) + upper);
}

/// median() of a copy, NaN for no values (the hand-eye solvers' reports).
inline double medianOrNaN(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  return median(v, "kdereg");
}

/// The value of rank ⌊q (n − 1)⌋, q in [0, 1]. v is reordered.
inline double lowerQuantile(std::vector<double>& v, double q, const char* what) {
  return valueOfRank(v, lowerQuantileRank(v.size(), q), what);
}

/// The value of rank ⌈q (n − 1)⌉, q in [0, 1]. v is reordered.
inline double upperQuantile(std::vector<double>& v, double q, const char* what) {
  const double last = v.empty() ? 0.0 : static_cast<double>(v.size() - 1);
  return valueOfRank(v, static_cast<std::size_t>(std::ceil(q * last)), what);
}

}  // namespace kdereg::detail

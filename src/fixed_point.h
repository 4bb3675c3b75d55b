// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The fixed-point scale of the density grid's deposits (density_grid.h: the passes and
// densityWeightsBinned()): each residual's linear-binning deposit on a node is its trilinear weight w ≤ 1 as
// round(w · 2^shift), an integer ≤ 2^shift, so a node that n residuals reach sums to at most
// n · 2^shift. The shift is the largest one that keeps that below 4·10¹⁸ < 2⁶³: no int64 node
// count can overflow for any n, and integer sums are exact in any order (the thread count changes
// no value). Private to src/.
#include <cstdint>

namespace kdereg::detail {

/// The largest shift ≤ max_shift with n · 2^shift < 4·10¹⁸ (0 for n ≥ 4·10¹⁸, which no caller
/// reaches: estimate() takes at most PairView::kMaxPairs pairs).
inline int fixedPointShift(std::uint64_t n, int max_shift) {
  constexpr std::uint64_t kBound = 4000000000000000000ull;  // 4·10¹⁸
  int shift = max_shift;
  while (shift > 0 && n > ((kBound - 1) >> shift)) --shift;  // n · 2^shift ≤ kBound − 1
  return shift;
}

}  // namespace kdereg::detail

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Deterministic subsampling shared by the bandwidth rule and the binned evaluator. Private to src/.
#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <vector>

namespace kdereg::detail {

/// Index of the j-th residual of a subsample that takes one residual per window of `stride`:
/// j·stride + (splitmix64(j) mod stride), at most n − 1. Unlike every stride-th residual it cannot
/// alias with a periodic pattern in the input order: with every 10th pair an outlier and a stride
/// that is a multiple of 10, a strided sample holds only outliers (at 2e7 pairs that makes the
/// bandwidth ~100× too wide and one density evaluation take minutes).
inline Eigen::Index jitteredIndex(Eigen::Index j, Eigen::Index stride, Eigen::Index n) {
  std::uint64_t z = static_cast<std::uint64_t>(j) + 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  const Eigen::Index offset = static_cast<Eigen::Index>(z % static_cast<std::uint64_t>(stride));
  return std::min(j * stride + offset, n - 1);
}

/// The pairs of a subsample drawn from those whose state byte has `bit` (m of the n): all m below
/// 2 · size, else one per window of m / size of them (the j-th pick is the flagged pair of rank
/// jitteredIndex(j, m / size, m)), so the sample holds size to 2 · size − 1 pairs however few of
/// the n are flagged. Indices in ascending order; with every pair flagged (m = n) the ranks are
/// the indices and the state is not read.
inline std::vector<Eigen::Index> sampleFlagged(const std::uint8_t* state, Eigen::Index n,
                                               std::uint8_t bit, Eigen::Index m,
                                               Eigen::Index size) {
  std::vector<Eigen::Index> picks;
  if (m < 2 * size) {
    picks.reserve(static_cast<std::size_t>(m));
    for (Eigen::Index k = 0; k < n; ++k) {
      if (state[k] & bit) picks.push_back(k);
    }
    return picks;
  }
  const Eigen::Index stride = m / size;
  const Eigen::Index count = (m + stride - 1) / stride;
  picks.reserve(static_cast<std::size_t>(count));
  // Ranks ascend with j, so one scan of the state finds them all (k: the pair of rank `rank`).
  Eigen::Index k = -1, rank = -1;
  for (Eigen::Index j = 0; j < count; ++j) {
    const Eigen::Index want = jitteredIndex(j, stride, m);
    if (m == n) {
      picks.push_back(want);
      continue;
    }
    while (rank < want) {
      ++k;
      rank += (state[k] & bit) ? 1 : 0;
    }
    picks.push_back(k);
  }
  return picks;
}

}  // namespace kdereg::detail

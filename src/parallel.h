// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// KDEREG_OMP(omp ...) expands to the OpenMP pragma when the core is built with OpenMP
// (KDEREG_USE_OPENMP and a compiler that has it) and to nothing otherwise, so a build without
// OpenMP has no -Wunknown-pragmas warnings. Private to src/.
#ifdef _OPENMP
#define KDEREG_OMP(...) _Pragma(#__VA_ARGS__)
#else
#define KDEREG_OMP(...)
#endif

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <vector>

namespace kdereg {
namespace detail {

// Pairs per block of the passes over all pairs (moment sums, acceptance rule, residuals): below
// one block a pass is a plain serial loop (the hand-eye scale), from there on the blocks are
// split over the threads. Parallel blocks write per-pair flags as bytes (std::vector<std::uint8_t>),
// never into a std::vector<bool>, whose bits share words.
inline constexpr Eigen::Index kPassBlock = 16384;

// pass(lo, hi) over the blocks [begin + b·kPassBlock, …) of [begin, end), on all threads from two
// blocks up, the block results combined by add(sum, part) in block order starting from the first
// block's: the blocks are fixed by the range alone, so the result is the same for any thread
// count. With one block (or none) it is the single call pass(begin, end).
template <typename Pass, typename Add>
auto blockSum(Eigen::Index begin, Eigen::Index end, const Pass& pass, const Add& add) {
  const Eigen::Index blocks = (end - begin + kPassBlock - 1) / kPassBlock;
  if (blocks <= 1) return pass(begin, end);
  std::vector<decltype(pass(begin, end))> part(static_cast<std::size_t>(blocks));
  // Blocks dealt round-robin, so two threads' shares differ by at most one block: ICP's 1.66·10⁵
  // pairs are 11 blocks, 5 full ones plus the short last against 5 full, where the contiguous
  // split gave one thread 6 full blocks (98k pairs against 68k). Which thread sums a block changes
  // no value.
KDEREG_OMP(omp parallel for schedule(static, 1))
  for (Eigen::Index b = 0; b < blocks; ++b) {
    const Eigen::Index lo = begin + b * kPassBlock;
    part[static_cast<std::size_t>(b)] = pass(lo, std::min(end, lo + kPassBlock));
  }
  auto sum = part[0];
  for (std::size_t b = 1; b < part.size(); ++b) add(sum, part[b]);
  return sum;
}

}  // namespace detail
}  // namespace kdereg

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

#ifdef _OPENMP
#include <omp.h>
#endif

namespace kdereg {
namespace detail {

// Items (pairs, grid nodes) from which a loop runs on all threads. Below it every loop is serial:
// a parallel region costs a barrier, and on a host whose cores are busy with other work a barrier
// waits for a descheduled thread (a scheduler time slice, milliseconds), which made one estimate of
// 10⁴ pairs take 120 ms instead of 1.6 ms (docs/BENCHMARKS.md). With blocks of 2048 pairs that is
// 32 blocks; at 10⁴ pairs the two threads gained nothing measurable.
inline constexpr Eigen::Index kParallelMinItems = Eigen::Index(1) << 16;

// Pairs per block of the passes over all pairs (moment sums, acceptance rule, residuals): below
// one block a pass is a plain serial loop (the hand-eye scale), from there on the blocks are
// split over the threads. Parallel blocks write per-pair flags as bytes (std::vector<std::uint8_t>),
// never into a std::vector<bool>, whose bits share words.
inline constexpr Eigen::Index kPassBlock = 16384;

// The one block reducer of the core: pass(b, lo, hi) over the blocks [begin + b·block, …) of
// [begin, end), on all threads from kParallelMinItems on, the block results combined by add(sum, part)
// in block order starting from the first block's: the blocks are fixed by the range and the block
// size alone, so the result is the same for any thread count. With one block (or none) it is the
// single call pass(0, begin, end). The callers' block sizes: kPassBlock for passes over 3×N
// doubles, 2048 for the large-n passes over a PairView (passes.h).
template <typename Pass, typename Add>
auto blockReduce(Eigen::Index begin, Eigen::Index end, Eigen::Index block, const Pass& pass,
                 const Add& add) {
  const Eigen::Index blocks = (end - begin + block - 1) / block;
  if (blocks <= 1) return pass(Eigen::Index(0), begin, end);
  std::vector<decltype(pass(Eigen::Index(0), begin, end))> part(static_cast<std::size_t>(blocks));
  // Blocks dealt round-robin, so two threads' shares differ by at most one block: ICP's 1.66·10⁵
  // pairs are 11 blocks of kPassBlock, 5 full ones plus the short last against 5 full, where the
  // contiguous split gave one thread 6 full blocks (98k pairs against 68k). Which thread sums a
  // block changes no value.
  [[maybe_unused]] const bool parallel = end - begin >= kParallelMinItems;
KDEREG_OMP(omp parallel for schedule(static, 1) if (parallel))
  for (Eigen::Index b = 0; b < blocks; ++b) {
    const Eigen::Index lo = begin + b * block;
    part[static_cast<std::size_t>(b)] = pass(b, lo, std::min(end, lo + block));
  }
  auto sum = part[0];
  for (std::size_t b = 1; b < part.size(); ++b) add(sum, part[b]);
  return sum;
}

// fn(b, lo, hi, thread) over the same blocks as blockReduce() (on all threads from
// kParallelMinItems on), for passes whose blocks write per-thread state (the density grid's
// counts) instead of returning a value.
template <typename Fn>
void forEachBlock(Eigen::Index begin, Eigen::Index end, Eigen::Index block, const Fn& fn) {
  const Eigen::Index blocks = (end - begin + block - 1) / block;
  if (blocks <= 1) {
    fn(Eigen::Index(0), begin, end, 0);
    return;
  }
  [[maybe_unused]] const bool parallel = end - begin >= kParallelMinItems;
KDEREG_OMP(omp parallel for schedule(static, 1) if (parallel))
  for (Eigen::Index b = 0; b < blocks; ++b) {
    int thread = 0;
#ifdef _OPENMP
    thread = omp_get_thread_num();
#endif
    const Eigen::Index lo = begin + b * block;
    fn(b, lo, std::min(end, lo + block), thread);
  }
}

// blockReduce() with blocks of kPassBlock and pass(lo, hi).
template <typename Pass, typename Add>
auto blockSum(Eigen::Index begin, Eigen::Index end, const Pass& pass, const Add& add) {
  return blockReduce(begin, end, kPassBlock,
                     [&](Eigen::Index, Eigen::Index lo, Eigen::Index hi) { return pass(lo, hi); },
                     add);
}

}  // namespace detail
}  // namespace kdereg

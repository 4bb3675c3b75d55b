// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The large-n passes' buffers kept across the estimates of one calling thread (the grid's also
// across densityWeightsBinned()'s calls), and the bound on what a call leaves behind. Private to
// src/.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace kdereg::detail {

// Kept so that a registration calling the estimator once per iteration does not fault in fresh
// pages each time (page faults cost 1–14 µs each on the hosts measured, docs/BENCHMARKS.md). During
// a call they hold n state bytes, one int64 grid per OpenMP thread and two double grids (each grid
// at most 2²² nodes, 32 MiB). When the call returns (or throws), a buffer above its keep limit is
// freed, so a calling thread keeps at most kKeptStateBytes + (threads + 2) · 8 · kKeptGridNodes
// bytes plus the row flags (kKeptGridNodes bytes): 16 MiB + (T + 2) · 8 MiB + 1 MiB for T
// OpenMP threads. The limits cover ICP's sizes (10⁶ correspondences: 10⁶ state bytes, grids
// of 10⁵ to 10⁶ nodes).
inline constexpr std::size_t kKeptStateBytes = std::size_t(1) << 24;
inline constexpr std::size_t kKeptGridNodes = std::size_t(1) << 20;

struct PassWorkspace {
  std::vector<std::uint8_t> state;
  std::vector<std::vector<std::int64_t>> counts;  // binned counts, one grid per thread
  std::vector<double> values;                     // the convolved grid
  std::vector<double> other;                      // the convolution's intermediate axis
  std::vector<std::uint8_t> rows;                 // the convolution's non-zero rows
  std::size_t largest_grid = 0;                   // nodes of the largest grid of this call

  // Frees the buffers above their keep limits.
  void trim();
  // The same for the grid's buffers only (densityWeightsBinned(), which an estimate's copied
  // rounds may call while its passes hold the state bytes).
  void trimGrids();
  // Bytes the buffers hold now (their capacities).
  std::size_t bytes() const;
};

// The calling thread's workspace.
PassWorkspace& passWorkspace();

// Trims the workspace when it goes out of scope, also when an exception leaves the call.
struct TrimOnExit {
  PassWorkspace& w;
  ~TrimOnExit() { w.trim(); }
};
struct TrimGridsOnExit {
  PassWorkspace& w;
  ~TrimGridsOnExit() { w.trimGrids(); }
};

}  // namespace kdereg::detail

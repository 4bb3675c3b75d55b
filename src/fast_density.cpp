// SPDX-License-Identifier: BSD-3-Clause
// The binned evaluator densityWeightsBinned() on the estimator's density grid (density_grid.h:
// box, fixed-point linear binning, separable convolution; trilinear interpolation with the exact
// self term, pass_kernels.h; the exact sums off the grid in fast_density_exact.cpp) and
// evaluateDensity(), which picks the evaluator.
#include "kdereg/fast_density.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "density_grid.h"
#include "fast_density_detail.h"
#include "kdereg/errors.h"
#include "parallel.h"
#include "pass_workspace.h"
#include "pass_kernels.h"
#include "target_clones.h"

namespace kdereg {
namespace {

using detail::Index;
using detail::kChunk;

// Residuals [k0, k0 + len) into a chunk's residual arrays, each with weight 1 (binned).
void loadResiduals(const double* e, Index k0, int len, detail::Chunk& c) {
  c.len = len;
  const double* at = e + 3 * k0;
  for (int i = 0; i < len; ++i) {
    c.e[0][i] = at[3 * i];
    c.e[1][i] = at[3 * i + 1];
    c.e[2][i] = at[3 * i + 2];
    c.w[i] = 1.0;
  }
}

// For every residual i in [begin, end) whose 4-node stencil lies inside the grid (cell c in
// [1, n − 3] on every axis): sums[i] = the tricubic interpolation of the convolved grid at e_i,
// minus its own binned contribution (exact: the taps k[axis][0..2] between its two binning nodes
// and the interpolation nodes), floored at 0, plus `self`; for the others outside[i] = 1 (the
// exact path). Returns the count interpolated. Written without early exits so that the loop over
// i vectorises (grid values gathered); every lane does the scalar operations in the scalar order,
// so each clone gives the same values (the file is built with -ffp-contract=off).
KDEREG_TARGET_CLONES
Index interpolateCubic(const double* __restrict e, Index begin, Index end,
                       const detail::DensityGrid& g, const double* __restrict grid,
                       const double (*k)[3], double self, double* __restrict sums,
                       std::uint8_t* __restrict outside) {
  const Index nx = g.n[0], nxy = g.n[0] * g.n[1];
  Index count = 0;
  for (Index i = begin; i < end; ++i) {
    bool in = true;
    Index c[3];
    double w[3][4];
    double own = 1.0;
#pragma GCC unroll 3
    for (int a = 0; a < 3; ++a) {
      const double t0 = (e[3 * i + a] - g.lo[a]) * g.inv[a];
      const double top = static_cast<double>(g.n[a] - 3);
      in = in && t0 >= 1.0 && t0 < top + 1.0;
      // The clamp changes nothing for residuals inside; it keeps the others' reads inside the
      // grid (their sums are not kept).
      const double t = std::min(std::max(t0, 1.0), top);
      c[a] = static_cast<Index>(t);
      const double x = t - static_cast<double>(c[a]);
      // Cubic Lagrange weights on nodes c − 1 .. c + 2.
      w[a][0] = -x * (x - 1.0) * (x - 2.0) / 6.0;
      w[a][1] = (x + 1.0) * (x - 1.0) * (x - 2.0) / 2.0;
      w[a][2] = -(x + 1.0) * x * (x - 2.0) / 2.0;
      w[a][3] = (x + 1.0) * x * (x - 1.0) / 6.0;
      // Own contribution on this axis: binned mass (1 − x, x) on nodes (c, c + 1), kernel taps
      // between them and the interpolation nodes.
      const double m0 = 1.0 - x, m1 = x;
      const double k0 = k[a][0], k1 = k[a][1], k2 = k[a][2];
      own *= w[a][0] * (m0 * k1 + m1 * k2) + w[a][1] * (m0 * k0 + m1 * k1) +
             w[a][2] * (m0 * k1 + m1 * k0) + w[a][3] * (m0 * k2 + m1 * k1);
    }
    double v = 0.0;
#pragma GCC unroll 4
    for (int dz = 0; dz < 4; ++dz) {
#pragma GCC unroll 4
      for (int dy = 0; dy < 4; ++dy) {
        const Index row = (c[2] - 1 + dz) * nxy + (c[1] - 1 + dy) * nx + (c[0] - 1);
        const double line = w[0][0] * grid[row] + w[0][1] * grid[row + 1] +
                            w[0][2] * grid[row + 2] + w[0][3] * grid[row + 3];
        v += w[2][dz] * w[1][dy] * line;
      }
    }
    const double value = std::max(v - own, 0.0) + self;
    sums[i] = in ? value : self;
    outside[i] = in ? 0 : 1;
    count += in ? 1 : 0;
  }
  return count;
}

}  // namespace

Eigen::VectorXd densityWeightsBinned(const Points& residuals, const Eigen::Vector3d& h,
                                     bool leave_one_out, const BinnedDensityOptions& options,
                                     BinnedDensityStats* stats) {
  detail::binned::checkArgs(residuals, h, leave_one_out, "densityWeightsBinned");
  if (!(options.cells_per_bandwidth >= 0.5 && options.cells_per_bandwidth <= 16.0) ||
      !(options.truncation >= 2.0 && options.truncation <= 10.0) ||
      !(options.bulk_extent > 0.0) || !std::isfinite(options.bulk_extent) ||
      !(options.margin >= 0.0 && options.margin <= options.truncation) ||
      options.max_grid_nodes < 64 || !(options.grow_tail >= 0.0 && options.grow_tail < 0.5) ||
      !(options.grow_nodes_per_residual >= 0.0) ||
      !std::isfinite(options.grow_nodes_per_residual)) {
    std::ostringstream msg;
    msg << "kdereg::densityWeightsBinned: need cells_per_bandwidth in [0.5, 16] (is "
        << options.cells_per_bandwidth << "), truncation in [2, 10] (is " << options.truncation
        << "), bulk_extent > 0 (is " << options.bulk_extent << "), margin in [0, truncation] (is "
        << options.margin << "), max_grid_nodes >= 64 (is "
        << options.max_grid_nodes << "), grow_tail in [0, 0.5) (is " << options.grow_tail
        << ") and grow_nodes_per_residual >= 0 (is " << options.grow_nodes_per_residual << ")";
    throw InvalidInput(msg.str());
  }
  const Eigen::Index n = residuals.cols();
  if (n > static_cast<Eigen::Index>(UINT32_MAX)) {
    throw InvalidInput("kdereg::densityWeightsBinned: " + std::to_string(n) +
                       " residuals are more than 2^32 - 1");
  }
  const detail::DensityGrid g = detail::gridFor(residuals, h, n, options);
  const Index nodes = g.nodes();
  const Index chunks = (n + kChunk - 1) / kChunk;
  [[maybe_unused]] const bool parallel = n >= detail::kParallelMinItems;
  int threads = 1;
#ifdef _OPENMP
  if (parallel) threads = omp_get_max_threads();
#endif
  const std::int32_t n0 = static_cast<std::int32_t>(g.n[0]);
  const std::int32_t n01 = static_cast<std::int32_t>(g.n[0] * g.n[1]);
  double top[3];
  detail::gridTop(g, top);
  const double* e = residuals.data();
  // The grid's buffers are the calling thread's workspace (pass_workspace.h: a call keeps no new
  // pages; the ones above the keep limits are freed when it returns).
  detail::PassWorkspace& ws = detail::passWorkspace();
  const detail::TrimGridsOnExit trim{ws};
  // Linear binning into one fixed-point grid per thread (integer sums: the same for any split).
  Index binned = 0;
  {
    const double unit = detail::depositUnit(static_cast<std::uint64_t>(n));
    // One grid per possible thread, all cleared: a nested call's team may have fewer threads.
    std::vector<std::vector<std::int64_t>>& counts = ws.counts;
    counts.resize(static_cast<std::size_t>(threads));
    for (auto& c : counts) c.assign(static_cast<std::size_t>(nodes), 0);
KDEREG_OMP(omp parallel num_threads(threads) if (parallel))
    {
#ifdef _OPENMP
      const int tid = omp_get_thread_num();
#else
      const int tid = 0;
#endif
      std::int64_t* mine = counts[static_cast<std::size_t>(tid)].data();
      detail::Chunk c;
      detail::Cells cells;
      detail::Masses masses;
KDEREG_OMP(omp for schedule(static) reduction(+ : binned))
      for (Index ch = 0; ch < chunks; ++ch) {
        const Index k0 = ch * kChunk;
        loadResiduals(e, k0, static_cast<int>(std::min<Index>(kChunk, n - k0)), c);
        detail::chunkCells(c, g.lo, g.inv, top, n0, n01, cells);
        detail::chunkMasses(cells, c.len, unit, masses);
        detail::depositChunk(cells, masses, c.len, mine, n0, n01);
        for (int i = 0; i < c.len; ++i) binned += cells.cell[i] >= 0 ? 1 : 0;
      }
    }
    detail::countsToValues(counts, threads, nodes, unit, ws.values);
  }
  const detail::GridTaps taps = detail::tapsFor(g, h, options);
  detail::convolveGrid(ws.values, ws.other, ws.rows, g, taps);
  const double* values = ws.values.data();
  double g0[3], g1[3];
  for (int k = 0; k < 3; ++k) {
    g0[k] = taps.g[k][0];
    g1[k] = taps.g[k].size() > 1 ? taps.g[k][1] : 0.0;
  }
  // Interpolation minus the binned self term; off the grid (or, tricubic, where the stencil
  // leaves it), the self term alone, replaced by the exact sums below.
  const double self_add = leave_one_out ? 0.0 : 1.0;
  Eigen::VectorXd sums(n);
  std::vector<std::uint8_t> outside(static_cast<std::size_t>(n));
  Index interpolated = 0;
  if (options.cubic_interpolation) {
    double k[3][3];
    for (int a = 0; a < 3; ++a) {
      for (int d = 0; d < 3; ++d) {
        k[a][d] = static_cast<std::size_t>(d) < taps.g[a].size() ? taps.g[a][static_cast<std::size_t>(d)] : 0.0;
      }
    }
KDEREG_OMP(omp parallel for schedule(static) reduction(+ : interpolated) if (parallel))
    for (Index ch = 0; ch < chunks; ++ch) {
      const Index k0 = ch * kChunk;
      interpolated += interpolateCubic(e, k0, std::min<Index>(n, k0 + kChunk), g, values,
                                       k, self_add, sums.data(), outside.data());
    }
  } else {
KDEREG_OMP(omp parallel for schedule(static) reduction(+ : interpolated) if (parallel))
    for (Index ch = 0; ch < chunks; ++ch) {
      const Index k0 = ch * kChunk;
      detail::Chunk c;
      detail::Cells cells;
      alignas(64) double ones[kChunk];
      loadResiduals(e, k0, static_cast<int>(std::min<Index>(kChunk, n - k0)), c);
      for (int i = 0; i < c.len; ++i) ones[i] = 1.0;
      detail::chunkCells(c, g.lo, g.inv, top, n0, n01, cells);
      detail::chunkDensity(c, cells, values, n0, n01, g0, g1, self_add, ones);
      for (int i = 0; i < c.len; ++i) {
        sums(k0 + i) = c.w[i];
        const bool off = cells.cell[i] < 0;
        outside[static_cast<std::size_t>(k0 + i)] = off ? 1 : 0;
        interpolated += off ? 0 : 1;
      }
    }
  }
  // The exact sums off the grid. Residuals within the cut-off of one lie outside the span of the
  // grid's nodes shrunk by the cut-off and one node (the tricubic stencil's; in scaled units, and
  // 10⁻⁶ bandwidths more for the rounding of the two coordinates).
  const detail::binned::Scaled u{e, {1.0 / h(0), 1.0 / h(1), 1.0 / h(2)}};
  double inner_lo[3], inner_hi[3];
  for (int k = 0; k < 3; ++k) {
    const double lo = g.lo[k] / h(k), hi = (g.lo[k] + top[k] / g.inv[k]) / h(k);
    const double shrink = options.truncation + 1.0 / options.cells_per_bandwidth + 1e-6;
    inner_lo[k] = lo + shrink;
    inner_hi[k] = hi - shrink;
  }
  const Index exact = detail::binned::exactOutside(u, n, outside.data(), inner_lo, inner_hi,
                                                   options.truncation, leave_one_out, sums);
  if (stats) {
    for (int k = 0; k < 3; ++k) stats->grid_nodes[k] = g.n[k];
    stats->binned = binned;
    stats->interpolated = interpolated;
    stats->exact = exact;
  }
  sums *= detail::binned::normaliser(n, h, leave_one_out);
  return sums;
}

Eigen::VectorXd evaluateDensity(const Points& residuals, const Eigen::Vector3d& h,
                                const DensityParams& params) {
  switch (params.evaluator) {
    case DensityEvaluator::Exact:
      return densityWeightsExact(residuals, h, params.leave_one_out);
    case DensityEvaluator::Binned:
      return densityWeightsBinned(residuals, h, params.leave_one_out);
    case DensityEvaluator::Auto:
      break;
  }
  if (residuals.cols() >= kBinnedDensityMinResiduals) {
    return densityWeightsBinned(residuals, h, params.leave_one_out);
  }
  return densityWeightsExact(residuals, h, params.leave_one_out);
}

}  // namespace kdereg

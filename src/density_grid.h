// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The one binned density grid: its box from a subsample of residuals, the fixed-point deposits of
// linear binning, the Gaussian's taps and the separable convolution of the binned counts (the
// cells, masses and interpolation are chunk kernels, pass_kernels.h). The passes over a PairView
// (passes.h) and the public evaluator densityWeightsBinned() (fast_density.cpp) both use it, with
// BinnedDensityOptions' defaults in the passes. Private to src/.
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "kdereg/fast_density.h"
#include "kdereg/rigid_fit.h"
#include "pass_kernels.h"

namespace kdereg::detail {

using Index = std::ptrdiff_t;

// Upper bound on the grid's nodes in the passes (8 bytes each, 32 MiB): BinnedDensityOptions'
// default.
inline constexpr Index kMaxGridNodes = Index(1) << 22;
static_assert(kMaxGridNodes == BinnedDensityOptions{}.max_grid_nodes);

// The density grid of one round: origin, nodes per unit length and node counts per axis (its
// values live in the workspace; chunkCells() maps residuals onto it).
struct DensityGrid {
  double lo[3] = {0, 0, 0};
  double inv[3] = {1, 1, 1};
  Index n[3] = {0, 0, 0};
  Index nodes() const { return n[0] * n[1] * n[2]; }
};

// The options of the estimator's density rounds: BinnedDensityOptions' defaults with trilinear
// interpolation (chunkDensity()).
inline BinnedDensityOptions passGridOptions() {
  BinnedDensityOptions o;
  o.cubic_interpolation = false;
  return o;
}

// The grid of a round from the sampled residuals (every step-th, about kGridSample of them): per
// axis the box median ± o.bulk_extent robust σ (1.4826 MAD, at least one bandwidth), grown to the
// o.grow_tail quantiles where that keeps at most o.grow_nodes_per_residual nodes per residual (of
// m) and o.max_grid_nodes, shrunk about its centre where even the MAD box exceeds o.max_grid_nodes;
// then a margin of o.margin bandwidths on every side; o.cells_per_bandwidth nodes per bandwidth.
// The margin is not the kernel's cut-off: residuals beyond the box are in the tail (beyond 4 σ on
// an axis), their densities under 1 % of the peak, and at 10⁴ pairs the cut-off's margin made 2.1
// times the nodes (41³ against 32³), the convolution being most of a round's fixed cost.
DensityGrid gridFor(const Points& sample, const Eigen::Vector3d& h, Index m,
                    const BinnedDensityOptions& o);

// Separable convolution of the binned counts with the sampled Gaussian of variance h² − Δ²/3 per
// axis (o.variance_matched: linear binning and linear interpolation each add Δ²/6; h² − Δ²/6 with
// cubic interpolation; else h²),
// scaled to keep the kernel's mass, cut off at o.truncation bandwidths. Values are in units of one
// residual's peak kernel.
struct GridTaps {
  std::vector<double> g[3];
};
GridTaps tapsFor(const DensityGrid& grid, const Eigen::Vector3d& h, const BinnedDensityOptions& o);

// The fixed-point scale of the deposits of n residuals (fixed_point.h): 2³² parts per unit of
// mass up to 9.3·10⁸ residuals, fewer above.
double depositUnit(std::uint64_t n);

// A chunk's linear-binning masses added to the grid's fixed-point counts (residuals outside the
// grid have cell −1 and are not binned). Integer sums: exact in any order.
inline void depositChunk(const Cells& cells, const Masses& masses, int len, std::int64_t* cnt,
                         std::int32_t n0, std::int32_t n01) {
  for (int i = 0; i < len; ++i) {
    if (cells.cell[i] < 0) continue;
    std::int64_t* at = cnt + cells.cell[i];
    at[0] += masses.q[0][i];
    at[1] += masses.q[1][i];
    at[n0] += masses.q[2][i];
    at[n0 + 1] += masses.q[3][i];
    at[n01] += masses.q[4][i];
    at[n01 + 1] += masses.q[5][i];
    at[n01 + n0] += masses.q[6][i];
    at[n01 + n0 + 1] += masses.q[7][i];
  }
}

// The threads' counts summed exactly (in integers) and converted to the grid's values (resized to
// the grid's nodes).
void countsToValues(const std::vector<std::vector<std::int64_t>>& counts, int threads,
                    Index nodes, double unit, std::vector<double>& values);

// The top node coordinate per axis (n − 1) that chunkCells() takes.
inline void gridTop(const DensityGrid& g, double* top) {
  for (int k = 0; k < 3; ++k) top[k] = static_cast<double>(g.n[k] - 1);
}

// The separable convolution of the grid's values, axis by axis, between `values` and `other`
// (same size); the result ends in `values`. The rows of n0 values that are zero are tracked from
// axis to axis (`rows`, one flag per row), so that the empty parts of the grid cost one pass.
// Every node's sum is the same for any thread count.
void convolveGrid(std::vector<double>& values, std::vector<double>& other,
                  std::vector<std::uint8_t>& rows, const DensityGrid& g, const GridTaps& taps);

}  // namespace kdereg::detail

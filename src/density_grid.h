// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The density grid of the passes over a PairView: its box from a subsample of residuals, the
// Gaussian's taps and the separable convolution of the binned counts (binning and interpolation
// are chunk kernels, pass_kernels.h). Private to src/.
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "kdereg/rigid_fit.h"

namespace kdereg::detail {

using Index = std::ptrdiff_t;

// Upper bound on the grid's nodes (8 bytes each, 32 MiB).
inline constexpr Index kMaxGridNodes = Index(1) << 22;

// The density grid of one round: origin, nodes per unit length and node counts per axis (its
// values live in the workspace; chunkCells() maps residuals onto it).
struct DensityGrid {
  double lo[3] = {0, 0, 0};
  double inv[3] = {1, 1, 1};
  Index n[3] = {0, 0, 0};
  Index nodes() const { return n[0] * n[1] * n[2]; }
};

// The grid of a round from the sampled residuals (every step-th, about kGridSample of them): per
// axis the box median ± kBulkExtent robust σ (1.4826 MAD), grown to the kGrowTail quantiles where
// that keeps at most one node per pair, shrunk about its centre where even the MAD box exceeds
// kMaxGridNodes; then a margin of kGridMargin bandwidths on every side. The margin is not the
// kernel's cut-off: residuals beyond the box are in the tail (beyond 4 σ on an axis), their
// densities under 1 % of the peak, and at 10⁴ pairs the cut-off's margin made 2.1 times the
// nodes (41³ against 32³), the convolution being most of a round's fixed cost.
DensityGrid gridFor(const Points& sample, const Eigen::Vector3d& h, Index m);

// Separable convolution of the binned counts with the sampled Gaussian of variance h² − Δ²/3 per
// axis (linear binning and linear interpolation each add Δ²/6), scaled to keep the kernel's mass,
// cut off at kTruncation bandwidths. Values are in units of one residual's peak kernel.
struct GridTaps {
  std::vector<double> g[3];
};
GridTaps tapsFor(const DensityGrid& grid, const Eigen::Vector3d& h);

// The separable convolution of the grid's values, axis by axis, between `values` and `other`
// (same size); the result ends in `values`. The rows of n0 values that are zero are tracked from
// axis to axis (`rows`, one flag per row), so that the empty parts of the grid cost one pass.
// Every node's sum is the same for any thread count.
void convolveGrid(std::vector<double>& values, std::vector<double>& other,
                  std::vector<std::uint8_t>& rows, const DensityGrid& g, const GridTaps& taps);

}  // namespace kdereg::detail

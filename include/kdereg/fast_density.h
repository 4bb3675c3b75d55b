// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file fast_density.h
/// \brief Evaluators of the kernel density at the residuals (paper eq. 20) for large n: an exact
/// O(n²) sum parallelised over rows, a binned O(n + G) evaluator with controlled error, and the
/// dispatch by DensityParams::evaluator.
///
/// All evaluators are deterministic: the result does not depend on the number of OpenMP threads
/// (every floating-point sum is taken in a fixed order and threads only split independent outputs;
/// the binned evaluator's grid is accumulated in fixed point, whose integer sums are exact in any
/// order).

#include <Eigen/Core>
#include <cstddef>

#include "kdereg/density.h"

namespace kdereg {

/// \brief Residual count from which DensityEvaluator::Auto uses the binned evaluator (and the
/// estimator runs its density rounds on the grid). Measured (docs/BENCHMARKS.md, "Density
/// evaluators"): below it the exact sum costs at most a few milliseconds and has no approximation
/// error; from it on the binned evaluator is several times faster and its error stays within the
/// 1% bound tested in tests/core/test_fast_density.cpp.
inline constexpr Eigen::Index kBinnedDensityMinResiduals = 2000;

/// \brief Options of densityWeightsBinned() and of the estimator's density grid, which runs with
/// the defaults; they meet max |f_binned − f_exact| ≤ 1% of max f_exact on Gaussian residuals
/// with up to 30% uniform outliers (tested at n = 10⁴).
struct BinnedDensityOptions {
  /// Grid nodes per bandwidth along each axis (node spacing Δ = h_k / cells_per_bandwidth).
  double cells_per_bandwidth = 1.5;
  /// The kernel is cut off where |e_ik − e_jk| > truncation · h_k on some axis (the Gaussian mass
  /// beyond 4 h per axis is 6·10⁻⁵, so the relative truncation error is below 2·10⁻⁴).
  double truncation = 4.0;
  /// Half-width of the bulk box, in robust standard deviations per axis (1.4826 · MAD about the
  /// median of a deterministic subsample of about 1024 residuals, one per window, and at least one
  /// bandwidth): the grid covers it, residuals outside the grid (gross errors) are summed exactly
  /// against all residuals within the truncation radius, so outliers never enlarge the grid.
  double bulk_extent = 4.0;
  /// The grid's margin beyond the (grown) bulk box, in bandwidths per side. Residuals in the
  /// margin are binned and interpolated; what lies beyond it (the tail past bulk_extent σ̂) is not
  /// on the grid, so residuals near the grid's edge miss those residuals' kernels (under 1% of the
  /// peak density; a margin of `truncation` bandwidths would remove that error at 2.1 times the
  /// nodes at n = 10⁴).
  double margin = 1.0;
  /// Upper bound on grid nodes (memory 8 bytes each); a larger bulk box is shrunk about its
  /// centre, sending more residuals to the exact path.
  Eigen::Index max_grid_nodes = Eigen::Index(1) << 22;
  /// Growth of the bulk box beyond median ± bulk_extent · σ̂ to the per-axis [grow_tail,
  /// 1 − grow_tail] quantiles of the subsample, where the grown grid keeps at most
  /// grow_nodes_per_residual · n nodes (and max_grid_nodes); otherwise the box is not grown. A
  /// dense cluster of residuals outside the MAD box (inside ICP: a surface patch displaced by the
  /// misalignment) is then binned instead of summed exactly, whose cost grows with the square of
  /// the cluster's size: measured on cturtle ICP correspondences (docs/BENCHMARKS.md), 10⁴ such
  /// residuals took 150–200 ms on the exact path. Sparse gross errors stay outside either way.
  /// grow_nodes_per_residual = 0 turns the growth off. Need grow_tail in [0, 0.5) and
  /// grow_nodes_per_residual ≥ 0.
  double grow_tail = 0.005;
  double grow_nodes_per_residual = 1.0;
  /// Interpolation of the convolved grid at the residuals: tricubic (Lagrange, 4 nodes per axis;
  /// residuals whose stencil would leave the grid take the exact path) or trilinear. Measured at
  /// n = 10⁴ on Gaussian residuals (tests/core/test_fast_density.cpp): trilinear leaves an error
  /// of about 1.1% of the peak density, up to 2.3% with a bandwidth wide against the spread (its
  /// bias depends on the cell position and does not average out), tricubic about 0.3%. The
  /// estimator's density rounds use trilinear (8 grid reads per pair instead of 64; the
  /// transforms agree with the exact density's within 1e-5 rad, tested).
  bool cubic_interpolation = true;
  /// Shrink the grid kernel to h_g² = h² − Δ²/6 (tricubic) or h² − Δ²/3 (trilinear), and scale it
  /// by h / h_g per axis to keep its mass, so that with the variance Δ²/6 that linear binning adds
  /// (and the Δ²/6 of linear interpolation) the effective kernel has variance h²: removes the
  /// leading O(Δ²/h²) bias.
  bool variance_matched = true;
};

/// \brief What densityWeightsBinned() did (for tests and benchmarks).
struct BinnedDensityStats {
  Eigen::Index grid_nodes[3] = {0, 0, 0};  ///< nodes per axis
  Eigen::Index binned = 0;                 ///< residuals deposited on the grid
  Eigen::Index interpolated = 0;           ///< residuals evaluated from the grid
  Eigen::Index exact = 0;                  ///< residuals evaluated by the exact truncated sum
};

/// \brief Exact Gaussian kernel density at every residual, the same quantity as densityWeights()
/// (eq. 20), with rows split over OpenMP threads from 2048 residuals up. O(n²).
/// \param[in] residuals 3×n finite residuals (n ≥ 2 with leave_one_out)
/// \param[in] h         positive per-axis bandwidth
/// \param[in] leave_one_out exclude the self term (divide by n − 1) or include it (divide by n)
/// \throws InvalidInput for a non-positive bandwidth or too few residuals
Eigen::VectorXd densityWeightsExact(const Points& residuals, const Eigen::Vector3d& h,
                                    bool leave_one_out);

/// \brief Binned approximation of eq. 20 in O(n + G · taps) time for G grid nodes, on the same
/// grid as the estimator's density rounds (src/density_grid.h):
///  1. the bulk box median ± bulk_extent · σ̂ per axis from a subsample of about 1024 residuals,
///     grown to the subsample's grow_tail quantiles within the node budget, shrunk to
///     max_grid_nodes, plus `margin` bandwidths; a grid of spacing Δ = h / cells_per_bandwidth;
///  2. every residual inside the grid is deposited by linear binning (trilinear weights, summed in
///     fixed point: the result is the same for any thread count);
///  3. separable convolution with the sampled Gaussian g(kΔ) = exp(−½ (kΔ / h_g)²), |kΔ| ≤
///     truncation · h (h_g: see variance_matched);
///  4. tricubic (or trilinear: cubic_interpolation) interpolation at the residuals inside the
///     grid; the self contribution that binning and interpolation put in is removed exactly. It
///     factorises per axis: with fractional cell position f_k, binned masses (1 − f_k, f_k) on
///     nodes (c, c + 1), interpolation weights L_a(f_k) on nodes c + a and grid taps g_d at |d|
///     nodes, self = Π_k Σ_a L_a(f_k) [(1 − f_k) g_|a| + f_k g_|a−1|] (trilinear:
///     Π_k [g_0 ((1 − f_k)² + f_k²) + 2 f_k (1 − f_k) g_1]); the exact self term 1 is added back
///     when leave_one_out is false;
///  5. residuals outside the grid: exact sum over all residuals within the truncation box (cell
///     list).
/// \param[in] residuals 3×n finite residuals (n ≥ 2 with leave_one_out)
/// \param[in] h         positive per-axis bandwidth
/// \param[in] leave_one_out exclude (true) or include (false) each residual's own kernel
/// \param[in] options   grid options
/// \param[out] stats    optional: grid size and how many residuals took which path
/// \throws InvalidInput for a non-positive bandwidth, too few residuals or bad options
Eigen::VectorXd densityWeightsBinned(const Points& residuals, const Eigen::Vector3d& h,
                                     bool leave_one_out,
                                     const BinnedDensityOptions& options = BinnedDensityOptions(),
                                     BinnedDensityStats* stats = nullptr);

/// \brief The density of eq. 20 by the evaluator chosen in params (Auto: exact below
/// kBinnedDensityMinResiduals residuals, binned from there on), with params.leave_one_out.
Eigen::VectorXd evaluateDensity(const Points& residuals, const Eigen::Vector3d& h,
                                const DensityParams& params);

}  // namespace kdereg

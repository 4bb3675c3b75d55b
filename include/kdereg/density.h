// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file density.h
/// \brief Kernel density of residual vectors (paper eq. 20) and the bandwidth rules.

#include <Eigen/Core>

#include "kdereg/rigid_fit.h"

namespace kdereg {

/// \brief How the kernel bandwidth h is chosen when DensityParams::bandwidth is 0.
///
/// Both rules are Scott's rule for a d = 3 dimensional Gaussian kernel, h = σ · n^(−1/(d+4)) =
/// σ · n^(−1/7), on a robust scale σ so that gross errors do not inflate h.
enum class BandwidthRule {
  /// One scalar h for all axes (paper eq. 20), with a rotation-invariant robust scale:
  ///   σ = median_i ‖e_i − m‖ / 1.5382,  m = spatial (geometric) median of the residuals,
  /// 1.5382 = sqrt(χ²₃ median), so σ is the per-axis standard deviation for isotropic Gaussian
  /// residuals. Rotating either frame rotates the residuals and leaves h, the weights and hence
  /// the estimate equivariant. The default.
  RobustScottIsotropic,
  /// A diagonal bandwidth h_k = σ_k · n^(−1/7) per axis with σ_k = 1.4826 · MAD_k (median absolute
  /// deviation of axis k about its median). Follows anisotropic residuals that are aligned with the
  /// target frame's axes, but is not invariant to rotations of the target frame.
  RobustScottPerAxis,
};

/// Zero-scale fallback of both rules: when the median deviation is zero (more than half the
/// residuals share one value), the mean deviation is used instead (σ = 1.5958⁻¹ · mean ‖e_i − m‖,
/// resp. σ_k = 1.2533 · mean |e_ik − median_k|); a scale below `scale_floor` (see
/// selectBandwidth()) is raised to it.

/// \brief How the density at the residuals is computed (fast_density.h).
enum class DensityEvaluator {
  /// Exact below kBinnedDensityMinResiduals (2000) residuals, binned from there on; the switch
  /// point was measured (docs/BENCHMARKS.md). The default.
  Auto,
  /// Exact O(n²) sum (densityWeightsExact()).
  Exact,
  /// Linear binning on a grid over the bulk, separable convolution, interpolation; residuals
  /// outside the bulk summed exactly (densityWeightsBinned()). O(n) for a fixed grid.
  Binned,
};

/// \brief Options of the density weights.
struct DensityParams {
  /// > 0: fixed isotropic bandwidth h in the residuals' units; 0: chosen by `rule`.
  double bandwidth = 0.0;
  /// Rule used when bandwidth is 0.
  BandwidthRule rule = BandwidthRule::RobustScottIsotropic;
  /// Factor k on the rule's bandwidth (k · σ · n^(−1/7)); 1 is the rule itself. Larger k flattens
  /// the weights of the bulk towards least squares while far residuals keep ~0. Must be > 0.
  double bandwidth_scale = 1.0;
  /// Exclude each residual's own kernel from its density. The paper includes it, so an isolated
  /// gross error keeps the weight 1/(n h³) of its self term; leaving it out gives it ~0.
  bool leave_one_out = true;
  /// Exact or binned evaluation of the density; Auto picks by the number of residuals.
  DensityEvaluator evaluator = DensityEvaluator::Auto;
};

/// \brief Residuals from which on the rules' robust scale is computed on a subsample: with
/// n ≥ 2 · kBandwidthSample residuals, σ is taken from one residual per window of s = n /
/// kBandwidthSample (integer division) at a fixed pseudo-random offset, i.e. 16384 to 32767 of them
/// (a plain stride aliased with periodic input orders), so the spatial median and the
/// medians cost O(1) instead of O(n) per round. Deterministic; the relative error of σ from the
/// subsample is about 1% (1/sqrt of the sample). Scott's factor n^(−1/7) uses the full n.
inline constexpr Eigen::Index kBandwidthSample = 16384;

/// \brief Per-axis bandwidth (h_x, h_y, h_z) for the residuals by the rule in params (robust
/// scale on a subsample from 2 · kBandwidthSample residuals on).
/// \param[in] residuals   3×n residual vectors, all finite, n ≥ 1
/// \param[in] params      if params.bandwidth > 0 it is returned on every axis
/// \param[in] scale_floor lower bound of each axis' robust scale σ_k (≥ 0); the estimator passes
///                        1e-9 × the spread of the target points, so that round-off residuals of
///                        noise-free data give uniform weights (least squares) rather than
///                        dividing by zero
/// \throws InvalidInput for a negative or non-finite bandwidth, or no residuals
Eigen::Vector3d selectBandwidth(const Points& residuals, const DensityParams& params,
                                double scale_floor = 0.0);

/// \brief Gaussian kernel density of the residuals evaluated at each residual (paper eq. 20):
///   f(e_i) = 1/(m · (2π)^{3/2} h_x h_y h_z) · Σ_j exp(−½ Σ_k ((e_ik − e_jk)/h_k)²),
/// with j over all n residuals and m = n (paper), or j ≠ i and m = n − 1 (leave_one_out).
/// Exact O(n²) summation without an n×n matrix.
/// \param[in] residuals 3×n finite residual vectors, n ≥ 2 when leave_one_out
/// \param[in] h         positive per-axis bandwidth
/// \param[in] leave_one_out exclude the self term
/// \return n densities (units 1/length³)
/// \throws InvalidInput for a non-positive bandwidth or too few residuals
Eigen::VectorXd densityWeights(const Points& residuals, const Eigen::Vector3d& h,
                               bool leave_one_out);

}  // namespace kdereg

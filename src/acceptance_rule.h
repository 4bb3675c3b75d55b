// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The acceptance rule's constants, shared by refitAccepted() and the large-n passes of
// estimate(const PairView&). Private to src/.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>

#include "kdereg/robust_start.h"

namespace kdereg::detail {

// P(χ²₁ ≤ x).
inline double chi1Cdf(double x) { return std::erf(std::sqrt(0.5 * x)); }
// P(χ²₃ ≤ x) and P(χ²₅ ≤ x) via P(k + 2, x) = P(k, x) − (x/2)^{k/2} e^{−x/2} / Γ(k/2 + 1).
inline double chi3Cdf(double x) {
  return std::erf(std::sqrt(0.5 * x)) - std::sqrt(2.0 * x / M_PI) * std::exp(-0.5 * x);
}
inline double chi5Cdf(double x) {
  constexpr double kGamma2_5 = 1.329340388179137;  // Γ(5/2)
  return chi3Cdf(x) - std::pow(0.5 * x, 1.5) * std::exp(-0.5 * x) / kGamma2_5;
}

// κ of the rule: the variance of the residuals it accepts, E[z² | z ∈ accepted], relative to
// the Gaussian's, for dimension 3 (‖z‖² ≤ c², per axis: P(χ²₅ ≤ c²) / P(χ²₃ ≤ c²)) and for
// dimension 1 (z² ≤ c²: P(χ²₃ ≤ c²) / P(χ²₁ ≤ c²)). The accepted pairs' scatter divided by κ is
// the rule's Σ for the next round.
inline double truncatedVariance3(double c2) { return chi5Cdf(c2) / chi3Cdf(c2); }
inline double truncatedVariance1(double c2) { return chi3Cdf(c2) / chi1Cdf(c2); }

// Small-sample corrections of the accepted pairs' residual covariance S (m pairs): the fit's 6
// parameters take 6 of the 3m residual degrees of freedom (factor m / (m − 2)), and S is shrunk
// towards (tr S / 3) I with weight min(1, k / m), k = shrinkage_pairs: a 3×3 covariance from m
// pairs has a smallest eigenvalue of about (1 − sqrt(3/m))² of the true one (0.38 at m = 20), which
// would reject inliers along that axis.
inline Eigen::Matrix3d shrink(const Eigen::Matrix3d& s, std::size_t m, const AcceptanceParams& p) {
  if (p.shrinkage_pairs <= 0.0 || m <= 2) return s;
  const double md = static_cast<double>(m);
  const Eigen::Matrix3d dof = s * (md / (md - 2.0));
  const double rho = std::min(1.0, p.shrinkage_pairs / md);
  return (1.0 - rho) * dof + rho * (dof.trace() / 3.0) * Eigen::Matrix3d::Identity();
}

// shrink() for a scalar residual's variance s from m pairs (the point-to-plane rule): the fit's 6
// parameters take 6 of the m degrees of freedom (factor m / (m − 6)), applied when shrink() applies
// its own (shrinkage_pairs > 0); there is no other axis to shrink towards.
inline double shrinkVariance(double s, std::size_t m, const AcceptanceParams& p) {
  if (p.shrinkage_pairs <= 0.0 || m <= 6) return s;
  const double md = static_cast<double>(m);
  return s * (md / (md - 6.0));
}

// Changed decisions up to which a round of the rule counts as settled: ⌊settled_fraction ·
// accepted⌋ (0, an exact repeat, below 1 / settled_fraction accepted pairs).
inline std::size_t settledChanges(const AcceptanceParams& p, std::size_t accepted) {
  return static_cast<std::size_t>(std::floor(p.settled_fraction * static_cast<double>(accepted)));
}

// Round 0's Σ of the rule from density weights: the pairs whose weight is at least exp(−c²/2) of
// the largest (for density weights, ≈ a Gaussian in the residual, the same Mahalanobis test; it
// keeps the many small weights of far outliers out of Σ), their residual scatter under `start`
// unweighted, divided by their count and κ, with the small-sample correction (shrink()). Used by
// refitAccepted() and by the estimator's driver after density rounds on copied pairs.
Eigen::Matrix3d densityStartCovariance(const Points& s, const Points& d,
                                       const Eigen::Isometry3d& start,
                                       const Eigen::VectorXd& weights,
                                       const AcceptanceParams& params);

}  // namespace kdereg::detail

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The adaptive final loss (AcceptanceParams::adaptive_loss): the candidate losses, the scale of the
// whitened residual norms and the choice of the loss of smallest estimated asymptotic variance.
// Shared by refitAccepted() and the estimator's driver, which fit the chosen loss each on their
// own pairs. Private to src/.
#include <algorithm>
#include <cmath>
#include <vector>

#include "robust_stats.h"

namespace kdereg::detail {

// Median of the χ distribution with 3 degrees of freedom, sqrt(χ²₃ median 2.365974).
inline constexpr double kChi3Median = 1.538172;
// Candidate losses of the adaptive final fit: Huber's (k) and Tukey's biweight (c), on the
// whitened residual norm u. weight = ψ(u)/u, slope = (2 ψ/u + ψ′(u)) / 3.
struct Loss {
  bool tukey;
  double k;
  double weight(double u) const {
    if (tukey) {
      if (u >= k) return 0.0;
      const double a = 1.0 - (u / k) * (u / k);
      return a * a;
    }
    return u <= k ? 1.0 : k / u;
  }
  double slope(double u) const {
    if (tukey) {
      if (u >= k) return 0.0;
      const double q = (u / k) * (u / k);
      return (2.0 * (1.0 - q) * (1.0 - q) + (1.0 - q) * (1.0 - 5.0 * q)) / 3.0;
    }
    return u <= k ? 1.0 : 2.0 * k / (3.0 * u);
  }
};
inline constexpr Loss kLossCandidates[] = {{false, 1.345}, {false, 2.0}, {false, 3.0}, {true, 4.685}};

// ŝ = upper median of the accepted pairs' whitened norms `acc` / kChi3Median, not below the scale
// floor in whitened units (floor / sqrt(tr Σ / 3), `cov_trace` = tr Σ): round-off residuals of
// noise-free pairs have no distribution to adapt to, and keep least squares' uniform weights.
// `acc` is reordered.
inline double lossScale(std::vector<double>& acc, double floor, double cov_trace) {
  const double mid = upperMedian(acc, "kdereg::refitAccepted");
  return std::max(mid / kChi3Median, floor / std::sqrt(cov_trace / 3.0));
}

// The loss of smallest estimated asymptotic variance for the whitened norms `acc` at scale ŝ, or
// nullptr for least squares. For a loss ρ(u) of the whitened norm with isotropic noise the
// estimate's covariance is ∝ (E ψ² / 3) / (E (2 ψ/u + ψ′) / 3)²; least squares gives E u² / 3.
inline const Loss* chooseLoss(const std::vector<double>& acc, double scale) {
  const double m = static_cast<double>(acc.size());
  double best_v = 0.0;
  for (double x : acc) best_v += (x / scale) * (x / scale);
  best_v /= 3.0 * m;
  const Loss* best = nullptr;
  for (const Loss& loss : kLossCandidates) {
    double psi2 = 0.0, slope = 0.0;
    for (double x : acc) {
      const double u = x / scale, psi = u * loss.weight(u);
      psi2 += psi * psi;
      slope += loss.slope(u);
    }
    const double v = (psi2 / (3.0 * m)) / ((slope / m) * (slope / m));
    if (slope > 0.0 && v < best_v) {
      best_v = v;
      best = &loss;
    }
  }
  return best;
}

}  // namespace kdereg::detail

// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/estimator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "kdereg/errors.h"
#include "kdereg/fast_density.h"
#include "estimator_detail.h"

namespace kdereg {
namespace detail {

void checkAcceptance(const AcceptanceParams& a, const char* where) {
  if (!(a.threshold > 0.0) || !std::isfinite(a.threshold) || a.max_rounds < 1 ||
      !(a.shrinkage_pairs >= 0.0) || !std::isfinite(a.shrinkage_pairs) ||
      !(a.settled_fraction >= 0.0 && a.settled_fraction < 1.0)) {
    std::ostringstream msg;
    msg << where << ": acceptance threshold " << a.threshold << " must be > 0, max_rounds "
        << a.max_rounds << " >= 1, shrinkage_pairs " << a.shrinkage_pairs
        << " >= 0 and settled_fraction " << a.settled_fraction << " in [0, 1)";
    throw InvalidInput(msg.str());
  }
}

void validateParams(const Params& p, const char* where) {
  std::ostringstream msg;
  msg << where << ": ";
  if (p.max_iterations < 0) {
    msg << "max_iterations is " << p.max_iterations << ", must be >= 0";
  } else if (!(p.tolerance >= 0.0) || !std::isfinite(p.tolerance)) {
    msg << "tolerance is " << p.tolerance << ", must be finite and >= 0";
  } else if (p.min_pairs_for_density < 3) {
    msg << "min_pairs_for_density is " << p.min_pairs_for_density << ", must be >= 3";
  } else if (!(p.degeneracy_ratio >= 0.0 && p.degeneracy_ratio < 1.0)) {
    msg << "degeneracy_ratio is " << p.degeneracy_ratio << ", must be in [0, 1)";
  } else if (!(p.weight_cap >= 0.0) || !std::isfinite(p.weight_cap)) {
    msg << "weight_cap is " << p.weight_cap << ", must be finite and >= 0 (0 = off)";
  } else if (!std::isfinite(p.density.bandwidth) || p.density.bandwidth < 0.0) {
    msg << "bandwidth is " << p.density.bandwidth << ", must be > 0, or 0 for automatic";
  } else if (p.density.bandwidth == 0.0 &&
             (!(p.density.bandwidth_scale > 0.0) || !std::isfinite(p.density.bandwidth_scale))) {
    msg << "bandwidth_scale is " << p.density.bandwidth_scale << ", must be finite and > 0";
  } else {
    checkAcceptance(p.acceptance, where);
    return;
  }
  throw InvalidInput(msg.str());
}

bool roundIsSmall(const Eigen::Isometry3d& next, const Eigen::Isometry3d& t, const Params& p,
                  double target_spread) {
  const double dr = rotationAngle(next, t);
  const double dt = (next.translation() - t.translation()).norm();
  return dr < p.tolerance && dt <= p.tolerance * target_spread;
}

void resetResult(Result& result, Eigen::Index n) {
  Eigen::VectorXd weights = std::move(result.weights), residuals = std::move(result.residuals);
  std::vector<bool> accepted = std::move(result.accepted);
  std::vector<Eigen::Vector3d> bandwidths = std::move(result.bandwidths);
  result = Result{};
  result.weights = std::move(weights);
  result.residuals = std::move(residuals);
  result.accepted = std::move(accepted);
  result.accepted.clear();
  result.bandwidths = std::move(bandwidths);
  result.bandwidths.clear();
  result.weights.resize(n);
  result.residuals.resize(n);
}

void throwAllWeightsZero(int round, const Eigen::Vector3d& h) {
  std::ostringstream msg;
  msg << "kdereg::estimate: all density weights are zero in round " << round << " (bandwidth "
      << h.transpose() << "): every residual is isolated; use a larger bandwidth or 0 for automatic";
  throw DegenerateInput(msg.str());
}

}  // namespace detail

Params Params::paper() {
  Params p;
  p.max_iterations = 3;
  p.early_stop = false;
  p.density.leave_one_out = false;
  p.density.rule = BandwidthRule::RobustScottIsotropic;
  p.consensus.enabled = false;
  p.acceptance.enabled = false;
  return p;
}

Params Params::icp() {
  Params p;
  p.consensus.enabled = false;
  p.density.bandwidth_scale = 2.0;
  p.acceptance.threshold = 3.5;
  p.acceptance.shrinkage_pairs = 0.0;  // as measured in the ICP study (ICP has ≥ 100s of pairs)
  p.acceptance.adaptive_loss = false;  // the ICP study measured least squares on the accepted pairs
  return p;
}

Params Params::highBreakdown() {
  Params p;
  p.consensus.min_samples = p.consensus.max_samples;
  return p;
}

Params Params::leastSquares() {
  Params p;
  p.max_iterations = 0;
  return p;
}

Params Params::preset(const std::string& name) {
  if (name == "default") return Params{};
  if (name == "paper") return paper();
  if (name == "least-squares") return leastSquares();
  if (name == "icp") return icp();
  if (name == "high-breakdown") return highBreakdown();
  throw InvalidInput("kdereg: preset must be default, paper, least-squares, high-breakdown or icp, "
                     "not '" + name + "'");
}

const char* toString(Termination t) {
  switch (t) {
    case Termination::LeastSquares: return "least_squares";
    case Termination::TooFewPairs: return "too_few_pairs";
    case Termination::Converged: return "converged";
    case Termination::MaxIterations: return "max_iterations";
    case Termination::DegenerateWeights: return "degenerate_weights";
  }
  return "unknown";
}

Result estimate(const Points& source, const Points& target, const Params& params,
                const Eigen::VectorXd& prior) {
  detail::validateParams(params);
  return estimate(PairView::of(source, target, prior), params);
}

}  // namespace kdereg

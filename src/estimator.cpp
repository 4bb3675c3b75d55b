// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/estimator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "kdereg/errors.h"
#include "kdereg/fast_density.h"
#include "estimator_detail.h"
#include "parallel.h"
#include "robust_stats.h"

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

void throwAllWeightsZero(int round, const Eigen::Vector3d& h) {
  std::ostringstream msg;
  msg << "kdereg::estimate: all density weights are zero in round " << round << " (bandwidth "
      << h.transpose() << "): every residual is isolated; use a larger bandwidth or 0 for automatic";
  throw DegenerateInput(msg.str());
}

}  // namespace detail

namespace {

// w_i = min(1, f_i / (c · median f)); the median of n values by partial sort (upper median).
void capWeights(Eigen::VectorXd& f, double c) {
  std::vector<double> v(f.data(), f.data() + f.size());
  const double level = c * detail::upperMedian(v, "kdereg::estimate");
  if (!(level > 0.0)) return;  // more than half the densities are zero: keep f / max f
  f = (f / level).cwiseMin(1.0);
}

// e_i = T s_i − d_i into a buffer the rounds reuse (one pass, no product temporary; on all threads
// from one block of detail::kPassBlock pairs up: every output on its own, so the thread count
// changes no value).
void residualVectors(const Eigen::Isometry3d& t, const Points& s, const Points& d, Points& e) {
  const Eigen::Index n = s.cols();
  e.resize(3, n);
  const Eigen::Matrix3d r = t.linear();
  const Eigen::Vector3d v = t.translation();
  if (n < detail::kPassBlock) {
    for (Eigen::Index i = 0; i < n; ++i) e.col(i) = r * s.col(i) + v - d.col(i);
    return;
  }
KDEREG_OMP(omp parallel for schedule(static))
  for (Eigen::Index i = 0; i < n; ++i) e.col(i) = r * s.col(i) + v - d.col(i);
}

}  // namespace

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

Result detail::estimatePoints(const Points& source, const Points& target, const Params& params,
                              const Eigen::VectorXd& prior) {
  validateParams(params);
  const Eigen::Index n = source.cols();
  if (target.cols() != n) {
    std::ostringstream msg;
    msg << "kdereg::estimate: " << n << " source points but " << target.cols()
        << " target points; pairs must match one to one";
    throw InvalidInput(msg.str());
  }
  if (prior.size() != 0 && prior.size() != n) {
    std::ostringstream msg;
    msg << "kdereg::estimate: " << prior.size() << " prior weights for " << n << " pairs";
    throw InvalidInput(msg.str());
  }

  // Count the finite pairs; the index map back to input order is only built when some are
  // skipped, and when none is the caller's matrices are used without a copy.
  Eigen::Index m = 0;
  const auto finitePair = [&](Eigen::Index i) {
    return source.col(i).allFinite() && target.col(i).allFinite();
  };
  if (prior.size() == 0 && n >= detail::kPassBlock) {
    // An integer count: the same for any thread count (with a prior the loop below also reports
    // the first bad prior weight, in index order).
KDEREG_OMP(omp parallel for schedule(static) reduction(+ : m))
    for (Eigen::Index i = 0; i < n; ++i) m += finitePair(i) ? 1 : 0;
  } else {
    for (Eigen::Index i = 0; i < n; ++i) {
      if (!finitePair(i)) continue;
      if (prior.size() != 0 && (!std::isfinite(prior(i)) || prior(i) < 0.0)) {
        std::ostringstream msg;
        msg << "kdereg::estimate: prior weight " << i << " is " << prior(i)
            << "; must be finite and >= 0";
        throw InvalidInput(msg.str());
      }
      ++m;
    }
  }
  Result result;
  result.used_pairs = static_cast<std::size_t>(m);
  result.skipped_nonfinite = static_cast<std::size_t>(n - m);
  if (m < 3) {
    std::ostringstream msg;
    msg << "kdereg::estimate: " << m << " usable pairs (of " << n << ", "
        << result.skipped_nonfinite << " skipped as non-finite); at least 3 are needed";
    throw InvalidInput(msg.str());
  }
  const bool all_used = (m == n);
  std::vector<Eigen::Index> used;
  Points s_used, d_used;
  if (!all_used) {
    used.reserve(static_cast<std::size_t>(m));
    s_used.resize(3, m);
    d_used.resize(3, m);
    for (Eigen::Index i = 0; i < n; ++i) {
      if (!finitePair(i)) continue;
      s_used.col(static_cast<Eigen::Index>(used.size())) = source.col(i);
      d_used.col(static_cast<Eigen::Index>(used.size())) = target.col(i);
      used.push_back(i);
    }
  }
  const Points& s = all_used ? source : s_used;
  const Points& d = all_used ? target : d_used;
  const auto input = [&](Eigen::Index k) {
    return all_used ? k : used[static_cast<std::size_t>(k)];
  };
  // Prior of each used pair; empty (all ones) without a prior.
  Eigen::VectorXd p0;
  if (prior.size() != 0) {
    p0.resize(m);
    for (Eigen::Index k = 0; k < m; ++k) p0(k) = prior(input(k));
  }

  Eigen::VectorXd w = Eigen::VectorXd::Ones(m);
  if (p0.size() != 0) w = p0;
  Eigen::Isometry3d t = fitRigid(s, d, w, params.degeneracy_ratio);
  // Inlier residual covariance of the consensus start (zero: none), round 0 of the acceptance rule.
  Eigen::Matrix3d start_covariance = Eigen::Matrix3d::Zero();
  std::size_t start_pairs = 0;
  const double target_spread = std::sqrt((d.colwise() - d.rowwise().mean()).squaredNorm() /
                                         static_cast<double>(m));
  const double scale_floor = 1e-9 * target_spread;

  if (params.max_iterations == 0) {
    result.termination = Termination::LeastSquares;
    result.converged = true;
  } else if (m < params.min_pairs_for_density) {
    result.termination = Termination::TooFewPairs;
    result.converged = true;
  } else {
    result.termination = Termination::MaxIterations;
    DensityParams density = params.density;
    if (params.consensus.enabled && m >= 6) {
      const ConsensusResult start = consensusStart(s, d, p0, params.consensus, scale_floor,
                                                   params.degeneracy_ratio);
      t = start.T_target_source;
      result.consensus_samples = start.samples;
      if (start.accepted >= 3) {
        start_covariance = start.covariance;
        start_pairs = start.accepted;
        if (density.bandwidth == 0.0) {
          // Scott's rule on the consensus scale: the median of all residuals breaks down at 50%.
          density.bandwidth = std::sqrt(start.covariance.trace() / 3.0) *
                              std::pow(static_cast<double>(start.accepted), -1.0 / 7.0);
        }
      }
    }
    // The bandwidth rule takes the residuals of the pairs with a positive prior (as the large-n
    // passes' subsample): pairs that count for nothing do not set the kernel's width.
    std::vector<Eigen::Index> counted;
    if (p0.size() != 0 && !(p0.array() > 0.0).all()) {
      for (Eigen::Index k = 0; k < m; ++k) {
        if (p0(k) > 0.0) counted.push_back(k);
      }
    }
    Points e, e_counted;
    for (int it = 0; it < params.max_iterations; ++it) {
      residualVectors(t, s, d, e);
      if (!counted.empty()) {
        e_counted.resize(3, static_cast<Eigen::Index>(counted.size()));
        for (std::size_t j = 0; j < counted.size(); ++j) {
          e_counted.col(static_cast<Eigen::Index>(j)) = e.col(counted[j]);
        }
      }
      const Eigen::Vector3d h =
          selectBandwidth(counted.empty() ? e : e_counted, density, scale_floor);
      Eigen::VectorXd f = evaluateDensity(e, h, params.density);
      if (p0.size() != 0) f.array() *= p0.array();
      const double fmax = f.maxCoeff();
      if (!(fmax > 0.0) || !std::isfinite(fmax)) throwAllWeightsZero(it + 1, h);
      f /= fmax;
      if (params.weight_cap > 0.0) capWeights(f, params.weight_cap);
      Eigen::Isometry3d next;
      try {
        next = fitRigid(s, d, f, params.degeneracy_ratio);
      } catch (const DegenerateInput&) {
        result.termination = Termination::DegenerateWeights;
        break;
      }
      result.bandwidths.push_back(h);
      result.iterations = it + 1;
      w = f;
      const bool small = roundIsSmall(next, t, params, target_spread);
      t = next;
      result.converged = small;
      if (small && params.early_stop) {
        result.termination = Termination::Converged;
        break;
      }
    }
  }

  std::vector<bool> accepted;
  if (params.acceptance.enabled && result.iterations > 0) {
    const AcceptanceResult a = refitAccepted(s, d, t, w, p0, params.acceptance, scale_floor,
                                             params.degeneracy_ratio, start_covariance,
                                             start_pairs);
    t = a.T_target_source;
    accepted = a.accepted;
    result.accepted_count = a.accepted_count;
    result.residual_covariance = a.covariance;
    result.final_loss = a.loss;
    result.final_loss_k = a.loss_k;
    w = a.weights;
    if (!(w.maxCoeff() > 0.0)) {  // the rule accepted nothing with a positive prior
      if (p0.size() != 0) w = p0; else w.setOnes();
    }
  }

  result.T_target_source = t;
  Eigen::VectorXd r(m);
  {
    const Eigen::Matrix3d rot = t.linear();
    const Eigen::Vector3d v = t.translation();
    const auto norms = [&](Eigen::Index k) { r(k) = (rot * s.col(k) + v - d.col(k)).norm(); };
    if (m < detail::kPassBlock) {
      for (Eigen::Index k = 0; k < m; ++k) norms(k);
    } else {
KDEREG_OMP(omp parallel for schedule(static))
      for (Eigen::Index k = 0; k < m; ++k) norms(k);
    }
  }
  const double sw = w.sum();
  result.rms = std::sqrt(r.squaredNorm() / static_cast<double>(m));
  result.weighted_rms = std::sqrt(w.dot(r.cwiseAbs2()) / sw);
  const double wmax = w.maxCoeff();
  if (!accepted.empty()) {
    result.accepted.assign(static_cast<std::size_t>(n), false);
    for (Eigen::Index k = 0; k < m; ++k) {
      result.accepted[static_cast<std::size_t>(input(k))] = accepted[static_cast<std::size_t>(k)];
    }
  }
  if (all_used) {
    w /= wmax;
    result.weights = std::move(w);
    result.residuals = std::move(r);
  } else {
    result.weights = Eigen::VectorXd::Zero(n);
    result.residuals = Eigen::VectorXd::Constant(n, std::numeric_limits<double>::quiet_NaN());
    for (Eigen::Index k = 0; k < m; ++k) {
      const Eigen::Index i = used[static_cast<std::size_t>(k)];
      result.weights(i) = w(k) / wmax;
      result.residuals(i) = r(k);
    }
  }
  return result;
}

}  // namespace kdereg

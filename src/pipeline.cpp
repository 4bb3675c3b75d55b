// SPDX-License-Identifier: BSD-3-Clause
// estimate(const PairView&): the estimator on pairs read in place. From
// kStreamMinPairs usable pairs on (and for the settings it covers, see streamable()) every step is
// a pass over the pairs that recomputes the residuals instead of storing them (passes.h):
//   pass 0       validity of each pair (one state byte), least-squares moments;
//   per round    a bandwidth from a deterministic subsample of residuals; pass A bins the
//                residuals (linear binning, fixed point) on a grid over their bulk; the grid is
//                convolved with the Gaussian; pass B interpolates each residual's density
//                (trilinear, its own kernel removed; a residual outside the grid, which is the
//                bulk's box plus one bandwidth, keeps its self term only) and accumulates
//                the weighted moments of the next fit and the moments of the acceptance start;
//   acceptance   one pass per round: the rule, the moments of the refit on the accepted pairs and
//                of their residual covariance under the refit, the residual norms and flags.
// Below kStreamMinPairs, and for the consensus start, the adaptive final loss and weight capping,
// the pairs are copied into 3×N doubles and estimated by the general path (estimator.cpp).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <vector>

#include "acceptance_rule.h"
#include "bandwidth.h"
#include "estimator_detail.h"
#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "kdereg/fast_density.h"
#include "passes.h"

namespace kdereg {

namespace {

using detail::Index;
using detail::kAccepted;
using detail::kUsable;
using detail::Passes;
using detail::Typed;
using detail::Validity;

// Usable pairs from which the passes run (the binned density's own switch point).
constexpr Index kStreamMinPairs = kBinnedDensityMinResiduals;

// The settings the passes cover; the others go to the general path.
bool streamable(const Params& p) {
  if (p.max_iterations == 0) return true;
  return !p.consensus.enabled && p.weight_cap == 0.0 &&
         p.density.evaluator != DensityEvaluator::Exact &&
         !(p.acceptance.enabled && p.acceptance.adaptive_loss);
}

// The general path on a copy of the view's pairs (out-of-range indices are errors).
template <typename S>
Result generalPath(const PairView& view, const Params& params) {
  const Typed<S> v(view);
  const Index n = static_cast<Index>(view.size);
  Points s(3, n), d(3, n);
  Eigen::VectorXd w;
  if (view.prior) w.resize(n);
  for (Index k = 0; k < n; ++k) {
    const std::int32_t a = v.si ? v.si[k * v.sis] : 0;
    const std::int32_t b = v.ti ? v.ti[k * v.tis] : 0;
    if ((v.si && (a < 0 || static_cast<std::size_t>(a) >= view.source_points)) ||
        (v.ti && (b < 0 || static_cast<std::size_t>(b) >= view.target_points))) {
      std::ostringstream msg;
      msg << "kdereg::estimate: pair " << k << " indexes point " << (v.si ? a : k) << " -> "
          << (v.ti ? b : k) << ", outside the " << view.source_points << " source and "
          << view.target_points << " target points";
      throw InvalidInput(msg.str());
    }
    const S* ps = v.s(k);
    const S* pd = v.d(k);
    s.col(k) << ps[0], ps[1], ps[2];
    d.col(k) << pd[0], pd[1], pd[2];
    if (view.prior) w(k) = v.w(k);
  }
  return detail::estimatePoints(s, d, params, w);
}

template <typename S>
void streamPath(const PairView& view, const Params& params, Result& result) {
  detail::PassWorkspace& ws = detail::passWorkspace();
  ws.largest_grid = 0;
  const detail::TrimOnExit trim{ws};  // after `passes`, which uses the workspace
  Passes<S> passes(view, params);
  const Validity valid = passes.validate(view);
  const Index n = static_cast<Index>(view.size);
  if (valid.bad_index >= 0 || valid.bad_prior >= 0 || valid.count < kStreamMinPairs ||
      !streamable(params)) {
    // Errors are reported, and small sets estimated, by the general path, as for 3×N input.
    result = generalPath<S>(view, params);
    return;
  }
  const Index m = static_cast<Index>(valid.count);
  // The pairs with a positive prior: the bandwidth rule's n and the subsample's population.
  const Index sampled = static_cast<Index>(valid.sampled);
  // Every field is set below; the per-pair vectors keep their storage when their size matches
  // (every entry is written).
  {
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
  }
  result.used_pairs = static_cast<std::size_t>(m);
  result.skipped_nonfinite = static_cast<std::size_t>(n - m);
  const Eigen::Vector3d p0 = passes.p0(), q0 = passes.q0();
  if (!(valid.fit.v[0] > 0.0)) throw DegenerateInput("kdereg::estimate: all prior weights are zero");
  Eigen::Isometry3d t = detail::rigidFromMoments(valid.fit.moments(), p0, q0, params.degeneracy_ratio);
  const double md = static_cast<double>(m);
  const Eigen::Vector3d mean_q(valid.sq[0] / md, valid.sq[1] / md, valid.sq[2] / md);
  const double target_spread = std::sqrt(std::max(valid.sqq / md - mean_q.squaredNorm(), 0.0));
  const double scale_floor = 1e-9 * target_spread;

  result.weights.resize(n);
  result.residuals.resize(n);
  const auto& state = passes.state();

  const bool rounds = params.max_iterations > 0 && m >= params.min_pairs_for_density;
  result.termination = params.max_iterations == 0 ? Termination::LeastSquares
                                                  : (rounds ? Termination::MaxIterations
                                                            : Termination::TooFewPairs);
  result.converged = !rounds;
  const bool accept = params.acceptance.enabled && rounds;
  const double c = params.acceptance.threshold;
  const double cut = std::exp(-0.5 * c * c);
  typename Passes<S>::Round last;
  // Without the acceptance refit the weights are the last successful round's: written to scratch,
  // swapped in when the round's fit succeeds.
  Eigen::VectorXd scratch;
  if (!accept && rounds) scratch = Eigen::VectorXd::Zero(n);
  Eigen::Isometry3d last_from = t;  // the transform the last round's residuals were taken under
  bool have_round = false;
  if (rounds) {
    for (int it = 0; it < params.max_iterations; ++it) {
      const Points sample = passes.sampleResiduals(t, sampled);
      const Eigen::Vector3d h =
          detail::bandwidthOfSample(sample, sampled, params.density, scale_floor);
      const bool final_round = it + 1 == params.max_iterations;
      typename Passes<S>::Round round = passes.densityRound(
          t, sample, h, m, valid.max_prior, cut, accept ? nullptr : scratch.data(),
          accept && final_round);
      if (!(round.max_weight > 0.0) || !std::isfinite(round.max_weight)) {
        detail::throwAllWeightsZero(it + 1, h);
      }
      Eigen::Isometry3d next;
      try {
        next = detail::rigidFromMoments(round.fit.moments(), p0, q0, params.degeneracy_ratio);
      } catch (const DegenerateInput&) {
        result.termination = Termination::DegenerateWeights;
        break;
      }
      result.bandwidths.push_back(h);
      result.iterations = it + 1;
      last = round;
      last_from = t;
      have_round = true;
      if (!accept) result.weights.swap(scratch);
      const bool small = detail::roundIsSmall(next, t, params, target_spread);
      t = next;
      result.converged = small;
      if (small && params.early_stop) {
        result.termination = Termination::Converged;
        if (accept && !final_round) {
          // The acceptance start's moments of this round, which the pass above did not sum: the
          // same round again (same transform, sample and bandwidth, so the same grid).
          last.selected = passes.densityRound(last_from, sample, h, m, valid.max_prior, cut,
                                              nullptr, true).selected;
        }
        break;
      }
    }
  }

  if (accept && have_round) {
    const AcceptanceParams& ap = params.acceptance;
    const double c2 = c * c;
    const double kappa = detail::chi5Cdf(c2) / detail::chi3Cdf(c2);
    const Eigen::Matrix3d reg = scale_floor * scale_floor * Eigen::Matrix3d::Identity();
    const std::size_t sel = last.selected.count();
    Eigen::Matrix3d cov;
    if (sel >= 3) {
      cov = detail::shrink(
                last.selected.under(last_from, t, p0) / (static_cast<double>(sel) * kappa), sel,
                ap) + reg;
    } else {
      // No pair reached the cut (the largest weight is only bounded, not known, in the pass):
      // start from a covariance that accepts the bulk, 100 last bandwidths wide.
      const double wide = 100.0 * result.bandwidths.back().maxCoeff();
      cov = Eigen::Matrix3d::Identity() * wide * wide + reg;
    }
    for (int round = 0; round <= ap.max_rounds; ++round) {

      const Eigen::Matrix3d inv = cov.inverse();
      const typename Passes<S>::Rule r = passes.rule(t, inv, c2, result.residuals.data());
      result.accepted_count = static_cast<std::size_t>(r.accepted);
      result.residual_covariance = cov;
      result.rms = std::sqrt(r.sum_r2 / md);
      result.weighted_rms = r.sum_w > 0.0 ? std::sqrt(r.sum_wr2 / r.sum_w) : 0.0;
      if (round > 0 && r.changed <= static_cast<double>(detail::settledChanges(
                                         ap, static_cast<std::size_t>(r.accepted)))) {
        break;
      }
      if (round == ap.max_rounds || r.accepted < 3.0 || !(r.fit.v[0] > 0.0)) break;
      Eigen::Isometry3d next;
      try {
        next = detail::rigidFromMoments(r.fit.moments(), p0, q0, params.degeneracy_ratio);
      } catch (const DegenerateInput&) {
        break;
      }
      const std::size_t acc = r.scatter.count();
      cov = detail::shrink(r.scatter.under(t, next, p0) / (static_cast<double>(acc) * kappa), acc,
                           ap) + reg;
      t = next;
    }
    const double wmax_found = detail::blockSum(
        0, n,
        [&](Index b, Index e) {
          double mx = 0.0;
          for (Index k = b; k < e; ++k) {
            const bool acc = (state[static_cast<std::size_t>(k)] & kAccepted) != 0;
            result.weights(k) = acc ? passes.prior(k) : 0.0;
            mx = std::max(mx, result.weights(k));
          }
          return mx;
        },
        [](double& x, double y) { x = std::max(x, y); });
    // The public bit vector from the state bytes, serially (threads never share its words).
    result.accepted.assign(static_cast<std::size_t>(n), false);
    for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) {
      result.accepted[k] = (state[k] & kAccepted) != 0;
    }
    double wmax = wmax_found;
    if (!(wmax > 0.0)) {  // the rule accepted nothing with a positive prior
      for (Index k = 0; k < n; ++k) {
        result.weights(k) = (state[static_cast<std::size_t>(k)] & kUsable) ? passes.prior(k) : 0.0;
      }
      wmax = result.weights.maxCoeff();
      const auto sums = passes.norms(t, result.weights.data(), result.residuals.data());
      result.weighted_rms = std::sqrt(sums.sum_wr2 / sums.sum_w);
    }
    result.weights /= wmax;
  } else {
    const auto sums =
        passes.norms(t, result.weights.data(), result.residuals.data(), !have_round);
    result.rms = std::sqrt(sums.sum_r2 / md);
    result.weighted_rms = std::sqrt(sums.sum_wr2 / sums.sum_w);
    result.weights /= result.weights.maxCoeff();
  }
  result.T_target_source = t;
}

}  // namespace

void estimate(const PairView& pairs, const Params& params, Result& result) {
  detail::validateParams(params);
  detail::validateView(pairs);
  if (pairs.type == PairView::Type::Float) {
    streamPath<float>(pairs, params, result);
  } else {
    streamPath<double>(pairs, params, result);
  }
}

Result estimate(const PairView& pairs, const Params& params) {
  Result result;
  estimate(pairs, params, result);
  return result;
}

}  // namespace kdereg

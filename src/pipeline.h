// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Driver<Model>: the estimator's one driver. Every estimate, whatever its preset and residual
// model, runs these stages in this order, written once here:
//   pass 0       validity of each pair and the least-squares moments → T⁰, the target spread;
//                least squares when max_iterations = 0 or too few usable pairs (roundsRun());
//   preparation  what the model's rounds need (Model::prepareRounds(): the sample, the start);
//   rounds       the density rounds: Model::round() from the current transform (bandwidth,
//                density of the residuals, the weighted fit's moments and, with the acceptance
//                refit, the moments of the pairs whose weight reaches the rule's cut), the step
//                from them, the early stop;
//   acceptance   over all pairs, one pass per round (Model::rule()): the rule on the residuals'
//                spread (a 3×3 covariance, or a variance for a scalar residual), the refit on the
//                accepted pairs and their spread under it, until the decisions settle; then the
//                model's final loss (Model::finalLoss());
//   outputs      weights, residual norms, accepted flags of every pair.
// The models (the residual, its moments, the density's dimension, the step, the rule's spread):
// the point-to-point model in pipeline.cpp (estimate()), the point-to-plane model in
// plane_pipeline.cpp (estimatePointToPlane()). A model's interface, as the driver calls it:
//   Spread, Step (with .pose), kMinPairs, kTooFew (the too-few-pairs message's tail);
//   validate() → a Validity with fit, count, sampled, sq[3], sqq, max_prior, bad_index,
//   bad_prior, weight(); solve(fit, about) → Step (throws DegenerateInput);
//   prepareRounds(valid); round(t, cut) → a Round with h, max_weight; solveRound(round, t) → Step;
//   keep(round, step); kappa(c²); startSpread(kappa); rule(t, spread, c², norms) → a Rule with
//   fit, changed, accepted, sum_r2, sum_wr2, sum_w; spreadAfter(rule, t, step, kappa);
//   covariance(spread); state(); prior(k); norms(t, weights, norms, fill_prior);
//   finalLoss(wmax) → the largest weight; lastWeights(weights).
// Private to src/.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "acceptance_rule.h"
#include "estimator_detail.h"
#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "parallel.h"
#include "passes.h"

namespace kdereg::detail {

// What the stages and the model share: the settings, the result being filled, the current
// transform, the usable count, the target spread and the scale floor.
struct Stages {
  const Params& params;
  Result& result;
  Index n = 0;  // pairs in the view
  Index m = 0;  // usable pairs
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  double spread = 0.0;  // the target points' RMS distance from their mean
  double floor = 0.0;   // 1e-9 of it: the scales' floor
  bool accept = false;  // the acceptance rule follows the rounds
  // The acceptance stage alone (Driver::runAcceptance()): its Σ⁰ is given.
  bool alone = false;
  Eigen::Matrix3d given_cov0 = Eigen::Matrix3d::Zero();
};

// InvalidInput for what pass 0 found wrong: an index outside its cloud, a bad prior, fewer than
// min_pairs usable pairs (the message ends with `too_few`).
template <typename S, typename Validity>
void checkPass0(const PairView& view, const Validity& valid, const char* where, double min_pairs,
                const char* too_few) {
  const Typed<S> v(view);
  std::ostringstream msg;
  msg << where << ": ";
  if (valid.bad_index >= 0) {
    const Index k = valid.bad_index;
    msg << "pair " << k << " indexes point " << (v.si ? v.si[k * v.sis] : k) << " -> "
        << (v.ti ? v.ti[k * v.tis] : k) << ", outside the " << view.source_points
        << " source and " << view.target_points << " target points";
  } else if (valid.bad_prior >= 0) {
    msg << "prior weight " << valid.bad_prior << " is " << v.w(valid.bad_prior)
        << "; must be finite and >= 0";
  } else if (valid.count < min_pairs) {
    const auto m = static_cast<std::size_t>(valid.count);
    msg << m << " usable pairs (of " << view.size << ", " << view.size - m
        << " skipped as non-finite); " << too_few;
  } else {
    return;
  }
  throw InvalidInput(msg.str());
}

template <typename S, typename Model>
class Driver {
 public:
  // The model is built from the stages and `args` (its view and what else it takes).
  template <typename... Args>
  Driver(const PairView& view, const Params& params, Result& result, Args&&... args)
      : view_(view), st_{params, result, static_cast<Index>(view.size)},
        model_(st_, view, std::forward<Args>(args)...) {}

  // The whole estimate; InvalidInput messages start with `where`.
  void run(const char* where) {
    const auto valid = passZero(where);
    if (!(valid.weight() > 0.0)) {
      throw DegenerateInput(std::string(where) + ": all prior weights are zero");
    }
    st_.t = model_.solve(valid.fit, Eigen::Isometry3d::Identity()).pose;
    const double md = static_cast<double>(st_.m);
    const Eigen::Vector3d mean_q(valid.sq[0] / md, valid.sq[1] / md, valid.sq[2] / md);
    st_.spread = std::sqrt(std::max(valid.sqq / md - mean_q.squaredNorm(), 0.0));
    st_.floor = 1e-9 * st_.spread;

    const bool rounds = roundsRun(params(), st_.m, result().termination);
    result().converged = !rounds;
    st_.accept = params().acceptance.enabled && rounds;
    if (rounds) {
      model_.prepareRounds(valid);
      densityRounds();
    }
    if (st_.accept && have_round_) {
      acceptance();
    } else {
      finishWithoutAcceptance();
    }
    result().T_target_source = st_.t;
  }

  // The acceptance stage alone (detail::acceptOnView(): refitAccepted(), the consensus start's
  // refinement): pass 0, then the rule and its refits from `start` with Σ⁰ = cov0 (the floor's
  // regularisation added) and the final loss; the weights are not normalised.
  void runAcceptance(const Eigen::Isometry3d& start, const Eigen::Matrix3d& cov0, double floor,
                     const char* where) {
    passZero(where);
    st_.floor = floor;
    st_.t = start;
    st_.given_cov0 = cov0;
    st_.alone = true;
    model_.prepareAlone();
    acceptance();
    result().T_target_source = st_.t;
  }
  int refits() const { return refits_; }
  bool settled() const { return settled_; }

 private:
  const Params& params() const { return st_.params; }
  Result& result() { return st_.result; }

  // Pass 0 and its checks; the result reset, its counts.
  auto passZero(const char* where) {
    const auto valid = model_.validate();
    checkPass0<S>(view_, valid, where, static_cast<double>(Model::kMinPairs), Model::kTooFew);
    st_.m = static_cast<Index>(valid.count);
    resetResult(result(), st_.n);
    result().used_pairs = static_cast<std::size_t>(st_.m);
    result().skipped_nonfinite = static_cast<std::size_t>(st_.n - st_.m);
    return valid;
  }

  // The density rounds from st_.t: each the model's round and the step from its moments. The
  // model keeps the last successful round (its weights without the acceptance refit, the moments
  // of its selected pairs with it).
  void densityRounds() {
    const Params& p = params();
    const double c = p.acceptance.threshold;
    const double cut = std::exp(-0.5 * c * c);
    for (int it = 0; it < p.max_iterations; ++it) {
      auto round = model_.round(st_.t, cut);
      if (!(round.max_weight > 0.0) || !std::isfinite(round.max_weight)) {
        throwAllWeightsZero(it + 1, round.h);
      }
      typename Model::Step step;
      try {
        step = model_.solveRound(round, st_.t);
      } catch (const DegenerateInput&) {
        result().termination = Termination::DegenerateWeights;
        break;
      }
      result().bandwidths.push_back(round.h);
      result().iterations = it + 1;
      model_.keep(round, step);
      have_round_ = true;
      const bool small = roundIsSmall(step.pose, st_.t, p, st_.spread);
      st_.t = step.pose;
      result().converged = small;
      if (small && p.early_stop) {
        result().termination = Termination::Converged;
        break;
      }
    }
  }

  // The acceptance rule and its refits over all pairs, then the final loss; the outputs of every
  // pair.
  void acceptance() {
    const AcceptanceParams& ap = params().acceptance;
    Result& res = result();
    const double c2 = ap.threshold * ap.threshold;
    const double kappa = model_.kappa(c2);
    const double md = static_cast<double>(st_.m);
    typename Model::Spread spread = model_.startSpread(kappa);
    for (int round = 0; round <= ap.max_rounds; ++round) {
      const auto r = model_.rule(st_.t, spread, c2, res.residuals.data());
      res.accepted_count = static_cast<std::size_t>(r.accepted);
      res.residual_covariance = model_.covariance(spread);
      res.rms = std::sqrt(r.sum_r2 / md);
      res.weighted_rms = r.sum_w > 0.0 ? std::sqrt(r.sum_wr2 / r.sum_w) : 0.0;
      if (round > 0 && r.changed <= static_cast<double>(settledChanges(
                                         ap, static_cast<std::size_t>(r.accepted)))) {
        settled_ = true;
        break;
      }
      if (round == ap.max_rounds || r.accepted < static_cast<double>(Model::kMinPairs) ||
          !(r.sum_w > 0.0)) {
        break;
      }
      typename Model::Step step;
      try {
        step = model_.solve(r.fit, st_.t);
      } catch (const DegenerateInput&) {
        break;
      }
      spread = model_.spreadAfter(r, st_.t, step, kappa);
      st_.t = step.pose;
      ++refits_;
    }
    const auto& state = model_.state();
    const Index n = st_.n;
    double wmax = blockSum(
        0, n,
        [&](Index b, Index e) {
          double mx = 0.0;
          for (Index k = b; k < e; ++k) {
            const bool acc = (state[static_cast<std::size_t>(k)] & kAccepted) != 0;
            res.weights(k) = acc ? model_.prior(k) : 0.0;
            mx = std::max(mx, res.weights(k));
          }
          return mx;
        },
        [](double& x, double y) { x = std::max(x, y); });
    // The public bit vector from the state bytes, serially (threads never share its words).
    res.accepted.assign(static_cast<std::size_t>(n), false);
    for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) {
      res.accepted[k] = (state[k] & kAccepted) != 0;
    }
    const bool final_loss = ap.adaptive_loss && refits_ > 0 && res.accepted_count >= 6;
    if (st_.alone) {
      // refitAccepted()'s weights: the prior on the accepted pairs, or the final loss' weights.
      if (final_loss) model_.finalLoss(wmax);
      return;
    }
    if (!(wmax > 0.0)) {  // the rule accepted nothing with a positive prior
      for (Index k = 0; k < n; ++k) {
        res.weights(k) = (state[static_cast<std::size_t>(k)] & kUsable) ? model_.prior(k) : 0.0;
      }
      wmax = res.weights.maxCoeff();
      const auto sums = model_.norms(st_.t, res.weights.data(), res.residuals.data(), false);
      res.weighted_rms = sums.sum_w > 0.0 ? std::sqrt(sums.sum_wr2 / sums.sum_w) : 0.0;
    } else if (final_loss) {
      wmax = model_.finalLoss(wmax);
    }
    res.weights /= wmax;
  }

  // Least squares, or the last density round's weights (the prior when no round succeeded).
  void finishWithoutAcceptance() {
    Result& res = result();
    if (have_round_) model_.lastWeights(res.weights);
    const auto sums =
        model_.norms(st_.t, res.weights.data(), res.residuals.data(), !have_round_);
    res.rms = std::sqrt(sums.sum_r2 / static_cast<double>(st_.m));
    res.weighted_rms = sums.sum_w > 0.0 ? std::sqrt(sums.sum_wr2 / sums.sum_w) : 0.0;
    res.weights /= res.weights.maxCoeff();
  }

  const PairView& view_;
  Stages st_;
  Model model_;
  bool have_round_ = false;  // a density round succeeded
  bool settled_ = false;     // the acceptance decisions settled
  int refits_ = 0;
};

}  // namespace kdereg::detail

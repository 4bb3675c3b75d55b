// SPDX-License-Identifier: BSD-3-Clause
// estimate(const PairView&): the estimator's one driver. Every setting runs the same stages over
// the pairs where they are (passes.h: each pass recomputes the residuals it needs instead of
// storing them; per-pair state is one byte):
//   pass 0       validity of each pair, least-squares moments, target spread → T⁰;
//                least squares when max_iterations = 0 or too few usable pairs;
//   sample       the usable pairs copied into 3×k doubles when a stage needs them: all of them
//                for the density rounds on copied pairs, else a deterministic stratified sample
//                of 4096–8191 (all below 8192) for the consensus start and the adaptive loss'
//                statistics;
//   start        least squares, or consensusStart() on the sample;
//   rounds       the density rounds: with the acceptance refit from 8192 usable pairs on, on the
//                stratified sample (Params::sampled_rounds); else passes over all pairs (the grid,
//                pass A bins, pass B interpolates and sums the weighted fit's moments) from
//                kBinnedDensityMinResiduals usable pairs on, else, and for the exact evaluator and
//                weight capping, on the copied pairs (sample_rounds.h);
//   acceptance   over all pairs, one pass per round: the rule, the refit's moments on the
//                accepted pairs and their residual scatter under the refit; then the adaptive
//                final loss, its loss chosen from the sample's accepted pairs and fitted over all
//                pairs, one pass per reweighting;
//   outputs      weights, residual norms, accepted flags of every pair.
// Determinism: every floating-point sum over the pairs is taken per block and the blocks are
// added in order; the grid is summed in fixed point; so the thread count changes no value.
#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <vector>

#include "acceptance_rule.h"
#include "bandwidth.h"
#include "estimator_detail.h"
#include "final_loss.h"
#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "kdereg/fast_density.h"
#include "passes.h"
#include "sample_rounds.h"

namespace kdereg {

namespace {

using detail::Index;
using detail::kAccepted;
using detail::kUsable;
using detail::PairSample;
using detail::Passes;
using detail::Typed;
using detail::Validity;

// Usable pairs from which the density rounds are passes over the grid (the binned density's own
// switch point).
constexpr Index kGridMinPairs = kBinnedDensityMinResiduals;
using detail::kSampleHalf;

// Whether the density rounds run on the copied usable pairs: the exact evaluator and weight
// capping need every residual's density at once, and below kGridMinPairs the grid does not pay.
bool roundsOnCopy(const Params& p, Index m) {
  return m < kGridMinPairs || p.density.evaluator == DensityEvaluator::Exact ||
         p.weight_cap > 0.0;
}

// InvalidInput for what pass 0 found wrong: an index outside its cloud, a bad prior, too few
// usable pairs.
template <typename S>
void checkPass0(const PairView& view, const Validity& valid, const char* where) {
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
  } else if (valid.count < 3.0) {
    const auto m = static_cast<std::size_t>(valid.count);
    msg << m << " usable pairs (of " << view.size << ", " << view.size - m
        << " skipped as non-finite); at least 3 are needed";
  } else {
    return;
  }
  throw InvalidInput(msg.str());
}

template <typename S>
class Driver {
 public:
  // `state`: the pairs' state bytes when not the calling thread's workspace (a driver that runs
  // while another one is alive: the consensus start's refinement inside an estimate).
  Driver(const PairView& view, const Params& params, Result& result,
         std::vector<std::uint8_t>* state = nullptr)
      : view_(view), params_(params), result_(result), passes_(view, params, state),
        n_(static_cast<Index>(view.size)) {}

  void run() {
    const Validity valid = passZero("kdereg::estimate");
    if (!(valid.fit.v[0] > 0.0)) {
      throw DegenerateInput("kdereg::estimate: all prior weights are zero");
    }
    t_ = fit(valid.fit);
    const double md = static_cast<double>(m_);
    const Eigen::Vector3d mean_q(valid.sq[0] / md, valid.sq[1] / md, valid.sq[2] / md);
    spread_ = std::sqrt(std::max(valid.sqq / md - mean_q.squaredNorm(), 0.0));
    floor_ = 1e-9 * spread_;

    const bool rounds = detail::roundsRun(params_, m_, result_.termination);
    result_.converged = !rounds;
    accept_ = params_.acceptance.enabled && rounds;
    if (rounds) {
      on_copy_ = roundsOnCopy(params_, m_);
      on_sample_ = !on_copy_ && accept_ && params_.sampled_rounds && m_ >= 2 * kSampleHalf;
      const bool adaptive = accept_ && params_.acceptance.adaptive_loss;
      if (on_copy_ || on_sample_ || params_.consensus.enabled || adaptive) {
        sample_ = passes_.samplePairs(m_, on_copy_ ? m_ : kSampleHalf);
      }
      if (on_copy_) {
        // The same least squares from the copied pairs, summed as the rounds' fits sum theirs.
        t_ = fitRigid(sample_.s, sample_.d,
                      sample_.prior.size() != 0 ? sample_.prior
                                                : Eigen::VectorXd::Ones(sample_.s.cols()),
                      params_.degeneracy_ratio);
      }
      density_ = params_.density;
      if (params_.consensus.enabled && m_ >= 6) startFromConsensus();
      if (on_copy_) {
        roundsOnCopiedPairs();
      } else if (on_sample_) {
        roundsOnSample();
      } else {
        roundsOnGrid(passes_, valid, m_);
      }
    }
    if (accept_ && have_round_) {
      acceptance();
    } else {
      finishWithoutAcceptance();
    }
    result_.T_target_source = t_;
  }

  // The acceptance stage alone (detail::acceptOnView(): refitAccepted(), the consensus start's
  // refinement): pass 0, then the rule and its refits from `start` with Σ⁰ = cov0 (the floor's
  // regularisation added) and the adaptive loss; the weights are not normalised.
  void runAcceptance(const Eigen::Isometry3d& start, const Eigen::Matrix3d& cov0, double floor,
                     const char* where) {
    passZero(where);
    floor_ = floor;
    t_ = start;
    given_cov0_ = cov0;
    alone_ = true;
    if (params_.acceptance.adaptive_loss) sample_ = passes_.samplePairs(m_, kSampleHalf);
    acceptance();
    result_.T_target_source = t_;
  }
  int refits() const { return refits_; }
  bool settled() const { return settled_; }

 private:
  // Pass 0 and its checks (InvalidInput messages start with `where`); the result reset, its
  // counts, the reference pair.
  Validity passZero(const char* where) {
    const Validity valid = passes_.validate(view_);
    checkPass0<S>(view_, valid, where);
    m_ = static_cast<Index>(valid.count);
    detail::resetResult(result_, n_);
    result_.used_pairs = static_cast<std::size_t>(m_);
    result_.skipped_nonfinite = static_cast<std::size_t>(n_ - m_);
    p0_ = passes_.p0();
    q0_ = passes_.q0();
    return valid;
  }

  Eigen::Isometry3d fit(const detail::Fit& f) const {
    return detail::rigidFromMoments(f.moments(), p0_, q0_, params_.degeneracy_ratio);
  }
  // The sample's pairs stand for m_ / sample size pairs each.
  double sampleScale() const {
    return static_cast<double>(m_) / static_cast<double>(sample_.s.cols());
  }

  // The consensus start on the sample: its transform, its inliers' covariance for the acceptance
  // rule's round 0 and, with the automatic bandwidth, Scott's rule on its scale (the median of all
  // residuals breaks down at 50%). Counts from a subsample stand for m_ / k pairs each.
  void startFromConsensus() {
    const ConsensusResult start = consensusStart(sample_.s, sample_.d, sample_.prior,
                                                 params_.consensus, floor_,
                                                 params_.degeneracy_ratio);
    t_ = start.T_target_source;
    result_.consensus_samples = start.samples;
    if (start.accepted < 3) return;
    const double accepted = static_cast<double>(start.accepted) * sampleScale();
    start_covariance_ = start.covariance;
    start_pairs_ = static_cast<std::size_t>(std::llround(accepted));
    if (density_.bandwidth == 0.0) {
      // Scott's rule for the residuals the rounds estimate the density from: the sample's own
      // count when the rounds run on it.
      const double from = on_sample_ ? static_cast<double>(start.accepted) : accepted;
      density_.bandwidth =
          std::sqrt(start.covariance.trace() / 3.0) * std::pow(from, -1.0 / 7.0);
    }
  }

  void roundsOnCopiedPairs() {
    copy_rounds_ = detail::densityRoundsOnCopy(sample_.s, sample_.d, sample_.prior, params_,
                                               density_, floor_, spread_, t_, result_);
    have_round_ = copy_rounds_.any;
  }

  // The density rounds as passes over the sample's pairs (Params::sampled_rounds): the same
  // passes on a view of the copied sample, with its own state bytes and reference pair.
  void roundsOnSample() {
    const PairView view = PairView::of(sample_.s, sample_.d, sample_.prior);
    std::vector<std::uint8_t> state;
    Passes<double> passes(view, params_, &state);
    const Validity valid = passes.validate(view);
    roundsOnGrid(passes, valid, static_cast<Index>(valid.count));
  }

  // The density rounds as passes over the pairs of `passes` (all pairs, or the sample's), m of
  // them usable. Without the acceptance refit the weights are the last successful round's: written
  // to scratch, copied in when the round's fit succeeds.
  template <typename T>
  void roundsOnGrid(Passes<T>& passes, const Validity& valid, Index m) {
    const Eigen::Vector3d p0 = passes.p0(), q0 = passes.q0();
    rounds_p0_ = p0;
    const auto fitOf = [&](const detail::Fit& f) {
      return detail::rigidFromMoments(f.moments(), p0, q0, params_.degeneracy_ratio);
    };
    const Index sampled = static_cast<Index>(valid.sampled);
    const double c = params_.acceptance.threshold;
    const double cut = std::exp(-0.5 * c * c);
    Eigen::VectorXd scratch;
    if (!accept_) scratch = Eigen::VectorXd::Zero(static_cast<Index>(passes.state().size()));
    Points last_sample;  // the kept round's bandwidth sample (with the acceptance refit)
    for (int it = 0; it < params_.max_iterations; ++it) {
      const Points sample = passes.sampleResiduals(t_, sampled);
      const Eigen::Vector3d h = detail::bandwidthOfSample(sample, sampled, density_, floor_);
      const bool final_round = it + 1 == params_.max_iterations;
      typename Passes<T>::Round round = passes.densityRound(
          t_, sample, h, m, valid.max_prior, cut, accept_ ? nullptr : scratch.data(),
          accept_ && final_round);
      if (!(round.max_weight > 0.0) || !std::isfinite(round.max_weight)) {
        detail::throwAllWeightsZero(it + 1, h);
      }
      Eigen::Isometry3d next;
      try {
        next = fitOf(round.fit);
      } catch (const DegenerateInput&) {
        result_.termination = Termination::DegenerateWeights;
        if (accept_ && have_round_) {
          // The kept round was not the final one, so its pass did not sum the acceptance start:
          // that round again, as on an early stop below.
          last_selected_ = passes.densityRound(last_from_, last_sample, result_.bandwidths.back(),
                                                m, valid.max_prior, cut, nullptr, true).selected;
        }
        break;
      }
      result_.bandwidths.push_back(h);
      result_.iterations = it + 1;
      last_selected_ = round.selected;
      last_from_ = t_;
      if (accept_) last_sample = sample;
      have_round_ = true;
      if (!accept_) result_.weights = scratch;  // a copy: the result's own storage is kept
      const bool small = detail::roundIsSmall(next, t_, params_, spread_);
      t_ = next;
      result_.converged = small;
      if (small && params_.early_stop) {
        result_.termination = Termination::Converged;
        if (accept_ && !final_round) {
          // The acceptance start's moments of this round, which the pass above did not sum: the
          // same round again (same transform, sample and bandwidth, so the same grid).
          last_selected_ = passes.densityRound(last_from_, sample, h, m, valid.max_prior, cut,
                                                nullptr, true).selected;
        }
        break;
      }
    }
  }

  // Σ of the rule's round 0 (with the floor's regularisation): the consensus inliers' covariance,
  // else from the last round's density weights (refitAccepted()'s rule).
  Eigen::Matrix3d startCovariance(double kappa, const Eigen::Matrix3d& reg) const {
    const AcceptanceParams& ap = params_.acceptance;
    if (alone_) return given_cov0_ + reg;
    if (start_covariance_.allFinite() && start_covariance_.trace() > 0.0) {
      return detail::shrink(start_covariance_, start_pairs_, ap) + reg;
    }
    if (on_copy_) {
      return detail::densityStartCovariance(sample_.s, sample_.d, t_, copy_rounds_.weights, ap) +
             reg;
    }
    const std::size_t sel = last_selected_.count();
    if (sel >= 3) {
      return detail::shrink(last_selected_.under(last_from_, t_, rounds_p0_) /
                                (static_cast<double>(sel) * kappa),
                            sel, ap) + reg;
    }
    // No pair reached the cut (the largest weight is only bounded, not known, in the pass): start
    // from a covariance that accepts the bulk, 100 last bandwidths wide.
    const double wide = 100.0 * result_.bandwidths.back().maxCoeff();
    return Eigen::Matrix3d::Identity() * wide * wide + reg;
  }

  // The acceptance rule and its refits over all pairs (refitAccepted()'s rule and rounds), then
  // the adaptive final loss; the outputs of every pair.
  void acceptance() {
    const AcceptanceParams& ap = params_.acceptance;
    const double c2 = ap.threshold * ap.threshold;
    const double kappa = detail::truncatedVariance3(c2);
    const Eigen::Matrix3d reg = floor_ * floor_ * Eigen::Matrix3d::Identity();
    const double md = static_cast<double>(m_);
    Eigen::Matrix3d cov = startCovariance(kappa, reg);
    int& refits = refits_;
    for (int round = 0; round <= ap.max_rounds; ++round) {
      const Eigen::Matrix3d inv = cov.inverse();
      const typename Passes<S>::Rule r = passes_.rule(t_, inv, c2, result_.residuals.data());
      result_.accepted_count = static_cast<std::size_t>(r.accepted);
      result_.residual_covariance = cov;
      result_.rms = std::sqrt(r.sum_r2 / md);
      result_.weighted_rms = r.sum_w > 0.0 ? std::sqrt(r.sum_wr2 / r.sum_w) : 0.0;
      if (round > 0 && r.changed <= static_cast<double>(detail::settledChanges(
                                         ap, static_cast<std::size_t>(r.accepted)))) {
        settled_ = true;
        break;
      }
      if (round == ap.max_rounds || r.accepted < 3.0 || !(r.fit.v[0] > 0.0)) break;
      Eigen::Isometry3d next;
      try {
        next = fit(r.fit);
      } catch (const DegenerateInput&) {
        break;
      }
      const std::size_t acc = r.scatter.count();
      cov = detail::shrink(r.scatter.under(t_, next, p0_) / (static_cast<double>(acc) * kappa),
                           acc, ap) + reg;
      t_ = next;
      ++refits;
    }
    const auto& state = passes_.state();
    double wmax = detail::blockSum(
        0, n_,
        [&](Index b, Index e) {
          double mx = 0.0;
          for (Index k = b; k < e; ++k) {
            const bool acc = (state[static_cast<std::size_t>(k)] & kAccepted) != 0;
            result_.weights(k) = acc ? passes_.prior(k) : 0.0;
            mx = std::max(mx, result_.weights(k));
          }
          return mx;
        },
        [](double& x, double y) { x = std::max(x, y); });
    // The public bit vector from the state bytes, serially (threads never share its words).
    result_.accepted.assign(static_cast<std::size_t>(n_), false);
    for (std::size_t k = 0; k < static_cast<std::size_t>(n_); ++k) {
      result_.accepted[k] = (state[k] & kAccepted) != 0;
    }
    if (alone_) {
      // refitAccepted()'s weights: the prior on the accepted pairs, or the final loss' weights.
      if (ap.adaptive_loss && refits > 0 && result_.accepted_count >= 6) adaptiveLoss(wmax);
      return;
    }
    if (!(wmax > 0.0)) {  // the rule accepted nothing with a positive prior
      for (Index k = 0; k < n_; ++k) {
        result_.weights(k) =
            (state[static_cast<std::size_t>(k)] & kUsable) ? passes_.prior(k) : 0.0;
      }
      wmax = result_.weights.maxCoeff();
      const auto sums = passes_.norms(t_, result_.weights.data(), result_.residuals.data());
      result_.weighted_rms = std::sqrt(sums.sum_wr2 / sums.sum_w);
    } else if (ap.adaptive_loss && refits > 0 && result_.accepted_count >= 6) {
      wmax = adaptiveLoss(wmax);
    }
    result_.weights /= wmax;
  }

  // The adaptive final loss (AcceptanceParams::adaptive_loss): the loss chosen from the whitened
  // norms of the sample's accepted pairs (all accepted pairs below 8192 usable ones), then fitted
  // by reweighting over all pairs, the accepted set, Σ and ŝ fixed. Returns the largest weight.
  double adaptiveLoss(double wmax) {
    const Eigen::Matrix3d cov = result_.residual_covariance;
    const Eigen::LLT<Eigen::Matrix3d> llt(cov);
    const Eigen::Matrix3d l_inv = llt.matrixL().solve(Eigen::Matrix3d::Identity());
    const auto& state = passes_.state();
    const Eigen::Matrix3d r = t_.linear();
    const Eigen::Vector3d v = t_.translation();
    std::vector<double> acc;
    for (Index j = 0; j < sample_.s.cols(); ++j) {
      if (!(state[static_cast<std::size_t>(sample_.index[static_cast<std::size_t>(j)])] &
            kAccepted)) {
        continue;
      }
      acc.push_back((l_inv * (r * sample_.s.col(j) + v - sample_.d.col(j))).norm());
    }
    if (acc.size() < 6) return wmax;
    const double scale = detail::lossScale(acc, floor_, cov.trace());
    if (!(scale > 0.0) || !std::isfinite(scale)) return wmax;
    const detail::Loss* best = detail::chooseLoss(acc, scale);
    if (best == nullptr) return wmax;
    Eigen::Isometry3d t = t_;
    for (int it = 0; it < 20; ++it) {
      const auto round = passes_.lossRound(t, l_inv, scale, best->tukey, best->k, nullptr);
      Eigen::Isometry3d next;
      try {
        next = fit(round.fit);
      } catch (const DegenerateInput&) {
        return wmax;  // keep least squares on the accepted pairs
      }
      const double change = rotationAngle(next, t) +
                            (next.translation() - t.translation()).norm() / std::sqrt(cov.trace());
      t = next;
      if (change < 1e-10) break;
    }
    Eigen::VectorXd w(n_);
    const auto last = passes_.lossRound(t, l_inv, scale, best->tukey, best->k, w.data());
    if (!(last.max_weight > 0.0)) return wmax;
    result_.weights.swap(w);
    t_ = t;
    result_.final_loss = best->tukey ? FinalLoss::Tukey : FinalLoss::Huber;
    result_.final_loss_k = best->k;
    const auto sums = passes_.norms(t_, result_.weights.data(), result_.residuals.data());
    result_.rms = std::sqrt(sums.sum_r2 / static_cast<double>(m_));
    result_.weighted_rms = std::sqrt(sums.sum_wr2 / sums.sum_w);
    return last.max_weight;
  }

  // Least squares, or the last density round's weights (the prior when no round succeeded).
  void finishWithoutAcceptance() {
    bool fill_prior = !have_round_;
    if (have_round_ && on_copy_) {
      result_.weights.setZero();
      for (Index j = 0; j < sample_.s.cols(); ++j) {
        result_.weights(sample_.index[static_cast<std::size_t>(j)]) = copy_rounds_.weights(j);
      }
    }
    const auto sums =
        passes_.norms(t_, result_.weights.data(), result_.residuals.data(), fill_prior);
    result_.rms = std::sqrt(sums.sum_r2 / static_cast<double>(m_));
    result_.weighted_rms = std::sqrt(sums.sum_wr2 / sums.sum_w);
    result_.weights /= result_.weights.maxCoeff();
  }

  const PairView& view_;
  const Params& params_;
  Result& result_;
  Passes<S> passes_;
  const Index n_;
  Index m_ = 0;
  Eigen::Vector3d p0_, q0_;
  Eigen::Isometry3d t_ = Eigen::Isometry3d::Identity();
  double spread_ = 0.0, floor_ = 0.0;
  // on_copy_: the rounds on a copy of all usable pairs; on_sample_: on the stratified sample
  // (Params::sampled_rounds), the acceptance over all pairs.
  bool accept_ = false, on_copy_ = false, on_sample_ = false, have_round_ = false;
  // runAcceptance(): the acceptance stage alone from a given Σ⁰; its refits and whether the
  // decisions settled.
  bool alone_ = false, settled_ = false;
  int refits_ = 0;
  Eigen::Matrix3d given_cov0_ = Eigen::Matrix3d::Zero();
  PairSample sample_;
  DensityParams density_;
  Eigen::Matrix3d start_covariance_ = Eigen::Matrix3d::Zero();
  std::size_t start_pairs_ = 0;
  detail::CopyRounds copy_rounds_;
  detail::Scatter last_selected_;
  Eigen::Isometry3d last_from_ = Eigen::Isometry3d::Identity();
  Eigen::Vector3d rounds_p0_ = Eigen::Vector3d::Zero();  // the rounds' reference point
};

template <typename S>
void runDriver(const PairView& view, const Params& params, Result& result) {
  detail::PassWorkspace& ws = detail::passWorkspace();
  ws.largest_grid = 0;
  const detail::TrimOnExit trim{ws};  // after the driver, whose passes use the workspace
  Driver<S>(view, params, result).run();
}

}  // namespace

AcceptanceResult detail::acceptOnView(const PairView& pairs, const Eigen::Isometry3d& start,
                                      const Eigen::Matrix3d& cov0, const AcceptanceParams& ap,
                                      double scale_floor, double degeneracy_ratio,
                                      const char* where) {
  detail::validateView(pairs);
  Params params;
  params.acceptance = ap;
  params.degeneracy_ratio = degeneracy_ratio;
  Result r;
  std::vector<std::uint8_t> state;
  AcceptanceResult out;
  const auto run = [&](auto driver) {
    driver.runAcceptance(start, cov0, scale_floor, where);
    out.rounds = driver.refits();
    out.converged = driver.settled();
  };
  if (pairs.type == PairView::Type::Float) {
    run(Driver<float>(pairs, params, r, &state));
  } else {
    run(Driver<double>(pairs, params, r, &state));
  }
  out.T_target_source = r.T_target_source;
  out.accepted = std::move(r.accepted);
  out.accepted_count = r.accepted_count;
  out.covariance = r.residual_covariance;
  out.loss = r.final_loss;
  out.loss_k = r.final_loss_k;
  out.weights = std::move(r.weights);
  return out;
}

void estimate(const PairView& pairs, const Params& params, Result& result) {
  detail::validateParams(params);
  detail::validateView(pairs);
  if (pairs.type == PairView::Type::Float) {
    runDriver<float>(pairs, params, result);
  } else {
    runDriver<double>(pairs, params, result);
  }
}

Result estimate(const PairView& pairs, const Params& params) {
  Result result;
  estimate(pairs, params, result);
  return result;
}

}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
// estimate(const PairView&): the point-to-point residual model e = R s + t − d of the one driver
// (pipeline.h, Driver<S, Model>). Its passes recompute the residuals they need instead of storing
// them (passes.h; per-pair state: one byte):
//   pass 0       validity of each pair, least-squares moments, target spread → T⁰ (Kabsch);
//   preparation  the usable pairs copied into 3×k doubles when a stage needs them: all of them
//                for the density rounds on copied pairs, else a deterministic stratified sample
//                of 1024–2047 (all below 2048) for the consensus start, the sampled rounds and
//                the adaptive loss' statistics; the start: least squares, or consensusStart() on
//                the sample;
//   rounds       with the acceptance refit from 2048 usable pairs on, passes over the stratified
//                sample (Params::sampled_rounds); else passes over all pairs (the grid: pass A
//                bins, pass B interpolates and sums the weighted fit's moments) from
//                kBinnedDensityMinResiduals usable pairs on; else, and for the exact evaluator and
//                weight capping, on the copied pairs (evaluateDensity(), fitRigid());
//   acceptance   the rule r = eᵀ Σ⁻¹ e ≤ c² over all pairs with its refits (Kabsch on the
//                accepted pairs, Σ their residual scatter under the refit); then the adaptive
//                final loss, its loss chosen from the sample's accepted pairs and fitted over all
//                pairs, one pass per reweighting.
// Determinism: every floating-point sum over the pairs is taken per block and the blocks are
// added in order; the grid is summed in fixed point; so the thread count changes no value.
#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "bandwidth.h"
#include "final_loss.h"
#include "kdereg/fast_density.h"
#include "pipeline.h"
#include "robust_stats.h"

namespace kdereg {

namespace {

using detail::Index;
using detail::kAccepted;
using detail::PairSample;
using detail::Passes;
using detail::Stages;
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

// w_i = min(1, f_i / (c · median f)), the upper median of the n values.
void capWeights(Eigen::VectorXd& f, double c) {
  std::vector<double> v(f.data(), f.data() + f.size());
  const double level = c * detail::upperMedian(v, "kdereg::estimate");
  if (!(level > 0.0)) return;  // more than half the densities are zero: keep f / max f
  f = (f / level).cwiseMin(1.0);
}

// e_i = T s_i − d_i into a buffer the rounds reuse (one pass, no product temporary; on all threads
// from kParallelMinItems pairs: every output on its own, so the thread count changes no value).
void residualVectors(const Eigen::Isometry3d& t, const Points& s, const Points& d, Points& e) {
  const Eigen::Index n = s.cols();
  e.resize(3, n);
  const Eigen::Matrix3d r = t.linear();
  const Eigen::Vector3d v = t.translation();
  if (n < detail::kParallelMinItems) {
    for (Eigen::Index i = 0; i < n; ++i) e.col(i) = r * s.col(i) + v - d.col(i);
    return;
  }
KDEREG_OMP(omp parallel for schedule(static))
  for (Eigen::Index i = 0; i < n; ++i) e.col(i) = r * s.col(i) + v - d.col(i);
}

template <typename S>
class PointModel {
 public:
  static constexpr int kMinPairs = 3;
  static constexpr const char* kTooFew = "at least 3 are needed";
  using Spread = Eigen::Matrix3d;  // Σ of the rule
  struct Step {
    Eigen::Isometry3d pose;
  };
  // One density round: its bandwidth and largest weight; the weighted fit's moments and the
  // selected pairs' scatter (passes), or the weights (copied pairs).
  struct Round {
    Eigen::Vector3d h = Eigen::Vector3d::Zero();
    double max_weight = 0.0;
    detail::Fit fit;
    detail::Scatter selected;
    Eigen::VectorXd weights;  // copied pairs: f · prior / max f (capped)
  };

  // `state`: the pairs' state bytes when not the calling thread's workspace (a driver that runs
  // while another one is alive: the consensus start's refinement inside an estimate).
  PointModel(Stages& st, const PairView& view, std::vector<std::uint8_t>* state = nullptr)
      : st_(st), view_(view), passes_(view, st.params, state) {}

  Validity validate() {
    const Validity valid = passes_.validate(view_);
    p0_ = passes_.p0();
    q0_ = passes_.q0();
    return valid;
  }
  Step solve(const detail::Fit& f, const Eigen::Isometry3d&) const {
    return {detail::rigidFromMoments(f.moments(), p0_, q0_, st_.params.degeneracy_ratio)};
  }

  // Where the rounds run (the copy, the sample, all pairs), the sample they and the other stages
  // need, the start.
  void prepareRounds(const Validity& valid) {
    const Params& p = st_.params;
    const Index m = st_.m;
    valid_ = valid;
    on_copy_ = roundsOnCopy(p, m);
    on_sample_ = !on_copy_ && st_.accept && p.sampled_rounds && m >= 2 * kSampleHalf;
    const bool adaptive = st_.accept && p.acceptance.adaptive_loss;
    if (on_copy_ || on_sample_ || p.consensus.enabled || adaptive) {
      sample_ = passes_.samplePairs(m, on_copy_ ? m : kSampleHalf);
    }
    density_ = p.density;
    if (on_copy_) {
      // The same least squares from the copied pairs, summed as the rounds' fits sum theirs.
      st_.t = fitRigid(sample_.s, sample_.d, priorOfCopy(), p.degeneracy_ratio);
      copy_weights_ = priorOfCopy();
      if (sample_.prior.size() != 0 && !(sample_.prior.array() > 0.0).all()) {
        // The bandwidth rule takes the residuals of the pairs with a positive prior (as the
        // passes' subsample): pairs that count for nothing do not set the kernel's width.
        for (Index k = 0; k < sample_.s.cols(); ++k) {
          if (sample_.prior(k) > 0.0) counted_.push_back(k);
        }
      }
    }
    if (p.consensus.enabled && m >= 6) startFromConsensus();
    if (on_sample_) {
      // The rounds' passes over the sample's pairs: a view of the copy with its own state bytes
      // and reference pair (the grids are shared).
      sample_view_ = PairView::of(sample_.s, sample_.d, sample_.prior);
      sample_passes_ = std::make_unique<Passes<double>>(sample_view_, p, &sample_state_);
      sample_valid_ = sample_passes_->validate(sample_view_);
    } else if (!on_copy_ && !st_.accept) {
      // Without the acceptance refit the weights are the last successful round's: written to
      // scratch, copied in when the round's fit succeeds.
      scratch_ = Eigen::VectorXd::Zero(st_.n);
    }
  }
  void prepareAlone() {
    if (st_.params.acceptance.adaptive_loss) sample_ = passes_.samplePairs(st_.m, kSampleHalf);
  }

  Round round(const Eigen::Isometry3d& t, double cut) {
    if (on_copy_) return copyRound(t);
    if (on_sample_) return gridRound(*sample_passes_, sample_valid_, t, cut);
    return gridRound(passes_, valid_, t, cut);
  }
  Step solveRound(const Round& round, const Eigen::Isometry3d&) const {
    const double ratio = st_.params.degeneracy_ratio;
    if (on_copy_) return {fitRigid(sample_.s, sample_.d, round.weights, ratio)};
    return {detail::rigidFromMoments(round.fit.moments(), rounds_p0_, rounds_q0_, ratio)};
  }
  void keep(Round& round, const Step&) {
    if (on_copy_) {
      copy_weights_ = std::move(round.weights);
      return;
    }
    last_selected_ = round.selected;
    last_from_ = from_;
    if (!st_.accept) st_.result.weights = scratch_;  // a copy: the result's own storage is kept
  }
  void lastWeights(Eigen::VectorXd& weights) const {
    if (!on_copy_) return;  // the passes wrote them when their round was kept
    weights.setZero();
    for (Index j = 0; j < sample_.s.cols(); ++j) {
      weights(sample_.index[static_cast<std::size_t>(j)]) = copy_weights_(j);
    }
  }

  static double kappa(double c2) { return detail::truncatedVariance3(c2); }
  // Σ of the rule's round 0 (with the floor's regularisation): the given one; the consensus
  // inliers' covariance; else from the last round's density weights (refitAccepted()'s rule).
  Spread startSpread(double kappa) const {
    const AcceptanceParams& ap = st_.params.acceptance;
    const Eigen::Matrix3d reg = st_.floor * st_.floor * Eigen::Matrix3d::Identity();
    if (st_.alone) return st_.given_cov0 + reg;
    if (start_covariance_.allFinite() && start_covariance_.trace() > 0.0) {
      return detail::shrink(start_covariance_, start_pairs_, ap) + reg;
    }
    if (on_copy_) {
      return detail::densityStartCovariance(sample_.s, sample_.d, st_.t, copy_weights_, ap) + reg;
    }
    const std::size_t sel = last_selected_.count();
    if (sel >= 3) {
      return detail::shrink(last_selected_.under(last_from_, st_.t, rounds_p0_) /
                                (static_cast<double>(sel) * kappa),
                            sel, ap) + reg;
    }
    // No pair reached the cut (the largest weight is only bounded, not known, in the pass): start
    // from a covariance that accepts the bulk, 100 last bandwidths wide.
    const double wide = 100.0 * st_.result.bandwidths.back().maxCoeff();
    return Eigen::Matrix3d::Identity() * wide * wide + reg;
  }
  typename Passes<S>::Rule rule(const Eigen::Isometry3d& t, const Spread& cov, double c2,
                                double* norms) {
    return passes_.rule(t, cov.inverse(), c2, norms);
  }
  Spread spreadAfter(const typename Passes<S>::Rule& r, const Eigen::Isometry3d& t,
                     const Step& step, double kappa) const {
    const std::size_t acc = r.scatter.count();
    return detail::shrink(r.scatter.under(t, step.pose, p0_) / (static_cast<double>(acc) * kappa),
                          acc, st_.params.acceptance) +
           st_.floor * st_.floor * Eigen::Matrix3d::Identity();
  }
  static Eigen::Matrix3d covariance(const Spread& cov) { return cov; }

  const std::vector<std::uint8_t>& state() const { return passes_.state(); }
  double prior(Index k) const { return passes_.prior(k); }
  typename Passes<S>::Norms norms(const Eigen::Isometry3d& t, double* weights, double* out,
                                  bool fill_prior) {
    return passes_.norms(t, weights, out, fill_prior);
  }

  // The adaptive final loss (AcceptanceParams::adaptive_loss): the loss chosen from the whitened
  // norms of the sample's accepted pairs (all accepted pairs below 2048 usable ones), then fitted
  // by reweighting over all pairs, the accepted set, Σ and ŝ fixed. Returns the largest weight.
  double finalLoss(double wmax) {
    Result& res = st_.result;
    const Eigen::Matrix3d cov = res.residual_covariance;
    const Eigen::LLT<Eigen::Matrix3d> llt(cov);
    const Eigen::Matrix3d l_inv = llt.matrixL().solve(Eigen::Matrix3d::Identity());
    const auto& state = passes_.state();
    const Eigen::Matrix3d r = st_.t.linear();
    const Eigen::Vector3d v = st_.t.translation();
    std::vector<double> acc;
    for (Index j = 0; j < sample_.s.cols(); ++j) {
      if (!(state[static_cast<std::size_t>(sample_.index[static_cast<std::size_t>(j)])] &
            kAccepted)) {
        continue;
      }
      acc.push_back((l_inv * (r * sample_.s.col(j) + v - sample_.d.col(j))).norm());
    }
    if (acc.size() < 6) return wmax;
    const double scale = detail::lossScale(acc, st_.floor, cov.trace());
    if (!(scale > 0.0) || !std::isfinite(scale)) return wmax;
    const detail::Loss* best = detail::chooseLoss(acc, scale);
    if (best == nullptr) return wmax;
    Eigen::Isometry3d t = st_.t;
    for (int it = 0; it < 20; ++it) {
      const auto round = passes_.lossRound(t, l_inv, scale, best->tukey, best->k, nullptr);
      Eigen::Isometry3d next;
      try {
        next = solve(round.fit, t).pose;
      } catch (const DegenerateInput&) {
        return wmax;  // keep least squares on the accepted pairs
      }
      const double change = rotationAngle(next, t) +
                            (next.translation() - t.translation()).norm() / std::sqrt(cov.trace());
      t = next;
      if (change < 1e-10) break;
    }
    Eigen::VectorXd w(st_.n);
    const auto last = passes_.lossRound(t, l_inv, scale, best->tukey, best->k, w.data());
    if (!(last.max_weight > 0.0)) return wmax;
    res.weights.swap(w);
    st_.t = t;
    res.final_loss = best->tukey ? FinalLoss::Tukey : FinalLoss::Huber;
    res.final_loss_k = best->k;
    const auto sums = passes_.norms(st_.t, res.weights.data(), res.residuals.data());
    res.rms = std::sqrt(sums.sum_r2 / static_cast<double>(st_.m));
    res.weighted_rms = std::sqrt(sums.sum_wr2 / sums.sum_w);
    return last.max_weight;
  }

 private:
  Eigen::VectorXd priorOfCopy() const {
    return sample_.prior.size() != 0 ? sample_.prior : Eigen::VectorXd::Ones(sample_.s.cols());
  }
  // The sample's pairs stand for m / sample size pairs each.
  double sampleScale() const {
    return static_cast<double>(st_.m) / static_cast<double>(sample_.s.cols());
  }

  // The consensus start on the sample: its transform, its inliers' covariance for the acceptance
  // rule's round 0 and, with the automatic bandwidth, Scott's rule on its scale (the median of all
  // residuals breaks down at 50%). Counts from a subsample stand for m / k pairs each.
  void startFromConsensus() {
    const Params& p = st_.params;
    const ConsensusResult start = consensusStart(sample_.s, sample_.d, sample_.prior,
                                                 p.consensus, st_.floor, p.degeneracy_ratio);
    st_.t = start.T_target_source;
    st_.result.consensus_samples = start.samples;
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

  // A round on the copied pairs (paper eqs. 20-23): e_i = T s_i − d_i, h = selectBandwidth() on
  // the residuals of the pairs with a positive prior, f = evaluateDensity(), w = f · prior / max
  // (capped by Params::weight_cap).
  Round copyRound(const Eigen::Isometry3d& t) {
    const Params& p = st_.params;
    Round out;
    residualVectors(t, sample_.s, sample_.d, e_);
    if (!counted_.empty()) {
      e_counted_.resize(3, static_cast<Index>(counted_.size()));
      for (std::size_t j = 0; j < counted_.size(); ++j) {
        e_counted_.col(static_cast<Index>(j)) = e_.col(counted_[j]);
      }
    }
    out.h = selectBandwidth(counted_.empty() ? e_ : e_counted_, density_, st_.floor);
    out.weights = evaluateDensity(e_, out.h, p.density);
    if (sample_.prior.size() != 0) out.weights.array() *= sample_.prior.array();
    out.max_weight = out.weights.maxCoeff();
    if (out.max_weight > 0.0 && std::isfinite(out.max_weight)) {
      out.weights /= out.max_weight;
      if (p.weight_cap > 0.0) capWeights(out.weights, p.weight_cap);
    }
    return out;
  }

  // A round as passes over the pairs of `passes` (all pairs, or the sample's): the bandwidth of
  // their sampled residuals, pass A bins, pass B interpolates and sums the fit's moments and, with
  // the acceptance refit, the scatter of the pairs whose weight reaches the cut.
  template <typename T>
  Round gridRound(Passes<T>& passes, const Validity& valid, const Eigen::Isometry3d& t,
                  double cut) {
    rounds_p0_ = passes.p0();
    rounds_q0_ = passes.q0();
    from_ = t;
    const Index sampled = static_cast<Index>(valid.sampled);
    const Points sample = passes.sampleResiduals(t, sampled);
    Round out;
    out.h = detail::bandwidthOfSample(sample, sampled, density_, st_.floor);
    const auto r = passes.densityRound(t, sample, out.h, static_cast<Index>(valid.count),
                                       valid.max_prior, cut,
                                       st_.accept ? nullptr : scratch_.data(), st_.accept);
    out.fit = r.fit;
    out.selected = r.selected;
    out.max_weight = r.max_weight;
    return out;
  }

  Stages& st_;
  const PairView& view_;
  Passes<S> passes_;
  Eigen::Vector3d p0_ = Eigen::Vector3d::Zero(), q0_ = Eigen::Vector3d::Zero();
  Validity valid_;
  // on_copy_: the rounds on a copy of all usable pairs; on_sample_: on the stratified sample
  // (Params::sampled_rounds), the acceptance over all pairs.
  bool on_copy_ = false, on_sample_ = false;
  PairSample sample_;
  DensityParams density_;
  Eigen::Matrix3d start_covariance_ = Eigen::Matrix3d::Zero();
  std::size_t start_pairs_ = 0;
  // The rounds on the copy: the residual buffers, the pairs the bandwidth counts, the kept weights.
  Points e_, e_counted_;
  std::vector<Index> counted_;
  Eigen::VectorXd copy_weights_;
  // The rounds on the sample: its view, state bytes, passes and pass 0.
  PairView sample_view_;
  std::vector<std::uint8_t> sample_state_;
  std::unique_ptr<Passes<double>> sample_passes_;
  Validity sample_valid_;
  Eigen::VectorXd scratch_;
  // The rounds' reference pair, the transform the last round started from, the kept round's
  // selected pairs (the acceptance start).
  Eigen::Vector3d rounds_p0_ = Eigen::Vector3d::Zero(), rounds_q0_ = Eigen::Vector3d::Zero();
  Eigen::Isometry3d from_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d last_from_ = Eigen::Isometry3d::Identity();
  detail::Scatter last_selected_;
};

template <typename S>
using PointDriver = detail::Driver<S, PointModel<S>>;

template <typename S>
void runDriver(const PairView& view, const Params& params, Result& result) {
  detail::PassWorkspace& ws = detail::passWorkspace();
  ws.largest_grid = 0;
  const detail::TrimOnExit trim{ws};  // after the driver, whose passes use the workspace
  PointDriver<S>(view, params, result).run("kdereg::estimate");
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
    run(PointDriver<float>(pairs, params, r, &state));
  } else {
    run(PointDriver<double>(pairs, params, r, &state));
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

// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/robust_start.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>

#include "acceptance_rule.h"
#include "estimator_detail.h"
#include "kdereg/errors.h"
#include "parallel.h"
#include "random.h"
#include "robust_stats.h"
#include "target_clones.h"

namespace kdereg {
namespace {

// Smallest k of the score: 3 pairs beyond the sample. With k = 4 a single outlier landing near the
// origin by chance outscores a true hypothesis with few inliers (measured: 90% outliers, n = 150).
constexpr std::size_t kMinSupport = 6;

using detail::chi3Cdf;
using detail::chi5Cdf;
using detail::shrink;

// Per-pair selections as one byte each.
using Flags = std::vector<std::uint8_t>;

void checkPairs(const Points& source, const Points& target, const Eigen::VectorXd& v,
                const char* what, const char* fn) {
  if (target.cols() != source.cols() || (v.size() != 0 && v.size() != source.cols())) {
    std::ostringstream msg;
    msg << "kdereg::" << fn << ": " << source.cols() << " source points, " << target.cols()
        << " target points and " << v.size() << " " << what << " do not match";
    throw InvalidInput(msg.str());
  }
}

// o = m a for a 3×3 matrix m, the sums in the order Eigen 3.4 gives Matrix3d * Vector3d on SSE2
// (its third row adds the last two products first): the loops below reproduce Eigen's values bit
// for bit (each checked on 2·10⁷ random pairs against the expression it replaced).
inline void multiply(const Eigen::Matrix3d& m, double a0, double a1, double a2, double& o0,
                     double& o1, double& o2) {
  o0 = (m(0, 0) * a0 + m(0, 1) * a1) + m(0, 2) * a2;
  o1 = (m(1, 0) * a0 + m(1, 1) * a1) + m(1, 2) * a2;
  o2 = m(2, 0) * a0 + (m(2, 1) * a1 + m(2, 2) * a2);
}

// e = h s − d as Eigen's (R * s + t - d).
inline void residual(const Eigen::Matrix3d& r, const Eigen::Vector3d& t, const double* s,
                     const double* d, double& e0, double& e1, double& e2) {
  multiply(r, s[0], s[1], s[2], e0, e1, e2);
  e0 = (e0 + t.x()) - d[0];
  e1 = (e1 + t.y()) - d[1];
  e2 = (e2 + t.z()) - d[2];
}

// The squared residuals of hypothesis h below `bound2`, into kept[0, m), in pair order; returns m.
// q_i = max(‖h s_i − d_i‖², floor2) (Eigen's squaredNorm() order) goes through r2 (n values) so
// that its loop vectorises.
KDEREG_TARGET_CLONES
std::size_t residualsBelow(const Eigen::Isometry3d& h, const Points& s, const Points& d,
                           double floor2, double bound2, double* __restrict r2,
                           double* __restrict kept) {
  const Eigen::Matrix3d r = h.linear();
  const Eigen::Vector3d t = h.translation();
  const double* __restrict ps = s.data();
  const double* __restrict pd = d.data();
  const Eigen::Index n = s.cols();
  for (Eigen::Index i = 0; i < n; ++i) {
    double ex, ey, ez;
    residual(r, t, ps + 3 * i, pd + 3 * i, ex, ey, ez);
    r2[i] = std::max(ex * ex + ey * ey + ez * ez, floor2);
  }
  std::size_t m = 0;  // branch-free: whether a residual passes depends on the hypothesis
  for (Eigen::Index i = 0; i < n; ++i) {
    kept[m] = r2[i];
    m += r2[i] < bound2 ? 1 : 0;
  }
  return m;
}

// Pairs given more than once (a pair exported twice: the same source and target coordinates and
// prior): per pair the smallest index of its copies, itself for a pair given once.
std::vector<Eigen::Index> firstCopies(const Points& s, const Points& d, const Eigen::VectorXd& prior) {
  const Eigen::Index n = s.cols();
  const auto key = [&](Eigen::Index i) {
    return std::array<double, 7>{s(0, i), s(1, i), s(2, i), d(0, i), d(1, i), d(2, i),
                                 prior.size() != 0 ? prior(i) : 1.0};
  };
  std::vector<Eigen::Index> order(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = i;
  // Stable: copies stay in index order, so a run's first element is its smallest index.
  std::stable_sort(order.begin(), order.end(),
                   [&](Eigen::Index a, Eigen::Index b) { return key(a) < key(b); });
  std::vector<Eigen::Index> first(static_cast<std::size_t>(n));
  for (std::size_t b = 0; b < order.size();) {
    std::size_t e = b + 1;
    while (e < order.size() && key(order[e]) == key(order[b])) ++e;
    for (std::size_t k = b; k < e; ++k) first[static_cast<std::size_t>(order[k])] = order[b];
    b = e;
  }
  return first;
}

// The score max_{k ≥ kMinSupport} (k − 3) / r₍ₖ₎³ of the sorted squared residuals kept[0, m), m ≥
// kMinSupport, and the first k that reaches it (kbest). v (m values) holds the score at each k, in
// a loop that vectorises: k − 3 as a double base plus a 32-bit offset (SSE2 converts 32-bit
// integers to double, not 64-bit ones; the sum is exact, so the values are those of k − 3).
KDEREG_TARGET_CLONES
double bestScore(const double* __restrict kept, std::size_t m, double* __restrict v,
                 std::size_t& kbest) {
  constexpr std::size_t kSpan = std::size_t(1) << 30;
  for (std::size_t k0 = kMinSupport; k0 <= m; k0 += kSpan) {
    const int len = static_cast<int>(std::min(kSpan, m - k0 + 1));
    const double base = static_cast<double>(k0 - 3);
    const double* q = kept + (k0 - 1);
    double* out = v + (k0 - 1);
    for (int j = 0; j < len; ++j) out[j] = (base + j) / (q[j] * std::sqrt(q[j]));
  }
  double score = 0.0;
  kbest = kMinSupport;
  for (std::size_t k = kMinSupport; k <= m; ++k) {
    if (v[k - 1] > score) score = v[k - 1], kbest = k;
  }
  return score;
}

// Σ_{accepted} e_i e_iᵀ with e_i = t s_i − d_i, in index order within each block, blocks added in
// order (detail::blockSum()).
Eigen::Matrix3d acceptedScatter(const Eigen::Isometry3d& t, const Points& s, const Points& d,
                                const Flags& accepted) {
  const Eigen::Matrix3d r = t.linear();
  const Eigen::Vector3d v = t.translation();
  const Eigen::Index n = s.cols();
  const auto pass = [&](Eigen::Index begin, Eigen::Index end) {
    Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
    for (Eigen::Index i = begin; i < end; ++i) {
      if (!accepted[static_cast<std::size_t>(i)]) continue;
      const Eigen::Vector3d e = r * s.col(i) + v - d.col(i);
      sum.noalias() += e * e.transpose();
    }
    return sum;
  };
  return detail::blockSum(0, n, pass,
                          [](Eigen::Matrix3d& a, const Eigen::Matrix3d& b) { a += b; });
}

}  // namespace

Eigen::Matrix3d detail::densityStartCovariance(const Points& s, const Points& d,
                                               const Eigen::Isometry3d& start,
                                               const Eigen::VectorXd& weights,
                                               const AcceptanceParams& params) {
  const double cut = weights.maxCoeff() * std::exp(-0.5 * params.threshold * params.threshold);
  Flags selected(static_cast<std::size_t>(s.cols()));
  std::size_t count = 0;
  for (Eigen::Index i = 0; i < s.cols(); ++i) {
    // Pairs with a non-finite coordinate are skipped, as the acceptance stage skips them.
    const bool finite = s.col(i).allFinite() && d.col(i).allFinite();
    selected[static_cast<std::size_t>(i)] = finite && weights(i) >= cut ? 1 : 0;
    count += selected[static_cast<std::size_t>(i)];
  }
  const double c2 = params.threshold * params.threshold;
  return shrink(acceptedScatter(start, s, d, selected) /
                    (static_cast<double>(count) * chi5Cdf(c2) / chi3Cdf(c2)),
                count, params);
}

namespace {

void validate(const AcceptanceParams& p, double floor) {
  detail::checkAcceptance(p, "kdereg::refitAccepted");
  if (!(floor > 0.0)) {
    std::ostringstream msg;
    msg << "kdereg::refitAccepted: scale_floor " << floor << " must be > 0";
    throw InvalidInput(msg.str());
  }
}

}  // namespace

const char* toString(FinalLoss loss) {
  switch (loss) {
    case FinalLoss::LeastSquares: return "least_squares";
    case FinalLoss::Huber: return "huber";
    case FinalLoss::Tukey: return "tukey";
  }
  return "?";
}

AcceptanceResult refitAccepted(const Points& source, const Points& target,
                               const Eigen::Isometry3d& start, const Eigen::VectorXd& weights,
                               const Eigen::VectorXd& prior, const AcceptanceParams& params,
                               double scale_floor, double degeneracy_ratio,
                               const Eigen::Matrix3d& start_covariance,
                               std::size_t start_covariance_pairs) {
  checkPairs(source, target, weights, "weights", "refitAccepted");
  checkPairs(source, target, prior, "prior weights", "refitAccepted");
  if (weights.size() != source.cols() || !(weights.array() >= 0.0).all() || !(weights.sum() > 0.0)) {
    throw InvalidInput("kdereg::refitAccepted: weights must be one non-negative value per pair,"
                       " not all zero");
  }
  validate(params, scale_floor);
  // Round 0: Σ from the pairs whose weight is at least exp(−c²/2) of the largest; for density
  // weights (≈ a Gaussian in the residual) this is the same Mahalanobis test, and it keeps the many
  // small weights of far outliers out of Σ.
  Eigen::Matrix3d cov0 = shrink(start_covariance, start_covariance_pairs, params);
  if (!start_covariance.allFinite() || !(start_covariance.trace() > 0.0)) {
    cov0 = detail::densityStartCovariance(source, target, start, weights, params);
  }
  // The estimator's acceptance stage (src/pipeline.cpp), the one acceptance loop.
  return detail::acceptOnView(PairView::of(source, target, prior), start, cov0, params,
                              scale_floor, degeneracy_ratio, "kdereg::refitAccepted");
}

ConsensusResult consensusStart(const Points& source, const Points& target,
                               const Eigen::VectorXd& prior, const ConsensusParams& params,
                               double scale_floor, double degeneracy_ratio) {
  checkPairs(source, target, prior, "prior weights", "consensusStart");
  const Eigen::Index n = source.cols();
  if (n < static_cast<Eigen::Index>(kMinSupport)) {
    throw InvalidInput("kdereg::consensusStart: " + std::to_string(n) +
                       " pairs; at least 6 are needed");
  }
  if (params.max_samples < 1 || params.min_samples < 1 || params.min_samples > params.max_samples ||
      !(params.confidence > 0.0 && params.confidence < 1.0) || !(scale_floor > 0.0)) {
    std::ostringstream msg;
    msg << "kdereg::consensusStart: need 1 <= min_samples (" << params.min_samples
        << ") <= max_samples (" << params.max_samples << "), confidence (" << params.confidence
        << ") in (0, 1) and scale_floor (" << scale_floor << ") > 0";
    throw InvalidInput(msg.str());
  }
  // A pair given more than once is one pair to the sampling and the score: its copies are no
  // support of a sample that holds it, and with them three outliers that fit each other and one
  // more pair closely outscore the truth (the pairs of the score's k ≥ 6 are then 4 distinct
  // ones). The consensus of the distinct pairs, each copy taking its first's decision.
  const std::vector<Eigen::Index> first = firstCopies(source, target, prior);
  std::vector<Eigen::Index> distinct;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (first[static_cast<std::size_t>(i)] == i) distinct.push_back(i);
  }
  const auto u = static_cast<Eigen::Index>(distinct.size());
  if (u < n && u >= static_cast<Eigen::Index>(kMinSupport)) {
    Points s(3, u), d(3, u);
    Eigen::VectorXd p(prior.size() != 0 ? u : 0);
    std::vector<Eigen::Index> position(static_cast<std::size_t>(n), -1);
    for (Eigen::Index j = 0; j < u; ++j) {
      const Eigen::Index i = distinct[static_cast<std::size_t>(j)];
      s.col(j) = source.col(i);
      d.col(j) = target.col(i);
      if (p.size() != 0) p(j) = prior(i);
      position[static_cast<std::size_t>(i)] = j;
    }
    ConsensusResult r = consensusStart(s, d, p, params, scale_floor, degeneracy_ratio);
    std::vector<bool> accepted(static_cast<std::size_t>(n));
    r.accepted = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Index j = position[static_cast<std::size_t>(first[static_cast<std::size_t>(i)])];
      accepted[static_cast<std::size_t>(i)] = r.accepted_pairs[static_cast<std::size_t>(j)];
      r.accepted += accepted[static_cast<std::size_t>(i)] ? 1 : 0;
    }
    r.accepted_pairs = std::move(accepted);
    return r;
  }
  detail::Xoshiro256 rng(params.seed);
  // The refinement's rule: the 99.9% radius without the small-sample correction. A wider rule lets
  // the accepted set of a wrong hypothesis grow over uniformly spread outliers to all pairs
  // (measured: 70% uniform outliers, n = 150, radius 4.59 with shrinkage — a wrong start), the more
  // so with the default radius 6.
  AcceptanceParams lo;
  lo.threshold = kChi3Quantile999Root;
  lo.shrinkage_pairs = 0.0;
  lo.adaptive_loss = false;
  ConsensusResult best;
  best.score = -1.0;
  bool have_best = false;
  int needed = params.max_samples;
  // r2: the squared residuals of a hypothesis, then the score at each k of `kept`; kept: those
  // below the score bound (sorted).
  std::vector<double> r2(static_cast<std::size_t>(n)), kept(static_cast<std::size_t>(n));
  Eigen::Matrix3d s3, d3;
  const double floor2 = scale_floor * scale_floor;
  int drawn = 0;
  // The best raw hypothesis and the radius its refinement starts from. A new best is refined when
  // the loop next consults `needed`, which is only once min_samples are drawn (before that,
  // needed ≥ min_samples > drawn whatever the refinement finds): the same samples, the same
  // stopping and the same result as refining every new best at once, without the refinements of
  // the bests that a later sample beats within the first min_samples (measured at n = 150 with
  // 10% or 30% gross errors, 200 seeds: 4.5–4.7 new bests but 1.02–1.03 refinements per call).
  Eigen::Isometry3d best_raw = Eigen::Isometry3d::Identity();
  double best_radius = 0.0;
  bool refined = true;
  const auto refine = [&] {
    const Eigen::Matrix3d cov0 =
        Eigen::Matrix3d::Identity() * (best_radius / lo.threshold) * (best_radius / lo.threshold);
    AcceptanceResult loop = detail::acceptOnView(PairView::of(source, target, prior), best_raw,
                                                 cov0, lo, scale_floor, degeneracy_ratio,
                                                 "kdereg::consensusStart");
    best.T_target_source = loop.T_target_source;
    best.accepted = loop.accepted_count;
    best.accepted_pairs = std::move(loop.accepted);
    best.covariance = loop.covariance;
    const double frac =
        std::min(1.0, static_cast<double>(loop.accepted_count) / static_cast<double>(n));
    const double p3 = frac * frac * frac;
    double want = static_cast<double>(params.max_samples);
    if (p3 >= 1.0) {
      want = 1.0;
    } else if (p3 > 0.0) {
      want = std::ceil(std::log(1.0 - params.confidence) / std::log1p(-p3));
    }
    needed = static_cast<int>(std::clamp(want, static_cast<double>(params.min_samples),
                                         static_cast<double>(params.max_samples)));
    refined = true;
  };
  for (;;) {
    if (!refined && drawn >= params.min_samples) refine();
    if (drawn >= needed) break;
    ++drawn;
    Eigen::Index a = rng.index(n), b = rng.index(n), c = rng.index(n);
    if (a == b || a == c || b == c) continue;
    s3 << source.col(a), source.col(b), source.col(c);
    d3 << target.col(a), target.col(b), target.col(c);
    Eigen::Isometry3d h;
    try {
      h = fitThreePairs(s3, d3, degeneracy_ratio);
    } catch (const DegenerateInput&) {
      continue;
    }
    // Only residuals below R = ((n − 3) / best)^(1/3) can lift the score above the best so far:
    // for r₍ₖ₎ ≥ R, (k − 3) / r₍ₖ₎³ ≤ (n − 3) / R³ = best. So those are collected and sorted, not
    // all n (exact: the same score whenever it can win; wrong hypotheses leave a handful).
    const double bound2 = have_best ? std::cbrt((static_cast<double>(n) - 3.0) / best.score) *
                                          std::cbrt((static_cast<double>(n) - 3.0) / best.score)
                                    : std::numeric_limits<double>::infinity();
    const std::size_t m = residualsBelow(h, source, target, floor2, bound2, r2.data(), kept.data());
    if (m < kMinSupport) continue;
    std::sort(kept.begin(), kept.begin() + static_cast<std::ptrdiff_t>(m));
    std::size_t kbest = kMinSupport;
    const double score = bestScore(kept.data(), m, r2.data(), kbest);
    if (score <= best.score) continue;
    // New best: to be refined from the radius 2 r₍ₖ*₎, which updates the samples needed.
    best.score = score;
    best_raw = h;
    best_radius = 2.0 * std::sqrt(kept[kbest - 1]);
    have_best = true;
    refined = false;
  }
  if (!have_best) {
    throw DegenerateInput("kdereg::consensusStart: none of " + std::to_string(drawn) +
                          " minimal samples of 3 pairs spans a plane");
  }
  best.samples = drawn;
  return best;
}

}  // namespace kdereg

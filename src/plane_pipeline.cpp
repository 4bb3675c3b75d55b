// SPDX-License-Identifier: BSD-3-Clause
// estimatePointToPlane(): the point-to-plane residual model through the estimator's stages
// (docs/ARCHITECTURE.md, "Seams for a second residual model"). Shared with the point-to-point
// driver (pipeline.cpp): validateParams(), the PairView check, the pairs' state bytes and index
// reading (passes.h), the fixed-order block sums (blockReduce()), the stratified sample
// (sampleFlagged(), kSampleHalf, Params::sampled_rounds), the bandwidth rule (its 1-D form,
// bandwidth.h), the early stop (roundIsSmall()), the acceptance rule's constants, small-sample
// correction and settled rule (acceptance_rule.h), Termination and the Result's reset. Its own:
// the residual r = nᵀ(T s − d), the moments of the linearised fit (J Jᵀ, J r with J = [T s × n; n]),
// the 6×6 step, the 1-D density (density_1d.h) and the rule's variance in place of Σ.
//   pass 0       usable pairs (finite point, target point and normal, index in range, valid
//                prior), the moments at the identity → T⁰ (PCL's PointToPlaneLLS);
//   rounds       on the stratified sample when the acceptance refit follows and 8192 or more
//                pairs are usable, else on every usable pair: r, h, f(r) · prior, one weighted step;
//   acceptance   over all pairs, one pass per round: r² ≤ c² σ², the step on the accepted pairs,
//                their variance under it (from the moments: the linearised residuals);
//   outputs      weights, |r|, accepted flags of every pair.
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

#include "acceptance_rule.h"
#include "bandwidth.h"
#include "density_1d.h"
#include "estimator_detail.h"
#include "kdereg/errors.h"
#include "kdereg/fast_density.h"
#include "kdereg/point_to_plane.h"
#include "passes.h"
#include "sampling.h"

namespace kdereg {

namespace {

using detail::Index;
using detail::kAccepted;
using detail::kSampled;
using detail::kUsable;
using detail::PassPose;
using detail::Typed;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

// The moments of the weighted linearised fit: Σ w J Jᵀ (upper triangle), Σ w J r, Σ w r², Σ w.
struct PlaneMoments {
  double a[21] = {};
  double b[6] = {};
  double rr = 0.0, w = 0.0, count = 0.0;
  void add(const double* j, double r, double w_) {
    int k = 0;
    for (int p = 0; p < 6; ++p) {
      const double wj = w_ * j[p];
      for (int q = p; q < 6; ++q) a[k++] += wj * j[q];
      b[p] += wj * r;
    }
    rr += w_ * r * r;
    w += w_;
    count += 1.0;
  }
  void add(const PlaneMoments& o) {
    for (int k = 0; k < 21; ++k) a[k] += o.a[k];
    for (int k = 0; k < 6; ++k) b[k] += o.b[k];
    rr += o.rr;
    w += o.w;
    count += o.count;
  }
  Matrix6d A() const {
    Matrix6d m;
    int k = 0;
    for (int p = 0; p < 6; ++p) {
      for (int q = p; q < 6; ++q) m(p, q) = m(q, p) = a[k++];
    }
    return m;
  }
  Vector6d B() const { return Eigen::Map<const Vector6d>(b); }
  // Σ w (r + Jᵀx)²: the weighted squared residuals after the linearised step x.
  double after(const Vector6d& x) const { return rr + 2.0 * x.dot(B()) + x.dot(A() * x); }
};

// PCL's constructTransformationMatrix(): R = R_z(γ) R_y(β) R_x(α), x = (α, β, γ, tx, ty, tz).
Eigen::Isometry3d poseOfStep(const Vector6d& x) {
  const double ca = std::cos(x(0)), sa = std::sin(x(0)), cb = std::cos(x(1)), sb = std::sin(x(1));
  const double cg = std::cos(x(2)), sg = std::sin(x(2));
  Eigen::Matrix3d r;
  r << cg * cb, -sg * ca + cg * sb * sa, sg * sa + cg * sb * ca,  //
      sg * cb, cg * ca + sg * sb * sa, -cg * sa + sg * sb * ca,   //
      -sb, cb * sa, cb * ca;
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = r;
  t.translation() = x.tail<3>();
  return t;
}

// The step x of the normal equations A x = −b, with A's conditioning checked on its Jacobi-scaled
// form (units of rotation and translation differ): DegenerateInput when its smallest eigenvalue is
// below degeneracy_ratio² of its largest (the ratio bounds standard deviations, as fitRigid()'s).
Vector6d solveStep(const PlaneMoments& m, double degeneracy_ratio) {
  const Matrix6d a = m.A();
  const Vector6d d = a.diagonal();
  if (!(d.minCoeff() > 0.0) || !d.allFinite()) {
    throw DegenerateInput("kdereg::estimatePointToPlane: the weighted pairs leave a rotation or "
                          "translation unconstrained (a zero diagonal of the normal equations)");
  }
  const Vector6d s = d.cwiseSqrt().cwiseInverse();
  const Matrix6d scaled = s.asDiagonal() * a * s.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(scaled, Eigen::EigenvaluesOnly);
  const double lo = eig.eigenvalues()(0), hi = eig.eigenvalues()(5);
  if (!(lo > degeneracy_ratio * degeneracy_ratio * hi)) {
    std::ostringstream msg;
    msg << "kdereg::estimatePointToPlane: the normal equations are singular (scaled eigenvalues "
        << lo << " to " << hi << "): the weighted pairs' normals do not fix all 6 degrees of "
        << "freedom (e.g. one plane leaves the translation along it free)";
    throw DegenerateInput(msg.str());
  }
  return -(a.ldlt().solve(m.B()));
}

template <typename S>
class PlaneDriver {
 public:
  PlaneDriver(const PairView& view, const Params& params, Result& result)
      : view_(view), v_(view), params_(params), result_(result),
        n_(static_cast<Index>(view.size)),
        normals_(static_cast<const S*>(view.target_normals)) {}

  void run() {
    pass0();
    const bool rounds = detail::roundsRun(params_, m_, result_.termination);
    result_.converged = !rounds;
    accept_ = params_.acceptance.enabled && rounds;
    if (rounds) {
      const bool on_sample = accept_ && params_.sampled_rounds && m_ >= 2 * detail::kSampleHalf;
      set_ = detail::sampleFlagged(state_.data(), n_, kUsable, m_,
                                   on_sample ? detail::kSampleHalf : m_);
      densityRounds();
    }
    if (accept_ && have_round_) {
      acceptance();
    } else {
      finishWithoutAcceptance();
    }
    result_.T_target_source = t_;
  }

 private:
  // Pair k's source point moved by x (s = T p), target point and normal.
  void load(Index k, const PassPose& x, double* s, double* d, double* nn) const {
    const S* a = v_.s(k);
    const S* b = v_.d(k);
    const S* c = normals_ + (v_.ti ? static_cast<Index>(v_.ti[k * v_.tis]) : k) *
                                view_.target_normal_stride;
    const double p[3] = {static_cast<double>(a[0]), static_cast<double>(a[1]),
                         static_cast<double>(a[2])};
    for (int i = 0; i < 3; ++i) {
      s[i] = x.r[3 * i] * p[0] + x.r[3 * i + 1] * p[1] + x.r[3 * i + 2] * p[2] + x.t[i];
      d[i] = static_cast<double>(b[i]);
      nn[i] = static_cast<double>(c[i]);
    }
  }
  // Residual r and Jacobian J = [s' × n; n] of pair k under x (s' = T s).
  double residual(Index k, const PassPose& x, double* j) const {
    double s[3], d[3], nn[3];
    load(k, x, s, d, nn);
    j[0] = s[1] * nn[2] - s[2] * nn[1];
    j[1] = s[2] * nn[0] - s[0] * nn[2];
    j[2] = s[0] * nn[1] - s[1] * nn[0];
    j[3] = nn[0], j[4] = nn[1], j[5] = nn[2];
    return nn[0] * (s[0] - d[0]) + nn[1] * (s[1] - d[1]) + nn[2] * (s[2] - d[2]);
  }
  template <typename Pass, typename Add>
  auto blocks(Index n, const Pass& pass, const Add& add) const {
    return detail::blockReduce(0, n, detail::kStreamBlock, pass, add);
  }

  // Pass 0: state bytes, the moments at the identity, the target spread, the checks.
  void pass0() {
    struct Zero {
      PlaneMoments fit;
      double sampled = 0.0, sq[3] = {0, 0, 0}, sqq = 0.0, max_prior = 0.0;
      Index bad_index = -1, bad_prior = -1;
    };
    state_.assign(view_.size, 0);
    const PassPose id(Eigen::Isometry3d::Identity());
    const Zero z = blocks(n_, [&](Index, Index b, Index e) {
      Zero out;
      for (Index k = b; k < e; ++k) {
        if ((v_.si && (v_.si[k * v_.sis] < 0 ||
                       static_cast<std::size_t>(v_.si[k * v_.sis]) >= view_.source_points)) ||
            (v_.ti && (v_.ti[k * v_.tis] < 0 ||
                       static_cast<std::size_t>(v_.ti[k * v_.tis]) >= view_.target_points))) {
          if (out.bad_index < 0) out.bad_index = k;
          continue;
        }
        double s[3], d[3], nn[3];
        load(k, id, s, d, nn);
        bool finite = true;
        for (int i = 0; i < 3; ++i) {
          finite = finite && std::isfinite(s[i]) && std::isfinite(d[i]) && std::isfinite(nn[i]);
        }
        if (!finite) continue;
        const double w = v_.w(k);
        if (!(w >= 0.0) || !std::isfinite(w)) {
          if (out.bad_prior < 0) out.bad_prior = k;
          continue;
        }
        state_[static_cast<std::size_t>(k)] = w > 0.0 ? kUsable | kSampled : kUsable;
        double j[6];
        const double r = residual(k, id, j);
        out.fit.add(j, r, w);
        out.sampled += w > 0.0 ? 1.0 : 0.0;
        for (int i = 0; i < 3; ++i) out.sq[i] += d[i];
        out.sqq += d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        out.max_prior = std::max(out.max_prior, w);
      }
      return out;
    }, [](Zero& a, const Zero& o) {
      a.fit.add(o.fit);
      a.sampled += o.sampled;
      for (int i = 0; i < 3; ++i) a.sq[i] += o.sq[i];
      a.sqq += o.sqq;
      a.max_prior = std::max(a.max_prior, o.max_prior);
      if (a.bad_index < 0) a.bad_index = o.bad_index;
      if (a.bad_prior < 0) a.bad_prior = o.bad_prior;
    });
    m_ = static_cast<Index>(z.fit.count);
    std::ostringstream msg;
    msg << "kdereg::estimatePointToPlane: ";
    if (z.bad_index >= 0) {
      const Index k = z.bad_index;
      msg << "pair " << k << " indexes point " << (v_.si ? v_.si[k * v_.sis] : k) << " -> "
          << (v_.ti ? v_.ti[k * v_.tis] : k) << ", outside the " << view_.source_points
          << " source and " << view_.target_points << " target points";
      throw InvalidInput(msg.str());
    }
    if (z.bad_prior >= 0) {
      msg << "prior weight " << z.bad_prior << " is " << v_.w(z.bad_prior)
          << "; must be finite and >= 0";
      throw InvalidInput(msg.str());
    }
    if (m_ < 6) {
      msg << m_ << " usable pairs (of " << n_ << ", " << n_ - m_
          << " skipped as non-finite); at least 6 are needed for the 6 degrees of freedom";
      throw InvalidInput(msg.str());
    }
    detail::resetResult(result_, n_);
    result_.used_pairs = static_cast<std::size_t>(m_);
    result_.skipped_nonfinite = static_cast<std::size_t>(n_ - m_);
    if (!(z.fit.w > 0.0)) {
      throw DegenerateInput("kdereg::estimatePointToPlane: all prior weights are zero");
    }
    t_ = poseOfStep(solveStep(z.fit, params_.degeneracy_ratio)) * t_;
    const double md = static_cast<double>(m_);
    const Eigen::Vector3d mean_q(z.sq[0] / md, z.sq[1] / md, z.sq[2] / md);
    spread_ = std::sqrt(std::max(z.sqq / md - mean_q.squaredNorm(), 0.0));
    floor_ = 1e-9 * spread_;
  }

  // The density rounds on the pairs of set_ (all usable pairs, or the stratified sample).
  void densityRounds() {
    const Index k = static_cast<Index>(set_.size());
    const double c = params_.acceptance.threshold;
    const double cut = std::exp(-0.5 * c * c);
    std::vector<double> r(static_cast<std::size_t>(k)), f(static_cast<std::size_t>(k));
    for (int it = 0; it < params_.max_iterations; ++it) {
      const PassPose x(t_);
      blocks(k, [&](Index, Index b, Index e) {
        double j[6];
        for (Index i = b; i < e; ++i) r[static_cast<std::size_t>(i)] = residual(set_[static_cast<std::size_t>(i)], x, j);
        return 0;
      }, [](int&, int) {});
      const detail::ScalarBandwidth bw = bandwidth(r);
      const Eigen::Vector3d h3(bw.h, 0.0, 0.0);
      density(r, bw, f);
      double wmax = 0.0;
      for (Index i = 0; i < k; ++i) {
        f[static_cast<std::size_t>(i)] *= v_.w(set_[static_cast<std::size_t>(i)]);
        wmax = std::max(wmax, f[static_cast<std::size_t>(i)]);
      }
      if (!(wmax > 0.0) || !std::isfinite(wmax)) detail::throwAllWeightsZero(it + 1, h3);
      const double cut_weight = cut * wmax;
      struct Sums {
        PlaneMoments fit, selected;
      };
      const Sums sums = blocks(k, [&](Index, Index b, Index e) {
        Sums out;
        double j[6];
        for (Index i = b; i < e; ++i) {
          const double w = f[static_cast<std::size_t>(i)];
          const double ri = residual(set_[static_cast<std::size_t>(i)], x, j);
          if (w > 0.0) out.fit.add(j, ri, w);
          if (accept_ && w > 0.0 && w >= cut_weight) out.selected.add(j, ri, 1.0);
        }
        return out;
      }, [](Sums& a, const Sums& o) {
        a.fit.add(o.fit);
        a.selected.add(o.selected);
      });
      Vector6d step;
      try {
        step = solveStep(sums.fit, params_.degeneracy_ratio);
      } catch (const DegenerateInput&) {
        result_.termination = Termination::DegenerateWeights;
        break;
      }
      const Eigen::Isometry3d next = poseOfStep(step) * t_;
      result_.bandwidths.push_back(h3);
      result_.iterations = it + 1;
      // The acceptance start: the selected pairs' variance under the step (linearised).
      selected_ = sums.selected.count;
      selected_var_ = selected_ > 0.0 ? std::max(sums.selected.after(step), 0.0) / selected_ : 0.0;
      have_round_ = true;
      if (!accept_) last_weights_ = f;
      const bool small = detail::roundIsSmall(next, t_, params_, spread_);
      t_ = next;
      result_.converged = small;
      if (small && params_.early_stop) {
        result_.termination = Termination::Converged;
        break;
      }
    }
  }

  // The bandwidth rule on the residuals of the set's pairs with a positive prior (one per window
  // of 4096–8191 of them from 8192 on, as the passes' rule).
  detail::ScalarBandwidth bandwidth(const std::vector<double>& r) const {
    std::vector<double> counted;
    counted.reserve(r.size());
    for (std::size_t i = 0; i < r.size(); ++i) {
      if (state_[static_cast<std::size_t>(set_[i])] & kSampled) counted.push_back(r[i]);
    }
    const Index m = static_cast<Index>(counted.size());
    if (m >= 2 * detail::kStreamSample) {
      const Index stride = m / detail::kStreamSample;
      std::vector<double> sub(static_cast<std::size_t>((m + stride - 1) / stride));
      for (std::size_t j = 0; j < sub.size(); ++j) {
        sub[j] = counted[static_cast<std::size_t>(
            detail::jitteredIndex(static_cast<Index>(j), stride, m))];
      }
      counted.swap(sub);
    }
    return detail::bandwidthOfScalars(counted, m, params_.density, floor_);
  }

  // The densities of the residuals r: exact below kBinnedDensityMinResiduals (and for
  // DensityEvaluator::Exact), else binned over the bulk, median ± (8 σ + the kernel's reach).
  void density(const std::vector<double>& r, const detail::ScalarBandwidth& bw,
               std::vector<double>& f) const {
    const Index k = static_cast<Index>(r.size());
    const bool loo = params_.density.leave_one_out;
    const DensityEvaluator ev = params_.density.evaluator;
    if (ev == DensityEvaluator::Exact ||
        (ev == DensityEvaluator::Auto && k < kBinnedDensityMinResiduals)) {
      detail::density1dExact(r.data(), k, bw.h, loo, f.data());
      return;
    }
    const auto [rmin, rmax] = std::minmax_element(r.begin(), r.end());
    double reach = 8.0 * bw.sigma + detail::kDensity1dCut * bw.h;
    // At most 2²² nodes (a fixed bandwidth far below the residuals' scale).
    reach = std::min(reach, 0.5 * std::ldexp(1.0, 22) * bw.h / detail::kDensity1dNodesPerBandwidth);
    const double lo = std::max(*rmin, bw.median - reach);
    const double hi = std::min(*rmax, bw.median + reach);
    detail::density1dBinned(r.data(), k, bw.h, loo, lo, hi, f.data());
  }

  // The acceptance rule and its refits over all pairs (estimate()'s rule for a scalar residual).
  void acceptance() {
    const AcceptanceParams& ap = params_.acceptance;
    const double c2 = ap.threshold * ap.threshold;
    const double kappa = detail::truncatedVariance1(c2);
    const double reg = floor_ * floor_;
    const double md = static_cast<double>(m_);
    double var;
    if (selected_ >= 6.0) {
      var = detail::shrinkVariance(selected_var_ / kappa, static_cast<std::size_t>(selected_), ap) +
            reg;
    } else {
      const double wide = 100.0 * result_.bandwidths.back()(0);
      var = wide * wide + reg;
    }
    struct Rule {
      PlaneMoments fit, scatter;
      double changed = 0.0, sum_r2 = 0.0;
    };
    double* norms = result_.residuals.data();
    for (int round = 0; round <= ap.max_rounds; ++round) {
      const PassPose x(t_);
      const double bound = c2 * var;
      const Rule rule = blocks(n_, [&](Index, Index b, Index e) {
        Rule out;
        double j[6];
        for (Index k = b; k < e; ++k) {
          std::uint8_t& st = state_[static_cast<std::size_t>(k)];
          if (!(st & kUsable)) {
            norms[k] = std::numeric_limits<double>::quiet_NaN();
            continue;
          }
          const double r = residual(k, x, j);
          const bool acc = r * r <= bound;
          out.changed += acc != ((st & kAccepted) != 0) ? 1.0 : 0.0;
          st = static_cast<std::uint8_t>(acc ? st | kAccepted : st & ~kAccepted);
          norms[k] = std::abs(r);
          out.sum_r2 += r * r;
          if (acc) {
            out.fit.add(j, r, v_.w(k));
            if (v_.prior) out.scatter.add(j, r, 1.0);
          }
        }
        return out;
      }, [](Rule& a, const Rule& o) {
        a.fit.add(o.fit);
        a.scatter.add(o.scatter);
        a.changed += o.changed;
        a.sum_r2 += o.sum_r2;
      });
      // Without priors the refit's moments are the scatter's (unit weights).
      const PlaneMoments& scatter = v_.prior ? rule.scatter : rule.fit;
      const double accepted = scatter.count;
      result_.accepted_count = static_cast<std::size_t>(accepted);
      result_.residual_covariance = Eigen::Matrix3d::Zero();
      result_.residual_covariance(0, 0) = var;
      result_.rms = std::sqrt(rule.sum_r2 / md);
      result_.weighted_rms = rule.fit.w > 0.0 ? std::sqrt(rule.fit.rr / rule.fit.w) : 0.0;
      if (round > 0 && rule.changed <= static_cast<double>(detail::settledChanges(
                                            ap, static_cast<std::size_t>(accepted)))) {
        break;
      }
      if (round == ap.max_rounds || accepted < 6.0 || !(rule.fit.w > 0.0)) break;
      Vector6d step;
      try {
        step = solveStep(rule.fit, params_.degeneracy_ratio);
      } catch (const DegenerateInput&) {
        break;
      }
      var = detail::shrinkVariance(std::max(scatter.after(step), 0.0) / (accepted * kappa),
                                   static_cast<std::size_t>(accepted), ap) + reg;
      t_ = poseOfStep(step) * t_;
    }
    double wmax = 0.0;
    result_.accepted.assign(static_cast<std::size_t>(n_), false);
    for (Index k = 0; k < n_; ++k) {
      const bool acc = (state_[static_cast<std::size_t>(k)] & kAccepted) != 0;
      result_.accepted[static_cast<std::size_t>(k)] = acc;
      result_.weights(k) = acc ? v_.w(k) : 0.0;
      wmax = std::max(wmax, result_.weights(k));
    }
    if (!(wmax > 0.0)) {  // the rule accepted nothing with a positive prior
      for (Index k = 0; k < n_; ++k) {
        result_.weights(k) = (state_[static_cast<std::size_t>(k)] & kUsable) ? v_.w(k) : 0.0;
      }
      wmax = result_.weights.maxCoeff();
      norms_(false);
    }
    result_.weights /= wmax;
  }

  // Least squares, or the last density round's weights (the prior when no round succeeded).
  void finishWithoutAcceptance() {
    for (Index k = 0; k < n_; ++k) {
      result_.weights(k) = (state_[static_cast<std::size_t>(k)] & kUsable) ? v_.w(k) : 0.0;
    }
    if (have_round_) {
      result_.weights.setZero();
      for (std::size_t i = 0; i < set_.size(); ++i) result_.weights(set_[i]) = last_weights_[i];
    }
    norms_(true);
    result_.weights /= result_.weights.maxCoeff();
  }

  // |r| of every pair under t_ (NaN for skipped pairs), the weighted RMS; with `rms` also the RMS.
  void norms_(bool rms) {
    const PassPose x(t_);
    double* norms = result_.residuals.data();
    struct Sums {
      double r2 = 0.0, wr2 = 0.0, w = 0.0;
    };
    const Sums s = blocks(n_, [&](Index, Index b, Index e) {
      Sums out;
      double j[6];
      for (Index k = b; k < e; ++k) {
        if (!(state_[static_cast<std::size_t>(k)] & kUsable)) {
          norms[k] = std::numeric_limits<double>::quiet_NaN();
          continue;
        }
        const double r = residual(k, x, j);
        norms[k] = std::abs(r);
        out.r2 += r * r;
        out.wr2 += result_.weights(k) * r * r;
        out.w += result_.weights(k);
      }
      return out;
    }, [](Sums& a, const Sums& o) {
      a.r2 += o.r2;
      a.wr2 += o.wr2;
      a.w += o.w;
    });
    if (rms) result_.rms = std::sqrt(s.r2 / static_cast<double>(m_));
    result_.weighted_rms = s.w > 0.0 ? std::sqrt(s.wr2 / s.w) : 0.0;
  }

  const PairView& view_;
  Typed<S> v_;
  const Params& params_;
  Result& result_;
  const Index n_;
  const S* normals_;
  Index m_ = 0;
  std::vector<std::uint8_t> state_;
  std::vector<Index> set_;  // the rounds' pairs
  std::vector<double> last_weights_;
  Eigen::Isometry3d t_ = Eigen::Isometry3d::Identity();
  double spread_ = 0.0, floor_ = 0.0;
  double selected_ = 0.0, selected_var_ = 0.0;
  bool accept_ = false, have_round_ = false;
};

void checkNormals(const PairView& v, const Params& p) {
  std::ostringstream msg;
  msg << "kdereg::estimatePointToPlane: ";
  const auto most = static_cast<std::size_t>(std::numeric_limits<std::ptrdiff_t>::max());
  if (v.size > 0 && v.target_normals == nullptr) {
    msg << "the pair view has " << v.size << " pairs but no target normals (target_normals)";
  } else if (v.target_normal_stride < 3) {
    msg << "target normal stride " << v.target_normal_stride << " must be at least 3 (x, y, z)";
  } else if (v.target_points > most / static_cast<std::size_t>(v.target_normal_stride)) {
    msg << "the " << v.target_points << " target normals at stride " << v.target_normal_stride
        << " reach beyond the address space";
  } else if (p.weight_cap != 0.0) {
    msg << "weight_cap is " << p.weight_cap << "; weight capping is point-to-point only (use 0)";
  } else {
    return;
  }
  throw InvalidInput(msg.str());
}

}  // namespace

void estimatePointToPlane(const PairView& pairs, const Params& params, Result& result) {
  detail::validateParams(params, "kdereg::estimatePointToPlane");
  detail::validateView(pairs);
  checkNormals(pairs, params);
  if (pairs.type == PairView::Type::Float) {
    PlaneDriver<float>(pairs, params, result).run();
  } else {
    PlaneDriver<double>(pairs, params, result).run();
  }
}

Result estimatePointToPlane(const PairView& pairs, const Params& params) {
  Result result;
  estimatePointToPlane(pairs, params, result);
  return result;
}

Result estimatePointToPlane(const Points& source, const Points& target, const Points& normals,
                            const Params& params) {
  if (normals.cols() != target.cols()) {
    std::ostringstream msg;
    msg << "kdereg::estimatePointToPlane: " << target.cols() << " target points but "
        << normals.cols() << " normals; one normal per target point";
    throw InvalidInput(msg.str());
  }
  PairView view = PairView::of(source, target);
  view.target_normals = normals.data();
  view.target_normal_stride = 3;
  return estimatePointToPlane(view, params);
}

}  // namespace kdereg

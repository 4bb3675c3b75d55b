// SPDX-License-Identifier: BSD-3-Clause
// estimatePointToPlane(): the point-to-plane residual model of the one driver (pipeline.h,
// Driver<S, Model>; docs/ARCHITECTURE.md, "Residual models"). The driver's stages, with this
// model's parts: the residual r = nᵀ(T s − d), the moments of the linearised fit (J Jᵀ, J r with
// J = [T s × n; n]), the 6×6 step, the 1-D density (density_1d.h) and the rule's variance in place
// of Σ:
//   pass 0       usable pairs (finite point, target point and normal, index in range, valid
//                prior), the moments at the identity → T⁰ (PCL's PointToPlaneLLS);
//   preparation  the rounds' pairs: the stratified sample when the acceptance refit follows and
//                2048 or more pairs are usable, else every usable pair;
//   rounds       r of the rounds' pairs, h, f(r) · prior, one weighted step;
//   acceptance   over all pairs, one pass per round: r² ≤ c² σ², the step on the accepted pairs,
//                their variance under it (from the moments: the linearised residuals); the refit
//                is the final loss.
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
#include "pipeline.h"
#include "robust_stats.h"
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

constexpr const char* kWhere = "kdereg::estimatePointToPlane";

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
class PlaneModel {
 public:
  static constexpr int kMinPairs = 6;
  static constexpr const char* kTooFew =
      "at least 6 are needed for the 6 degrees of freedom";
  using Spread = double;  // σ² of the rule
  struct Step {
    Eigen::Isometry3d pose;
    Vector6d x;  // the linearised step: pose = ΔT(x) · about
  };
  struct Validity {
    PlaneMoments fit;
    double count = 0.0, sampled = 0.0, sq[3] = {0, 0, 0}, sqq = 0.0, max_prior = 0.0;
    Index bad_index = -1, bad_prior = -1;
    double weight() const { return fit.w; }
  };
  // One density round: (h, 0, 0), the largest weight, the weighted fit's moments, the selected
  // pairs' unweighted moments, the weights of the rounds' pairs.
  struct Round {
    Eigen::Vector3d h = Eigen::Vector3d::Zero();
    double max_weight = 0.0;
    PlaneMoments fit;
    std::vector<double> weights;
    std::vector<Index> selected;  // with the acceptance refit: the pairs at or above the cut
  };
  struct Rule {
    PlaneMoments fit, scatter;
    double changed = 0.0, accepted = 0.0, sum_r2 = 0.0, sum_wr2 = 0.0, sum_w = 0.0;
  };
  struct Norms {
    double sum_r2 = 0.0, sum_wr2 = 0.0, sum_w = 0.0;
  };

  PlaneModel(detail::Stages& st, const PairView& view)
      : st_(st), view_(view), v_(view), n_(static_cast<Index>(view.size)),
        normals_(static_cast<const S*>(view.target_normals)) {}

  // Pass 0: state bytes, the moments at the identity, the target spread's sums, the first bad
  // index or prior.
  Validity validate() {
    state_.assign(view_.size, 0);
    const PassPose id(Eigen::Isometry3d::Identity());
    Validity z = blocks(n_, [&](Index, Index b, Index e) {
      Validity out;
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
    }, [](Validity& a, const Validity& o) {
      a.fit.add(o.fit);
      a.sampled += o.sampled;
      for (int i = 0; i < 3; ++i) a.sq[i] += o.sq[i];
      a.sqq += o.sqq;
      a.max_prior = std::max(a.max_prior, o.max_prior);
      if (a.bad_index < 0) a.bad_index = o.bad_index;
      if (a.bad_prior < 0) a.bad_prior = o.bad_prior;
    });
    z.count = z.fit.count;
    return z;
  }
  Step solve(const PlaneMoments& m, const Eigen::Isometry3d& about) const {
    const Vector6d x = solveStep(m, st_.params.degeneracy_ratio);
    return {poseOfStep(x) * about, x};
  }

  // The rounds' pairs: the stratified sample with the acceptance refit from 2048 usable pairs,
  // else all usable pairs.
  void prepareRounds(const Validity&) {
    const Params& p = st_.params;
    const bool on_sample = st_.accept && p.sampled_rounds && st_.m >= 2 * detail::kSampleHalf;
    set_ = detail::sampleFlagged(state_.data(), n_, kUsable, st_.m,
                                 on_sample ? detail::kSampleHalf : st_.m);
  }

  Round round(const Eigen::Isometry3d& t, double cut) {
    const Index k = static_cast<Index>(set_.size());
    Round out;
    std::vector<double> r(static_cast<std::size_t>(k));
    out.weights.resize(static_cast<std::size_t>(k));
    std::vector<double>& f = out.weights;
    const PassPose x(t);
    blocks(k, [&](Index, Index b, Index e) {
      double j[6];
      for (Index i = b; i < e; ++i) {
        r[static_cast<std::size_t>(i)] = residual(set_[static_cast<std::size_t>(i)], x, j);
      }
      return 0;
    }, [](int&, int) {});
    const detail::ScalarBandwidth bw = bandwidth(r);
    out.h = Eigen::Vector3d(bw.h, 0.0, 0.0);
    density(r, bw, f);
    double wmax = 0.0;
    for (Index i = 0; i < k; ++i) {
      f[static_cast<std::size_t>(i)] *= v_.w(set_[static_cast<std::size_t>(i)]);
      wmax = std::max(wmax, f[static_cast<std::size_t>(i)]);
    }
    out.max_weight = wmax;
    if (!(wmax > 0.0) || !std::isfinite(wmax)) return out;
    out.fit = blocks(k, [&](Index, Index b, Index e) {
      PlaneMoments o;
      double j[6];
      for (Index i = b; i < e; ++i) {
        const double w = f[static_cast<std::size_t>(i)];
        const double ri = residual(set_[static_cast<std::size_t>(i)], x, j);
        if (w > 0.0) o.add(j, ri, w);
      }
      return o;
    }, [](PlaneMoments& a, const PlaneMoments& o) { a.add(o); });
    if (st_.accept) {
      const double cut_weight = cut * wmax;
      for (Index i = 0; i < k; ++i) {
        const double w = f[static_cast<std::size_t>(i)];
        if (w > 0.0 && w >= cut_weight) out.selected.push_back(i);
      }
    }
    return out;
  }
  Step solveRound(const Round& round, const Eigen::Isometry3d& t) const {
    return solve(round.fit, t);
  }
  // The kept round: its weights without the acceptance refit; with it, the acceptance start from
  // the selected pairs' residuals under the step: σ_m = 1.4826 · median |r| bounds them at c σ_m,
  // and σ² is the mean square of those within it over κ₁, the refits' own estimator (so the rule's
  // second round settles as with a plain mean square). Not the plain mean square of all selected
  // pairs: in one dimension a gross error with another one close by reaches the cut, and a few of
  // them at 100 σ would make σ² accept every pair.
  void keep(Round& round, const Step& step) {
    if (!st_.accept) {
      last_weights_ = std::move(round.weights);
      return;
    }
    selected_ = 0.0;
    if (round.selected.empty()) return;
    const PassPose x(step.pose);
    std::vector<double> r(round.selected.size());
    double j[6];
    for (std::size_t i = 0; i < r.size(); ++i) {
      r[i] = std::abs(residual(set_[static_cast<std::size_t>(round.selected[i])], x, j));
    }
    const double c = st_.params.acceptance.threshold;
    std::vector<double> ordered = r;  // median() reorders; the sum runs in the pairs' order
    const double bound = c * detail::kMadToSigma * detail::median(ordered, kWhere);
    double sum = 0.0;
    for (const double a : r) {
      if (a > bound) continue;
      sum += a * a;
      selected_ += 1.0;
    }
    const double within = selected_;
    selected_var_ = within > 0.0 ? sum / (within * detail::truncatedVariance1(c * c)) : 0.0;
  }
  void lastWeights(Eigen::VectorXd& weights) const {
    weights.setZero();
    for (std::size_t i = 0; i < set_.size(); ++i) weights(set_[i]) = last_weights_[i];
  }

  static double kappa(double c2) { return detail::truncatedVariance1(c2); }
  Spread startSpread(double) const {
    const double reg = st_.floor * st_.floor;
    if (selected_ >= 6.0) {
      return detail::shrinkVariance(selected_var_, static_cast<std::size_t>(selected_),
                                    st_.params.acceptance) + reg;
    }
    const double wide = 100.0 * st_.result.bandwidths.back()(0);
    return wide * wide + reg;
  }
  // One round of the rule r² ≤ c² σ² under t: flags, |r|, the refit's moments on the accepted
  // pairs (times the prior) and their unweighted moments.
  Rule rule(const Eigen::Isometry3d& t, double var, double c2, double* norms) {
    const PassPose x(t);
    const double bound = c2 * var;
    Rule rule = blocks(n_, [&](Index, Index b, Index e) {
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
    if (!v_.prior) rule.scatter = rule.fit;
    rule.accepted = rule.scatter.count;
    rule.sum_wr2 = rule.fit.rr;
    rule.sum_w = rule.fit.w;
    return rule;
  }
  Spread spreadAfter(const Rule& r, const Eigen::Isometry3d&, const Step& step,
                     double kappa) const {
    return detail::shrinkVariance(std::max(r.scatter.after(step.x), 0.0) / (r.accepted * kappa),
                                  static_cast<std::size_t>(r.accepted), st_.params.acceptance) +
           st_.floor * st_.floor;
  }
  static Eigen::Matrix3d covariance(double var) {
    Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
    c(0, 0) = var;
    return c;
  }
  // The refit on the accepted pairs is least squares: no adaptive loss for this model.
  double finalLoss(double wmax) const { return wmax; }

  const std::vector<std::uint8_t>& state() const { return state_; }
  double prior(Index k) const { return v_.w(k); }
  // |r| of every pair under t (NaN for skipped pairs), Σ r², Σ w r², Σ w; with fill_prior the
  // weights are first set to the prior of usable pairs, 0 for the others.
  Norms norms(const Eigen::Isometry3d& t, double* weights, double* out_norms, bool fill_prior) {
    const PassPose x(t);
    return blocks(n_, [&](Index, Index b, Index e) {
      Norms out;
      double j[6];
      for (Index k = b; k < e; ++k) {
        const bool usable = (state_[static_cast<std::size_t>(k)] & kUsable) != 0;
        if (fill_prior) weights[k] = usable ? v_.w(k) : 0.0;
        if (!usable) {
          out_norms[k] = std::numeric_limits<double>::quiet_NaN();
          continue;
        }
        const double r = residual(k, x, j);
        out_norms[k] = std::abs(r);
        out.sum_r2 += r * r;
        out.sum_wr2 += weights[k] * r * r;
        out.sum_w += weights[k];
      }
      return out;
    }, [](Norms& a, const Norms& o) {
      a.sum_r2 += o.sum_r2;
      a.sum_wr2 += o.sum_wr2;
      a.sum_w += o.sum_w;
    });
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
    return detail::bandwidthOfScalars(counted, m, st_.params.density, st_.floor);
  }

  // The densities of the residuals r: exact below kDensity1dBinnedMin (and for
  // DensityEvaluator::Exact), else binned over the bulk, median ± (8 σ + the kernel's reach).
  void density(const std::vector<double>& r, const detail::ScalarBandwidth& bw,
               std::vector<double>& f) const {
    const Index k = static_cast<Index>(r.size());
    const bool loo = st_.params.density.leave_one_out;
    const DensityEvaluator ev = st_.params.density.evaluator;
    if (ev == DensityEvaluator::Exact ||
        (ev == DensityEvaluator::Auto && k < detail::kDensity1dBinnedMin)) {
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

  detail::Stages& st_;
  const PairView& view_;
  Typed<S> v_;
  const Index n_;
  const S* normals_;
  std::vector<std::uint8_t> state_;
  std::vector<Index> set_;  // the rounds' pairs
  std::vector<double> last_weights_;
  double selected_ = 0.0, selected_var_ = 0.0;  // the kept round's selected pairs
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
  detail::validateParams(params, kWhere);
  detail::validateView(pairs);
  checkNormals(pairs, params);
  if (pairs.type == PairView::Type::Float) {
    detail::Driver<float, PlaneModel<float>>(pairs, params, result).run(kWhere);
  } else {
    detail::Driver<double, PlaneModel<double>>(pairs, params, result).run(kWhere);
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

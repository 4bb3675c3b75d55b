// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/icp_probe.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "estimator_detail.h"
#include "kdereg/errors.h"
#include "kdereg/point_to_plane.h"
#include "kdereg/rigid_fit.h"

namespace kdereg {
namespace {

// Calls f(s, d) with the coordinates of every finite pair of the view, in double.
template <typename S, typename F>
void forFinitePairsTyped(const PairView& v, F&& f) {
  const S* src = static_cast<const S*>(v.source);
  const S* tgt = static_cast<const S*>(v.target);
  for (std::size_t k = 0; k < v.size; ++k) {
    const auto kk = static_cast<std::ptrdiff_t>(k);
    const std::ptrdiff_t i = v.source_index ? v.source_index[kk * v.source_index_stride] : kk;
    const std::ptrdiff_t j = v.target_index ? v.target_index[kk * v.target_index_stride] : kk;
    if (i < 0 || static_cast<std::size_t>(i) >= v.source_points || j < 0 ||
        static_cast<std::size_t>(j) >= v.target_points) {
      std::ostringstream msg;
      msg << "kdereg::IcpProbe::step: pair " << k << " indexes point " << i << " -> " << j
          << ", outside the " << v.source_points << " source and " << v.target_points
          << " target points";
      throw InvalidInput(msg.str());
    }
    const S* a = src + i * v.source_stride;
    const S* b = tgt + j * v.target_stride;
    const Eigen::Vector3d s(a[0], a[1], a[2]), d(b[0], b[1], b[2]);
    if (s.allFinite() && d.allFinite()) f(s, d);
  }
}

// forFinitePairsTyped() with the target normal: f(s, d, n) for the pairs whose normal is finite
// too (the indices were checked by a forFinitePairs() pass of the same call).
template <typename S, typename F>
void forFinitePairsNormalTyped(const PairView& v, F&& f) {
  for (std::size_t k = 0; k < v.size; ++k) {
    const auto kk = static_cast<std::ptrdiff_t>(k);
    const std::ptrdiff_t i = v.source_index ? v.source_index[kk * v.source_index_stride] : kk;
    const std::ptrdiff_t j = v.target_index ? v.target_index[kk * v.target_index_stride] : kk;
    const S* a = static_cast<const S*>(v.source) + i * v.source_stride;
    const S* b = static_cast<const S*>(v.target) + j * v.target_stride;
    const S* c = static_cast<const S*>(v.target_normals) + j * v.target_normal_stride;
    const Eigen::Vector3d s(a[0], a[1], a[2]), d(b[0], b[1], b[2]), n(c[0], c[1], c[2]);
    if (s.allFinite() && d.allFinite() && n.allFinite()) f(s, d, n);
  }
}

template <typename F>
void forFinitePairsNormal(const PairView& v, F&& f) {
  if (v.type == PairView::Type::Float) {
    forFinitePairsNormalTyped<float>(v, std::forward<F>(f));
  } else {
    forFinitePairsNormalTyped<double>(v, std::forward<F>(f));
  }
}

template <typename F>
void forFinitePairs(const PairView& v, F&& f) {
  if (v.type == PairView::Type::Float) {
    forFinitePairsTyped<float>(v, std::forward<F>(f));
  } else {
    forFinitePairsTyped<double>(v, std::forward<F>(f));
  }
}

// RMS distance of the pairs' source points from their centroid.
double sourceSpread(const PairView& v) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double n = 0.0;
  forFinitePairs(v, [&](const Eigen::Vector3d& s, const Eigen::Vector3d&) { sum += s, n += 1.0; });
  if (n == 0.0) return 0.0;
  const Eigen::Vector3d mean = sum / n;
  double ss = 0.0;
  forFinitePairs(v, [&](const Eigen::Vector3d& s, const Eigen::Vector3d&) {
    ss += (s - mean).squaredNorm();
  });
  return std::sqrt(ss / n);
}

// RMS displacement of the pairs' source points by `x`.
double displacement(const PairView& v, const Eigen::Isometry3d& x) {
  double ss = 0.0, n = 0.0;
  forFinitePairs(v, [&](const Eigen::Vector3d& s, const Eigen::Vector3d&) {
    ss += (x * s - s).squaredNorm(), n += 1.0;
  });
  return n > 0.0 ? std::sqrt(ss / n) : 0.0;
}

std::vector<double> distances(const PairView& v) {
  std::vector<double> r;
  r.reserve(v.size);
  if (v.target_normals != nullptr) {
    // Point-to-plane: the distance along the target normal (the indices checked first).
    forFinitePairs(v, [](const Eigen::Vector3d&, const Eigen::Vector3d&) {});
    forFinitePairsNormal(v, [&](const Eigen::Vector3d& s, const Eigen::Vector3d& d,
                                const Eigen::Vector3d& n) { r.push_back(std::abs(n.dot(s - d))); });
    return r;
  }
  forFinitePairs(v, [&](const Eigen::Vector3d& s, const Eigen::Vector3d& d) {
    r.push_back((s - d).norm());
  });
  return r;
}

}  // namespace

const char* toString(ProbeStep s) {
  switch (s) {
    case ProbeStep::Robust: return "robust";
    case ProbeStep::LeastSquares: return "least_squares";
    case ProbeStep::ReturnToKept: return "return_to_kept";
  }
  return "unknown";
}

const char* toString(ProbePhase p) {
  switch (p) {
    case ProbePhase::Robust: return "robust";
    case ProbePhase::Probing: return "probing";
    case ProbePhase::Kept: return "kept";
  }
  return "unknown";
}

IcpProbe::IcpProbe(const ProbeParams& params) { setParams(params); }

void IcpProbe::setParams(const ProbeParams& p) {
  std::ostringstream msg;
  if (!(p.trigger_ratio > 0.0 && p.trigger_ratio <= 1.0)) {
    msg << "ProbeParams::trigger_ratio must be in (0, 1], got " << p.trigger_ratio;
  } else if (!(p.settled_rotation > 0.0 && std::isfinite(p.settled_rotation))) {
    msg << "ProbeParams::settled_rotation must be finite and > 0, got " << p.settled_rotation;
  } else if (!(p.settled_translation > 0.0 && std::isfinite(p.settled_translation))) {
    msg << "ProbeParams::settled_translation must be finite and > 0, got " << p.settled_translation;
  } else if (!(p.score_drop >= 0.0 && p.score_drop <= 1.0)) {
    msg << "ProbeParams::score_drop must be in [0, 1], got " << p.score_drop;
  }
  if (!msg.str().empty()) throw InvalidInput(msg.str());
  params_ = p;
  reset();
}

void IcpProbe::reset() {
  phase_ = ProbePhase::Robust;
  last_step_ = ProbeStep::Robust;
  pose_ = kept_pose_ = Eigen::Isometry3d::Identity();
  kept_score_ = last_score_ = std::numeric_limits<double>::quiet_NaN();
  delta_ = 0.0;
}

namespace {
// The estimate of the registration's model: point-to-plane when the view carries target normals.
void fitOf(const PairView& pairs, const Params& params, Result& result) {
  if (pairs.target_normals != nullptr) {
    estimatePointToPlane(pairs, params, result);
  } else {
    estimate(pairs, params, result);
  }
}
}  // namespace

Eigen::Isometry3d IcpProbe::step(const PairView& pairs, std::size_t source_points,
                                 const Params& params, Result& result) {
  // The probe reads the pairs itself (scores, spreads) before estimate() would check them.
  detail::validateView(pairs);
  if (pairs.target_normals != nullptr && pairs.target_normal_stride < 3) {
    throw InvalidInput("kdereg::IcpProbe::step: target normal stride " +
                       std::to_string(pairs.target_normal_stride) + " must be at least 3");
  }
  const double points = static_cast<double>(std::max<std::size_t>(1, source_points));
  const auto score = [&](const std::vector<double>& r) {
    const double inv = 1.0 / (2.0 * delta_ * delta_);
    double sum = 0.0;
    for (const double d : r) sum += std::exp(-d * d * inv);
    return sum / points;
  };
  const auto rotationSettled = [&](const Eigen::Isometry3d& x) {
    return rotationAngle(x, Eigen::Isometry3d::Identity()) < params_.settled_rotation;
  };
  const auto translationSettled = [&](const Eigen::Isometry3d& x, double spread) {
    return x.translation().norm() < params_.settled_translation * spread;
  };

  Eigen::Isometry3d increment;
  if (phase_ == ProbePhase::Probing) {
    const double now = score(distances(pairs));
    fitOf(pairs, Params::leastSquares(), result);
    const bool ls_settled = rotationSettled(result.T_target_source) &&
                            translationSettled(result.T_target_source, sourceSpread(pairs));
    last_score_ = now;
    if (now < params_.score_drop * kept_score_ || (ls_settled && now < kept_score_)) {
      increment = kept_pose_ * pose_.inverse();
      phase_ = ProbePhase::Kept;
      last_step_ = ProbeStep::ReturnToKept;
    } else {
      increment = result.T_target_source;
      last_step_ = ProbeStep::LeastSquares;
    }
  } else {
    fitOf(pairs, params, result);
    increment = result.T_target_source;
    last_step_ = ProbeStep::Robust;
    // Least squares is a candidate only for an estimator that starts from it: with the
    // consensus start (beyond 50 % outliers) the probe does not run.
    // The rotation test first: the spread's passes run only once the rotation has settled.
    if (phase_ == ProbePhase::Robust && params_.enabled && params.max_iterations > 0 &&
        !params.consensus.enabled && (!params_.settled_trigger || rotationSettled(increment))) {
      const double spread = sourceSpread(pairs);
      if (!params_.settled_trigger || translationSettled(increment, spread)) {
        fitOf(pairs, Params::leastSquares(), scratch_);
        if (displacement(pairs, increment) <
            params_.trigger_ratio * displacement(pairs, scratch_.T_target_source)) {
          std::vector<double> r = distances(pairs);
          std::vector<double> sorted = r;
          const auto mid = sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2);
          std::nth_element(sorted.begin(), mid, sorted.end());
          delta_ = std::max(sorted.empty() ? 0.0 : *mid, 1e-9 * spread);
          if (!(delta_ > 0.0)) delta_ = std::numeric_limits<double>::min();
          kept_score_ = score(r);
          kept_pose_ = pose_;
          phase_ = ProbePhase::Probing;
          std::swap(result, scratch_);
          increment = result.T_target_source;
          last_step_ = ProbeStep::LeastSquares;
        }
      }
    }
  }
  pose_ = increment * pose_;
  return increment;
}

}  // namespace kdereg

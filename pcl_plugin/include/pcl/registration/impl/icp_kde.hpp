// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file impl/icp_kde.hpp
/// \brief Template bodies of IterativeClosestPointKDE; included by the instantiation unit, or by
/// user code under PCL_NO_PRECOMPILE for custom point types.

#include <pcl/registration/icp_kde.h>
#include <pcl/registration/impl/transformation_estimation_kde.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

namespace pcl {

template <typename PointSource, typename PointTarget, typename Scalar>
IterativeClosestPointKDE<PointSource, PointTarget, Scalar>::IterativeClosestPointKDE() {
  reg_name_ = "IterativeClosestPointKDE";
  transformation_estimation_ = pcl::make_shared<KDE>(kdereg::Params::icp());
  refinement_estimation_ = pcl::make_shared<KDE>(kdereg::Params::leastSquares());
}

template <typename PointSource, typename PointTarget, typename Scalar>
void IterativeClosestPointKDE<PointSource, PointTarget, Scalar>::setRefinementEstimation(
    const TransformationEstimationPtr& e) {
  if (!e) throw std::invalid_argument("IterativeClosestPointKDE: the refinement estimator is null");
  refinement_estimation_ = e;
}

template <typename PointSource, typename PointTarget, typename Scalar>
void IterativeClosestPointKDE<PointSource, PointTarget, Scalar>::setScoreScale(double delta) {
  if (!(std::isfinite(delta) && delta >= 0.0)) {
    throw std::invalid_argument(
        "IterativeClosestPointKDE: the score scale must be finite and >= 0 (0 = automatic)");
  }
  score_scale_ = delta;
}

template <typename PointSource, typename PointTarget, typename Scalar>
double IterativeClosestPointKDE<PointSource, PointTarget, Scalar>::targetSpacing() {
  if (!target_ || target_->empty() || !tree_) return std::numeric_limits<double>::quiet_NaN();
  const std::size_t n = target_->size();
  const std::size_t step = std::max<std::size_t>(1, n / 2000);
  std::vector<double> spacing;
  spacing.reserve(n / step + 1);
  pcl::Indices k(2);
  std::vector<float> d2(2);
  for (std::size_t i = 0; i < n; i += step) {
    const PointTarget& q = (*target_)[i];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z)) continue;
    const int found = tree_->nearestKSearch(q, 2, k, d2);
    // The nearest other point: the first hit is the point itself when it is in the tree.
    for (int j = 0; j < found; ++j) {
      if (d2[static_cast<std::size_t>(j)] > 0.f) {
        spacing.push_back(std::sqrt(static_cast<double>(d2[static_cast<std::size_t>(j)])));
        break;
      }
    }
  }
  if (spacing.empty()) return std::numeric_limits<double>::quiet_NaN();
  const auto mid = spacing.begin() + static_cast<std::ptrdiff_t>(spacing.size() / 2);
  std::nth_element(spacing.begin(), mid, spacing.end());
  return *mid;
}

template <typename PointSource, typename PointTarget, typename Scalar>
double IterativeClosestPointKDE<PointSource, PointTarget, Scalar>::alignmentScore(
    const Matrix4& transformation, double delta) {
  if (!input_ || !indices_ || !target_ || !tree_ || !(delta > 0.0)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const Eigen::Matrix3d R = transformation.template topLeftCorner<3, 3>().template cast<double>();
  const Eigen::Vector3d t = transformation.template topRightCorner<3, 1>().template cast<double>();
  const double inv = 1.0 / (2.0 * delta * delta);
  pcl::Indices k(1);
  std::vector<float> d2(1);
  double sum = 0.0;
  std::size_t count = 0;
  for (const auto idx : *indices_) {
    const PointSource& p = (*input_)[static_cast<std::size_t>(idx)];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    const Eigen::Vector3d m = R * Eigen::Vector3d(p.x, p.y, p.z) + t;
    PointTarget q;
    q.x = static_cast<float>(m.x()), q.y = static_cast<float>(m.y()), q.z = static_cast<float>(m.z());
    ++count;
    if (tree_->nearestKSearch(q, 1, k, d2) == 1) sum += std::exp(-static_cast<double>(d2[0]) * inv);
  }
  return count ? sum / static_cast<double>(count) : std::numeric_limits<double>::quiet_NaN();
}

template <typename PointSource, typename PointTarget, typename Scalar>
void IterativeClosestPointKDE<PointSource, PointTarget, Scalar>::computeTransformation(
    PointCloudSource& output, const Matrix4& guess) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  chosen_ = Phase::None;
  robust_score_ = refined_score_ = last_delta_ = nan;
  robust_iterations_ = refinement_iterations_ = 0;

  // Phase 1: ICP with the robust estimator, from the guess.
  Base::computeTransformation(output, guess);
  chosen_ = Phase::Robust;
  robust_iterations_ = nr_iterations_;
  const Matrix4 robust = final_transformation_;
  const bool robust_converged = converged_;
  const int budget = max_iterations_;
  if (!refinement_ || budget - robust_iterations_ < 1) return;
  const double delta = score_scale_ > 0.0 ? score_scale_ : targetSpacing();
  if (!(delta > 0.0)) return;  // no spacing to score with (a target of coincident points)
  last_delta_ = delta;

  // Phase 2: ICP with the refinement estimator, from the robust result, within the iterations
  // the robust phase left. The estimator and the budget are restored even if it throws.
  struct Restore {
    IterativeClosestPointKDE& icp;
    TransformationEstimationPtr estimation;
    int budget;
    ~Restore() {
      icp.transformation_estimation_ = estimation;
      icp.max_iterations_ = budget;
    }
  } restore{*this, transformation_estimation_, budget};
  transformation_estimation_ = refinement_estimation_;
  max_iterations_ = budget - robust_iterations_;
  Base::computeTransformation(output, robust);
  refinement_iterations_ = nr_iterations_;
  const Matrix4 refined = final_transformation_;
  const bool refined_converged = converged_;

  robust_score_ = alignmentScore(robust, delta);
  refined_score_ = alignmentScore(refined, delta);
  nr_iterations_ = robust_iterations_ + refinement_iterations_;
  if (refined_score_ > robust_score_) {
    chosen_ = Phase::Refined;
    converged_ = refined_converged;
  } else {
    // A tie keeps the robust pose; the output is rewritten with it.
    final_transformation_ = robust;
    converged_ = robust_converged;
    this->transformCloud(*input_, output, final_transformation_);
  }
}

}  // namespace pcl

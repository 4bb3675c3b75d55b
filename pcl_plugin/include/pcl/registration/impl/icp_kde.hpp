// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file impl/icp_kde.hpp
/// \brief Template bodies of IterativeClosestPointKDE; included by the instantiation unit, or by
/// user code under PCL_NO_PRECOMPILE for custom point types.

#include <pcl/registration/icp_kde.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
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
double IterativeClosestPointKDE<PointSource, PointTarget, Scalar>::targetSpacing() const {
  if (!target_ || target_->empty() || !tree_) return std::numeric_limits<double>::quiet_NaN();
  const std::size_t n = target_->size();
  const std::size_t step = (n + 1999) / 2000;  // at most 2000 queries
  std::vector<double> spacing;
  spacing.reserve(n / step + 1);
  pcl::Indices k(2);
  std::vector<float> d2(2);
  for (std::size_t i = 0; i < n; i += step) {
    const PointTarget& q = (*target_)[i];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z)) continue;
    const int found = tree_->nearestKSearch(q, 2, k, d2);
    // The nearest other point: the first hit is the point itself when it is in the tree. Distances
    // are taken in x, y, z (a point representation set on the tree may weigh other fields).
    for (int j = 0; j < found; ++j) {
      const PointTarget& r = (*target_)[static_cast<std::size_t>(k[static_cast<std::size_t>(j)])];
      const double d = (Eigen::Vector3d(r.x, r.y, r.z) - Eigen::Vector3d(q.x, q.y, q.z)).norm();
      if (d > 0.0) {
        spacing.push_back(d);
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
    const Matrix4& transformation, double delta) const {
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
    if (tree_->nearestKSearch(q, 1, k, d2) != 1) continue;
    const PointTarget& r = (*target_)[static_cast<std::size_t>(k[0])];
    sum += std::exp(-(Eigen::Vector3d(r.x, r.y, r.z) - m).squaredNorm() * inv);
  }
  return count ? sum / static_cast<double>(count) : 0.0;
}

template <typename PointSource, typename PointTarget, typename Scalar>
void IterativeClosestPointKDE<PointSource, PointTarget, Scalar>::computeTransformation(
    PointCloudSource& output, const Matrix4& guess) {
  using Criteria = registration::DefaultConvergenceCriteria<Scalar>;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  chosen_ = Phase::None;
  robust_score_ = refined_score_ = last_delta_ = nan;
  robust_iterations_ = refinement_iterations_ = 0;
  failed_ = false;
  failure_iteration_ = 0;
  failure_message_.clear();
  refinement_error_.clear();
  // Each align() is a new registration for the estimators that keep state across ICP's calls.
  for (const auto& e : {transformation_estimation_, refinement_estimation_}) {
    if (const auto kde = std::dynamic_pointer_cast<KDEBase>(e)) kde->reset();
  }
  // An estimator that failed returned identity, which PCL's criteria take for convergence.
  const auto failedIn = [&](const TransformationEstimationPtr& e) {
    const auto kde = std::dynamic_pointer_cast<KDEBase>(e);
    if (!kde || kde->lastEstimateSucceeded() || nr_iterations_ == 0) return false;
    failed_ = true;
    failure_iteration_ = nr_iterations_;
    failure_message_ = kde->getLastError();
    converged_ = false;
    return true;
  };

  // Phase 1: ICP with the robust estimator, from the guess, within its share of the budget: with
  // the refinement on, the refinement's reserve max(1, ⌊budget / 5⌋) is kept back, so a robust
  // phase that runs out of its share is still refined and scored.
  const int budget = max_iterations_;
  const bool refine = refinement_ && budget >= 2;
  if (refine) max_iterations_ = budget - std::max(1, budget / 5);
  try {
    Base::computeTransformation(output, guess);
  } catch (...) {
    max_iterations_ = budget;
    throw;
  }
  max_iterations_ = budget;
  chosen_ = Phase::Robust;
  robust_iterations_ = nr_iterations_;
  if (failedIn(transformation_estimation_)) return;
  const Matrix4 robust = final_transformation_;
  const bool robust_converged = converged_;
  if (!refine || budget - robust_iterations_ < 1 ||
      convergence_criteria_->getConvergenceState() == Criteria::CONVERGENCE_CRITERIA_NO_CORRESPONDENCES) {
    return;
  }
  const double delta = score_scale_ > 0.0 ? score_scale_ : targetSpacing();
  if (!(delta > 0.0)) return;  // no spacing to score with (a target of coincident points)
  last_delta_ = delta;

  // Phase 2: ICP with the refinement estimator, from the robust result, within the iterations
  // the robust phase left, under fresh convergence criteria with the user's settings (PCL's keep
  // the last phase's MSE). The estimator, the criteria and the budget are restored on every path;
  // if the refinement throws, the robust result is restored too.
  const typename Criteria::Ptr user_criteria = convergence_criteria_;
  const auto fresh = pcl::make_shared<Criteria>(nr_iterations_, transformation_, *correspondences_);
  fresh->setMaximumIterationsSimilarTransforms(user_criteria->getMaximumIterationsSimilarTransforms());
  fresh->setFailureAfterMaximumIterations(user_criteria->getFailureAfterMaximumIterations());
  fresh->setAbsoluteMSE(user_criteria->getAbsoluteMSE());
  const TransformationEstimationPtr robust_estimation = transformation_estimation_;
  const auto restore = [&] {
    transformation_estimation_ = robust_estimation;
    convergence_criteria_ = user_criteria;
    max_iterations_ = budget;
  };
  transformation_estimation_ = refinement_estimation_;
  convergence_criteria_ = fresh;
  max_iterations_ = budget - robust_iterations_;
  try {
    Base::computeTransformation(output, robust);
  } catch (...) {
    restore();
    final_transformation_ = robust;
    converged_ = robust_converged;
    nr_iterations_ = robust_iterations_;
    throw;
  }
  restore();
  refinement_iterations_ = nr_iterations_;
  if (const auto kde = std::dynamic_pointer_cast<KDEBase>(refinement_estimation_);
      kde && !kde->lastEstimateSucceeded() && refinement_iterations_ > 0) {
    // The refinement failed: the robust result stands, unscored.
    refinement_error_ = kde->getLastError();
    final_transformation_ = robust;
    converged_ = robust_converged;
    nr_iterations_ = robust_iterations_ + refinement_iterations_;
    this->transformCloud(*input_, output, final_transformation_);
    return;
  }
  const Matrix4 refined = final_transformation_;
  const bool refined_converged = converged_;

  robust_score_ = alignmentScore(robust, delta);
  refined_score_ = alignmentScore(refined, delta);
  nr_iterations_ = robust_iterations_ + refinement_iterations_;
  if (refined_score_ > robust_score_) {
    // The kept phase's convergence state is the one getConvergeCriteria() reports.
    chosen_ = Phase::Refined;
    converged_ = refined_converged;
    user_criteria->setConvergenceState(fresh->getConvergenceState());
  } else {
    // A tie keeps the robust pose; the output is rewritten with it.
    final_transformation_ = robust;
    converged_ = robust_converged;
    this->transformCloud(*input_, output, final_transformation_);
  }
}

}  // namespace pcl

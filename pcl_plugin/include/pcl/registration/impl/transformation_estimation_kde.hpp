// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file impl/transformation_estimation_kde.hpp
/// \brief Template bodies of TransformationEstimationKDE; included by the instantiation unit, or by
/// user code under PCL_NO_PRECOMPILE for custom point types.

#include <pcl/console/print.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include <exception>
#include <sstream>

#include "kdereg/errors.h"

namespace pcl {
namespace registration {

template <typename PointSource, typename PointTarget, typename Scalar>
template <typename SourceAt, typename TargetAt, typename PriorAt>
void TransformationEstimationKDE<PointSource, PointTarget, Scalar>::run(
    std::size_t n, SourceAt src, TargetAt tgt, PriorAt prior, bool use_prior,
    Matrix4& transformation_matrix, const char* overload) const {
  try {
    kdereg::Points s(3, static_cast<Eigen::Index>(n));
    kdereg::Points d(3, static_cast<Eigen::Index>(n));
    Eigen::VectorXd w;
    if (use_prior) w.resize(static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i) {
      const auto k = static_cast<Eigen::Index>(i);
      const PointSource& ps = src(i);
      const PointTarget& pt = tgt(i);
      s.col(k) << ps.x, ps.y, ps.z;
      d.col(k) << pt.x, pt.y, pt.z;
      if (use_prior) w(k) = prior(i);
    }
    kdereg::Result result = kdereg::estimate(s, d, params_, w);
    transformation_matrix = result.T_target_source.matrix().template cast<Scalar>();
    const std::lock_guard<std::mutex> lock(mutex_);
    last_ = std::move(result);
    last_ok_ = true;
    last_error_.clear();
  } catch (const std::exception& e) {
    const bool degenerate = dynamic_cast<const kdereg::DegenerateInput*>(&e) != nullptr;
    fail(std::string("[pcl::TransformationEstimationKDE::estimateRigidTransformation") + overload +
             "] " + e.what(),
         transformation_matrix, degenerate);
  }
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDE<PointSource, PointTarget, Scalar>::fail(
    const std::string& message, Matrix4& transformation_matrix, bool degenerate) const {
  if (degenerate) {
    PCL_WARN("%s\n", message.c_str());
  } else {
    PCL_ERROR("%s\n", message.c_str());
  }
  transformation_matrix.setIdentity();
  const std::lock_guard<std::mutex> lock(mutex_);
  last_ = kdereg::Result{};
  last_ok_ = false;
  last_error_ = message;
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDE<PointSource, PointTarget, Scalar>::estimateRigidTransformation(
    const pcl::PointCloud<PointSource>& cloud_src, const pcl::PointCloud<PointTarget>& cloud_tgt,
    Matrix4& transformation_matrix) const {
  if (cloud_src.size() != cloud_tgt.size()) {
    std::ostringstream msg;
    msg << "[pcl::TransformationEstimationKDE::estimateRigidTransformation] source has "
        << cloud_src.size() << " points, target " << cloud_tgt.size()
        << "; clouds paired by index must have equal sizes";
    fail(msg.str(), transformation_matrix);
    return;
  }
  run(
      cloud_src.size(), [&](std::size_t i) -> const PointSource& { return cloud_src[i]; },
      [&](std::size_t i) -> const PointTarget& { return cloud_tgt[i]; },
      [](std::size_t) { return 1.0; }, false, transformation_matrix, "(clouds)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDE<PointSource, PointTarget, Scalar>::estimateRigidTransformation(
    const pcl::PointCloud<PointSource>& cloud_src, const pcl::Indices& indices_src,
    const pcl::PointCloud<PointTarget>& cloud_tgt, Matrix4& transformation_matrix) const {
  std::ostringstream msg;
  if (indices_src.size() != cloud_tgt.size()) {
    msg << "[pcl::TransformationEstimationKDE::estimateRigidTransformation] "
        << indices_src.size() << " source indices but " << cloud_tgt.size()
        << " target points; they must be equal";
  } else {
    for (std::size_t i = 0; i < indices_src.size(); ++i) {
      if (indices_src[i] < 0 || static_cast<std::size_t>(indices_src[i]) >= cloud_src.size()) {
        msg << "[pcl::TransformationEstimationKDE::estimateRigidTransformation] source index "
            << indices_src[i] << " at position " << i << " is outside the cloud of "
            << cloud_src.size() << " points";
        break;
      }
    }
  }
  if (!msg.str().empty()) {
    fail(msg.str(), transformation_matrix);
    return;
  }
  run(
      indices_src.size(),
      [&](std::size_t i) -> const PointSource& { return cloud_src[indices_src[i]]; },
      [&](std::size_t i) -> const PointTarget& { return cloud_tgt[i]; },
      [](std::size_t) { return 1.0; }, false, transformation_matrix, "(indices)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDE<PointSource, PointTarget, Scalar>::estimateRigidTransformation(
    const pcl::PointCloud<PointSource>& cloud_src, const pcl::Indices& indices_src,
    const pcl::PointCloud<PointTarget>& cloud_tgt, const pcl::Indices& indices_tgt,
    Matrix4& transformation_matrix) const {
  std::ostringstream msg;
  if (indices_src.size() != indices_tgt.size()) {
    msg << "[pcl::TransformationEstimationKDE::estimateRigidTransformation] "
        << indices_src.size() << " source indices but " << indices_tgt.size()
        << " target indices; they must be equal";
  } else {
    for (std::size_t i = 0; i < indices_src.size(); ++i) {
      const bool bad_src =
          indices_src[i] < 0 || static_cast<std::size_t>(indices_src[i]) >= cloud_src.size();
      const bool bad_tgt =
          indices_tgt[i] < 0 || static_cast<std::size_t>(indices_tgt[i]) >= cloud_tgt.size();
      if (bad_src || bad_tgt) {
        msg << "[pcl::TransformationEstimationKDE::estimateRigidTransformation] index pair "
            << i << " (" << indices_src[i] << ", " << indices_tgt[i]
            << ") is outside the clouds of " << cloud_src.size() << " and " << cloud_tgt.size()
            << " points";
        break;
      }
    }
  }
  if (!msg.str().empty()) {
    fail(msg.str(), transformation_matrix);
    return;
  }
  run(
      indices_src.size(),
      [&](std::size_t i) -> const PointSource& { return cloud_src[indices_src[i]]; },
      [&](std::size_t i) -> const PointTarget& { return cloud_tgt[indices_tgt[i]]; },
      [](std::size_t) { return 1.0; }, false, transformation_matrix, "(two indices)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDE<PointSource, PointTarget, Scalar>::estimateRigidTransformation(
    const pcl::PointCloud<PointSource>& cloud_src, const pcl::PointCloud<PointTarget>& cloud_tgt,
    const pcl::Correspondences& correspondences, Matrix4& transformation_matrix) const {
  for (std::size_t i = 0; i < correspondences.size(); ++i) {
    const auto& c = correspondences[i];
    if (c.index_query < 0 || static_cast<std::size_t>(c.index_query) >= cloud_src.size() ||
        c.index_match < 0 || static_cast<std::size_t>(c.index_match) >= cloud_tgt.size()) {
      std::ostringstream msg;
      msg << "[pcl::TransformationEstimationKDE::estimateRigidTransformation] correspondence "
          << i << " (" << c.index_query << " -> " << c.index_match
          << ") is outside the clouds of " << cloud_src.size() << " and " << cloud_tgt.size()
          << " points";
      fail(msg.str(), transformation_matrix);
      return;
    }
  }
  run(
      correspondences.size(),
      [&](std::size_t i) -> const PointSource& {
        return cloud_src[static_cast<std::size_t>(correspondences[i].index_query)];
      },
      [&](std::size_t i) -> const PointTarget& {
        return cloud_tgt[static_cast<std::size_t>(correspondences[i].index_match)];
      },
      [&](std::size_t i) { return static_cast<double>(correspondences[i].weight); },
      use_correspondence_weights_, transformation_matrix, "(correspondences)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
Eigen::VectorXd TransformationEstimationKDE<PointSource, PointTarget, Scalar>::getWeights() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_.weights;
}

template <typename PointSource, typename PointTarget, typename Scalar>
Eigen::VectorXd TransformationEstimationKDE<PointSource, PointTarget, Scalar>::getResiduals()
    const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_.residuals;
}

template <typename PointSource, typename PointTarget, typename Scalar>
kdereg::Result TransformationEstimationKDE<PointSource, PointTarget, Scalar>::getLastResult()
    const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_;
}

template <typename PointSource, typename PointTarget, typename Scalar>
bool TransformationEstimationKDE<PointSource, PointTarget, Scalar>::lastEstimateSucceeded() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_ok_;
}

template <typename PointSource, typename PointTarget, typename Scalar>
std::string TransformationEstimationKDE<PointSource, PointTarget, Scalar>::getLastError() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_error_;
}

}  // namespace registration
}  // namespace pcl

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file impl/transformation_estimation_point_to_plane_kde.hpp
/// \brief Template bodies of TransformationEstimationPointToPlaneKDE; included by the instantiation
/// unit, or by user code under PCL_NO_PRECOMPILE for custom point types.

#include <pcl/console/print.h>
#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>

#include <cstdint>
#include <exception>
#include <sstream>
#include <type_traits>
#include <vector>

#include "kdereg/errors.h"

namespace pcl {
namespace registration {
namespace detail_kde {

/// normal_x, normal_y, normal_z of a cloud's points as (first coordinate, stride in floats), read
/// in place when they are three consecutive floats at a fixed stride (PCL's PCL_ADD_NORMAL4D),
/// else copied once into 4-float rows of `copy`.
template <typename PointT>
void normalLayout(const pcl::PointCloud<PointT>& cloud, std::vector<float>& copy,
                  const float*& base, std::ptrdiff_t& stride) {
  stride = static_cast<std::ptrdiff_t>(sizeof(PointT) / sizeof(float));
  base = cloud.empty() ? nullptr : &cloud[0].normal_x;
  if (sizeof(PointT) % sizeof(float) == 0 && stride >= 3 &&
      (cloud.empty() ||
       (&cloud[0].normal_y == base + 1 && &cloud[0].normal_z == base + 2))) {
    return;
  }
  copy.resize(4 * cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    copy[4 * i] = cloud[i].normal_x, copy[4 * i + 1] = cloud[i].normal_y;
    copy[4 * i + 2] = cloud[i].normal_z;
  }
  base = copy.data();
  stride = 4;
}

/// The first index of `indices` outside [0, points), or -1.
inline std::ptrdiff_t firstOutside(const pcl::Indices& indices, std::size_t points) {
  for (std::size_t i = 0; i < indices.size(); ++i) {
    if (indices[i] < 0 || static_cast<std::size_t>(indices[i]) >= points) {
      return static_cast<std::ptrdiff_t>(i);
    }
  }
  return -1;
}

}  // namespace detail_kde

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::run(
    kdereg::PairView view, const pcl::PointCloud<PointSource>& cloud_src,
    const pcl::PointCloud<PointTarget>& cloud_tgt, Matrix4& transformation_matrix,
    const char* overload, bool registration) const {
  Registration* reg = nullptr;
  try {
    std::vector<float> src_copy, tgt_copy, normal_copy;
    const float* src = nullptr;
    const float* tgt = nullptr;
    const float* normals = nullptr;
    std::ptrdiff_t src_stride = 4, tgt_stride = 4, normal_stride = 4;
    detail_kde::xyzLayout(cloud_src, src_copy, src, src_stride);
    detail_kde::xyzLayout(cloud_tgt, tgt_copy, tgt, tgt_stride);
    detail_kde::normalLayout(cloud_tgt, normal_copy, normals, normal_stride);
    view.type = kdereg::PairView::Type::Float;
    view.source = src;
    view.target = tgt;
    view.source_stride = src_stride;
    view.target_stride = tgt_stride;
    view.source_points = cloud_src.size();
    view.target_points = cloud_tgt.size();
    view.target_normals = normals;
    view.target_normal_stride = normal_stride;
    kdereg::Result result;
    {
      // The last result's storage is reused (ICP calls once per iteration with about as many
      // pairs); a concurrent estimate on the same object gets fresh storage.
      const std::lock_guard<std::mutex> lock(mutex_);
      std::swap(result, last_);
      if (registration && probe_.enabled && params_.max_iterations > 0) {
        reg = detail_kde::threadRegistration(registrations_, probe_);
      }
    }
    Eigen::Isometry3d step;
    kdereg::ProbeStep kind = kdereg::ProbeStep::Robust;
    if (reg) {
      step = detail_kde::probeStep(*reg, view, cloud_src, cloud_tgt, params_, result, kind);
    } else {
      kdereg::estimatePointToPlane(view, params_, result);
      step = result.T_target_source;
    }
    transformation_matrix = step.matrix().template cast<Scalar>();
    const std::lock_guard<std::mutex> lock(mutex_);
    last_ = std::move(result);
    last_ok_ = true;
    last_error_.clear();
    last_step_ = kind;
  } catch (const std::exception& e) {
    const bool degenerate = dynamic_cast<const kdereg::DegenerateInput*>(&e) != nullptr;
    fail(std::string("[pcl::TransformationEstimationPointToPlaneKDE::estimateRigidTransformation") +
             overload + "] " + e.what(),
         transformation_matrix, degenerate);
  }
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::setProbe(
    const kdereg::ProbeParams& probe) {
  const kdereg::IcpProbe check(probe);  // validates
  probe_ = probe;
  reset();
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::reset() {
  const std::lock_guard<std::mutex> lock(mutex_);
  registrations_.clear();
  last_step_ = kdereg::ProbeStep::Robust;
}

template <typename PointSource, typename PointTarget, typename Scalar>
kdereg::ProbeStep
TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::getLastStep() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_step_;
}

template <typename PointSource, typename PointTarget, typename Scalar>
kdereg::ProbePhase
TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::getProbePhase() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  const auto it = registrations_.find(std::this_thread::get_id());
  return it == registrations_.end() || !it->second.valid ? kdereg::ProbePhase::Robust
                                                          : it->second.probe.phase();
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::fail(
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
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::
    estimateRigidTransformation(const pcl::PointCloud<PointSource>& cloud_src,
                                const pcl::PointCloud<PointTarget>& cloud_tgt,
                                Matrix4& transformation_matrix) const {
  if (cloud_src.size() != cloud_tgt.size()) {
    std::ostringstream msg;
    msg << "[pcl::TransformationEstimationPointToPlaneKDE::estimateRigidTransformation] source "
        << "has " << cloud_src.size() << " points, target " << cloud_tgt.size()
        << "; clouds paired by index must have equal sizes";
    fail(msg.str(), transformation_matrix);
    return;
  }
  kdereg::PairView view;
  view.size = cloud_src.size();
  run(view, cloud_src, cloud_tgt, transformation_matrix, "(clouds)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::
    estimateRigidTransformation(const pcl::PointCloud<PointSource>& cloud_src,
                                const pcl::Indices& indices_src,
                                const pcl::PointCloud<PointTarget>& cloud_tgt,
                                Matrix4& transformation_matrix) const {
  std::ostringstream msg;
  const std::ptrdiff_t bad = detail_kde::firstOutside(indices_src, cloud_src.size());
  if (indices_src.size() != cloud_tgt.size()) {
    msg << indices_src.size() << " source indices but " << cloud_tgt.size()
        << " target points; they must be equal";
  } else if (bad >= 0) {
    msg << "source index " << indices_src[static_cast<std::size_t>(bad)] << " at position " << bad
        << " is outside the cloud of " << cloud_src.size() << " points";
  }
  if (!msg.str().empty()) {
    fail("[pcl::TransformationEstimationPointToPlaneKDE::estimateRigidTransformation] " +
             msg.str(),
         transformation_matrix);
    return;
  }
  kdereg::PairView view;
  view.size = indices_src.size();
  view.source_index = indices_src.data();
  run(view, cloud_src, cloud_tgt, transformation_matrix, "(indices)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::
    estimateRigidTransformation(const pcl::PointCloud<PointSource>& cloud_src,
                                const pcl::Indices& indices_src,
                                const pcl::PointCloud<PointTarget>& cloud_tgt,
                                const pcl::Indices& indices_tgt,
                                Matrix4& transformation_matrix) const {
  std::ostringstream msg;
  const std::ptrdiff_t bad_src = detail_kde::firstOutside(indices_src, cloud_src.size());
  const std::ptrdiff_t bad_tgt = detail_kde::firstOutside(indices_tgt, cloud_tgt.size());
  if (indices_src.size() != indices_tgt.size()) {
    msg << indices_src.size() << " source indices but " << indices_tgt.size()
        << " target indices; they must be equal";
  } else if (bad_src >= 0 || bad_tgt >= 0) {
    const auto i = static_cast<std::size_t>(
        bad_src < 0 ? bad_tgt : (bad_tgt < 0 ? bad_src : std::min(bad_src, bad_tgt)));
    msg << "index pair " << i << " (" << indices_src[i] << ", " << indices_tgt[i]
        << ") is outside the clouds of " << cloud_src.size() << " and " << cloud_tgt.size()
        << " points";
  }
  if (!msg.str().empty()) {
    fail("[pcl::TransformationEstimationPointToPlaneKDE::estimateRigidTransformation] " +
             msg.str(),
         transformation_matrix);
    return;
  }
  kdereg::PairView view;
  view.size = indices_src.size();
  view.source_index = indices_src.data();
  view.target_index = indices_tgt.data();
  run(view, cloud_src, cloud_tgt, transformation_matrix, "(two indices)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::
    estimateRigidTransformation(const pcl::PointCloud<PointSource>& cloud_src,
                                const pcl::PointCloud<PointTarget>& cloud_tgt,
                                const pcl::Correspondences& correspondences,
                                Matrix4& transformation_matrix) const {
  for (std::size_t i = 0; i < correspondences.size(); ++i) {
    const auto& c = correspondences[i];
    if (c.index_query < 0 || static_cast<std::size_t>(c.index_query) >= cloud_src.size() ||
        c.index_match < 0 || static_cast<std::size_t>(c.index_match) >= cloud_tgt.size()) {
      std::ostringstream msg;
      msg << "[pcl::TransformationEstimationPointToPlaneKDE::estimateRigidTransformation] "
          << "correspondence " << i << " (" << c.index_query << " -> " << c.index_match
          << ") is outside the clouds of " << cloud_src.size() << " and " << cloud_tgt.size()
          << " points";
      fail(msg.str(), transformation_matrix);
      return;
    }
  }
  static_assert(sizeof(pcl::Correspondence) % sizeof(std::int32_t) == 0 &&
                    std::is_same<pcl::index_t, std::int32_t>::value,
                "pcl::Correspondence's indices are read in place as 32-bit integers");
  kdereg::PairView view;
  view.size = correspondences.size();
  if (!correspondences.empty()) {
    const std::ptrdiff_t words =
        static_cast<std::ptrdiff_t>(sizeof(pcl::Correspondence) / sizeof(std::int32_t));
    view.source_index = &correspondences[0].index_query;
    view.target_index = &correspondences[0].index_match;
    view.source_index_stride = words;
    view.target_index_stride = words;
    if (use_correspondence_weights_) {
      view.prior = &correspondences[0].weight;
      view.prior_stride = words;
    }
  }
  run(view, cloud_src, cloud_tgt, transformation_matrix, "(correspondences)", true);
}

template <typename PointSource, typename PointTarget, typename Scalar>
Eigen::VectorXd
TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::getWeights() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_.weights;
}

template <typename PointSource, typename PointTarget, typename Scalar>
Eigen::VectorXd
TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::getResiduals() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_.residuals;
}

template <typename PointSource, typename PointTarget, typename Scalar>
kdereg::Result
TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::getLastResult() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_;
}

template <typename PointSource, typename PointTarget, typename Scalar>
bool TransformationEstimationPointToPlaneKDE<PointSource, PointTarget,
                                             Scalar>::lastEstimateSucceeded() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_ok_;
}

template <typename PointSource, typename PointTarget, typename Scalar>
std::string
TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::getLastError() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return last_error_;
}

}  // namespace registration
}  // namespace pcl

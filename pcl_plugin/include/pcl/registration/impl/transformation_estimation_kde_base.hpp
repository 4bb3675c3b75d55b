// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file impl/transformation_estimation_kde_base.hpp
/// \brief Template bodies of TransformationEstimationKDEBase; included by the instantiation unit,
/// or by user code under PCL_NO_PRECOMPILE for custom point types.

#include <pcl/console/print.h>
#include <pcl/registration/transformation_estimation_kde_base.h>

#include <cstdint>
#include <exception>
#include <type_traits>
#include <utility>
#include <vector>

#include "kdereg/errors.h"

namespace pcl {
namespace registration {

static_assert(std::is_same<pcl::index_t, std::int32_t>::value,
              "TransformationEstimationKDEBase reads PCL's indices in place as 32-bit integers");

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>::setProbe(
    const kdereg::ProbeParams& probe) {
  const kdereg::IcpProbe check(probe);  // validates
  probe_ = probe;
  reset();
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>::reset() {
  const std::lock_guard<std::mutex> lock(mutex_);
  registrations_.clear();
  last_step_ = kdereg::ProbeStep::Robust;
}

template <typename PointSource, typename PointTarget, typename Scalar>
kdereg::ProbePhase
TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>::getProbePhase() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  const auto it = registrations_.find(std::this_thread::get_id());
  return it == registrations_.end() || !it->second.valid ? kdereg::ProbePhase::Robust
                                                          : it->second.probe.phase();
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>::run(
    const std::string& input_error, kdereg::PairView view,
    const pcl::PointCloud<PointSource>& cloud_src, const pcl::PointCloud<PointTarget>& cloud_tgt,
    Matrix4& transformation_matrix, const char* overload, bool registration) const {
  if (!input_error.empty()) {
    fail(std::string("[") + name_ + "::estimateRigidTransformation] " + input_error,
         transformation_matrix);
    return;
  }
  Registration* reg = nullptr;
  try {
    // The pairs are read in place (no copy) when both clouds keep x, y, z as consecutive floats;
    // otherwise they are copied into 4-float rows once.
    std::vector<float> src_copy, tgt_copy, model_copy;
    const float* src = nullptr;
    const float* tgt = nullptr;
    std::ptrdiff_t src_stride = 4, tgt_stride = 4;
    detail_kde::xyzLayout(cloud_src, src_copy, src, src_stride);
    detail_kde::xyzLayout(cloud_tgt, tgt_copy, tgt, tgt_stride);
    view.type = kdereg::PairView::Type::Float;
    view.source = src;
    view.target = tgt;
    view.source_stride = src_stride;
    view.target_stride = tgt_stride;
    view.source_points = cloud_src.size();
    view.target_points = cloud_tgt.size();
    describeModel(view, cloud_tgt, model_copy);
    // The last result's storage is reused (a registration calls this once per iteration with
    // about as many pairs); a concurrent estimate on the same object gets fresh storage.
    kdereg::Result result;
    {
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
      estimatePairs(view, params_, result);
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
    fail(std::string("[") + name_ + "::estimateRigidTransformation" + overload + "] " + e.what(),
         transformation_matrix, degenerate);
  }
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>::fail(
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
void TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>::estimateRigidTransformation(
    const pcl::PointCloud<PointSource>& cloud_src, const pcl::PointCloud<PointTarget>& cloud_tgt,
    Matrix4& transformation_matrix) const {
  kdereg::PairView view;
  view.size = cloud_src.size();
  run(detail_kde::cloudSizesError(cloud_src.size(), cloud_tgt.size()), view, cloud_src, cloud_tgt,
      transformation_matrix, "(clouds)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>::estimateRigidTransformation(
    const pcl::PointCloud<PointSource>& cloud_src, const pcl::Indices& indices_src,
    const pcl::PointCloud<PointTarget>& cloud_tgt, Matrix4& transformation_matrix) const {
  kdereg::PairView view;
  view.size = indices_src.size();
  view.source_index = indices_src.data();
  run(detail_kde::indicesError(indices_src, cloud_src.size(), cloud_tgt.size()), view, cloud_src,
      cloud_tgt, transformation_matrix, "(indices)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>::estimateRigidTransformation(
    const pcl::PointCloud<PointSource>& cloud_src, const pcl::Indices& indices_src,
    const pcl::PointCloud<PointTarget>& cloud_tgt, const pcl::Indices& indices_tgt,
    Matrix4& transformation_matrix) const {
  kdereg::PairView view;
  view.size = indices_src.size();
  view.source_index = indices_src.data();
  view.target_index = indices_tgt.data();
  run(detail_kde::indexPairsError(indices_src, indices_tgt, cloud_src.size(), cloud_tgt.size()),
      view, cloud_src, cloud_tgt, transformation_matrix, "(two indices)");
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>::estimateRigidTransformation(
    const pcl::PointCloud<PointSource>& cloud_src, const pcl::PointCloud<PointTarget>& cloud_tgt,
    const pcl::Correspondences& correspondences, Matrix4& transformation_matrix) const {
  // Indices and weights read in place: the fields sit at a fixed stride in the vector.
  static_assert(sizeof(pcl::Correspondence) % sizeof(std::int32_t) == 0 &&
                    sizeof(pcl::Correspondence) % sizeof(float) == 0,
                "pcl::Correspondence must be a whole number of 4-byte words");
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
  run(detail_kde::correspondencesError(correspondences, cloud_src.size(), cloud_tgt.size()), view,
      cloud_src, cloud_tgt, transformation_matrix, "(correspondences)", true);
}

}  // namespace registration
}  // namespace pcl

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file impl/transformation_estimation_point_to_plane_kde.hpp
/// \brief Template bodies of TransformationEstimationPointToPlaneKDE; included by the instantiation
/// unit, or by user code under PCL_NO_PRECOMPILE for custom point types.

#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>

#include <cstddef>
#include <vector>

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

}  // namespace detail_kde

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::describeModel(
    kdereg::PairView& view, const pcl::PointCloud<PointTarget>& cloud_tgt,
    std::vector<float>& copy) const {
  const float* normals = nullptr;
  std::ptrdiff_t normal_stride = 4;
  detail_kde::normalLayout(cloud_tgt, copy, normals, normal_stride);
  view.target_normals = normals;
  view.target_normal_stride = normal_stride;
}

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>::estimatePairs(
    const kdereg::PairView& view, const kdereg::Params& params, kdereg::Result& result) const {
  kdereg::estimatePointToPlane(view, params, result);
}

}  // namespace registration
}  // namespace pcl

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file kde_point_types.h
/// \brief The point types kdereg::pcl precompiles, and how the plugin reads their x, y, z in place.

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <cstddef>
#include <vector>

/// The point types kdereg::pcl precompiles, each as both source and target: M(type) per type.
#define KDEREG_PCL_POINT_TYPES(M)                                                            \
  M(pcl::PointXYZ) M(pcl::PointXYZI) M(pcl::PointXYZRGB) M(pcl::PointXYZRGBA) M(pcl::PointNormal) \
  M(pcl::PointXYZINormal) M(pcl::PointXYZRGBNormal)

namespace pcl {
namespace registration {
namespace detail_kde {

/// x, y, z of a cloud's points as (first coordinate, stride in floats), read in place when they
/// are three consecutive floats at a fixed stride (every PCL point type with PCL_ADD_POINT4D), else
/// copied once into 4-float rows of `copy`.
template <typename PointT>
void xyzLayout(const pcl::PointCloud<PointT>& cloud, std::vector<float>& copy, const float*& base,
               std::ptrdiff_t& stride) {
  stride = static_cast<std::ptrdiff_t>(sizeof(PointT) / sizeof(float));
  base = cloud.empty() ? nullptr : &cloud[0].x;
  if (sizeof(PointT) % sizeof(float) == 0 && stride >= 3 &&
      (cloud.empty() || (&cloud[0].y == base + 1 && &cloud[0].z == base + 2))) {
    return;
  }
  copy.resize(4 * cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    copy[4 * i] = cloud[i].x, copy[4 * i + 1] = cloud[i].y, copy[4 * i + 2] = cloud[i].z;
  }
  base = copy.data();
  stride = 4;
}

}  // namespace detail_kde
}  // namespace registration
}  // namespace pcl

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file kde_point_types.h
/// \brief The point types kdereg::pcl precompiles, how the plugin reads their x, y, z in place, and
/// the index checks the estimators' shared base makes before reading pairs through indices.

#include <pcl/correspondence.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/types.h>

#include <cstddef>
#include <sstream>
#include <string>
#include <vector>

/// The point types kdereg::pcl precompiles, each as both source and target: M(type) per type.
#define KDEREG_PCL_POINT_TYPES(M)                                                            \
  M(pcl::PointXYZ) M(pcl::PointXYZI) M(pcl::PointXYZRGB) M(pcl::PointXYZRGBA) M(pcl::PointNormal) \
  M(pcl::PointXYZINormal) M(pcl::PointXYZRGBNormal)

/// The (source, target) point-type pairs kdereg::pcl precompiles the point-to-plane estimator for:
/// M(source, target) per pair. The target needs normal_x, normal_y, normal_z.
#define KDEREG_PCL_NORMAL_POINT_PAIRS(M)                                                    \
  M(pcl::PointNormal, pcl::PointNormal) M(pcl::PointXYZRGBNormal, pcl::PointXYZRGBNormal)     \
  M(pcl::PointXYZINormal, pcl::PointXYZINormal) KDEREG_PCL_MIXED_NORMAL_POINT_PAIRS(M)

/// The pairs of KDEREG_PCL_NORMAL_POINT_PAIRS whose source and target types differ; the others are
/// (T, T) pairs of KDEREG_PCL_POINT_TYPES. The estimators' shared base is precompiled for both
/// lists, each pair once.
#define KDEREG_PCL_MIXED_NORMAL_POINT_PAIRS(M) M(pcl::PointXYZ, pcl::PointNormal)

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

/// The first index of `indices` outside [0, points), or -1.
inline std::ptrdiff_t firstOutside(const pcl::Indices& indices, std::size_t points) {
  for (std::size_t i = 0; i < indices.size(); ++i) {
    if (indices[i] < 0 || static_cast<std::size_t>(indices[i]) >= points) {
      return static_cast<std::ptrdiff_t>(i);
    }
  }
  return -1;
}

/// What is wrong with two clouds paired point by point, or "".
inline std::string cloudSizesError(std::size_t source_points, std::size_t target_points) {
  if (source_points == target_points) return "";
  std::ostringstream msg;
  msg << "source has " << source_points << " points, target " << target_points
      << "; clouds paired by index must have equal sizes";
  return msg.str();
}

/// What is wrong with source indices paired with the target cloud in order, or "".
inline std::string indicesError(const pcl::Indices& indices_src, std::size_t source_points,
                                std::size_t target_points) {
  std::ostringstream msg;
  const std::ptrdiff_t bad = firstOutside(indices_src, source_points);
  if (indices_src.size() != target_points) {
    msg << indices_src.size() << " source indices but " << target_points
        << " target points; they must be equal";
  } else if (bad >= 0) {
    msg << "source index " << indices_src[static_cast<std::size_t>(bad)] << " at position " << bad
        << " is outside the cloud of " << source_points << " points";
  }
  return msg.str();
}

/// What is wrong with source and target indices paired position by position, or "".
inline std::string indexPairsError(const pcl::Indices& indices_src, const pcl::Indices& indices_tgt,
                                   std::size_t source_points, std::size_t target_points) {
  std::ostringstream msg;
  if (indices_src.size() != indices_tgt.size()) {
    msg << indices_src.size() << " source indices but " << indices_tgt.size()
        << " target indices; they must be equal";
    return msg.str();
  }
  for (std::size_t i = 0; i < indices_src.size(); ++i) {
    const bool bad_src =
        indices_src[i] < 0 || static_cast<std::size_t>(indices_src[i]) >= source_points;
    const bool bad_tgt =
        indices_tgt[i] < 0 || static_cast<std::size_t>(indices_tgt[i]) >= target_points;
    if (bad_src || bad_tgt) {
      msg << "index pair " << i << " (" << indices_src[i] << ", " << indices_tgt[i]
          << ") is outside the clouds of " << source_points << " and " << target_points
          << " points";
      break;
    }
  }
  return msg.str();
}

/// What is wrong with correspondences into the two clouds (the first outside them), or "".
inline std::string correspondencesError(const pcl::Correspondences& correspondences,
                                        std::size_t source_points, std::size_t target_points) {
  std::ostringstream msg;
  for (std::size_t i = 0; i < correspondences.size(); ++i) {
    const auto& c = correspondences[i];
    if (c.index_query < 0 || static_cast<std::size_t>(c.index_query) >= source_points ||
        c.index_match < 0 || static_cast<std::size_t>(c.index_match) >= target_points) {
      msg << "correspondence " << i << " (" << c.index_query << " -> " << c.index_match
          << ") is outside the clouds of " << source_points << " and " << target_points
          << " points";
      break;
    }
  }
  return msg.str();
}

}  // namespace detail_kde
}  // namespace registration
}  // namespace pcl

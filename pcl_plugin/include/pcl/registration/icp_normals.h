// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file icp_normals.h
/// \brief Normals for point-to-plane ICP (pcl::IterativeClosestPointWithNormals) from the points
/// alone, as kdereg_icp and the ICP basin study compute them.

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

namespace pcl {
namespace registration {

/// \brief Which neighbours pcl::NormalEstimation fits each point's plane to.
struct NormalSearch {
  /// The k nearest neighbours, the point itself among them (used when radius is 0). ≥ 3.
  int k = 20;
  /// > 0: every neighbour within this distance (cloud units) instead of the k nearest.
  double radius = 0.0;
};

/// \brief `cloud` with the normals (and curvature) pcl::NormalEstimation fits by PCA to each
/// point's neighbours, oriented towards PCL's default viewpoint, the origin. A point with fewer
/// than 3 neighbours gets a NaN normal (PCL's convention); the caller decides what to do with it.
/// \throws std::invalid_argument for k < 3 with radius 0, or a negative or non-finite radius
pcl::PointCloud<pcl::PointNormal>::Ptr estimateNormalsForIcp(
    const pcl::PointCloud<pcl::PointXYZ>& cloud, const NormalSearch& search = NormalSearch{});

}  // namespace registration
}  // namespace pcl

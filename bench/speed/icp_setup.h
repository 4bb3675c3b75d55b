// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The ICP set-up of the speed suite, shared by speed_bench (end-to-end timings) and icp_replay
// (per-call replay): target = PCL's cturtle.pcd, source = the same cloud moved by kIcpMove, exactly
// kIcpIterations iterations (no epsilon stop), max correspondence distance 0.1 m.
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>

#include <Eigen/Geometry>
#include <cmath>

namespace kdereg_bench {

constexpr int kIcpIterations = 10;

// 3° about a fixed axis and 3 cm.
inline Eigen::Affine3f icpMove() {
  return Eigen::Translation3f(0.03f, -0.02f, 0.01f) *
         Eigen::AngleAxisf(3.0f * float(M_PI) / 180.0f,
                           Eigen::Vector3f(0.2f, 1.0f, 0.1f).normalized());
}

// Target and settings (the target's k-d tree is built here, outside any timing).
inline void configureIcp(pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ>& icp,
                         const pcl::PointCloud<pcl::PointXYZ>::Ptr& target) {
  icp.setInputTarget(target);
  icp.setMaximumIterations(kIcpIterations);
  icp.setTransformationEpsilon(0.0);
  icp.setEuclideanFitnessEpsilon(-1.0);
  icp.setMaxCorrespondenceDistance(0.1);
  icp.getConvergeCriteria()->setAbsoluteMSE(-1.0);
}

}  // namespace kdereg_bench

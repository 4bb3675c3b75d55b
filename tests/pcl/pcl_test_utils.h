// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Helpers shared by the PCL test files: the bundled clouds and 4×4 → Isometry3d.
#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>

#include <Eigen/Geometry>
#include <string>

namespace kdereg::test {

/// Loads data/pcl/<name> as PointT; a missing or unreadable file fails the calling test.
template <typename PointT>
typename pcl::PointCloud<PointT>::Ptr loadTestCloud(const std::string& name) {
  typename pcl::PointCloud<PointT>::Ptr cloud(new pcl::PointCloud<PointT>);
  const std::string path = std::string(KDEREG_TEST_DATA_DIR) + "/pcl/" + name;
  if (pcl::io::loadPCDFile(path, *cloud) != 0) ADD_FAILURE() << "cannot load " << path;
  return cloud;
}

template <typename Scalar>
Eigen::Isometry3d toIsometry(const Eigen::Matrix<Scalar, 4, 4>& m) {
  Eigen::Isometry3d t;
  t.matrix() = m.template cast<double>();
  return t;
}

}  // namespace kdereg::test

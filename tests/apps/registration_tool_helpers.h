// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What the registration tools' test files share: the tools and data, stdout's matrix, the JSON
// report, a seeded perturbation and the pose error.
#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Geometry>
#include <cmath>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "apps/tool_runner.h"
#include "kdereg/rigid_fit.h"
#include "test_utils.h"

namespace kdereg::test::registration {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;

inline const std::string kIcp = KDEREG_ICP_EXE;
inline const std::string kEstimate = KDEREG_ESTIMATE_EXE;
inline const std::string kData = std::string(KDEREG_TEST_DATA_DIR) + "/pcl/";
inline const std::string kBun0 = kData + "bun0.pcd";
inline const std::string kBun4 = kData + "bun4.pcd";

// The last four lines of stdout as a 4×4.
inline Eigen::Matrix4d lastMatrix(const std::string& out) {
  std::vector<std::string> lines;
  std::istringstream in(out);
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  Eigen::Matrix4d m = Eigen::Matrix4d::Constant(std::nan(""));
  if (lines.size() < 4) {
    ADD_FAILURE() << "stdout has fewer than 4 lines:\n" << out;
    return m;
  }
  for (int r = 0; r < 4; ++r) {
    std::istringstream row(lines[lines.size() - 4 + static_cast<std::size_t>(r)]);
    for (int c = 0; c < 4; ++c) row >> m(r, c);
    EXPECT_FALSE(row.fail()) << "row " << r << " of:\n" << out;
  }
  return m;
}

inline Eigen::Isometry3d isometry(const Eigen::Matrix4d& m) {
  Eigen::Isometry3d t;
  t.matrix() = m;
  return t;
}

inline Cloud::Ptr loadXyz(const std::string& path) {
  auto c = pcl::make_shared<Cloud>();
  EXPECT_EQ(pcl::io::loadPCDFile(path, *c), 0) << path;
  return c;
}

inline nlohmann::json loadJson(const std::string& path) {
  return nlohmann::json::parse(readWholeFile(path));
}

// Known perturbation: ~3° about a random axis and 1% of the diagonal, seeded.
inline Eigen::Isometry3d perturbation(std::mt19937& rng, double diagonal) {
  std::normal_distribution<double> g(0.0, 1.0);
  const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(3.0 * M_PI / 180.0, axis).toRotationMatrix();
  t.translation() = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized() * 0.01 * diagonal;
  return t;
}

// Rotation error in degrees plus translation error in percent of the diagonal.
inline double poseError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double diagonal) {
  return rotationAngle(a, b) * 180.0 / M_PI + test::translationError(a, b) / diagonal * 100.0;
}

}  // namespace kdereg::test::registration

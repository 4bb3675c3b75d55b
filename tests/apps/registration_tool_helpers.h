// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What the registration tools' test files share: the tools and data, stdout's matrix, the JSON
// report, a seeded perturbation and the pose error.
#include <gtest/gtest.h>
#include <pcl/common/common.h>
#include <pcl/common/transforms.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <numeric>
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

// The fixture of the RegistrationTools tests, one class for all their files.
class RegistrationTools : public ToolTest {};

// bun0 moved by a known perturbation with noise of 0.1 % of the diagonal, then `fraction` of the
// targets replaced by points uniform in the moved cloud's bounding box.
inline Cloud uniformOutlierTarget(const Cloud& bun0, const Eigen::Isometry3d& truth, double fraction,
                                  double diagonal, std::mt19937& rng) {
  Cloud target;
  pcl::transformPointCloud(bun0, target, truth.matrix().cast<float>());
  std::normal_distribution<float> g(0.f, static_cast<float>(0.001 * diagonal));
  for (auto& p : target) p.getVector3fMap() += Eigen::Vector3f(g(rng), g(rng), g(rng));
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(target, lo, hi);
  std::vector<std::size_t> idx(target.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::shuffle(idx.begin(), idx.end(), rng);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  const auto outliers = static_cast<std::size_t>(fraction * static_cast<double>(target.size()));
  for (std::size_t k = 0; k < outliers; ++k) {
    target[idx[k]].getVector3fMap() =
        lo.head<3>() + Eigen::Vector3f(u(rng), u(rng), u(rng)).cwiseProduct((hi - lo).head<3>());
  }
  return target;
}

}  // namespace kdereg::test::registration

// SPDX-License-Identifier: BSD-3-Clause
// Runs the built kdereg_estimate: the adaptive final loss in its report, a known move of bun0 by
// index and from a correspondence file, 30 % outlier pairs, 85 % uniform outliers.
#include <pcl/common/common.h>
#include <pcl/common/transforms.h>
#include <pcl/io/pcd_io.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "apps/registration_tool_helpers.h"
#include "apps/tool_runner.h"
#include "test_utils.h"

namespace kdereg {
namespace {

using test::ToolRun;
using namespace test::registration;

// kdereg_estimate reports the final loss; --adaptive-loss off keeps least squares on the accepted
// pairs. Heavy-tailed (Student-t3) noise on a moved bun0 makes the adaptive loss leave least squares.
TEST_F(RegistrationTools, EstimateReportsTheAdaptiveFinalLoss) {
  std::mt19937 rng(11);
  const Eigen::Isometry3d truth = test::randomTransform(rng, 0.5);
  Cloud bun0, moved;
  ASSERT_EQ(pcl::io::loadPCDFile(kBun0, bun0), 0);
  pcl::transformPointCloud(bun0, moved, truth.matrix().cast<float>());
  std::student_t_distribution<float> t3(3.0f);
  for (auto& p : moved) {
    p.x += 2e-4f * t3(rng);
    p.y += 2e-4f * t3(rng);
    p.z += 2e-4f * t3(rng);
  }
  ASSERT_EQ(pcl::io::savePCDFileBinary(path("moved.pcd"), moved), 0);
  const ToolRun on = run(kEstimate, kBun0 + " " + path("moved.pcd") + " --json " + path("on.json"));
  ASSERT_EQ(on.code, 0) << on.err;
  const nlohmann::json jon = loadJson(path("on.json"));
  EXPECT_EQ(jon.at("estimator").at("adaptive_loss"), true);
  EXPECT_NE(jon.at("final_loss"), "least_squares");
  EXPECT_GT(jon.at("final_loss_constant").get<double>(), 1.0);
  EXPECT_GT(jon.at("accepted_pairs").get<std::size_t>(), 300u);
  const ToolRun off = run(kEstimate, kBun0 + " " + path("moved.pcd") + " --adaptive-loss off --json " +
                                         path("off.json"));
  ASSERT_EQ(off.code, 0) << off.err;
  const nlohmann::json joff = loadJson(path("off.json"));
  EXPECT_EQ(joff.at("estimator").at("adaptive_loss"), false);
  EXPECT_EQ(joff.at("final_loss"), "least_squares");
  EXPECT_EQ(joff.at("final_loss_constant").get<double>(), 0.0);
}

TEST_F(RegistrationTools, EstimateRecoversAKnownMoveOfBun0ByIndexAndFromACorrespondenceFile) {
  std::mt19937 rng(7);
  const Eigen::Isometry3d truth = test::randomTransform(rng, 0.5);
  pcl::PointCloud<pcl::PointNormal> bun0, moved;
  ASSERT_EQ(pcl::io::loadPCDFile(kBun0, bun0), 0);
  pcl::transformPointCloudWithNormals(bun0, moved, truth.matrix().cast<float>());
  ASSERT_EQ(pcl::io::savePCDFileBinary(path("moved.pcd"), moved), 0);

  const ToolRun by_index = run(kEstimate, kBun0 + " " + path("moved.pcd") + " --estimator svd");
  ASSERT_EQ(by_index.code, 0) << by_index.err;
  EXPECT_TRUE(test::posesNear(isometry(lastMatrix(by_index.out)), truth, 1e-5, 1e-5));

  // The target in shuffled order, paired through a file with a header line and a comment.
  std::vector<std::size_t> order(moved.size());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  pcl::PointCloud<pcl::PointNormal> shuffled;
  std::string pairs = "src tgt\n# shuffled\n";
  for (std::size_t k = 0; k < order.size(); ++k) {
    shuffled.push_back(moved[order[k]]);
    pairs += std::to_string(order[k]) + " " + std::to_string(k) + "\n";
  }
  ASSERT_EQ(pcl::io::savePCDFileASCII(path("shuffled.pcd"), shuffled), 0);
  write("pairs.txt", pairs);
  const ToolRun from_file = run(kEstimate, kBun0 + " " + path("shuffled.pcd") + " -c " +
                                               path("pairs.txt") + " --json " + path("e.json"));
  ASSERT_EQ(from_file.code, 0) << from_file.err;
  EXPECT_TRUE(test::posesNear(isometry(lastMatrix(from_file.out)), truth, 1e-5, 1e-5));
  const nlohmann::json j = loadJson(path("e.json"));
  ASSERT_EQ(j.at("pairs").size(), order.size());
  EXPECT_EQ(j["pairs"][5]["source_index"].get<std::size_t>(), order[5]);
  EXPECT_EQ(j["pairs"][5]["target_index"].get<std::size_t>(), 5u);
  EXPECT_LT(j["pairs"][5]["residual"].get<double>(), 1e-5);
  EXPECT_GT(j["pairs"][5]["weight"].get<double>(), 0.0);
}

// The same with known pairs: 30% of bun0's pairs get a gross error of 20% of the diagonal.
TEST_F(RegistrationTools, EstimateWithKdeRecoversAPerturbationWith30PercentOutlierPairs) {
  const Cloud::Ptr bun0 = loadXyz(kBun0);
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(*bun0, lo, hi);
  const double diagonal = (hi - lo).head<3>().norm();
  std::mt19937 rng(11);
  const Eigen::Isometry3d truth = perturbation(rng, diagonal);
  Cloud target;
  pcl::transformPointCloud(*bun0, target, truth.matrix().cast<float>());
  std::normal_distribution<float> g(0.f, 1.f);
  std::vector<std::size_t> idx(target.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::shuffle(idx.begin(), idx.end(), rng);
  std::vector<bool> is_outlier(target.size(), false);
  for (std::size_t k = 0; k < target.size() * 3 / 10; ++k) {
    const Eigen::Vector3f dir = Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
    target[idx[k]].getVector3fMap() += static_cast<float>(0.2 * diagonal) * dir;
    is_outlier[idx[k]] = true;
  }
  ASSERT_EQ(pcl::io::savePCDFileBinary(path("target.pcd"), target), 0);
  const ToolRun kde =
      run(kEstimate, kBun0 + " " + path("target.pcd") + " --json " + path("kde.json"));
  const ToolRun svd = run(kEstimate, kBun0 + " " + path("target.pcd") + " --estimator svd");
  ASSERT_EQ(kde.code, 0) << kde.err;
  ASSERT_EQ(svd.code, 0) << svd.err;
  const double e_kde = poseError(isometry(lastMatrix(kde.out)), truth, diagonal);
  const double e_svd = poseError(isometry(lastMatrix(svd.out)), truth, diagonal);
  std::printf("[ measured ] kdereg_estimate, 30%% outlier pairs: error (deg + %% of diagonal) "
              "KDE %.4g, SVD %.4g\n", e_kde, e_svd);
  EXPECT_LT(e_kde, 0.1 * e_svd);

  // The JSON's per-pair weights single out the outliers.
  const nlohmann::json j = loadJson(path("kde.json"));
  ASSERT_EQ(j.at("pairs").size(), target.size());
  double w_in = 0.0, w_out = 0.0;
  std::size_t n_in = 0, n_out = 0;
  for (const auto& p : j.at("pairs")) {
    const bool out = is_outlier[p.at("source_index").get<std::size_t>()];
    (out ? w_out : w_in) += p.at("weight").get<double>();
    ++(out ? n_out : n_in);
    EXPECT_GE(p.at("residual").get<double>(), 0.0);
  }
  EXPECT_LT(w_out / static_cast<double>(n_out), 0.1 * w_in / static_cast<double>(n_in));
}

// 85 % of the pairs uniform outliers: past the default's breakdown point (its consensus start stops
// sampling early and sometimes misses the inliers; docs/ACCURACY.md), within high-breakdown's.
TEST_F(RegistrationTools, EstimateHighBreakdownPresetRecoversATransformWith85PercentUniformOutliers) {
  // 150 pairs (every other point of bun0), as at n = 150 in the accuracy sweep: 22 inliers.
  const Cloud::Ptr bun0 = loadXyz(kBun0);
  Cloud source;
  for (std::size_t i = 0; i < bun0->size() && source.size() < 150; i += 2) source.push_back((*bun0)[i]);
  const std::string source_path = path("source.pcd");
  ASSERT_EQ(pcl::io::savePCDFileBinary(source_path, source), 0);
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(source, lo, hi);
  const double diagonal = (hi - lo).head<3>().norm();
  int default_broke = 0;
  for (unsigned seed = 0; seed < 12; ++seed) {
    std::mt19937 rng(100 + seed);
    const Eigen::Isometry3d truth = perturbation(rng, diagonal);
    const Cloud target = uniformOutlierTarget(source, truth, 0.85, diagonal, rng);
    const std::string target_path = path("target" + std::to_string(seed) + ".pcd");
    ASSERT_EQ(pcl::io::savePCDFileBinary(target_path, target), 0);
    const ToolRun high = run(kEstimate, source_path + " " + target_path +
                                            " --preset high-breakdown --json " + path("high.json"));
    const ToolRun def = run(kEstimate, source_path + " " + target_path);
    ASSERT_EQ(high.code, 0) << high.err;
    ASSERT_EQ(def.code, 0) << def.err;
    const double e_high = poseError(isometry(lastMatrix(high.out)), truth, diagonal);
    const double e_default = poseError(isometry(lastMatrix(def.out)), truth, diagonal);
    std::printf("[ measured ] kdereg_estimate, 85%% uniform outliers, seed %u: error (deg + %% of "
                "diagonal) high-breakdown %.4g, default %.4g\n", seed, e_high, e_default);
    EXPECT_LT(e_high, 0.5) << "seed " << seed;
    default_broke += e_default > 5.0;
    const nlohmann::json j = loadJson(path("high.json"));
    EXPECT_EQ(j.at("estimator").at("preset"), "high-breakdown");
    EXPECT_EQ(j.at("estimator").at("consensus_min_samples"), 10000);
  }
  // Measured: the default breaks down (> 5) in 4 of the 12 draws, high-breakdown in none.
  EXPECT_GE(default_broke, 2);
}

}  // namespace
}  // namespace kdereg

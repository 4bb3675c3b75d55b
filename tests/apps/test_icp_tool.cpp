// SPDX-License-Identifier: BSD-3-Clause
// Runs the built kdereg_icp: against PCL's own ICP on the bunny scans (with voxel filter and
// rejectors), the KDE estimator's report and weights, the two-phase refinement, the estimator
// options, 30 % and 85 % outliers, an initial guess from a file.
#include <pcl/common/common.h>
#include <pcl/common/transforms.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/registration/correspondence_rejection_median_distance.h>
#include <pcl/registration/correspondence_rejection_one_to_one.h>
#include <pcl/registration/icp.h>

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

// PCL's own ICP with its SVD estimator: 50 iterations, epsilon 1e-8, max distance 0.05.
Eigen::Matrix4d pclIcp(const Cloud::Ptr& src, const Cloud::Ptr& tgt,
                       const std::vector<pcl::registration::CorrespondenceRejector::Ptr>& rejectors,
                       bool* converged = nullptr) {
  pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
  icp.setInputSource(src);
  icp.setInputTarget(tgt);
  icp.setMaximumIterations(50);
  icp.setTransformationEpsilon(1e-8);
  icp.setMaxCorrespondenceDistance(0.05);
  for (const auto& r : rejectors) icp.addCorrespondenceRejector(r);
  Cloud unused;
  icp.align(unused);
  if (converged != nullptr) *converged = icp.hasConverged();
  return icp.getFinalTransformation().cast<double>();
}

// --------------------------------------------------------------------------- bunny scans

TEST_F(RegistrationTools, IcpWithSvdMatchesPclsOwnIcpOnTheBunnyScans) {
  const Cloud::Ptr src = loadXyz(kBun0);
  const Cloud::Ptr tgt = loadXyz(kBun4);
  bool converged = false;
  const Eigen::Matrix4d pcl_result = pclIcp(src, tgt, {}, &converged);
  ASSERT_TRUE(converged);

  const ToolRun r = run(kIcp, kBun0 + " " + kBun4 +
                                  " --estimator svd --max-iterations 50 --transformation-epsilon "
                                  "1e-8 --max-correspondence-distance 0.05 --output " +
                                  path("aligned.pcd") + " --json " + path("icp.json") +
                                  " --matrix " + path("m.txt"));
  ASSERT_EQ(r.code, 0) << r.err;
  const Eigen::Matrix4d tool = lastMatrix(r.out);
  const double diff = (tool - pcl_result).cwiseAbs().maxCoeff();
  std::printf("[ measured ] kdereg_icp --estimator svd vs pcl::IterativeClosestPoint: max |diff| %.3g\n",
              diff);
  EXPECT_LT(diff, 1e-3) << "tool:\n" << tool << "\nPCL:\n" << pcl_result;
  EXPECT_LT((lastMatrix(test::readWholeFile(path("m.txt"))) - tool).cwiseAbs().maxCoeff(), 1e-9);

  const nlohmann::json j = loadJson(path("icp.json"));
  EXPECT_TRUE(j.at("converged").get<bool>());
  EXPECT_EQ(j.at("estimator").at("name"), "svd");
  ASSERT_GE(j.at("iterations").get<int>(), 2);
  ASSERT_EQ(j.at("log").size(), j.at("iterations").get<std::size_t>());
  for (int rr = 0; rr < 4; ++rr) {
    for (int c = 0; c < 4; ++c) EXPECT_NEAR(j["transform"][rr][c].get<double>(), tool(rr, c), 1e-8);
  }
  for (const auto& e : j.at("log")) {
    EXPECT_GE(e.at("correspondences").get<int>(), 3);
    EXPECT_TRUE(e.at("bandwidth").is_null());
  }
  // The fitness of the last iteration is far below that of the first: ICP made progress.
  EXPECT_LT(j["log"].back()["fitness"].get<double>(), 0.5 * j["log"][0]["fitness"].get<double>());
  EXPECT_GT(j.at("fitness_score").get<double>(), 0.0);

  // The aligned cloud: bun0's fields in binary, each point and normal moved by the result.
  const std::string text = test::readWholeFile(path("aligned.pcd"));
  EXPECT_NE(text.find("FIELDS x y z normal_x normal_y normal_z curvature\n"), std::string::npos);
  EXPECT_NE(text.find("\nDATA binary\n"), std::string::npos);
  pcl::PointCloud<pcl::PointNormal> in, out;
  ASSERT_EQ(pcl::io::loadPCDFile(kBun0, in), 0);
  ASSERT_EQ(pcl::io::loadPCDFile(path("aligned.pcd"), out), 0);
  ASSERT_EQ(out.size(), in.size());
  const Eigen::Isometry3d t = isometry(tool);
  double worst_point = 0.0, worst_normal = 0.0;
  for (std::size_t i = 0; i < in.size(); ++i) {
    const Eigen::Vector3d p = t * in[i].getVector3fMap().cast<double>();
    const Eigen::Vector3d n = t.linear() * in[i].getNormalVector3fMap().cast<double>();
    worst_point = std::max(worst_point, (p - out[i].getVector3fMap().cast<double>()).norm());
    worst_normal = std::max(worst_normal, (n - out[i].getNormalVector3fMap().cast<double>()).norm());
    EXPECT_EQ(in[i].curvature, out[i].curvature);
  }
  EXPECT_LT(worst_point, 1e-6);
  EXPECT_LT(worst_normal, 1e-5);
}

// --voxel-leaf and --reject are PCL's VoxelGrid and rejectors: the same pipeline built here gives
// the same transform.
TEST_F(RegistrationTools, IcpVoxelAndRejectorsMatchTheSamePclPipeline) {
  const auto voxel = [](const Cloud::Ptr& in) {
    pcl::VoxelGrid<pcl::PointXYZ> grid;
    grid.setInputCloud(in);
    grid.setLeafSize(0.004f, 0.004f, 0.004f);
    auto out = pcl::make_shared<Cloud>();
    grid.filter(*out);
    return out;
  };
  const Cloud::Ptr src = voxel(loadXyz(kBun0));
  const Cloud::Ptr tgt = voxel(loadXyz(kBun4));
  ASSERT_LT(src->size(), 397u);
  auto median = pcl::make_shared<pcl::registration::CorrespondenceRejectorMedianDistance>();
  median->setMedianFactor(2.0);
  const Eigen::Matrix4d pcl_result = pclIcp(
      src, tgt, {pcl::make_shared<pcl::registration::CorrespondenceRejectorOneToOne>(), median});

  const ToolRun r = run(kIcp, kBun0 + " " + kBun4 +
                                  " --estimator svd --max-correspondence-distance 0.05 --voxel-leaf "
                                  "0.004 --reject one-to-one --reject median:2 --json " + path("j.json"));
  ASSERT_EQ(r.code, 0) << r.err;
  const Eigen::Matrix4d tool = lastMatrix(r.out);
  EXPECT_LT((tool - pcl_result).cwiseAbs().maxCoeff(), 1e-6) << "tool:\n" << tool << "\nPCL:\n"
                                                             << pcl_result;
  const nlohmann::json j = loadJson(path("j.json"));
  EXPECT_EQ(j["source"]["used"].get<std::size_t>(), src->size());
  EXPECT_EQ(j["target"]["used"].get<std::size_t>(), tgt->size());
  // The median rejector drops pairs: fewer correspondences than source points in every iteration.
  for (const auto& e : j.at("log")) EXPECT_LT(e.at("correspondences").get<std::size_t>(), src->size());
}

TEST_F(RegistrationTools, IcpWithKdeLogsTheBandwidthOfEveryIterationAndWritesWeights) {
  const ToolRun r = run(kIcp, kBun0 + " " + kBun4 + " --max-correspondence-distance 0.05 --json " +
                                  path("icp.json") + " --weights-pcd " + path("w.pcd") + " -v");
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json j = loadJson(path("icp.json"));
  EXPECT_EQ(j.at("estimator").at("name"), "kde");
  ASSERT_GE(j.at("log").size(), 2u);
  int robust_steps = 0;
  for (const auto& e : j.at("log")) {
    const std::string step = e.at("kde_step").get<std::string>();
    if (step != "robust") {
      // The least-squares probe's steps (docs/ICP.md): no density rounds.
      EXPECT_TRUE(step == "least_squares" || step == "return_to_kept") << e.dump();
      EXPECT_EQ(e.at("kde_rounds").get<int>(), 0) << e.dump();
      continue;
    }
    ++robust_steps;
    ASSERT_EQ(e.at("bandwidth").size(), 3u) << e.dump();
    for (const auto& h : e.at("bandwidth")) EXPECT_GT(h.get<double>(), 0.0);
    EXPECT_GE(e.at("kde_rounds").get<int>(), 1);
  }
  EXPECT_GE(robust_steps, 2);
  // Verbose progress: one line per iteration, with its time.
  std::size_t lines = 0;
  for (std::size_t at = r.err.find("iteration "); at != std::string::npos;
       at = r.err.find("iteration ", at + 1)) {
    ++lines;
  }
  EXPECT_EQ(lines, j.at("log").size()) << r.err;
  EXPECT_NE(r.err.find(" ms)"), std::string::npos);

  pcl::PCLPointCloud2 blob;
  ASSERT_EQ(pcl::io::loadPCDFile(path("w.pcd"), blob), 0);
  EXPECT_EQ(pcl::getFieldsList(blob), "x y z intensity");
  pcl::PointCloud<pcl::PointXYZI> w;
  pcl::fromPCLPointCloud2(blob, w);
  ASSERT_EQ(w.size(), 397u);
  float hi = 0.0f;
  for (const auto& p : w) {
    EXPECT_GE(p.intensity, 0.0f);
    EXPECT_LE(p.intensity, 1.0f);
    hi = std::max(hi, p.intensity);
  }
  EXPECT_FLOAT_EQ(hi, 1.0f);
}

// --two-phase (pcl::IterativeClosestPointKDE): the log marks each iteration's phase, the phases
// add up to the iterations, and the pose is the robust phase's (the plain run's) unless the
// refinement scored higher.
TEST_F(RegistrationTools, IcpTwoPhaseReportsBothPhasesAndKeepsTheHigherScoringPose) {
  const std::string common = kBun0 + " " + kBun4 + " --max-correspondence-distance 0.05";
  const ToolRun plain = run(kIcp, common);
  ASSERT_EQ(plain.code, 0) << plain.err;
  const ToolRun r = run(kIcp, common + " --two-phase -v --json " + path("two.json"));
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json j = loadJson(path("two.json"));
  const nlohmann::json& t = j.at("two_phase");
  const int robust = t.at("robust_iterations").get<int>();
  const int refinement = t.at("refinement_iterations").get<int>();
  EXPECT_GT(robust, 0);
  EXPECT_GT(refinement, 0);
  EXPECT_EQ(static_cast<std::size_t>(robust + refinement), j.at("log").size());
  EXPECT_EQ(j.at("iterations").get<int>(), robust + refinement);
  for (std::size_t i = 0; i < j.at("log").size(); ++i) {
    const nlohmann::json& e = j.at("log")[i];
    const bool in_refinement = static_cast<int>(i) >= robust;
    EXPECT_EQ(e.at("phase"), in_refinement ? "refinement" : "robust") << i;
    EXPECT_EQ(e.contains("kde_rounds"), !in_refinement) << i;
  }
  EXPECT_NE(r.err.find("(least-squares refinement)"), std::string::npos) << r.err;
  const double robust_score = t.at("robust_score").get<double>();
  const double refined_score = t.at("refined_score").get<double>();
  EXPECT_GT(t.at("score_scale").get<double>(), 0.0);
  std::printf("[ measured ] kdereg_icp --two-phase bun0 -> bun4: %d + %d iterations, scores %.4f / "
              "%.4f, kept %s\n", robust, refinement, robust_score, refined_score,
              t.at("kept").get<std::string>().c_str());
  if (t.at("kept") == "robust") {
    EXPECT_GE(robust_score, refined_score);
    EXPECT_TRUE(lastMatrix(r.out).isApprox(lastMatrix(plain.out), 1e-9)) << r.out << plain.out;
  } else {
    EXPECT_EQ(t.at("kept"), "refined");
    EXPECT_GT(refined_score, robust_score);
    EXPECT_FALSE(lastMatrix(r.out).isApprox(lastMatrix(plain.out), 1e-9));
  }
}

// The estimator options reach the estimator: with the acceptance refit (Params::icp()'s default)
// the final weights are the refit's 0/1 decisions; with --acceptance off they are density weights.
TEST_F(RegistrationTools, IcpEstimatorOptionsReachTheEstimatorAndTheReport) {
  const auto fractional = [&](const std::string& file) {
    pcl::PointCloud<pcl::PointXYZI> w;
    EXPECT_EQ(pcl::io::loadPCDFile(path(file), w), 0);
    std::size_t between = 0;
    for (const auto& p : w) between += (p.intensity > 1e-6f && p.intensity < 1.0f - 1e-6f) ? 1 : 0;
    return between;
  };
  const std::string common = kBun0 + " " + kBun4 + " --max-correspondence-distance 0.05";
  const ToolRun on = run(kIcp, common + " --json " + path("on.json") + " --weights-pcd " + path("on.pcd"));
  ASSERT_EQ(on.code, 0) << on.err;
  const nlohmann::json jon = loadJson(path("on.json")).at("estimator");
  EXPECT_EQ(jon.at("acceptance"), true);
  EXPECT_EQ(jon.at("consensus"), false);
  EXPECT_DOUBLE_EQ(jon.at("bandwidth_scale").get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(jon.at("acceptance_threshold").get<double>(), 3.5);
  EXPECT_EQ(jon.at("adaptive_loss"), false);  // Params::icp()
  EXPECT_EQ(fractional("on.pcd"), 0u);
  const ToolRun off = run(kIcp, common + " --acceptance off --bandwidth-scale 1 --density-evaluator exact"
                                         " --json " + path("off.json") + " --weights-pcd " + path("off.pcd"));
  ASSERT_EQ(off.code, 0) << off.err;
  const nlohmann::json joff = loadJson(path("off.json")).at("estimator");
  EXPECT_EQ(joff.at("acceptance"), false);
  EXPECT_DOUBLE_EQ(joff.at("bandwidth_scale").get<double>(), 1.0);
  EXPECT_EQ(joff.at("density_evaluator"), "exact");
  EXPECT_GT(fractional("off.pcd"), 100u);
}

// --------------------------------------------------------------------------- 30% outliers

// bun0 moved by a known perturbation, with 30% of its points replaced by outliers uniform in the
// bounding box grown by 20%. ICP starts from identity and must recover the perturbation.
TEST_F(RegistrationTools, IcpWithKdeRecoversAPerturbationWith30PercentOutliersBetterThanSvd) {
  const Cloud::Ptr bun0 = loadXyz(kBun0);
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(*bun0, lo, hi);
  const double diagonal = (hi - lo).head<3>().norm();
  const std::string settings = " --max-iterations 50 --transformation-epsilon 1e-8 "
                               "--max-correspondence-distance " + std::to_string(0.1 * diagonal);
  double sum_kde = 0.0, sum_svd = 0.0;
  for (unsigned seed = 0; seed < 3; ++seed) {
    std::mt19937 rng(seed);
    const Eigen::Isometry3d truth = perturbation(rng, diagonal);
    Cloud target;
    pcl::transformPointCloud(*bun0, target, truth.matrix().cast<float>());
    std::vector<std::size_t> idx(target.size());
    std::iota(idx.begin(), idx.end(), 0);
    std::shuffle(idx.begin(), idx.end(), rng);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    const Eigen::Vector3f span = 1.4f * (hi - lo).head<3>();
    const Eigen::Vector3f base = lo.head<3>() - 0.2f * (hi - lo).head<3>();
    const std::size_t outliers = target.size() * 3 / 10;
    for (std::size_t k = 0; k < outliers; ++k) {
      target[idx[k]].getVector3fMap() =
          truth.cast<float>() * (base + Eigen::Vector3f(u(rng), u(rng), u(rng)).cwiseProduct(span));
    }
    const std::string target_path = path("target" + std::to_string(seed) + ".pcd");
    ASSERT_EQ(pcl::io::savePCDFileBinary(target_path, target), 0);
    const ToolRun kde = run(kIcp, kBun0 + " " + target_path + settings + " --estimator kde");
    const ToolRun svd = run(kIcp, kBun0 + " " + target_path + settings + " --estimator svd");
    ASSERT_EQ(kde.code, 0) << kde.err;
    ASSERT_EQ(svd.code, 0) << svd.err;
    const double e_kde = poseError(isometry(lastMatrix(kde.out)), truth, diagonal);
    const double e_svd = poseError(isometry(lastMatrix(svd.out)), truth, diagonal);
    std::printf("[ measured ] kdereg_icp, 30%% outliers, seed %u: error (deg + %% of diagonal) "
                "KDE %.4g, SVD %.4g\n", seed, e_kde, e_svd);
    EXPECT_LT(e_kde, e_svd) << "seed " << seed;
    sum_kde += e_kde;
    sum_svd += e_svd;
  }
  EXPECT_LT(sum_kde, 0.5 * sum_svd);
}

TEST_F(RegistrationTools, InitialGuessFromAFileIsApplied) {
  // bun0 onto itself moved by a small rotation: the guess is the exact answer, so ICP stays put.
  std::mt19937 rng(5);
  const Eigen::Isometry3d truth = perturbation(rng, 0.2);
  pcl::PointCloud<pcl::PointXYZ> moved;
  pcl::transformPointCloud(*loadXyz(kBun0), moved, truth.matrix().cast<float>());
  ASSERT_EQ(pcl::io::savePCDFileBinary(path("moved.pcd"), moved), 0);
  std::ostringstream guess;
  guess.precision(17);
  guess << truth.matrix() << "\n";
  write("guess.txt", guess.str());
  const ToolRun r = run(kIcp, kBun0 + " " + path("moved.pcd") + " --estimator svd --initial-guess " +
                                  path("guess.txt"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(test::posesNear(isometry(lastMatrix(r.out)), truth, 1e-5, 1e-5));
  const ToolRun bad = run(kIcp, kBun0 + " " + kBun4 + " --initial-guess '1 0 0 0 0 1 0 0 0 0 2 0 0 0 0 1'");
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.err.find("not a rigid transform"), std::string::npos) << bad.err;
}

// ICP on bun0 against its moved copy with 85 % of the points replaced: the tool's default
// Params::icp() (no consensus start) is pulled off by 1.7-4.2 (deg + % of the diagonal) in every
// draw; high-breakdown's consensus start per ICP step finds the 15 % that still correspond.
TEST_F(RegistrationTools, IcpHighBreakdownPresetRecoversATransformWith85PercentUniformOutliers) {
  const Cloud::Ptr bun0 = loadXyz(kBun0);
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(*bun0, lo, hi);
  const double diagonal = (hi - lo).head<3>().norm();
  const std::string settings = " --max-iterations 50 --transformation-epsilon 1e-8 "
                               "--max-correspondence-distance " + std::to_string(0.1 * diagonal);
  for (unsigned seed = 0; seed < 4; ++seed) {
    std::mt19937 rng(200 + seed);
    const Eigen::Isometry3d truth = perturbation(rng, diagonal);
    const Cloud target = uniformOutlierTarget(*bun0, truth, 0.85, diagonal, rng);
    const std::string target_path = path("target" + std::to_string(seed) + ".pcd");
    ASSERT_EQ(pcl::io::savePCDFileBinary(target_path, target), 0);
    const ToolRun high = run(kIcp, kBun0 + " " + target_path + settings + " --preset high-breakdown");
    const ToolRun def = run(kIcp, kBun0 + " " + target_path + settings);
    ASSERT_EQ(high.code, 0) << high.err;
    ASSERT_EQ(def.code, 0) << def.err;
    const double e_high = poseError(isometry(lastMatrix(high.out)), truth, diagonal);
    const double e_default = poseError(isometry(lastMatrix(def.out)), truth, diagonal);
    std::printf("[ measured ] kdereg_icp, 85%% uniform outliers, seed %u: error (deg + %% of "
                "diagonal) high-breakdown %.4g, icp (default) %.4g\n", seed, e_high, e_default);
    EXPECT_LT(e_high, 0.5) << "seed " << seed;
    EXPECT_GT(e_default, 1.0) << "seed " << seed;  // Params::icp() has no consensus start
  }
}

}  // namespace
}  // namespace kdereg

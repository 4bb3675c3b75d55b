// SPDX-License-Identifier: BSD-3-Clause
// Runs the built kdereg_icp and kdereg_estimate on PCL's bunny scans, on a perturbed real cloud
// with 30% outliers, on other point types, and on every class of bad input the tools promise to
// reject (exit code, the one stderr line, no output file left, an existing one untouched).
#include <pcl/PCLPointCloud2.h>
#include <pcl/common/common.h>
#include <pcl/common/transforms.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/registration/correspondence_rejection_median_distance.h>
#include <pcl/registration/correspondence_rejection_one_to_one.h>
#include <pcl/registration/icp.h>

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "apps/registration_tool_helpers.h"
#include "apps/tool_runner.h"
#include "cloud_io.h"
#include "kdereg/errors.h"
#include "kdereg/version.h"
#include "test_utils.h"

namespace kdereg {
namespace {

using test::ToolRun;
using namespace test::registration;

const std::string kFuzz = std::string(KDEREG_SOURCE_DIR) + "/fuzz/";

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

class RegistrationTools : public test::ToolTest {};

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

// --------------------------------------------------------------------------- point types

// An organized XYZRGBA cloud with NaN holes: the holes are dropped and counted, the output keeps
// the organization, the colour field and the holes.
TEST_F(RegistrationTools, OrganizedColourCloudWithNaNsKeepsItsLayoutAndReportsTheDroppedPoints) {
  pcl::PointCloud<pcl::PointXYZRGBA> grid(20, 15);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-0.01f, 0.01f);
  std::size_t holes = 0;
  for (std::uint32_t r = 0; r < grid.height; ++r) {
    for (std::uint32_t c = 0; c < grid.width; ++c) {
      auto& p = grid.at(c, r);
      const float x = 0.01f * static_cast<float>(c), y = 0.01f * static_cast<float>(r);
      p.x = x;
      p.y = y;
      p.z = 0.02f * std::sin(20.0f * x) * std::cos(15.0f * y) + u(rng);
      p.r = static_cast<std::uint8_t>(c * 10);
      p.g = static_cast<std::uint8_t>(r * 10);
      p.b = 7;
      p.a = 255;
      if ((r * grid.width + c) % 13 == 0) {
        p.x = p.y = p.z = std::numeric_limits<float>::quiet_NaN();
        ++holes;
      }
    }
  }
  grid.is_dense = false;
  ASSERT_EQ(pcl::io::savePCDFileBinaryCompressed(path("grid.pcd"), grid), 0);
  const ToolRun r = run(kIcp, path("grid.pcd") + " " + path("grid.pcd") + " --output " +
                                  path("out.pcd") + " --json " + path("j.json"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.err.find("dropped " + std::to_string(holes) + " of 300 points"), std::string::npos)
      << r.err;
  EXPECT_TRUE(test::posesNear(isometry(lastMatrix(r.out)), Eigen::Isometry3d::Identity(), 1e-5, 1e-6));
  EXPECT_EQ(loadJson(path("j.json"))["source"]["nonfinite"].get<std::size_t>(), holes);
  pcl::PointCloud<pcl::PointXYZRGBA> out;
  ASSERT_EQ(pcl::io::loadPCDFile(path("out.pcd"), out), 0);
  EXPECT_NE(test::readWholeFile(path("out.pcd")).find("FIELDS x y z rgba\n"), std::string::npos);
  ASSERT_EQ(out.width, grid.width);
  ASSERT_EQ(out.height, grid.height);
  for (std::size_t i = 0; i < grid.size(); ++i) {
    EXPECT_EQ(std::isfinite(out[i].x), std::isfinite(grid[i].x)) << i;
    EXPECT_EQ(out[i].rgba, grid[i].rgba) << i;
  }
}

// Double-precision x y z (TYPE F, SIZE 8) load as well.
TEST_F(RegistrationTools, DoublePrecisionCoordinatesLoad) {
  std::string pcd = "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 6\n"
                    "HEIGHT 1\nPOINTS 6\nDATA ascii\n";
  const char* pts[] = {"0 0 0", "1 0 0", "0 1 0", "0 0 1", "1 1 0.5", "0.25 0.5 1"};
  std::string moved = pcd;
  for (const char* p : pts) {
    pcd += std::string(p) + "\n";
    std::istringstream s(p);
    double x, y, z;
    s >> x >> y >> z;
    moved += std::to_string(x + 100.0) + " " + std::to_string(y) + " " + std::to_string(z) + "\n";
  }
  write("a.pcd", pcd);
  write("b.pcd", moved);
  const ToolRun r = run(kEstimate, path("a.pcd") + " " + path("b.pcd"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_NEAR(lastMatrix(r.out)(0, 3), 100.0, 1e-9);
}

// --------------------------------------------------------------------------- faults
// A failed or killed run leaves an existing output file as it was and no temporary behind.
const std::string kCturtle = kData + "cturtle.pcd";

// A tmpfs of `size` mounted on a fresh directory; `ok()` is false where mounting is not permitted
// (not root, or no CAP_SYS_ADMIN in the container), and the test is then skipped.
class SmallFilesystem {
 public:
  SmallFilesystem(const std::string& dir, const std::string& size) : dir_(dir) {
    std::filesystem::create_directories(dir_);
    ok_ = std::system(("mount -t tmpfs -o size=" + size + " tmpfs '" + dir_ + "' 2>/dev/null").c_str()) == 0;
  }
  ~SmallFilesystem() {
    if (ok_) std::system(("umount '" + dir_ + "' 2>/dev/null").c_str());
  }
  bool ok() const { return ok_; }
  bool makeReadOnly() const {
    return std::system(("mount -o remount,ro '" + dir_ + "' 2>/dev/null").c_str()) == 0;
  }
  std::size_t entries() const {
    std::size_t n = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir_)) n += e.path().empty() ? 0 : 1;
    return n;
  }

 private:
  std::string dir_;
  bool ok_ = false;
};

TEST_F(RegistrationTools, DiskFullLeavesTheExistingOutputUntouched) {
  SmallFilesystem fs(path("small"), "64k");
  if (!fs.ok()) GTEST_SKIP() << "cannot mount a tmpfs here (needs root)";
  const std::string out = path("small") + "/moved.pcd";
  std::ofstream(out) << "previous result\n";
  // cturtle moved is ~2.7 MB of binary .pcd: it cannot fit in 64 KiB.
  const ToolRun r = run(kEstimate, kCturtle + " " + kCturtle + " --estimator svd --output " + out);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("moved.pcd"), std::string::npos) << r.err;
  EXPECT_EQ(r.errLines(), 1u) << r.err;
  EXPECT_EQ(test::readWholeFile(out), "previous result\n");
  EXPECT_EQ(fs.entries(), 1u) << "a temporary was left behind";
}

TEST_F(RegistrationTools, ReadOnlyFilesystemLeavesTheExistingOutputUntouched) {
  SmallFilesystem fs(path("ro"), "1m");
  if (!fs.ok()) GTEST_SKIP() << "cannot mount a tmpfs here (needs root)";
  const std::string out = path("ro") + "/m.txt";
  std::ofstream(out) << "previous result\n";
  ASSERT_TRUE(fs.makeReadOnly());
  const ToolRun r = run(kIcp, kBun0 + " " + kBun4 + " --matrix " + out);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("m.txt"), std::string::npos) << r.err;
  EXPECT_EQ(test::readWholeFile(out), "previous result\n");
  EXPECT_EQ(fs.entries(), 1u);
}

TEST_F(RegistrationTools, KilledMidRunLeavesTheExistingOutputUntouched) {
  // A long KDE ICP on the full cturtle scan from a 10° offset, killed after 0.5 s.
  const std::string out = path("m.txt");
  std::ofstream(out) << "previous result\n";
  write("guess.txt", "0.9848 -0.1736 0 0\n0.1736 0.9848 0 0\n0 0 1 0\n0 0 0 1\n");
  std::vector<std::string> args = {kIcp, kCturtle, kCturtle, "--initial-guess", path("guess.txt"),
                                   "--max-iterations", "200", "--transformation-epsilon", "0",
                                   "--matrix", out, "--json", path("r.json")};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  ASSERT_EQ(::posix_spawn(&pid, kIcp.c_str(), nullptr, nullptr, argv.data(), environ), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the run ended before it was killed; the test needs a longer one";
  EXPECT_EQ(test::readWholeFile(out), "previous result\n");
  EXPECT_FALSE(std::filesystem::exists(path("r.json")));
  EXPECT_EQ(fileCount(), 2u);  // m.txt and guess.txt: no temporaries
}

// Out of memory is a clear error, not an abort: 2e6 pairs with the address space capped at 300 MB
// (measured: it then fails while loading the clouds; 400 MB suffice since the estimator no longer
// copies the pairs, and at 340 MB libgomp cannot create its threads). Not under the sanitizers,
// which need terabytes of address space for their shadow memory.
TEST_F(RegistrationTools, OutOfMemoryIsAClearErrorAndWritesNothing) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "address-space limits do not work under the sanitizers";
#endif
  Cloud big;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  for (int i = 0; i < 2000000; ++i) big.push_back(pcl::PointXYZ(u(rng), u(rng), u(rng)));
  ASSERT_EQ(pcl::io::savePCDFileBinary(path("big.pcd"), big), 0);
  const std::string out = path("m.txt");
  std::ofstream(out) << "previous result\n";
  const std::string cmd = "ulimit -v 300000; '" + kEstimate + "' " + path("big.pcd") + " " +
                          path("big.pcd") + " --matrix " + out + " >'" + path(".stdout") + "' 2>'" +
                          path(".stderr") + "'";
  const int status = std::system(("bash -c \"" + cmd + "\"").c_str());
  const std::string err = test::readWholeFile(path(".stderr"));
  ASSERT_TRUE(WIFEXITED(status)) << "killed by a signal\n" << err;
  EXPECT_EQ(WEXITSTATUS(status), 1) << err;
  EXPECT_NE(err.find("out of memory"), std::string::npos) << err;
  EXPECT_EQ(test::readWholeFile(out), "previous result\n");
}

TEST_F(RegistrationTools, HelpListsTheOptionsWithTheirDefaults) {
  const ToolRun icp = run(kIcp, "--help");
  ASSERT_EQ(icp.code, 0);
  for (const char* o : {"--estimator arg (=kde)", "--max-iterations arg (=50)",
                        "--max-correspondence-distance arg (=0)", "--transformation-epsilon arg (=1e-08)",
                        "--euclidean-fitness-epsilon arg (=0)", "--initial-guess", "--voxel-leaf arg (=0)",
                        "--reject", "--output", "--matrix", "--json", "--weights-pcd",
                        "--kde-iterations arg (=3)", "--bandwidth arg (=0)", "--leave-one-out arg (=on)",
                        // kdereg::Params::icp()
                        "--bandwidth-scale arg (=2)", "--consensus arg (=off)", "--acceptance arg (=on)",
                        "--acceptance-threshold arg (=3.5)", "--density-evaluator arg (=auto)",
                        "--weight-cap arg (=0)", "--preset arg (=icp)", "--version"}) {
    EXPECT_NE(icp.out.find(o), std::string::npos) << o;
  }
  const ToolRun est = run(kEstimate, "--help");
  ASSERT_EQ(est.code, 0);
  // kdereg::Params{}
  for (const char* o : {"--correspondences", "--estimator arg (=kde)", "--json", "--weights-pcd",
                        "--bandwidth-scale arg (=1)", "--consensus arg (=on)",
                        "--acceptance-threshold arg (=6)", "--preset arg (=default)"}) {
    EXPECT_NE(est.out.find(o), std::string::npos) << o;
  }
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

// --------------------------------------------------------------------------- bad input

struct BadInput {
  const char* name;
  const char* tool;  // "icp" or "estimate"
  std::string args;  // {dir} is the scratch directory, {data} the bundled data
  const char* message;
  int code = 1;  // 2 for a usage error
};

void PrintTo(const BadInput& c, std::ostream* os) { *os << c.name; }

std::string expand(std::string s, const std::string& dir) {
  for (const auto& [key, value] : {std::pair<std::string, std::string>{"{dir}", dir},
                                   std::pair<std::string, std::string>{"{data}", kData}}) {
    for (std::size_t at = s.find(key); at != std::string::npos; at = s.find(key)) {
      s.replace(at, key.size(), value);
    }
  }
  return s;
}

class BadInputs : public test::ToolTest, public ::testing::WithParamInterface<BadInput> {
 protected:
  void SetUp() override {
    test::ToolTest::SetUp();
    write("garbage.pcd", "this is not\na point cloud\n");
    write("noxyz.pcd", "VERSION 0.7\nFIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                       "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n1 2 3\n4 5 6\n7 8 9\n");
    write("allnan.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                        "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\nnan nan nan\nnan 1 2\n3 nan 4\n");
    write("fewer.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                       "WIDTH 5\nHEIGHT 1\nPOINTS 5\nDATA ascii\n0 0 0\n1 0 0\nnan 0 0\n0 1 0\n"
                       "0 0 nan\n");
    // Found by fuzz_pcd: PCL reads a 2-byte F field, then writes it back as SIZE 0.
    write("half_float.pcd", "VERSION 0.7\nFIELDS x y z w\nSIZE 4 4 4 2\nTYPE F F F F\nCOUNT 1 1 1 1\n"
                            "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n0 0 0 1\n1 0 0 1\n0 1 0 1\n");
    write("ascii_short.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                             "WIDTH 5\nHEIGHT 1\nPOINTS 5\nDATA ascii\n0 0 0\n1 0 0\n");
    // A binary cloud cut short in its data.
    pcl::PointCloud<pcl::PointXYZ> bun4;
    pcl::io::loadPCDFile(kData + "bun4.pcd", bun4);
    pcl::io::savePCDFileBinary(path("bin.pcd"), bun4);
    const std::string bin = test::readWholeFile(path("bin.pcd"));
    write("truncated.pcd", bin.substr(0, bin.size() / 2));
    // Found by fuzz_pcd: a few hundred bytes announcing 1.3 GB made PCL allocate it.
    pcl::io::savePCDFileBinaryCompressed(path("packed.pcd"), bun4);
    std::string packed = test::readWholeFile(path("packed.pcd"));
    const std::size_t sizes_at = packed.find("DATA binary_compressed\n") + 23;
    const std::uint32_t huge = 0x50000000u;
    std::memcpy(&packed[sizes_at + 4], &huge, sizeof huge);
    write("packed_huge.pcd", packed);
    write("packed_short.pcd", packed.substr(0, sizes_at + 300));
    std::filesystem::remove(path("packed.pcd"));
    write("ascii_huge.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                            "WIDTH 100000000000\nHEIGHT 1\nPOINTS 100000000000\nDATA ascii\n0 0 0\n");
    // Found by fuzz_pcd: binary data whose first line PCL's header parser takes for a header line.
    write("data_like_header.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
                                  "COUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n"
                                  "WIDTH 9\n" + std::string(4, '\0'));
    // Found by fuzz_pcd: PCL's header parser stops at a blank line, reports success with no
    // fields, and PCDReader::read then crashes (SEGV).
    write("blank_line.pcd", "VERSION 0.7\r\n\r\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                            "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
    // Found by fuzz_pcd: a second FIELDS/SIZE block; PCL's reader resets the types to float32 at
    // the second FIELDS, so the cloud it reads differs from both blocks (and from its copy).
    write("repeated_fields.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 8 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                                 "WIDTH 1\nHEIGHT 1\nFIELDS x y z\nSIZE 8 8 4\nPOINTS 1\n"
                                 "DATA ascii\n1 2 3\n");
    write("type_before_size.pcd", "VERSION 0.7\nFIELDS x y z\nTYPE F F F\nSIZE 4 4 4\nCOUNT 1 1 1\n"
                                  "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
    // Found by fuzz_pcd: PCL splits TYPE at spaces only, so a form feed made a type '\f'.
    write("form_feed.pcd", "VERSION 0.7\nFIELDS x y z w\nSIZE 4 4 4 4\nTYPE F F F\fU\n"
                           "COUNT 1 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3 4\n");
    write("out_of_range.txt", "0 0\n1 1\n397 2\n");
    write("two_pairs.txt", "0 0\n1 1\n");
    write("nan_pairs.txt", "0 0\n1 1\n2 2\n4 4\n");
    write("fractional.txt", "0 0\n1.5 1\n2 2\n");
    write("existing.json", "old content\n");
  }
};

TEST_P(BadInputs, OneStderrLineNonZeroExitAndNoOutputFile) {
  const BadInput& c = GetParam();
  const std::size_t files_before = fileCount();
  const std::string exe = std::string(c.tool) == "icp" ? kIcp : kEstimate;
  const ToolRun r = run(exe, expand(c.args, dir_.string()) + " --output " + path("new.pcd") +
                                 " --json " + path("existing.json"));
  EXPECT_EQ(r.code, c.code) << r.err;
  EXPECT_EQ(r.errLines(), 1u) << r.err;
  EXPECT_NE(r.err.find(c.message), std::string::npos) << "stderr: " << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_EQ(fileCount(), files_before) << "an output or temporary file was left";
  EXPECT_EQ(test::readWholeFile(path("existing.json")), "old content\n");
}

const BadInput kBadInputs[] = {
    {"IcpMissingSource", "icp", "{dir}/missing.pcd {data}bun4.pcd", "missing.pcd: cannot open"},
    {"IcpMissingTarget", "icp", "{data}bun0.pcd {dir}/missing.pcd", "missing.pcd: cannot open"},
    {"IcpGarbage", "icp", "{dir}/garbage.pcd {data}bun4.pcd", "garbage.pcd:1: not a valid PCD header"},
    {"IcpTruncatedBinary", "icp", "{data}bun0.pcd {dir}/truncated.pcd", "truncated.pcd: corrupt PCD data"},
    {"IcpTruncatedAscii", "icp", "{dir}/ascii_short.pcd {data}bun4.pcd", "ascii_short.pcd: corrupt PCD data"},
    {"IcpHalfFloatField", "icp", "{dir}/half_float.pcd {data}bun4.pcd",
     "half_float.pcd:9: not a valid PCD header: field w has TYPE F with SIZE 2"},
    {"IcpCompressedSizeLie", "icp", "{dir}/packed_huge.pcd {data}bun4.pcd",
     "packed_huge.pcd: corrupt PCD data: the compressed block unpacks to 1342177280 bytes"},
    {"IcpCompressedShort", "icp", "{dir}/packed_short.pcd {data}bun4.pcd",
     "packed_short.pcd: corrupt PCD data: the compressed block announces"},
    {"IcpAsciiPointsLie", "icp", "{dir}/ascii_huge.pcd {data}bun4.pcd",
     "ascii_huge.pcd: corrupt PCD data: 100000000000 points of 3 values need at least"},
    {"IcpDataLikeHeader", "icp", "{dir}/data_like_header.pcd {data}bun4.pcd",
     "data_like_header.pcd: corrupt PCD data: the data after DATA begins like a WIDTH header line"},
    {"IcpBlankHeaderLine", "icp", "{dir}/blank_line.pcd {data}bun4.pcd",
     "blank_line.pcd:2: not a valid PCD header: a blank line before DATA"},
    {"IcpRepeatedHeaderLine", "icp", "{dir}/repeated_fields.pcd {data}bun4.pcd",
     "repeated_fields.pcd:8: not a valid PCD header: FIELDS out of order"},
    {"IcpHeaderLineOutOfOrder", "icp", "{dir}/type_before_size.pcd {data}bun4.pcd",
     "type_before_size.pcd:4: not a valid PCD header: SIZE out of order"},
    {"IcpControlCharacterInHeader", "icp", "{dir}/form_feed.pcd {data}bun4.pcd",
     "form_feed.pcd:4: not a valid PCD header: control character 12 in a header line"},
    {"IcpNoXyz", "icp", "{dir}/noxyz.pcd {data}bun4.pcd", "noxyz.pcd: no x y z fields (the file has: a b c)"},
    {"IcpEmptyAfterNaN", "icp", "{data}bun0.pcd {dir}/allnan.pcd", "allnan.pcd: no finite points"},
    {"IcpNoCorrespondences", "icp", "{data}bun0.pcd {data}bun4.pcd --max-correspondence-distance 1e-9",
     "fewer than 3 usable correspondences"},
    {"IcpUnwritableOutput", "icp", "{data}bun0.pcd {data}bun4.pcd --matrix {dir}/no/such/dir/m.txt",
     "cannot write to directory"},
    {"IcpBadOption", "icp", "{data}bun0.pcd {data}bun4.pcd --reject median:x", "median:x", 2},
    {"IcpTwoPhaseWithSvd", "icp", "{data}bun0.pcd {data}bun4.pcd --two-phase --estimator svd",
     "--two-phase needs a KDE estimator", 2},
    {"IcpBadBandwidthScale", "icp", "{data}bun0.pcd {data}bun4.pcd --bandwidth-scale 0",
     "--bandwidth-scale must be > 0", 2},
    {"IcpBadEvaluator", "icp", "{data}bun0.pcd {data}bun4.pcd --density-evaluator fast",
     "--density-evaluator must be auto, exact or binned", 2},
    {"IcpBadAcceptance", "icp", "{data}bun0.pcd {data}bun4.pcd --acceptance maybe", "acceptance", 2},
    {"EstimateBadThreshold", "estimate", "{data}bun0.pcd {data}bun0.pcd --acceptance-threshold -1",
     "--acceptance-threshold must be > 0", 2},
    {"EstimateMissing", "estimate", "{dir}/missing.pcd {data}bun0.pcd", "missing.pcd: cannot open"},
    {"EstimateGarbage", "estimate", "{data}bun0.pcd {dir}/garbage.pcd", "not a valid PCD header"},
    {"EstimateNoXyz", "estimate", "{dir}/noxyz.pcd {dir}/noxyz.pcd", "no x y z fields"},
    {"EstimateEmptyAfterNaN", "estimate", "{dir}/allnan.pcd {dir}/allnan.pcd", "no finite points"},
    {"EstimateIndexOutOfRange", "estimate", "{data}bun0.pcd {data}bun0.pcd -c {dir}/out_of_range.txt",
     "out_of_range.txt:3: source index 397 is outside"},
    {"EstimateFractionalIndex", "estimate", "{data}bun0.pcd {data}bun0.pcd -c {dir}/fractional.txt",
     "fractional.txt:2: source index 1.5 is not a non-negative integer"},
    {"EstimateMissingPairFile", "estimate", "{data}bun0.pcd {data}bun0.pcd -c {dir}/none.txt", "none.txt"},
    {"EstimateTwoPairs", "estimate", "{data}bun0.pcd {data}bun0.pcd -c {dir}/two_pairs.txt",
     "only 2 usable pairs (2 given"},
    {"EstimateNaNPairs", "estimate", "{dir}/fewer.pcd {dir}/fewer.pcd -c {dir}/nan_pairs.txt",
     "only 2 usable pairs (4 given, 2 with a NaN or infinite point)"},
    {"EstimateSizeMismatch", "estimate", "{data}bun0.pcd {data}bun4.pcd", "must have equal sizes"},
    {"EstimateUnwritableOutput", "estimate", "{data}bun0.pcd {data}bun0.pcd --weights-pcd {dir}/no/w.pcd",
     "cannot write to directory"},
};

INSTANTIATE_TEST_SUITE_P(Tools, BadInputs, ::testing::ValuesIn(kBadInputs),
                         [](const ::testing::TestParamInfo<BadInput>& info) {
                           return std::string(info.param.name);
                         });

// ---------------------------------------------------------------- .pcd reading (apps/common)
// Every seed of fuzz_pcd loads and survives the tools' write-then-read round trip unchanged; every
// input fuzz_pcd found a fault with is refused with InvalidInput (the fixes are in cloud_io.cpp).
std::vector<std::filesystem::path> filesIn(const std::string& dir) {
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

TEST_F(RegistrationTools, FuzzSeedsLoadAndRoundTrip) {
  const auto seeds = filesIn(kFuzz + "corpus/pcd");
  ASSERT_GE(seeds.size(), 5u);
  for (const auto& f : seeds) {
    SCOPED_TRACE(f.string());
    const apps::LoadedCloud cloud = apps::loadCloud(f.string());
    apps::saveTransformedCloud(path("back.pcd"), cloud, Eigen::Isometry3d::Identity());
    const apps::LoadedCloud back = apps::loadCloud(path("back.pcd"));
    EXPECT_EQ(back.blob.width, cloud.blob.width);
    EXPECT_EQ(back.blob.height, cloud.blob.height);
    EXPECT_EQ(back.blob.fields.size(), cloud.blob.fields.size());
    ASSERT_EQ(back.finite, cloud.finite);
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      if (cloud.isFinite(i)) {
        EXPECT_EQ(back.points.col(static_cast<Eigen::Index>(i)),
                  cloud.points.col(static_cast<Eigen::Index>(i)));
      }
    }
  }
}

TEST_F(RegistrationTools, FuzzFindingsAreRefused) {
  const auto found = filesIn(kFuzz + "regressions/pcd");
  ASSERT_GE(found.size(), 5u);
  for (const auto& f : found) {
    SCOPED_TRACE(f.string());
    try {
      apps::loadCloud(f.string());
      ADD_FAILURE() << "loaded";
    } catch (const InvalidInput& e) {
      const std::string what = e.what();
      EXPECT_TRUE(what.find("corrupt PCD data") != std::string::npos ||
                  what.find("not a valid PCD header") != std::string::npos)
          << what;
    }
  }
}

// A float whose bytes spell "SIZE" (x = 3492.58...) as the first coordinate: PCL's reader would take
// the binary data for a SIZE line, so the writer refuses instead of writing a file PCL misreads.
TEST_F(RegistrationTools, WriterRefusesDataPclWouldReadAsHeader) {
  Cloud cloud;
  cloud.push_back(pcl::PointXYZ(0, 0, 0));
  const std::uint32_t bits = 0x455A4953u;  // "SIZE" little-endian
  std::memcpy(&cloud[0].x, &bits, sizeof bits);
  cloud.push_back(pcl::PointXYZ(1, 2, 3));
  pcl::PCLPointCloud2 blob;
  pcl::toPCLPointCloud2(cloud, blob);
  try {
    apps::writeBinaryPcd(path("refused.pcd"), blob);
    ADD_FAILURE() << "written";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("begin like a SIZE header line"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(fileCount(), 0u);
  // An ordinary first point is written.
  std::swap(cloud[0], cloud[1]);
  pcl::toPCLPointCloud2(cloud, blob);
  apps::writeBinaryPcd(path("ok.pcd"), blob);
  EXPECT_EQ(apps::loadCloud(path("ok.pcd")).size(), 2u);
}

// --------------------------------------------------------------------------- --preset, --version

// bun0 moved by a known perturbation with noise of 0.1 % of the diagonal, then `fraction` of the
// targets replaced by points uniform in the moved cloud's bounding box.
Cloud uniformOutlierTarget(const Cloud& bun0, const Eigen::Isometry3d& truth, double fraction,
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

TEST_F(RegistrationTools, PresetContradictingTheSvdEstimatorIsAUsageError) {
  const ToolRun est = run(kEstimate, kBun0 + " " + kBun0 + " --estimator svd --preset paper");
  EXPECT_EQ(est.code, 2);
  EXPECT_NE(est.err.find("--estimator svd"), std::string::npos) << est.err;
  const ToolRun icp = run(kIcp, kBun0 + " " + kBun4 + " --estimator svd --preset icp");
  EXPECT_EQ(icp.code, 2);
  const ToolRun bad = run(kEstimate, kBun0 + " " + kBun0 + " --preset robust");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("default, paper, least-squares, high-breakdown or icp"), std::string::npos)
      << bad.err;
  EXPECT_EQ(bad.errLines(), 1u);
}

// A preset sets every KDE option; an option given explicitly overrides the preset's value.
TEST_F(RegistrationTools, PresetSetsTheKdeOptionsAndExplicitOptionsOverrideIt) {
  const ToolRun paper = run(kEstimate, kBun0 + " " + kBun0 + " --preset paper --kde-iterations 5" +
                                           " --json " + path("paper.json"));
  ASSERT_EQ(paper.code, 0) << paper.err;
  const nlohmann::json e = loadJson(path("paper.json")).at("estimator");
  EXPECT_EQ(e.at("preset"), "paper");
  EXPECT_EQ(e.at("kde_iterations"), 5);          // given
  EXPECT_EQ(e.at("leave_one_out"), false);       // Params::paper()
  EXPECT_EQ(e.at("consensus"), false);
  EXPECT_EQ(e.at("acceptance"), false);
  const ToolRun icp = run(kIcp, kBun0 + " " + kBun4 + " --max-correspondence-distance 0.05" +
                                    " --preset default --json " + path("icp.json"));
  ASSERT_EQ(icp.code, 0) << icp.err;
  const nlohmann::json i = loadJson(path("icp.json")).at("estimator");
  EXPECT_EQ(i.at("preset"), "default");
  EXPECT_EQ(i.at("consensus"), true);             // Params{}, not the tool's Params::icp()
  EXPECT_EQ(i.at("bandwidth_scale"), 1.0);
  EXPECT_EQ(i.at("acceptance_threshold"), 6.0);
}

TEST_F(RegistrationTools, VersionIsPrintedAndInEveryJsonReport) {
  for (const std::string& exe : {kIcp, kEstimate}) {
    const ToolRun v = run(exe, "--version");
    EXPECT_EQ(v.code, 0) << v.err;
    const std::string name = exe.substr(exe.find_last_of('/') + 1);
    EXPECT_EQ(v.out, name + " " + KDEREG_VERSION + "\n");
    EXPECT_NE(run(exe, "--help").out.find("--version"), std::string::npos);
  }
  ASSERT_EQ(run(kIcp, kBun0 + " " + kBun4 + " --json " + path("icp.json")).code, 0);
  ASSERT_EQ(run(kEstimate, kBun0 + " " + kBun0 + " --json " + path("est.json")).code, 0);
  for (const char* f : {"icp.json", "est.json"}) {
    EXPECT_EQ(loadJson(path(f)).at("kdereg_version"), KDEREG_VERSION) << f;
  }
}

}  // namespace
}  // namespace kdereg

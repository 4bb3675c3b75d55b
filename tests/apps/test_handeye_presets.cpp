// SPDX-License-Identifier: BSD-3-Clause
// kdereg_handeye's --preset (point pairs and pose mode) and --version of kdereg_handeye and
// kdereg_simulate, with kdereg_version in the JSON report.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "apps/tool_runner.h"
#include "kdereg/version.h"
#include "test_utils.h"

namespace kdereg {
namespace {

using test::ToolRun;

const std::string kTool = KDEREG_HANDEYE_EXE;
const std::string kSimulate = KDEREG_SIMULATE_EXE;
const std::string kJin = std::string(KDEREG_TEST_DATA_DIR) + "/handeye/jin2023_eye_to_base_rvc_single";

class HandeyePresets : public test::ToolTest {
 protected:
  ToolRun handeye(const std::string& args) const { return run(kTool, args); }
  std::string jinPoses() const {
    return "--poses " + kJin + "/POSES.txt --markers " + kJin +
           "/MARKERS.txt --mounting eye-to-hand --pose-format xyzrpy ";
  }
  nlohmann::json json(const std::string& name) const {
    return nlohmann::json::parse(test::readWholeFile(path(name)));
  }
};

Eigen::Isometry3d firstMatrix(const std::string& out) {
  std::istringstream in(out);
  Eigen::Matrix4d m = Eigen::Matrix4d::Constant(std::nan(""));
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) in >> m(r, c);
  EXPECT_FALSE(in.fail()) << out;
  Eigen::Isometry3d t;
  t.matrix() = m;
  return t;
}

// The accuracy sweep's protocol (docs/ACCURACY.md) as a pairs file: 150 camera points uniform in a
// cube of half-size 100 mm, a random T_base_camera, 1 mm noise per axis, `fraction` of the base
// points replaced by points uniform in their bounding box.
std::string pairsWithUniformOutliers(double fraction, std::mt19937& rng, Eigen::Isometry3d& truth) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  truth = Eigen::Isometry3d::Identity();
  truth.linear() = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
  truth.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 500.0;
  const int n = 150;
  Eigen::Matrix3Xd cam(3, n), base(3, n);
  for (int i = 0; i < n; ++i) {
    cam.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 100.0;
    base.col(i) = truth * Eigen::Vector3d(cam.col(i)) + Eigen::Vector3d(g(rng), g(rng), g(rng));
  }
  const Eigen::Vector3d lo = base.rowwise().minCoeff(), hi = base.rowwise().maxCoeff();
  std::vector<int> idx(n);
  for (int i = 0; i < n; ++i) idx[static_cast<std::size_t>(i)] = i;
  std::shuffle(idx.begin(), idx.end(), rng);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int k = 0; k < static_cast<int>(fraction * n); ++k) {
    base.col(idx[static_cast<std::size_t>(k)]) =
        lo + Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).cwiseProduct(hi - lo);
  }
  std::ostringstream text;
  text.precision(10);
  for (int i = 0; i < n; ++i) {
    text << cam(0, i) << " " << cam(1, i) << " " << cam(2, i) << " " << base(0, i) << " "
         << base(1, i) << " " << base(2, i) << "\n";
  }
  return text.str();
}

// 85 % uniform outliers at n = 150 (22 inliers): past the default's breakdown point, which stops
// sampling early and sometimes misses the inliers (docs/ACCURACY.md: at 90 % its median rotation
// error is 47°), within high-breakdown's (0.31° at 90 %, the oracle's).
TEST_F(HandeyePresets, HighBreakdownRecoversATransformWith85PercentUniformOutliers) {
  int default_broke = 0;
  for (unsigned seed = 0; seed < 12; ++seed) {
    std::mt19937 rng(300 + seed);
    Eigen::Isometry3d truth;
    const std::string pairs = write("pairs.txt", pairsWithUniformOutliers(0.85, rng, truth));
    const ToolRun high = handeye(pairs + " --preset high-breakdown -o " + path("high.json"));
    const ToolRun def = handeye(pairs);
    ASSERT_EQ(high.code, 0) << high.err;
    ASSERT_EQ(def.code, 0) << def.err;
    const Eigen::Isometry3d t_high = firstMatrix(high.out), t_default = firstMatrix(def.out);
    // Rotation error in degrees plus translation error in mm.
    const double e_high = rotationAngle(t_high, truth) * 180.0 / M_PI +
                          test::translationError(t_high, truth);
    const double e_default = rotationAngle(t_default, truth) * 180.0 / M_PI +
                             test::translationError(t_default, truth);
    std::printf("[ measured ] kdereg_handeye, 85%% uniform outliers, seed %u: error (deg + mm) "
                "high-breakdown %.4g, default %.4g\n", seed, e_high, e_default);
    EXPECT_LT(e_high, 1.5) << "seed " << seed;
    default_broke += e_default > 10.0;
    const nlohmann::json method = json("high.json").at("method");
    EXPECT_EQ(method.at("name"), "high-breakdown");
    EXPECT_EQ(method.at("preset"), "high-breakdown");
  }
  // Measured: the default breaks down (> 10 deg + mm) in 2 of the 12 draws, high-breakdown in none.
  EXPECT_GE(default_broke, 1);
}

// --method lse|kde|paper are the presets least-squares|default|paper: either selects, both must
// agree; every preset runs in pose mode and is named in the report.
TEST_F(HandeyePresets, MethodAndPresetSelectTheSameSettingsAndAContradictionIsAUsageError) {
  const ToolRun by_method = handeye(jinPoses() + "--method paper -o " + path("m.json"));
  const ToolRun by_preset = handeye(jinPoses() + "--preset paper -o " + path("p.json"));
  const ToolRun both = handeye(jinPoses() + "--method paper --preset paper");
  ASSERT_EQ(by_method.code, 0) << by_method.err;
  ASSERT_EQ(by_preset.code, 0) << by_preset.err;
  ASSERT_EQ(both.code, 0) << both.err;
  EXPECT_EQ(by_method.out, by_preset.out);
  EXPECT_EQ(by_method.out, both.out);
  EXPECT_EQ(json("p.json").at("method").at("name"), "paper");
  EXPECT_EQ(json("p.json").at("method").at("preset"), "paper");
  EXPECT_EQ(json("m.json").at("method").at("leave_one_out"), false);

  const ToolRun lse = handeye(jinPoses() + "--method lse");
  const ToolRun ls = handeye(jinPoses() + "--preset least-squares");
  ASSERT_EQ(ls.code, 0) << ls.err;
  EXPECT_EQ(lse.out, ls.out);
  EXPECT_NE(lse.out, by_method.out);

  for (const char* preset : {"default", "high-breakdown", "icp"}) {
    const ToolRun r = handeye(jinPoses() + "--preset " + preset + " -o " + path("r.json"));
    ASSERT_EQ(r.code, 0) << preset << ": " << r.err;
    EXPECT_EQ(json("r.json").at("method").at("preset"), preset);
  }

  for (const std::string args : {std::string("--method kde --preset paper"),
                                 std::string("--method lse --preset high-breakdown"),
                                 std::string("--preset robust")}) {
    const ToolRun r = handeye(jinPoses() + args);
    EXPECT_EQ(r.code, 2) << args << ": " << r.err;
    EXPECT_NE(r.err.find("usage error"), std::string::npos) << r.err;
    EXPECT_EQ(r.errLines(), 1u) << r.err;
  }
}

// --compare runs lse, kde and paper, and the chosen preset when it is none of them.
TEST_F(HandeyePresets, CompareListsAPresetWithoutAMethodName) {
  const ToolRun r = handeye(jinPoses() + "--preset high-breakdown --compare -o " + path("c.json"));
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json report = json("c.json");
  std::vector<std::string> names;
  for (const auto& c : report.at("compare")) names.push_back(c.at("method").at("name"));
  EXPECT_EQ(names, (std::vector<std::string>{"lse", "kde", "paper", "high-breakdown"}));
}

TEST_F(HandeyePresets, VersionIsPrintedAndInTheJsonReport) {
  for (const std::string& exe : {kTool, kSimulate}) {
    const ToolRun v = run(exe, "--version");
    EXPECT_EQ(v.code, 0) << v.err;
    EXPECT_EQ(v.out, exe.substr(exe.find_last_of('/') + 1) + " " + KDEREG_VERSION + "\n");
    EXPECT_NE(run(exe, "--help").out.find("--version"), std::string::npos) << exe;
  }
  ASSERT_EQ(handeye(jinPoses() + "-o " + path("r.json")).code, 0);
  EXPECT_EQ(json("r.json").at("kdereg_version"), KDEREG_VERSION);
  EXPECT_EQ(json("r.json").at("tool"), "kdereg_handeye");
}

}  // namespace
}  // namespace kdereg

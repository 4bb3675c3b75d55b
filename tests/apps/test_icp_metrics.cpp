// SPDX-License-Identifier: BSD-3-Clause
// kdereg_icp's --metric (point-to-point, point-to-plane, symmetric), its normals (read from the
// .pcd or estimated), --reject kde on a cluttered target, and the option combinations it refuses.
#include <pcl/common/common.h>
#include <pcl/common/io.h>
#include <pcl/common/transforms.h>
#include <pcl/io/pcd_io.h>

#include <algorithm>
#include <cstdio>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "apps/registration_tool_helpers.h"
#include "apps/tool_runner.h"
#include "pcl/stanford_bunny.h"

namespace kdereg {
namespace {

using test::ToolRun;
using namespace test::registration;
using NormalCloud = pcl::PointCloud<pcl::PointNormal>;

class IcpMetrics : public test::ToolTest {
 protected:
  // bun0 moved by a seeded 3° / 1 % perturbation, its normals rotated along (saved with them, or
  // as x y z only), with a fraction `clutter` of its points replaced by uniform points around it.
  struct Moved {
    std::string path;
    Eigen::Isometry3d truth;
    double diagonal = 0.0;
  };
  Moved movedBun0(unsigned seed, bool with_normals, double clutter, const std::string& name) const {
    NormalCloud bun0;
    EXPECT_EQ(pcl::io::loadPCDFile(kBun0, bun0), 0);
    Eigen::Vector4f lo, hi;
    pcl::getMinMax3D(bun0, lo, hi);
    Moved m;
    m.diagonal = (hi - lo).head<3>().norm();
    std::mt19937 rng(seed);
    m.truth = perturbation(rng, m.diagonal);
    NormalCloud moved;
    pcl::transformPointCloudWithNormals(bun0, moved, m.truth.matrix().cast<float>());
    std::uniform_real_distribution<float> u(0.f, 1.f);
    const Eigen::Vector3f span = 1.4f * (hi - lo).head<3>();
    const Eigen::Vector3f base = lo.head<3>() - 0.2f * (hi - lo).head<3>();
    std::vector<std::size_t> order(moved.size());
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    const auto replaced = static_cast<std::size_t>(clutter * static_cast<double>(moved.size()));
    for (std::size_t k = 0; k < replaced; ++k) {
      pcl::PointNormal& p = moved[order[k]];
      p.getVector3fMap() = m.truth.cast<float>() *
                           (base + Eigen::Vector3f(u(rng), u(rng), u(rng)).cwiseProduct(span));
      p.getNormalVector3fMap() = Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized();
    }
    m.path = path(name);
    if (with_normals) {
      EXPECT_EQ(pcl::io::savePCDFileBinary(m.path, moved), 0);
    } else {
      Cloud xyz;
      pcl::copyPointCloud(moved, xyz);
      EXPECT_EQ(pcl::io::savePCDFileBinary(m.path, xyz), 0);
    }
    return m;
  }
  static std::string distance(double diagonal) {
    return " --max-correspondence-distance " + std::to_string(0.1 * diagonal);
  }
};

// Every metric recovers the move of bun0 (normals read from both files), and the report names the
// metric, the estimator (point-to-plane: TransformationEstimationPointToPlaneKDE by default, with a
// KDE entry in every iteration of the log; PCL's LLS with --estimator svd) and where the normals
// came from.
TEST_F(IcpMetrics, EachMetricRecoversAKnownMoveOfBun0) {
  const Moved m = movedBun0(0, true, 0.0, "moved.pcd");
  for (const std::string metric :
       {"point-to-point", "point-to-plane", "point-to-plane --estimator svd", "symmetric"}) {
    const std::string json = path("metric.json");
    const ToolRun r = run(kIcp, kBun0 + " " + m.path + distance(m.diagonal) + " --metric " +
                                    metric + " --json " + json);
    ASSERT_EQ(r.code, 0) << metric << ": " << r.err;
    const double e = poseError(isometry(lastMatrix(r.out)), m.truth, m.diagonal);
    const nlohmann::json j = loadJson(json);
    std::printf(
        "[ measured ] kdereg_icp --metric %s, bun0 moved by 3° / 1 %%: error (deg + %% of "
        "diagonal) %.3g after %zu iterations\n",
        metric.c_str(), e, j.at("log").size());
    EXPECT_LT(e, 0.05) << metric;
    EXPECT_EQ(j.at("metric"), metric.substr(0, metric.find(' ')));
    if (metric == "point-to-point") {
      EXPECT_EQ(j.at("estimator").at("name"), "kde");
      EXPECT_FALSE(j.contains("normals"));
    } else if (metric == "point-to-plane") {
      EXPECT_EQ(j.at("estimator").at("name"), "kde");
      EXPECT_EQ(j.at("estimator").at("class"), "TransformationEstimationPointToPlaneKDE");
      EXPECT_EQ(j.at("estimator").at("preset"), "icp");
      for (const auto& entry : j.at("log")) {
        EXPECT_GE(entry.at("kde_rounds").get<int>(), 1) << entry;
        EXPECT_TRUE(entry.at("bandwidth").is_array()) << entry;
      }
      EXPECT_NE(r.err.find("TransformationEstimationPointToPlaneKDE"), std::string::npos) << r.err;
    } else {
      EXPECT_EQ(j.at("estimator").at("name"), metric == "symmetric" ? "symmetric_lls" : "lls");
      EXPECT_EQ(j.at("estimator").at("class"),
                metric == "symmetric" ? "TransformationEstimationSymmetricPointToPlaneLLS"
                                      : "TransformationEstimationPointToPlaneLLS");
      EXPECT_FALSE(j.at("log").at(0).contains("kde_rounds"));
    }
    if (metric != "point-to-point") {
      EXPECT_EQ(j.at("normals").at("source").at("from"), "file");
      EXPECT_EQ(j.at("normals").at("target").at("from"), "file");
      EXPECT_NE(r.err.find("normals from the file"), std::string::npos) << r.err;
    }
  }
}

// bun0 -> its moved copy saved without normals: read for bun0, estimated for the copy (k = 20 by
// default, or a radius), or estimated for both; each recovers the move. Points left without a
// normal are counted; --normals file on the copy is an error.
TEST_F(IcpMetrics, NormalsAreReadWhereTheFileHasThemAndEstimatedElsewhere) {
  const Moved m = movedBun0(1, false, 0.0, "xyz.pcd");
  struct Case {
    std::string options, source_from;
    nlohmann::json target_k, target_radius;
  };
  const std::vector<Case> cases = {
      {"", "file", 20, nullptr},
      {" --normals estimate --normals-k 12", "estimated", 12, nullptr},
      {" --normals-radius 0.02", "file", nullptr, 0.02},
  };
  for (const Case& c : cases) {
    const std::string json = path("n.json");
    const ToolRun r = run(kIcp, kBun0 + " " + m.path + " --metric point-to-plane" +
                                    distance(m.diagonal) + c.options + " --json " + json);
    ASSERT_EQ(r.code, 0) << c.options << ": " << r.err;
    const nlohmann::json j = loadJson(json);
    EXPECT_EQ(j.at("normals").at("source").at("from"), c.source_from) << c.options;
    EXPECT_EQ(j.at("normals").at("target").at("from"), "estimated") << c.options;
    EXPECT_EQ(j.at("normals").at("target").at("k"), c.target_k) << c.options;
    EXPECT_EQ(j.at("normals").at("target").at("radius"), c.target_radius) << c.options;
    EXPECT_NE(r.err.find("xyz.pcd: normals estimated with pcl::NormalEstimation"),
              std::string::npos)
        << r.err;
    const double e = poseError(isometry(lastMatrix(r.out)), m.truth, m.diagonal);
    std::printf(
        "[ measured ] kdereg_icp --metric point-to-plane, bun0 -> its moved copy without "
        "normals%s: error (deg + %% of diagonal) %.3g\n",
        c.options.c_str(), e);
    EXPECT_LT(e, 0.05) << c.options;
  }
  // Within 0.01 some points have fewer than 3 neighbours: they are left out, and counted.
  const std::string json = path("small.json");
  const ToolRun small =
      run(kIcp, kBun0 + " " + m.path + " --metric point-to-plane" + distance(m.diagonal) +
                    " --normals-radius 0.01 --json " + json);
  ASSERT_EQ(small.code, 0) << small.err;
  EXPECT_GT(loadJson(json).at("normals").at("target").at("dropped").get<int>(), 0);
  EXPECT_NE(small.err.find("points without a usable normal"), std::string::npos) << small.err;
  const ToolRun file = run(kIcp, kBun0 + " " + m.path + " --metric point-to-plane --normals file");
  EXPECT_EQ(file.code, 1);
  EXPECT_NE(file.err.find("xyz.pcd: no floating-point normal_x normal_y normal_z"),
            std::string::npos)
      << file.err;
}

// A cluttered target (30 % of its points replaced by uniform clutter): --reject kde brings every
// metric closer than the same metric without it.
TEST_F(IcpMetrics, RejectKdeImprovesEveryMetricOnAClutteredTarget) {
  struct Run {
    const char* name;
    std::string options;
  };
  const std::vector<Run> runs = {{"point-to-point (svd)", " --estimator svd"},
                                 {"point-to-plane (lls)", " --metric point-to-plane --estimator svd"},
                                 {"symmetric", " --metric symmetric"}};
  for (const Run& run_case : runs) {
    double sum_with = 0.0, sum_without = 0.0;
    for (unsigned seed = 0; seed < 3; ++seed) {
      const Moved m = movedBun0(seed, false, 0.3, "clutter" + std::to_string(seed) + ".pcd");
      const std::string base = kBun0 + " " + m.path + distance(m.diagonal) + run_case.options;
      const std::string json = path("rej.json");
      const ToolRun with = run(kIcp, base + " --reject kde --json " + json);
      const ToolRun without = run(kIcp, base);
      ASSERT_EQ(with.code, 0) << with.err;
      ASSERT_EQ(without.code, 0) << without.err;
      const double e_with = poseError(isometry(lastMatrix(with.out)), m.truth, m.diagonal);
      const double e_without = poseError(isometry(lastMatrix(without.out)), m.truth, m.diagonal);
      std::printf(
          "[ measured ] kdereg_icp %s, bun0 with 30%% clutter, seed %u: error (deg + %% of "
          "diagonal) %.4g with --reject kde, %.4g without\n",
          run_case.name, seed, e_with, e_without);
      EXPECT_LT(e_with, e_without) << run_case.name << ", seed " << seed;
      sum_with += e_with;
      sum_without += e_without;
      const nlohmann::json j = loadJson(json);
      EXPECT_EQ(j.at("kde_rejector").at("preset"), "icp");
      const nlohmann::json& first = j.at("log").at(0).at("kde_rejector");
      EXPECT_TRUE(first.at("applied").get<bool>());
      EXPECT_LT(first.at("kept").get<int>(), first.at("input").get<int>());
      EXPECT_EQ(j.at("log").at(0).at("correspondences"), first.at("kept"));
    }
    EXPECT_LT(sum_with, 0.5 * sum_without) << run_case.name;
  }
}

// The same cluttered target: point-to-plane with its default estimator
// (TransformationEstimationPointToPlaneKDE) against PCL's LLS (--estimator svd).
TEST_F(IcpMetrics, PointToPlaneKdeBeatsLlsOnAClutteredTarget) {
  double sum_kde = 0.0, sum_lls = 0.0;
  for (unsigned seed = 0; seed < 3; ++seed) {
    const Moved m = movedBun0(seed, false, 0.3, "clutter" + std::to_string(seed) + ".pcd");
    const std::string base = kBun0 + " " + m.path + distance(m.diagonal) + " --metric point-to-plane";
    const ToolRun kde = run(kIcp, base);
    const ToolRun lls = run(kIcp, base + " --estimator svd");
    ASSERT_EQ(kde.code, 0) << kde.err;
    ASSERT_EQ(lls.code, 0) << lls.err;
    const double e_kde = poseError(isometry(lastMatrix(kde.out)), m.truth, m.diagonal);
    const double e_lls = poseError(isometry(lastMatrix(lls.out)), m.truth, m.diagonal);
    std::printf(
        "[ measured ] kdereg_icp --metric point-to-plane, bun0 with 30%% clutter, seed %u: error "
        "(deg + %% of diagonal) %.4g (KDE), %.4g (--estimator svd: LLS)\n",
        seed, e_kde, e_lls);
    EXPECT_LT(e_kde, e_lls) << "seed " << seed;
    sum_kde += e_kde;
    sum_lls += e_lls;
  }
  EXPECT_LT(sum_kde, 0.5 * sum_lls);
}

// The real scans at partial overlap (bun4 sees part of bun0): --reject kde brings each metric near
// the Stanford registration, which each misses by degrees without it.
TEST_F(IcpMetrics, RejectKdeBringsEveryMetricNearTheStanfordPoseOfBun4) {
  const Eigen::Isometry3d truth = test::stanfordBun4FromBun0();
  for (const char* metric :
       {"point-to-point --estimator svd", "point-to-plane --estimator svd", "symmetric"}) {
    const std::string base =
        kBun0 + " " + kBun4 + " --max-correspondence-distance 0.05 --metric " + metric;
    const ToolRun with = run(kIcp, base + " --reject kde");
    const ToolRun without = run(kIcp, base);
    ASSERT_EQ(with.code, 0) << with.err;
    ASSERT_EQ(without.code, 0) << without.err;
    const auto degrees = [&](const ToolRun& r) {
      return rotationAngle(isometry(lastMatrix(r.out)), truth) * 180.0 / M_PI;
    };
    std::printf(
        "[ measured ] kdereg_icp --metric %s bun0 -> bun4: rotation error to the Stanford "
        "registration %.2f deg with --reject kde, %.2f without\n",
        metric, degrees(with), degrees(without));
    EXPECT_LT(degrees(with), 1.5) << metric;
    EXPECT_GT(degrees(without), 2.0 * degrees(with)) << metric;
  }
}

// The same scans with point-to-plane's default estimator (TransformationEstimationPointToPlaneKDE),
// without a rejector: nearer the Stanford registration than PCL's LLS.
TEST_F(IcpMetrics, PointToPlaneKdeNearerTheStanfordPoseOfBun4ThanLls) {
  const Eigen::Isometry3d truth = test::stanfordBun4FromBun0();
  const std::string base =
      kBun0 + " " + kBun4 + " --max-correspondence-distance 0.05 --metric point-to-plane";
  const ToolRun kde = run(kIcp, base);
  const ToolRun lls = run(kIcp, base + " --estimator svd");
  ASSERT_EQ(kde.code, 0) << kde.err;
  ASSERT_EQ(lls.code, 0) << lls.err;
  const auto degrees = [&](const ToolRun& r) {
    return rotationAngle(isometry(lastMatrix(r.out)), truth) * 180.0 / M_PI;
  };
  std::printf(
      "[ measured ] kdereg_icp --metric point-to-plane bun0 -> bun4: rotation error to the "
      "Stanford registration %.2f deg (KDE), %.2f (--estimator svd: LLS)\n",
      degrees(kde), degrees(lls));
  EXPECT_LT(2.0 * degrees(kde), degrees(lls));
}

TEST_F(IcpMetrics, HelpNamesTheMetricsTheNormalOptionsAndThePointToPlaneEstimators) {
  const ToolRun help = run(kIcp, "--help");
  ASSERT_EQ(help.code, 0);
  // The option texts wrap: compare with every run of blanks and line breaks as one space.
  std::string text;
  for (char c : help.out) {
    const bool blank = c == ' ' || c == '\n';
    if (!blank || (!text.empty() && text.back() != ' ')) text += blank ? ' ' : c;
  }
  for (const char* part :
       {"--metric arg (=point-to-point)", "--normals arg (=auto)", "--normals-k arg (=20)",
        "--normals-radius arg (=0)",
        "the KDE settings for --estimator kde", "onPointToPlaneLLS for --estimator svd",
        "| kde (drops the pairs whose residuals the KDE estimate's acceptance"}) {
    EXPECT_NE(text.find(part), std::string::npos) << part << " missing from:\n" << help.out;
  }
}

struct BadCombination {
  const char* name;
  std::string args;
  int code;
  const char* message;
};

void PrintTo(const BadCombination& c, std::ostream* os) { *os << c.name << ": " << c.args; }

class IcpMetricCombinations : public test::ToolTest,
                              public ::testing::WithParamInterface<BadCombination> {};

TEST_P(IcpMetricCombinations, ExitNonZeroWithOneLineAndNoOutput) {
  const BadCombination& c = GetParam();
  const ToolRun r = run(kIcp, kBun0 + " " + kBun4 + " " + c.args + " -o " + path("out.pcd"));
  EXPECT_EQ(r.code, c.code) << r.err;
  EXPECT_EQ(r.errLines(), 1u) << r.err;
  EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
  EXPECT_EQ(fileCount(), 0u);
}

const BadCombination kBadCombinations[] = {
    {"KdeEstimatorWithSymmetric", "--metric symmetric --estimator kde", 2,
     "a KDE symmetric estimator is not available"},
    {"SvdEstimatorWithSymmetric", "--metric symmetric --estimator svd", 2,
     "--estimator svd applies to point-to-point and point-to-plane"},
    {"TwoPhaseWithPointToPlane", "--metric point-to-plane --two-phase", 2,
     "--two-phase is point-to-point only"},
    {"KdeSettingsWithNothingToUseThem", "--metric symmetric --preset paper", 2,
     "nothing uses them"},
    {"NormalsWithPointToPoint", "--normals-k 10", 2, "applies to --metric point-to-plane"},
    {"NormalsKAndRadius", "--metric point-to-plane --normals-k 10 --normals-radius 0.01", 2,
     "not both"},
    {"NormalsKTooSmall", "--metric point-to-plane --normals-k 2", 2, "--normals-k must be >= 3"},
    {"NegativeRadius", "--metric point-to-plane --normals-radius -1", 2,
     "--normals-radius must be >= 0"},
    {"UnknownNormalsMode", "--metric point-to-plane --normals sometimes", 2,
     "--normals must be auto, file or estimate"},
    {"KSetWithNormalsFromTheFile", "--metric point-to-plane --normals file --normals-k 8", 2,
     "--normals file reads them"},
    {"UnknownMetric", "--metric plane", 2,
     "--metric must be point-to-point, point-to-plane or symmetric"},
    {"KdeRejectorTwice", "--reject kde --reject kde", 2, "--reject kde is given twice"},
    {"KdeRejectorWithAValue", "--reject kde:3", 2, "--reject kde takes no value"},
    {"KdeRejectorWithoutAcceptance", "--reject kde --acceptance off", 2,
     "--reject kde keeps the pairs the acceptance rule accepts"},
    {"FileNormalsMissing", "--metric point-to-plane --normals file", 1,
     "bun4.pcd: no floating-point normal_x normal_y normal_z fields"},
};

INSTANTIATE_TEST_SUITE_P(Tools, IcpMetricCombinations, ::testing::ValuesIn(kBadCombinations),
                         [](const ::testing::TestParamInfo<BadCombination>& info) {
                           return std::string(info.param.name);
                         });

// With --estimator svd the KDE settings still reach --reject kde, so --preset is allowed there.
TEST_F(IcpMetrics, PresetConfiguresTheKdeRejectorUnderTheSvdEstimator) {
  const std::string json = path("svd.json");
  const ToolRun r = run(kIcp, kBun0 + " " + kBun4 +
                                  " --max-correspondence-distance 0.05 "
                                  "--estimator svd --reject kde --preset default --json " +
                                  json);
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json j = loadJson(json);
  EXPECT_EQ(j.at("estimator").at("name"), "svd");
  EXPECT_EQ(j.at("kde_rejector").at("preset"), "default");
  EXPECT_TRUE(j.at("kde_rejector").at("consensus").get<bool>());
}

}  // namespace
}  // namespace kdereg

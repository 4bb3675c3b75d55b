// SPDX-License-Identifier: BSD-3-Clause
// The tools' .pcd files: an organized colour cloud with NaN holes through kdereg_icp, double
// coordinates through kdereg_estimate, and the reader and writer of apps/common (cloud_io) on the
// fuzz corpus, the fuzz findings and data PCL would misread.
#include <pcl/PCLPointCloud2.h>
#include <pcl/io/pcd_io.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "apps/registration_tool_helpers.h"
#include "apps/tool_runner.h"
#include "cloud_io.h"
#include "kdereg/errors.h"
#include "test_utils.h"

namespace kdereg {
namespace {

using test::ToolRun;
using namespace test::registration;

const std::string kFuzz = std::string(KDEREG_SOURCE_DIR) + "/fuzz/";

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

}  // namespace
}  // namespace kdereg

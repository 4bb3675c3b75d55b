// SPDX-License-Identifier: BSD-3-Clause
// TransformationEstimationPointToPlaneKDE: inside pcl::IterativeClosestPointWithNormals on the
// bunny (clean: as PCL's PointToPlaneLLS; a cluttered target: where LLS is pulled away), inside
// pcl::IterativeClosestPointKDE, against PCL's LLS for one step, and the precompiled point types.
#include <gtest/gtest.h>
#include <pcl/common/common.h>
#include <pcl/common/io.h>
#include <pcl/common/transforms.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/icp_kde.h>
#include <pcl/registration/icp_normals.h>
#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>
#include <pcl/registration/transformation_estimation_point_to_plane_lls.h>

#include <cstdio>
#include <numeric>
#include <random>
#include <string>
#include <type_traits>
#include <vector>

#include "pcl/pcl_test_utils.h"
#include "test_utils.h"

namespace plane_kde_test {
namespace {

using Point = pcl::PointNormal;
using Cloud = pcl::PointCloud<Point>;
using PlaneKde = pcl::registration::TransformationEstimationPointToPlaneKDE<Point, Point>;
using Lls = pcl::registration::TransformationEstimationPointToPlaneLLS<Point, Point>;

double diagonalOf(const pcl::PointCloud<pcl::PointXYZ>& c) {
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(c, lo, hi);
  return (hi - lo).head<3>().norm();
}

// Rotation error in degrees plus translation error in percent of the diagonal.
double poseError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double diagonal) {
  return kdereg::rotationAngle(a, b) * 180.0 / M_PI +
         kdereg::test::translationError(a, b) / diagonal * 100.0;
}

// bun0 as the source and, as the target, bun0 moved by `truth` (3° about a random axis, 1 % of
// the diagonal) with 0.1 % of the diagonal of noise, both with normals from estimateNormalsForIcp;
// then `clutter` of the source's points replaced by points uniform in its bounding box grown by
// 20 %: ICP matches each to its nearest target point, a gross error along that point's normal.
struct Scene {
  Cloud::Ptr source, target;
  Eigen::Isometry3d truth;
  double diagonal = 0.0;
};

Scene makeScene(unsigned seed, double clutter) {
  const auto bun0 = kdereg::test::loadTestCloud<pcl::PointXYZ>("bun0.pcd");
  Scene s;
  s.diagonal = diagonalOf(*bun0);
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  s.truth = Eigen::Isometry3d::Identity();
  s.truth.linear() = Eigen::AngleAxisd(3.0 * M_PI / 180.0,
                                       Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized())
                         .toRotationMatrix();
  s.truth.translation() = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized() * 0.01 * s.diagonal;
  pcl::PointCloud<pcl::PointXYZ> moved;
  pcl::transformPointCloud(*bun0, moved, s.truth.matrix().cast<float>());
  std::normal_distribution<float> noise(0.f, static_cast<float>(1e-3 * s.diagonal));
  for (auto& p : moved) p.getVector3fMap() += Eigen::Vector3f(noise(rng), noise(rng), noise(rng));
  s.source = pcl::registration::estimateNormalsForIcp(*bun0);
  s.target = pcl::registration::estimateNormalsForIcp(moved);
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(*bun0, lo, hi);
  std::vector<std::size_t> order(bun0->size());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  const Eigen::Vector3f span = 1.4f * (hi - lo).head<3>();
  const Eigen::Vector3f base = lo.head<3>() - 0.2f * (hi - lo).head<3>();
  const auto k = static_cast<std::size_t>(clutter * static_cast<double>(bun0->size()));
  for (std::size_t j = 0; j < k; ++j) {
    (*s.source)[order[j]].getVector3fMap() =
        base + Eigen::Vector3f(u(rng), u(rng), u(rng)).cwiseProduct(span);
  }
  return s;
}

// pcl::IterativeClosestPointWithNormals with `estimator` (PCL's LLS when null).
Eigen::Isometry3d align(const Scene& s,
                        const pcl::registration::TransformationEstimation<Point, Point>::Ptr& e) {
  pcl::IterativeClosestPointWithNormals<Point, Point> icp;
  if (e) icp.setTransformationEstimation(e);
  icp.setInputSource(s.source);
  icp.setInputTarget(s.target);
  icp.setMaximumIterations(50);
  icp.setTransformationEpsilon(1e-8);
  icp.setMaxCorrespondenceDistance(0.1 * s.diagonal);
  Cloud aligned;
  icp.align(aligned);
  return kdereg::test::toIsometry(icp.getFinalTransformation());
}

TEST(PointToPlaneKde, InIcpWithNormalsMatchesLlsOnCleanData) {
  for (unsigned seed = 0; seed < 3; ++seed) {
    const Scene s = makeScene(seed, 0.0);
    const auto kde = pcl::make_shared<PlaneKde>();
    const Eigen::Isometry3d t_kde = align(s, kde);
    const Eigen::Isometry3d t_lls = align(s, nullptr);
    std::printf("[ measured ] clean bun0, seed %u: error (deg + %% of diagonal) KDE %.4g, "
                "LLS %.4g, KDE - LLS %.4g\n",
                seed, poseError(t_kde, s.truth, s.diagonal), poseError(t_lls, s.truth, s.diagonal),
                poseError(t_kde, t_lls, s.diagonal));
    EXPECT_TRUE(kde->lastEstimateSucceeded()) << kde->getLastError();
    EXPECT_LT(poseError(t_lls, s.truth, s.diagonal), 0.15) << seed;
    EXPECT_LT(poseError(t_kde, t_lls, s.diagonal), 0.02) << seed;
    EXPECT_EQ(kde->getWeights().size(), kde->getLastResult().residuals.size());
    EXPECT_GT(kde->getLastResult().used_pairs, 0u);
  }
}

TEST(PointToPlaneKde, InIcpWithNormalsConvergesWithSourceClutterWhereLlsDoesNot) {
  double sum_kde = 0.0, sum_lls = 0.0;
  for (unsigned seed = 0; seed < 3; ++seed) {
    const Scene s = makeScene(seed, 0.3);
    const auto kde = pcl::make_shared<PlaneKde>();
    const Eigen::Isometry3d t_kde = align(s, kde);
    const Eigen::Isometry3d t_lls = align(s, nullptr);
    const double e_kde = poseError(t_kde, s.truth, s.diagonal);
    const double e_lls = poseError(t_lls, s.truth, s.diagonal);
    std::printf("[ measured ] bun0 with 30%% of the source clutter, seed %u: error (deg + %% of "
                "diagonal) KDE %.4g, LLS %.4g\n", seed, e_kde, e_lls);
    EXPECT_TRUE(kde->lastEstimateSucceeded()) << kde->getLastError();
    // Clean, both reach about 0.07 (the noise's error, test above).
    EXPECT_LT(e_kde, 0.15) << seed;
    EXPECT_GT(e_lls, 0.5) << seed;
    sum_kde += e_kde;
    sum_lls += e_lls;
  }
  EXPECT_LT(5.0 * sum_kde, sum_lls);
}

// A clean scan onto itself (cturtle_subset, 4020 points, from a 3° / 1 % start): most pairs lie on
// planes that already agree along their normals, so the robust steps alone stop short; the
// least-squares probe (on by default) follows LLS to its pose. Disabled, the estimator stops early.
TEST(PointToPlaneKde, ProbeFollowsLlsOnACleanScanOntoItself) {
  const auto xyz = kdereg::test::loadTestCloud<pcl::PointXYZ>("cturtle_subset.pcd");
  Scene s;
  s.diagonal = diagonalOf(*xyz);
  s.source = s.target = pcl::registration::estimateNormalsForIcp(*xyz);
  s.truth = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d start = Eigen::Isometry3d::Identity();
  start.linear() =
      Eigen::AngleAxisd(3.0 * M_PI / 180.0, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  start.translation() = Eigen::Vector3d(0.6, -0.5, 0.4).normalized() * 0.01 * s.diagonal;
  const auto run = [&](const pcl::registration::TransformationEstimation<Point, Point>::Ptr& e) {
    pcl::IterativeClosestPointWithNormals<Point, Point> icp;
    if (e) icp.setTransformationEstimation(e);
    icp.setInputSource(s.source);
    icp.setInputTarget(s.target);
    icp.setMaximumIterations(50);
    icp.setTransformationEpsilon(1e-8);
    icp.setMaxCorrespondenceDistance(0.1 * s.diagonal);
    Cloud aligned;
    icp.align(aligned, start.matrix().cast<float>());
    return poseError(kdereg::test::toIsometry(icp.getFinalTransformation()), s.truth, s.diagonal);
  };
  const auto kde = pcl::make_shared<PlaneKde>();
  const double e_kde = run(kde);
  const auto no_probe = pcl::make_shared<PlaneKde>();
  kdereg::ProbeParams off;
  off.enabled = false;
  no_probe->setProbe(off);
  const double e_off = run(no_probe);
  const double e_lls = run(nullptr);
  std::printf("[ measured ] cturtle_subset onto itself from 3 deg / 1 %%: error (deg + %% of "
              "diagonal) KDE %.4g, KDE without the probe %.4g, LLS %.4g\n", e_kde, e_off, e_lls);
  EXPECT_LT(e_kde, 1.5 * e_lls + 0.01);
  EXPECT_GT(e_off, 2.0 * e_kde);
}

// The robust phase of the two-phase ICP (refinement off: its default refinement estimator is the
// point-to-point one).
TEST(PointToPlaneKde, InIterativeClosestPointKde) {
  const Scene s = makeScene(4, 0.3);
  pcl::IterativeClosestPointKDE<Point, Point> icp;
  icp.setTransformationEstimation(pcl::make_shared<PlaneKde>());
  icp.setRefinement(false);
  icp.setInputSource(s.source);
  icp.setInputTarget(s.target);
  icp.setMaximumIterations(50);
  icp.setTransformationEpsilon(1e-8);
  icp.setMaxCorrespondenceDistance(0.1 * s.diagonal);
  Cloud aligned;
  icp.align(aligned);
  EXPECT_LT(poseError(kdereg::test::toIsometry(icp.getFinalTransformation()), s.truth, s.diagonal),
            0.2);
}

// The two-phase ICP resets the point-to-plane estimator at each align() and reports its failure
// as it does the point-to-point one's: a failed estimate returns identity, which PCL's criteria
// would take for convergence.
TEST(PointToPlaneKde, AFailedEstimateInIterativeClosestPointKdeIsReported) {
  const Scene s = makeScene(4, 0.3);
  kdereg::Params bad = kdereg::Params::icp();
  bad.min_pairs_for_density = 2;  // invalid: every estimate throws InvalidInput
  pcl::IterativeClosestPointKDE<Point, Point> icp;
  icp.setTransformationEstimation(pcl::make_shared<PlaneKde>(bad));
  icp.setInputSource(s.source);
  icp.setInputTarget(s.target);
  icp.setMaximumIterations(50);
  icp.setMaxCorrespondenceDistance(0.1 * s.diagonal);
  Cloud aligned;
  icp.align(aligned);
  EXPECT_TRUE(icp.hasFailed());
  EXPECT_FALSE(icp.hasConverged());
  EXPECT_EQ(icp.getFailedIteration(), 1);
  EXPECT_NE(icp.getFailureMessage().find("min_pairs_for_density"), std::string::npos)
      << icp.getFailureMessage();
  // A good registration on the same object afterwards is not marked failed.
  icp.setTransformationEstimation(pcl::make_shared<PlaneKde>());
  icp.align(aligned);
  EXPECT_FALSE(icp.hasFailed());
  EXPECT_TRUE(icp.hasConverged());
}

// One step with max_iterations = 0 is PCL's PointToPlaneLLS (its sums in float products, ours in
// double), for every overload and for the mixed PointXYZ → PointNormal pair.
TEST(PointToPlaneKde, NoRoundsIsPclsLls) {
  const Scene s = makeScene(5, 0.0);
  pcl::Correspondences c;
  pcl::Indices si, ti;
  for (std::size_t i = 0; i < s.source->size(); i += 3) {
    c.emplace_back(static_cast<int>(i), static_cast<int>(i), 0.f);
    si.push_back(static_cast<int>(i));
    ti.push_back(static_cast<int>(i));
  }
  Lls lls;
  Eigen::Matrix4f expected;
  lls.estimateRigidTransformation(*s.source, *s.target, c, expected);
  PlaneKde kde;
  kde.setMaximumIterations(0);
  Eigen::Matrix4f got[3];
  kde.estimateRigidTransformation(*s.source, *s.target, c, got[0]);
  kde.estimateRigidTransformation(*s.source, si, *s.target, ti, got[1]);
  pcl::PointCloud<pcl::PointXYZ> xyz;
  pcl::copyPointCloud(*s.source, xyz);
  pcl::registration::TransformationEstimationPointToPlaneKDE<pcl::PointXYZ, Point> mixed;
  mixed.setMaximumIterations(0);
  mixed.estimateRigidTransformation(xyz, si, *s.target, ti, got[2]);
  for (const auto& m : got) {
    EXPECT_LT((m - expected).cwiseAbs().maxCoeff(), 1e-5) << m << "\n" << expected;
  }
  EXPECT_EQ(kde.getLastResult().termination, kdereg::Termination::LeastSquares);
}

// Every precompiled point type with normals (same type both sides), Scalar float and double: the
// same estimate as PointNormal's on the same pairs, and max_iterations = 0 equal to PCL's LLS.
template <typename P>
class PointToPlaneKdeTypes : public ::testing::Test {};
using NormalTypes = ::testing::Types<pcl::PointNormal, pcl::PointXYZRGBNormal, pcl::PointXYZINormal>;
class NormalTypeNames {
 public:
  template <typename T>
  static std::string GetName(int) {
    if (std::is_same<T, pcl::PointNormal>::value) return "PointNormal";
    if (std::is_same<T, pcl::PointXYZRGBNormal>::value) return "PointXYZRGBNormal";
    return "PointXYZINormal";
  }
};
TYPED_TEST_SUITE(PointToPlaneKdeTypes, NormalTypes, NormalTypeNames);

TYPED_TEST(PointToPlaneKdeTypes, SameEstimateAsPointNormalAndNoRoundsIsLls) {
  using P = TypeParam;
  const Scene s = makeScene(7, 0.3);
  pcl::PointCloud<P> src, tgt;
  pcl::copyPointCloud(*s.source, src);
  pcl::copyPointCloud(*s.target, tgt);
  Eigen::Matrix4f reference, got;
  PlaneKde().estimateRigidTransformation(*s.source, *s.target, reference);
  pcl::registration::TransformationEstimationPointToPlaneKDE<P, P> kde;
  kde.estimateRigidTransformation(src, tgt, got);
  EXPECT_TRUE(kde.lastEstimateSucceeded()) << kde.getLastError();
  EXPECT_LT((got - reference).cwiseAbs().maxCoeff(), 1e-6);
  Eigen::Matrix4d got_d;
  pcl::registration::TransformationEstimationPointToPlaneKDE<P, P, double> kde_d;
  kde_d.estimateRigidTransformation(src, tgt, got_d);
  EXPECT_LT((got_d.cast<float>() - reference).cwiseAbs().maxCoeff(), 1e-6);
  kde.setMaximumIterations(0);
  kde.estimateRigidTransformation(src, tgt, got);
  Eigen::Matrix4f lls;
  pcl::registration::TransformationEstimationPointToPlaneLLS<P, P>().estimateRigidTransformation(
      src, tgt, lls);
  EXPECT_LT((got - lls).cwiseAbs().maxCoeff(), 1e-5);
}

TEST(PointToPlaneKde, BadInputIsIdentityAndAnError) {
  const Scene s = makeScene(6, 0.0);
  PlaneKde kde;
  Eigen::Matrix4f m = Eigen::Matrix4f::Constant(3.f);
  pcl::Correspondences c{pcl::Correspondence(0, static_cast<int>(s.target->size()), 0.f)};
  kde.estimateRigidTransformation(*s.source, *s.target, c, m);
  EXPECT_TRUE(m.isIdentity());
  EXPECT_FALSE(kde.lastEstimateSucceeded());
  EXPECT_NE(kde.getLastError().find("outside"), std::string::npos);
  // One plane: degenerate, also identity.
  Cloud plane(*s.target);
  for (auto& p : plane) p.normal_x = 0.f, p.normal_y = 0.f, p.normal_z = 1.f;
  m.setConstant(3.f);
  kde.estimateRigidTransformation(*s.source, plane, m);
  EXPECT_TRUE(m.isIdentity());
  EXPECT_FALSE(kde.lastEstimateSucceeded());
}

}  // namespace
}  // namespace plane_kde_test

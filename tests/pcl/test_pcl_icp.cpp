// SPDX-License-Identifier: BSD-3-Clause
// PCL's own ICP tests (test/registration/test_registration.cpp: ICP_translated,
// IterativeClosestPoint, IterativeClosestPointWithRejectors) with TransformationEstimationKDE
// injected (and the last two also with pcl::IterativeClosestPointKDE in place of
// pcl::IterativeClosestPoint), and IterativeClosestPointWithNormals with
// TransformationEstimationPointToPlaneKDE injected; same data, settings and tolerances.
// Differences from PCL, all deliberate:
// - random numbers come from a seeded std::mt19937 instead of rand() (newer PCL calls srand(0) in
//   sampleRandomTransform, so all its 10 rejector cases are one and the same transform);
// - IterativeClosestPoint: PCL's reference matrix is what least squares converges to on bun0 → bun4,
//   biased by the parts of bun0 that bun4 does not see. The KDE estimator is checked against the
//   Stanford registration of the two scans instead, and against PCL's reference only where the two
//   coincide (cloud size, the SVD oracle); see docs/ICP.md.
// - IterativeClosestPointWithNormals: PCL 1.13's test only sets and reads back the
//   symmetric-objective flag; PCL's master (after 1.13.1) adds the alignment,
//   runICPWithNormals<Scalar>: bun0 → bun4 as PointNormal with NormalEstimation's normals (k = 10), 50 iterations, epsilon 1e-8, max distance
//   0.05, then size, hasConverged() and fitness < 0.001, for float and double. Ported is that
//   alignment with TransformationEstimationPointToPlaneKDE injected, for both scalars. Not ported:
//   the symmetric objective, which has no KDE counterpart (setUseSymmetricObjective(true) installs
//   PCL's SymmetricPointToPlaneLLS in place of any injected estimator), so only the non-symmetric
//   case runs. The normals come from estimateNormalsForIcp (PCL's NormalEstimation, k = 10, on the
//   same points), which keeps pcl/features out of this file. PCL's checks alone also pass with an
//   estimator that returns the identity (fitness 0.00082 < 0.001 without moving: 34° from the
//   pose), so the test also asserts the pose, within 1.5° and 2.4 mm of Stanford's registration as
//   the point-to-point case above (measured: 0.72°, 0.28 mm; PCL's LLS 3.7°, 3.1 mm).
#include <gtest/gtest.h>
#include <pcl/common/transforms.h>
#include <pcl/io/pcd_io.h>
#include <pcl/registration/correspondence_rejection_median_distance.h>
#include <pcl/registration/correspondence_rejection_sample_consensus.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/icp_kde.h>
#include <pcl/registration/icp_normals.h>
#include <pcl/registration/transformation_estimation_kde.h>
#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>

#include <memory>
#include <random>

#include "pcl/pcl_test_utils.h"
#include "pcl/stanford_bunny.h"
#include "test_utils.h"

namespace {
using Point = pcl::PointXYZ;
using Cloud = pcl::PointCloud<Point>;
using KDE = pcl::registration::TransformationEstimationKDE<Point, Point>;

using kdereg::test::toIsometry;

Cloud::Ptr loadBunny(const std::string& name) { return kdereg::test::loadTestCloud<Point>(name); }

// PCL: TEST(PCL, ICP_translated). 5 points uniform in [0, 1024)³, target = source + 0.7 x, ICP with
// PCL's defaults. With 5 pairs the estimator is least squares (fewer than min_pairs_for_density), so
// the 200-point variant below is the one in which the density weights act.
void translatedCase(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1024.f);
  Cloud::Ptr in(new Cloud), out(new Cloud);
  for (int i = 0; i < n; ++i) in->push_back(Point(u(rng), u(rng), u(rng)));
  *out = *in;
  for (auto& p : *out) p.x += 0.7f;
  pcl::IterativeClosestPoint<Point, Point> icp;
  icp.setTransformationEstimation(pcl::make_shared<KDE>());
  icp.setInputSource(in);
  icp.setInputTarget(out);
  Cloud aligned;
  icp.align(aligned);
  ASSERT_TRUE(icp.hasConverged());
  EXPECT_LT(icp.getFitnessScore(), 1e-6);
  EXPECT_NEAR(icp.getFinalTransformation()(0, 3), 0.7, 2e-3);
  EXPECT_NEAR(icp.getFinalTransformation()(1, 3), 0.0, 2e-3);
  EXPECT_NEAR(icp.getFinalTransformation()(2, 3), 0.0, 2e-3);
}

TEST(PclIcpWithKde, ICP_translated) { translatedCase(5, 0); }
TEST(PclIcpWithKde, ICP_translatedWith200Points) { translatedCase(200, 1); }

// PCL's settings of its two bun0 → bun4 tests (IterativeClosestPoint, runICPWithNormals).
template <typename Registration, typename EstimatorPtr, typename CloudPtr>
void setUpAsPcl(Registration& reg, const EstimatorPtr& est, const CloudPtr& source,
                const CloudPtr& target) {
  if (est) reg.setTransformationEstimation(est);
  reg.setInputSource(source);
  reg.setInputTarget(target);
  reg.setMaximumIterations(50);
  reg.setTransformationEpsilon(1e-8);
  reg.setMaxCorrespondenceDistance(0.05);
}

Eigen::Matrix4f runBunnyIcp(const pcl::registration::TransformationEstimation<Point, Point>::Ptr& est,
                            std::size_t* aligned_size, bool two_phase = false) {
  const Cloud::Ptr source = loadBunny("bun0.pcd");
  const std::unique_ptr<pcl::IterativeClosestPoint<Point, Point>> icp =
      two_phase ? std::make_unique<pcl::IterativeClosestPointKDE<Point, Point>>()
                : std::make_unique<pcl::IterativeClosestPoint<Point, Point>>();
  pcl::IterativeClosestPoint<Point, Point>& reg = *icp;
  setUpAsPcl(reg, est, source, loadBunny("bun4.pcd"));
  Cloud aligned;
  reg.align(aligned);
  *aligned_size = aligned.size();
  EXPECT_EQ(aligned.size(), source->size());
  return reg.getFinalTransformation();
}

// PCL: TEST(PCL, IterativeClosestPoint) with its reference matrix and tolerances, for the stock SVD
// estimator (the oracle: our harness reproduces PCL's number).
TEST(PclIcpWithKde, IterativeClosestPointSvdReproducesPclReference) {
  std::size_t size = 0;
  const Eigen::Matrix4f t = runBunnyIcp(nullptr, &size);
  const double ref[3][4] = {{0.8806, 0.036481287330389023, -0.4724, 0.03453},
                            {-0.02354, 0.9992, 0.03326, -0.001519},
                            {0.4732, -0.01817, 0.8808, 0.04116}};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c)
      EXPECT_NEAR(t(r, c), ref[r][c], (r == 0 && c == 1) ? 1e-2 : 1e-3) << "(" << r << "," << c << ")";
  EXPECT_EQ(t.row(3), Eigen::RowVector4f(0, 0, 0, 1));
}

// The same ICP with the KDE estimator. It does not reproduce PCL's least-squares reference (28.3°):
// it down-weights the non-overlapping pairs and ends near the Stanford registration (34.3°).
// Asserted: within 1.5° and 1 % of the diagonal (2.4 mm) of Stanford's pose (measured with the
// plugin's default Params::icp(): 0.94°, 0.5 mm; with the rule's own bandwidth and radius 4.03
// 1.56°, 0.8 mm; the 400-point scans fix the pose only to about 0.8°: trimmed ICP
// started at Stanford's pose drifts that far), and closer to it than PCL's reference (6.6°, 3.9 mm).
void bunnyCase(bool two_phase) {
  std::size_t size = 0;
  const Eigen::Isometry3d kde =
      toIsometry(runBunnyIcp(two_phase ? nullptr : pcl::make_shared<KDE>(), &size, two_phase));
  Eigen::Matrix4f pcl_ref;
  pcl_ref << 0.8806f, 0.036481287f, -0.4724f, 0.03453f, -0.02354f, 0.9992f, 0.03326f, -0.001519f,
      0.4732f, -0.01817f, 0.8808f, 0.04116f, 0, 0, 0, 1;
  Eigen::Isometry3d ref = toIsometry(pcl_ref);
  // Re-orthonormalise PCL's 4-digit matrix before taking its angle.
  ref.linear() = Eigen::Quaterniond(Eigen::Matrix3d(ref.linear())).normalized().toRotationMatrix();
  const Eigen::Isometry3d truth = kdereg::test::stanfordBun4FromBun0();
  std::printf("[ measured ] bun0->bun4 vs Stanford: KDE %.3f deg %.2f mm, PCL's SVD reference"
              " %.3f deg %.2f mm\n",
              kdereg::rotationAngle(kde, truth) * 180 / M_PI,
              1e3 * kdereg::test::translationError(kde, truth),
              kdereg::rotationAngle(ref, truth) * 180 / M_PI,
              1e3 * kdereg::test::translationError(ref, truth));
  EXPECT_TRUE(kdereg::test::posesNear(kde, truth, 1.5 * M_PI / 180.0, 0.0024));
  EXPECT_LT(kdereg::rotationAngle(kde, truth), kdereg::rotationAngle(ref, truth));
}
TEST(PclIcpWithKde, IterativeClosestPoint) { bunnyCase(false); }
// pcl::IterativeClosestPointKDE with its defaults (the same estimator, plus the refinement).
TEST(PclIcpWithKde, IterativeClosestPointKdeSubclass) { bunnyCase(true); }

// PCL: TEST(PCL, IterativeClosestPointWithRejectors): bun0 against itself moved by a random global
// transform (angle < 2π, translation in [0, 10)³), source offset by a random translation in
// [0, 0.05)³; median-distance (factor 4) + sample-consensus rejectors, 50 iterations, epsilon 1e-8,
// max distance 0.15. PCL's tolerances: translation entries within 1e-2, rotation entries within 0.1.
Eigen::Affine3f sampleRandomTransform(std::mt19937& rng, float max_angle, float max_trans) {
  std::uniform_real_distribution<float> u(0.f, 1.f);
  Eigen::Vector3f axis(u(rng), u(rng), u(rng));
  axis.normalize();
  const float angle = u(rng) * max_angle;
  Eigen::Vector3f translation(u(rng), u(rng), u(rng));
  translation *= max_trans;
  return Eigen::Translation3f(translation) * Eigen::Affine3f(Eigen::AngleAxisf(angle, axis));
}

void rejectorCases(const kdereg::Params& params, unsigned seed, bool two_phase = false) {
  const Cloud::Ptr bun0 = loadBunny("bun0.pcd");
  const std::unique_ptr<pcl::IterativeClosestPoint<Point, Point>> icp =
      two_phase ? std::make_unique<pcl::IterativeClosestPointKDE<Point, Point>>()
                : std::make_unique<pcl::IterativeClosestPoint<Point, Point>>();
  pcl::IterativeClosestPoint<Point, Point>& reg = *icp;
  reg.setTransformationEstimation(pcl::make_shared<KDE>(params));
  reg.setMaximumIterations(50);
  reg.setTransformationEpsilon(1e-8);
  reg.setMaxCorrespondenceDistance(0.15);
  auto rej_med = pcl::make_shared<pcl::registration::CorrespondenceRejectorMedianDistance>();
  rej_med->setMedianFactor(4.0);
  reg.addCorrespondenceRejector(rej_med);
  reg.addCorrespondenceRejector(
      pcl::make_shared<pcl::registration::CorrespondenceRejectorSampleConsensus<Point>>());
  std::mt19937 rng(seed);
  for (int t = 0; t < 10; ++t) {
    const Eigen::Affine3f delta = sampleRandomTransform(rng, 0.f, 0.05f);
    const Eigen::Affine3f net = sampleRandomTransform(rng, 2.f * static_cast<float>(M_PI), 10.f);
    Cloud::Ptr source(new Cloud), target(new Cloud);
    pcl::transformPointCloud(*bun0, *source, delta.inverse() * net);
    pcl::transformPointCloud(*bun0, *target, net);
    reg.setInputSource(source);
    reg.setInputTarget(target);
    Cloud aligned;
    reg.align(aligned);
    const Eigen::Matrix4f final_t = reg.getFinalTransformation();
    for (int y = 0; y < 4; ++y) EXPECT_NEAR(final_t(y, 3), delta(y, 3), 1e-2) << "case " << t;
    for (int y = 0; y < 4; ++y)
      for (int x = 0; x < 3; ++x) EXPECT_NEAR(final_t(y, x), delta(y, x), 1e-1) << "case " << t;
  }
}

// With the plugin's default options.
TEST(PclIcpWithKde, IterativeClosestPointWithRejectors) { rejectorCases(KDE().getParams(), 0); }
TEST(PclIcpWithKde, IterativeClosestPointKdeSubclassWithRejectors) {
  rejectorCases(KDE().getParams(), 0, true);
}

// PCL (master, after 1.13.1): runICPWithNormals<Scalar> in TEST(PCL,
// IterativeClosestPointWithNormals), with PCL's own settings and checks; the pose against
// Stanford's is ours (header comment).
using NormalPoint = pcl::PointNormal;
using NormalCloud = pcl::PointCloud<NormalPoint>;
template <typename Scalar>
using NormalEstimator =
    pcl::registration::TransformationEstimation<NormalPoint, NormalPoint, Scalar>;

template <typename Scalar>
Eigen::Isometry3d runBunnyIcpWithNormals(const typename NormalEstimator<Scalar>::Ptr& est) {
  const pcl::registration::NormalSearch k10{10, 0.0};
  const Cloud::Ptr bun0 = loadBunny("bun0.pcd");
  const NormalCloud::Ptr src = pcl::registration::estimateNormalsForIcp(*bun0, k10);
  const NormalCloud::Ptr tgt =
      pcl::registration::estimateNormalsForIcp(*loadBunny("bun4.pcd"), k10);
  pcl::IterativeClosestPointWithNormals<NormalPoint, NormalPoint, Scalar> reg;
  setUpAsPcl(reg, est, src, tgt);
  NormalCloud output;
  reg.align(output);
  EXPECT_EQ(output.size(), bun0->size());
  EXPECT_TRUE(reg.hasConverged());
  EXPECT_LT(reg.getFitnessScore(), 0.001);
  const Eigen::Isometry3d t = toIsometry(reg.getFinalTransformation());
  const Eigen::Isometry3d truth = kdereg::test::stanfordBun4FromBun0();
  std::printf("[ measured ] bun0->bun4 point-to-plane (%s, %s): fitness %.3g, vs"
              " Stanford %.3f deg %.2f mm\n",
              est ? "KDE" : "PCL's LLS", sizeof(Scalar) == 4 ? "float" : "double",
              reg.getFitnessScore(),
              kdereg::rotationAngle(t, truth) * 180 / M_PI,
              1e3 * kdereg::test::translationError(t, truth));
  return t;
}

template <typename Scalar>
void bunnyWithNormalsCase() {
  using PlaneKde =
      pcl::registration::TransformationEstimationPointToPlaneKDE<NormalPoint, NormalPoint, Scalar>;
  const auto kde = pcl::make_shared<PlaneKde>();
  const Eigen::Isometry3d t = runBunnyIcpWithNormals<Scalar>(kde);
  EXPECT_TRUE(kde->lastEstimateSucceeded()) << kde->getLastError();
  EXPECT_TRUE(kdereg::test::posesNear(t, kdereg::test::stanfordBun4FromBun0(), 1.5 * M_PI / 180.0,
                                      0.0024));
}
TEST(PclIcpWithKde, IterativeClosestPointWithNormalsFloat) { bunnyWithNormalsCase<float>(); }
TEST(PclIcpWithKde, IterativeClosestPointWithNormalsDouble) { bunnyWithNormalsCase<double>(); }
// PCL's LLS under the same harness (the oracle: PCL's own checks pass).
TEST(PclIcpWithKde, IterativeClosestPointWithNormalsLlsPassesPclsChecks) {
  runBunnyIcpWithNormals<float>(nullptr);
}

}  // namespace

// SPDX-License-Identifier: BSD-3-Clause
// CorrespondenceRejectorKDE: which pairs of a scan with gross-error correspondences it keeps
// (against PCL's median-distance rejector), its effect inside pcl::IterativeClosestPoint with PCL's
// SVD estimator on a cluttered target, and its errors and pass-through cases.
#include <gtest/gtest.h>
#include <pcl/common/common.h>
#include <pcl/common/io.h>
#include <pcl/common/transforms.h>
#include <pcl/conversions.h>
#include <pcl/registration/correspondence_rejection_kde.h>
#include <pcl/registration/correspondence_rejection_median_distance.h>
#include <pcl/registration/icp.h>

#include <algorithm>
#include <cstdio>
#include <numeric>
#include <random>
#include <vector>

#include "kdereg/errors.h"
#include "pcl/pcl_test_utils.h"
#include "test_utils.h"

namespace rejector_kde_test {
namespace {

using Point = pcl::PointXYZ;
using Cloud = pcl::PointCloud<Point>;
using Rejector = pcl::registration::CorrespondenceRejectorKDE;

double diagonalOf(const Cloud& c) {
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(c, lo, hi);
  return (hi - lo).head<3>().norm();
}

Eigen::Isometry3d motion(std::mt19937& rng, double degrees, double shift) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(degrees * M_PI / 180.0,
                                 Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized())
                   .toRotationMatrix();
  t.translation() = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized() * shift;
  return t;
}

// Rotation error in degrees plus translation error in percent of the diagonal.
double poseError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double diagonal) {
  return kdereg::rotationAngle(a, b) * 180.0 / M_PI +
         kdereg::test::translationError(a, b) / diagonal * 100.0;
}

// bun0 and its copy moved by a 20° / 5 % move with 0.1 % noise, paired point by point; 30 % of
// the pairs rematched to clutter points added to the target, each 5-25 % of the diagonal from its
// source point's true partner in a random direction: wrong matches about as far apart as the true
// pairs are before the move is undone.
struct GrossPairs {
  Cloud::Ptr source, target;
  pcl::Correspondences pairs;
  std::vector<bool> gross;
};

GrossPairs grossPairs(unsigned seed) {
  GrossPairs g;
  g.source = kdereg::test::loadTestCloud<Point>("bun0.pcd");
  const double diagonal = diagonalOf(*g.source);
  std::mt19937 rng(seed);
  const Eigen::Isometry3d truth = motion(rng, 20.0, 0.05 * diagonal);
  g.target = pcl::make_shared<Cloud>();
  pcl::transformPointCloud(*g.source, *g.target, truth.matrix().cast<float>());
  std::normal_distribution<float> noise(0.f, static_cast<float>(1e-3 * diagonal));
  for (auto& p : *g.target)
    p.getVector3fMap() += Eigen::Vector3f(noise(rng), noise(rng), noise(rng));
  const int n = static_cast<int>(g.source->size());
  for (int i = 0; i < n; ++i) g.pairs.emplace_back(i, i, 0.f);
  g.gross.assign(static_cast<std::size_t>(n), false);
  std::vector<int> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  std::normal_distribution<float> dir(0.f, 1.f);
  std::uniform_real_distribution<float> offset(0.05f, 0.25f);
  for (int k = 0; k < n * 3 / 10; ++k) {
    const auto i = static_cast<std::size_t>(order[static_cast<std::size_t>(k)]);
    Point clutter;
    clutter.getVector3fMap() = (*g.target)[i].getVector3fMap() +
                               Eigen::Vector3f(dir(rng), dir(rng), dir(rng)).normalized() *
                                   offset(rng) * static_cast<float>(diagonal);
    g.pairs[i].index_match = static_cast<int>(g.target->size());
    g.target->push_back(clutter);
    g.gross[i] = true;
  }
  return g;
}

struct Kept {
  double true_kept = 0.0, gross_dropped = 0.0;  // fractions
};

Kept classify(const GrossPairs& g, const pcl::Correspondences& kept) {
  std::vector<bool> is_kept(g.pairs.size(), false);
  for (const auto& c : kept) is_kept[static_cast<std::size_t>(c.index_query)] = true;
  double n_true = 0, n_gross = 0;
  Kept k;
  for (std::size_t i = 0; i < g.pairs.size(); ++i) {
    (g.gross[i] ? n_gross : n_true) += 1;
    if (g.gross[i] && !is_kept[i]) k.gross_dropped += 1;
    if (!g.gross[i] && is_kept[i]) k.true_kept += 1;
  }
  k.true_kept /= n_true;
  k.gross_dropped /= n_gross;
  return k;
}

TEST(CorrespondenceRejectorKde, KeepsTheTruePairsAndDropsTheGrossOnesWhereTheMedianRuleCannot) {
  for (unsigned seed = 0; seed < 3; ++seed) {
    const GrossPairs g = grossPairs(seed);
    Rejector kde;
    kde.setInputSource<Point>(g.source);
    kde.setInputTarget<Point>(g.target);
    pcl::Correspondences kept;
    kde.getRemainingCorrespondences(g.pairs, kept);
    ASSERT_TRUE(kde.lastRejectionApplied()) << kde.getLastMessage();
    EXPECT_EQ(kde.getLastResult().accepted_count, kept.size());
    EXPECT_GT(kde.getLastBandwidth().minCoeff(), 0.0);
    const Kept k = classify(g, kept);

    // PCL's rule on raw distances: squared distance <= F x the median, F = 3 (kdereg_icp's
    // default).
    pcl::registration::CorrespondenceRejectorMedianDistance median;
    median.setInputSource<Point>(g.source);
    median.setInputTarget<Point>(g.target);
    median.setMedianFactor(3.0);
    pcl::Correspondences kept_median;
    median.getRemainingCorrespondences(g.pairs, kept_median);
    const Kept m = classify(g, kept_median);
    std::printf(
        "[ measured ] seed %u, 30%% gross pairs: KDE rejector keeps %.1f%% of the true pairs, "
        "drops %.1f%% of the gross; median (F = 3) %.1f%% / %.1f%%; no rejector 100%% / 0%%\n",
        seed, 100 * k.true_kept, 100 * k.gross_dropped, 100 * m.true_kept, 100 * m.gross_dropped);
    EXPECT_GE(k.true_kept, 0.95) << "seed " << seed;
    EXPECT_GE(k.gross_dropped, 0.95) << "seed " << seed;
    EXPECT_LT(std::min(m.true_kept, m.gross_dropped), std::min(k.true_kept, k.gross_dropped) - 0.1)
        << "seed " << seed;
  }
}

// pcl::IterativeClosestPoint with PCL's own SVD estimator, bun0 -> bun0 moved by 3° / 1 % with 30 %
// of its points replaced by clutter uniform around it: the rejector, handed the clouds by ICP
// itself, brings the final pose closer than plain SVD ICP.
TEST(CorrespondenceRejectorKde, InsidePclIcpWithSvdBeatsPlainSvdOnAClutteredTarget) {
  const Cloud::Ptr bun0 = kdereg::test::loadTestCloud<Point>("bun0.pcd");
  const double diagonal = diagonalOf(*bun0);
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(*bun0, lo, hi);
  double sum_kde = 0.0, sum_svd = 0.0;
  for (unsigned seed = 0; seed < 3; ++seed) {
    std::mt19937 rng(seed);
    const Eigen::Isometry3d truth = motion(rng, 3.0, 0.01 * diagonal);
    const Cloud::Ptr target(new Cloud);
    pcl::transformPointCloud(*bun0, *target, truth.matrix().cast<float>());
    std::vector<std::size_t> order(target->size());
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
    std::uniform_real_distribution<float> u(0.f, 1.f);
    const Eigen::Vector3f span = 1.4f * (hi - lo).head<3>();
    const Eigen::Vector3f base = lo.head<3>() - 0.2f * (hi - lo).head<3>();
    for (std::size_t k = 0; k < target->size() * 3 / 10; ++k) {
      (*target)[order[k]].getVector3fMap() =
          truth.cast<float>() * (base + Eigen::Vector3f(u(rng), u(rng), u(rng)).cwiseProduct(span));
    }
    double errors[2];
    for (int with_rejector = 0; with_rejector < 2; ++with_rejector) {
      pcl::IterativeClosestPoint<Point, Point> icp;  // TransformationEstimationSVD
      icp.setInputSource(bun0);
      icp.setInputTarget(target);
      icp.setMaximumIterations(50);
      icp.setTransformationEpsilon(1e-8);
      icp.setMaxCorrespondenceDistance(0.1 * diagonal);
      auto rejector = pcl::make_shared<Rejector>();
      if (with_rejector) icp.addCorrespondenceRejector(rejector);
      Cloud aligned;
      icp.align(aligned);
      if (with_rejector)
        EXPECT_TRUE(rejector->lastRejectionApplied()) << rejector->getLastMessage();
      errors[with_rejector] =
          poseError(kdereg::test::toIsometry(icp.getFinalTransformation()), truth, diagonal);
    }
    std::printf(
        "[ measured ] ICP (SVD) on bun0 with 30%% clutter, seed %u: error (deg + %% of "
        "diagonal) with the KDE rejector %.4g, plain %.4g\n",
        seed, errors[1], errors[0]);
    EXPECT_LT(errors[1], errors[0]) << "seed " << seed;
    sum_kde += errors[1];
    sum_svd += errors[0];
  }
  EXPECT_LT(sum_kde, 0.5 * sum_svd);
}

TEST(CorrespondenceRejectorKde, MissingCloudsAndBadInputAreClearErrors) {
  const GrossPairs g = grossPairs(0);
  pcl::Correspondences kept;
  // Runs `f`, which must throw kdereg::InvalidInput with `text` in its message.
  const auto expectError = [](const auto& f, const std::string& text) {
    try {
      f();
      ADD_FAILURE() << "no exception; expected one saying " << text;
    } catch (const kdereg::InvalidInput& e) {
      EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
    }
  };
  Rejector none;
  expectError([&] { none.getRemainingCorrespondences(g.pairs, kept); }, "no source points");
  Rejector source_only;
  source_only.setInputSource<Point>(g.source);
  expectError([&] { source_only.getRemainingCorrespondences(g.pairs, kept); }, "no target points");
  Rejector r;
  EXPECT_THROW(r.setSourcePoints(nullptr), kdereg::InvalidInput);
  pcl::PCLPointCloud2::Ptr no_xyz(new pcl::PCLPointCloud2);
  pcl::PointCloud<pcl::Normal> normals(3, 1);
  pcl::toPCLPointCloud2(normals, *no_xyz);
  EXPECT_THROW(r.setTargetPoints(no_xyz), kdereg::InvalidInput);
  r.setInputSource<Point>(g.source);
  r.setInputTarget<Point>(g.target);
  pcl::Correspondences outside = g.pairs;
  outside[7].index_match = static_cast<int>(g.target->size());
  EXPECT_THROW(r.getRemainingCorrespondences(outside, kept), kdereg::InvalidInput);
  EXPECT_THROW(r.setParams(kdereg::Params::leastSquares()), kdereg::InvalidInput);
  kdereg::Params no_acceptance = kdereg::Params::icp();
  no_acceptance.acceptance.enabled = false;
  EXPECT_THROW(Rejector{no_acceptance}, kdereg::InvalidInput);
}

TEST(CorrespondenceRejectorKde, TooFewOrDegeneratePairsPassThroughUnchanged) {
  const GrossPairs g = grossPairs(1);
  Rejector r;
  r.setInputSource<Point>(g.source);
  r.setInputTarget<Point>(g.target);
  for (const std::size_t n : {std::size_t{0}, std::size_t{5}}) {
    const pcl::Correspondences few(g.pairs.begin(), g.pairs.begin() + static_cast<long>(n));
    pcl::Correspondences kept(3);
    r.getRemainingCorrespondences(few, kept);
    EXPECT_EQ(kept.size(), n);
    EXPECT_FALSE(r.lastRejectionApplied());
    EXPECT_NE(r.getLastMessage().find("passed through unchanged"), std::string::npos)
        << r.getLastMessage();
  }
  // Ten pairs of one source point: no rigid fit, the pairs pass through.
  pcl::Correspondences same(10, pcl::Correspondence(0, 0, 0.f));
  for (int i = 0; i < 10; ++i) same[static_cast<std::size_t>(i)].index_match = i;
  pcl::Correspondences kept;
  r.getRemainingCorrespondences(same, kept);
  EXPECT_EQ(kept.size(), same.size());
  EXPECT_FALSE(r.lastRejectionApplied());
  // In place, and applied again afterwards.
  pcl::Correspondences in_place = g.pairs;
  r.getRemainingCorrespondences(in_place, in_place);
  EXPECT_TRUE(r.lastRejectionApplied());
  EXPECT_LT(in_place.size(), g.pairs.size());
  EXPECT_TRUE(r.getLastMessage().empty());
}

// The blob setters (ICP's path) and another precompiled point type see the same points.
TEST(CorrespondenceRejectorKde, BlobsAndPointTypesGiveTheSameDecision) {
  const GrossPairs g = grossPairs(2);
  Rejector typed;
  typed.setInputSource<Point>(g.source);
  typed.setInputTarget<Point>(g.target);
  pcl::Correspondences a;
  typed.getRemainingCorrespondences(g.pairs, a);

  Rejector blobs;
  pcl::PCLPointCloud2::Ptr src(new pcl::PCLPointCloud2), tgt(new pcl::PCLPointCloud2);
  pcl::toPCLPointCloud2(*g.source, *src);
  pcl::toPCLPointCloud2(*g.target, *tgt);
  blobs.setSourcePoints(src);
  blobs.setTargetPoints(tgt);
  pcl::Correspondences b;
  blobs.getRemainingCorrespondences(g.pairs, b);

  Rejector normals;
  auto src_n = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  auto tgt_n = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  pcl::copyPointCloud(*g.source, *src_n);
  pcl::copyPointCloud(*g.target, *tgt_n);
  normals.setInputSource<pcl::PointNormal>(src_n);
  normals.setInputTarget<pcl::PointNormal>(tgt_n);
  pcl::Correspondences c;
  normals.getRemainingCorrespondences(g.pairs, c);

  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.size(), c.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].index_query, b[i].index_query);
    EXPECT_EQ(a[i].index_query, c[i].index_query);
  }
}

}  // namespace
}  // namespace rejector_kde_test

// SPDX-License-Identifier: BSD-3-Clause
// estimatePointToPlane(): accuracy on planar-structured pairs, robustness to gross errors along the
// normals, input checks, and the 1-D density's binned evaluator against the exact one.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <random>
#include <utility>
#include <vector>

#include "density_1d.h"
#include "kdereg/errors.h"
#include "kdereg/point_to_plane.h"
#include "test_utils.h"

namespace kdereg {
namespace {

// Pairs on local planes: target points d_i with random unit normals n_i in a 2 m box, each source
// point the truth's preimage of a point on d_i's plane up to 5 cm away (so only the distance
// along n_i is a residual), with Gaussian noise of `sigma` along the normal. `outliers` of the
// pairs get a gross error of +5 to +50 cm along their normal (one-sided, so least squares is
// biased); `inlier` flags the others.
struct PlanePairs {
  Points source, target, normals;
  std::vector<bool> inlier;
  Eigen::Isometry3d truth;
};

PlanePairs makePairs(std::mt19937& rng, Eigen::Index n, double sigma, double outliers,
                     double angle = 0.05) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.0, 1.0), gross(0.05, 0.5), pick(0.0, 1.0);
  PlanePairs p;
  p.truth = Eigen::Isometry3d::Identity();
  p.truth.linear() =
      Eigen::AngleAxisd(angle, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()).toRotationMatrix();
  p.truth.translation() = Eigen::Vector3d(0.04, -0.03, 0.02);
  p.source.resize(3, n);
  p.target.resize(3, n);
  p.normals.resize(3, n);
  p.inlier.assign(static_cast<std::size_t>(n), true);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d d(u(rng), u(rng), u(rng));
    const Eigen::Vector3d nn = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    Eigen::Vector3d along = Eigen::Vector3d(g(rng), g(rng), g(rng));
    along -= along.dot(nn) * nn;
    double off = sigma * g(rng);
    if (pick(rng) < outliers) {
      off += gross(rng);
      p.inlier[static_cast<std::size_t>(i)] = false;
    }
    const Eigen::Vector3d on_plane = d + 0.05 * u(rng) * along.normalized() + off * nn;
    p.target.col(i) = d;
    p.normals.col(i) = nn;
    p.source.col(i) = p.truth.inverse() * on_plane;
  }
  return p;
}

double rotationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return rotationAngle(a, b);
}
double poseError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return rotationAngle(a, b) + (a.translation() - b.translation()).norm();
}

// Least squares iterated to its fixed point on the inliers only: the oracle.
Eigen::Isometry3d inlierOracle(const PlanePairs& p) {
  std::vector<Eigen::Index> keep;
  for (std::size_t i = 0; i < p.inlier.size(); ++i) {
    if (p.inlier[i]) keep.push_back(static_cast<Eigen::Index>(i));
  }
  const Eigen::Index k = static_cast<Eigen::Index>(keep.size());
  Points s(3, k), d(3, k), nn(3, k);
  for (Eigen::Index j = 0; j < k; ++j) {
    s.col(j) = p.source.col(keep[static_cast<std::size_t>(j)]);
    d.col(j) = p.target.col(keep[static_cast<std::size_t>(j)]);
    nn.col(j) = p.normals.col(keep[static_cast<std::size_t>(j)]);
  }
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  for (int it = 0; it < 10; ++it) {
    t = estimatePointToPlane(test::transformPoints(t, s), d, nn, Params::leastSquares())
            .T_target_source * t;
  }
  return t;
}

TEST(PointToPlane, CleanPairsRecoverTheTruth) {
  std::mt19937 rng(11);
  for (const Eigen::Index n : {500, 3000, 20000}) {
    const PlanePairs p = makePairs(rng, n, 0.0, 0.0);
    const Result r = estimatePointToPlane(p.source, p.target, p.normals, Params::icp());
    EXPECT_LT(rotationError(r.T_target_source, p.truth), 1e-9) << n;
    EXPECT_LT((r.T_target_source.translation() - p.truth.translation()).norm(), 1e-9) << n;
    EXPECT_EQ(r.used_pairs, static_cast<std::size_t>(n));
    ASSERT_GT(r.iterations, 0);
    ASSERT_EQ(r.bandwidths.size(), static_cast<std::size_t>(r.iterations));
    EXPECT_EQ(r.bandwidths.front()(1), 0.0);
    EXPECT_DOUBLE_EQ(r.weights.maxCoeff(), 1.0);
  }
}

TEST(PointToPlane, NoisyCleanPairsMatchTheOracle) {
  std::mt19937 rng(12);
  const PlanePairs p = makePairs(rng, 3000, 0.002, 0.0);
  const Result r = estimatePointToPlane(p.source, p.target, p.normals, Params::icp());
  const Eigen::Isometry3d oracle = inlierOracle(p);
  EXPECT_LT(poseError(r.T_target_source, oracle), 2e-4);
  EXPECT_LT(poseError(r.T_target_source, p.truth), 1e-3);
}

// 30 and 40 % one-sided gross errors along the normals: within 3× the inlier oracle's error, while
// least squares (one linearised step, as PCL's PointToPlaneLLS) is at least 10× worse; the rule
// keeps the inliers. The rounds over all pairs (300) and on the stratified sample (3000, 20000,
// Params::sampled_rounds). In one dimension a gross error with a neighbour reaches the rounds'
// cut, so the acceptance start must be robust to a few of them (the selected pairs' mean square
// made the rule accept every pair at 300 and 3000).
TEST(PointToPlane, GrossErrorsAlongNormals) {
  std::mt19937 rng(13);
  for (const auto& [n, outliers] : {std::pair<Eigen::Index, double>{300, 0.3}, {300, 0.4},
                                    {3000, 0.3}, {3000, 0.4}, {20000, 0.3}}) {
    const PlanePairs p = makePairs(rng, n, 0.002, outliers);
    const Eigen::Isometry3d oracle = inlierOracle(p);
    const double oracle_err = poseError(oracle, p.truth);
    const Result r = estimatePointToPlane(p.source, p.target, p.normals, Params::icp());
    const Result lls = estimatePointToPlane(p.source, p.target, p.normals, Params::leastSquares());
    const double err = poseError(r.T_target_source, p.truth);
    const double lls_err = poseError(lls.T_target_source, p.truth);
    EXPECT_LT(err, 3.0 * oracle_err + 1e-6) << n << " " << outliers << " oracle " << oracle_err;
    EXPECT_GT(lls_err, 10.0 * err) << n << " " << outliers;
    // The rule rejects the gross errors (all of them are beyond 12 σ).
    ASSERT_EQ(r.accepted.size(), p.inlier.size());
    std::size_t wrong = 0;
    for (std::size_t i = 0; i < p.inlier.size(); ++i) wrong += r.accepted[i] != p.inlier[i];
    EXPECT_LT(static_cast<double>(wrong), 0.01 * static_cast<double>(n)) << n << " " << outliers;
  }
}

TEST(PointToPlane, WithoutAcceptanceTheDensityWeightsAreTheResult) {
  std::mt19937 rng(14);
  const PlanePairs p = makePairs(rng, 3000, 0.002, 0.3);
  Params params = Params::icp();
  params.acceptance.enabled = false;
  const Result r = estimatePointToPlane(p.source, p.target, p.normals, params);
  EXPECT_TRUE(r.accepted.empty());
  double in = 0.0, out = 0.0;
  for (std::size_t i = 0; i < p.inlier.size(); ++i) {
    (p.inlier[i] ? in : out) += r.weights(static_cast<Eigen::Index>(i));
  }
  const double n_out = 0.3 * 3000.0;
  EXPECT_LT(out / n_out, 0.05 * in / (3000.0 - n_out));
  const Result lls = estimatePointToPlane(p.source, p.target, p.normals, Params::leastSquares());
  EXPECT_LT(10.0 * poseError(r.T_target_source, p.truth), poseError(lls.T_target_source, p.truth));
}

TEST(PointToPlane, MismatchedNormalsThrowInvalidInput) {
  std::mt19937 rng(15);
  const PlanePairs p = makePairs(rng, 100, 0.0, 0.0);
  const Points fewer = p.normals.leftCols(99);
  EXPECT_THROW(estimatePointToPlane(p.source, p.target, fewer, Params::icp()), InvalidInput);
  PairView view = PairView::of(p.source, p.target);
  EXPECT_THROW(estimatePointToPlane(view, Params::icp()), InvalidInput);  // no normals
  view.target_normals = p.normals.data();
  view.target_normal_stride = 2;
  EXPECT_THROW(estimatePointToPlane(view, Params::icp()), InvalidInput);
  view.target_normal_stride = 3;
  Params capped = Params::icp();
  capped.weight_cap = 0.2;
  EXPECT_THROW(estimatePointToPlane(view, capped), InvalidInput);
  EXPECT_NO_THROW(estimatePointToPlane(view, Params::icp()));
  // An index list reaching past the target points is caught before any normal is read.
  std::vector<std::int32_t> idx(100, 0);
  idx[7] = 100;
  view.target_index = idx.data();
  EXPECT_THROW(estimatePointToPlane(view, Params::icp()), InvalidInput);
}

TEST(PointToPlane, NonFiniteNormalsAreSkippedAndCounted) {
  std::mt19937 rng(16);
  PlanePairs p = makePairs(rng, 2000, 0.0, 0.0);
  for (Eigen::Index i = 0; i < 2000; i += 100) {
    p.normals(i % 3, i) = std::numeric_limits<double>::quiet_NaN();
  }
  p.normals(1, 5) = std::numeric_limits<double>::infinity();
  const Result r = estimatePointToPlane(p.source, p.target, p.normals, Params::icp());
  EXPECT_EQ(r.skipped_nonfinite, 21u);
  EXPECT_EQ(r.used_pairs, 2000u - 21u);
  EXPECT_TRUE(std::isnan(r.residuals(5)));
  EXPECT_EQ(r.weights(100), 0.0);
  ASSERT_EQ(r.accepted.size(), 2000u);
  EXPECT_FALSE(r.accepted[100]);
  EXPECT_LT(poseError(r.T_target_source, p.truth), 1e-9);
}

TEST(PointToPlane, OnePlaneIsDegenerate) {
  std::mt19937 rng(17);
  PlanePairs p = makePairs(rng, 200, 0.0, 0.0);
  for (Eigen::Index i = 0; i < 200; ++i) p.normals.col(i) = Eigen::Vector3d::UnitZ();
  EXPECT_THROW(estimatePointToPlane(p.source, p.target, p.normals, Params::icp()),
               DegenerateInput);
}

// Float coordinates at PCL's PointNormal layout (x y z pad nx ny nz pad ...): the same estimate
// as double to float precision.
TEST(PointToPlane, FloatViewAtPointNormalStride) {
  std::mt19937 rng(18);
  const PlanePairs p = makePairs(rng, 3000, 0.002, 0.3);
  std::vector<float> src(12 * 3000), tgt(12 * 3000);
  for (Eigen::Index i = 0; i < 3000; ++i) {
    for (int a = 0; a < 3; ++a) {
      src[static_cast<std::size_t>(12 * i + a)] = static_cast<float>(p.source(a, i));
      tgt[static_cast<std::size_t>(12 * i + a)] = static_cast<float>(p.target(a, i));
      tgt[static_cast<std::size_t>(12 * i + 4 + a)] = static_cast<float>(p.normals(a, i));
    }
  }
  PairView view;
  view.type = PairView::Type::Float;
  view.size = 3000;
  view.source = src.data();
  view.target = tgt.data();
  view.source_stride = view.target_stride = 12;
  view.source_points = view.target_points = 3000;
  view.target_normals = tgt.data() + 4;
  view.target_normal_stride = 12;
  const Result f = estimatePointToPlane(view, Params::icp());
  const Result d = estimatePointToPlane(p.source, p.target, p.normals, Params::icp());
  EXPECT_LT(poseError(f.T_target_source, d.T_target_source), 1e-5);
}

// The binned 1-D density against the exact one: every density within 10⁻³ of the largest.
TEST(PointToPlane, BinnedDensityAgreesWithTheExact) {
  std::mt19937 rng(19);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(-40.0, 40.0);
  std::vector<double> r(5000);
  for (std::size_t i = 0; i < r.size(); ++i) r[i] = i % 4 == 0 ? u(rng) : g(rng);
  for (const bool loo : {true, false}) {
    const double h = 0.3;
    std::vector<double> exact(r.size()), binned(r.size());
    detail::density1dExact(r.data(), 5000, h, loo, exact.data());
    detail::density1dBinned(r.data(), 5000, h, loo, -45.0, 45.0, binned.data());
    double top = 0.0, worst = 0.0;
    for (std::size_t i = 0; i < r.size(); ++i) {
      top = std::max(top, exact[i]);
      worst = std::max(worst, std::abs(exact[i] - binned[i]));
    }
    EXPECT_LT(worst, 1e-3 * top) << loo;
  }
}

}  // namespace
}  // namespace kdereg

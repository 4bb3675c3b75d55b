// SPDX-License-Identifier: BSD-3-Clause
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "kdereg/density.h"
#include "kdereg/errors.h"
#include "test_utils.h"

namespace kdereg {
namespace {

// Brute force eq. 20 with a diagonal bandwidth, straight from the formula.
Eigen::VectorXd bruteForce(const Points& e, const Eigen::Vector3d& h, bool loo) {
  const Eigen::Index n = e.cols();
  Eigen::VectorXd f(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    double sum = 0.0;
    for (Eigen::Index j = 0; j < n; ++j) {
      if (loo && i == j) continue;
      double k = 1.0;
      for (int a = 0; a < 3; ++a) {
        const double u = (e(a, i) - e(a, j)) / h(a);
        k *= std::exp(-0.5 * u * u) / std::sqrt(2.0 * M_PI);
      }
      sum += k;
    }
    f(i) = sum / (static_cast<double>(loo ? n - 1 : n) * h.prod());
  }
  return f;
}

TEST(DensityWeights, MatchesTheFormulaOfEquation20) {
  std::mt19937 rng(10);
  const Points e = test::randomPoints(rng, 57, 2.0);
  const Eigen::Vector3d h(0.4, 0.7, 1.1);
  for (bool loo : {false, true}) {
    const Eigen::VectorXd fast = densityWeights(e, h, loo);
    const Eigen::VectorXd ref = bruteForce(e, h, loo);
    EXPECT_LT((fast - ref).cwiseAbs().maxCoeff(), 1e-12 * ref.maxCoeff()) << "loo " << loo;
  }
}

TEST(DensityWeights, LeaveOneOutGivesAnIsolatedOutlierNearZeroWeight) {
  std::mt19937 rng(11);
  Points e = test::addNoise(rng, Points::Zero(3, 100), 1.0);
  e.col(0) = Eigen::Vector3d(40, 0, 0);
  const Eigen::Vector3d h = Eigen::Vector3d::Constant(0.5);
  const Eigen::VectorXd self = densityWeights(e, h, false);
  const Eigen::VectorXd loo = densityWeights(e, h, true);
  // The paper's self term: 1/(n (2π)^{3/2} h³) for the isolated point.
  EXPECT_NEAR(self(0), 1.0 / (100 * std::pow(2 * M_PI, 1.5) * 0.125), 1e-15);
  EXPECT_LT(loo(0), 1e-100);
  EXPECT_GT(loo.tail(99).minCoeff(), 0.0);
}

TEST(SelectBandwidth, IsScottsRuleOnTheMadPerAxis) {
  std::mt19937 rng(12);
  Points e = test::randomPoints(rng, 101, 1.0);
  e.row(1) *= 5.0;
  DensityParams per_axis;
  per_axis.rule = BandwidthRule::RobustScottPerAxis;
  const Eigen::Vector3d h = selectBandwidth(e, per_axis);
  for (int a = 0; a < 3; ++a) {
    std::vector<double> v;
    for (Eigen::Index i = 0; i < e.cols(); ++i) v.push_back(e(a, i));
    std::sort(v.begin(), v.end());
    const double med = v[50];
    for (double& x : v) x = std::abs(x - med);
    std::sort(v.begin(), v.end());
    EXPECT_NEAR(h(a), 1.482602218505602 * v[50] * std::pow(101.0, -1.0 / 7.0), 1e-14);
  }
}

TEST(SelectBandwidth, IsotropicRuleIsRotationInvariantAndConsistent) {
  std::mt19937 rng(14);
  const Points e = test::addNoise(rng, Points::Zero(3, 20000), 2.0);
  const Eigen::Vector3d h = selectBandwidth(e, DensityParams{});
  EXPECT_DOUBLE_EQ(h(0), h(1));
  EXPECT_DOUBLE_EQ(h(0), h(2));
  // σ estimates the per-axis standard deviation of isotropic Gaussian residuals.
  EXPECT_NEAR(h(0) / std::pow(20000.0, -1.0 / 7.0), 2.0, 0.05);
  const Eigen::Matrix3d rot = test::randomTransform(rng).linear();
  const Eigen::Vector3d hr = selectBandwidth(rot * e, DensityParams{});
  EXPECT_NEAR(hr(0), h(0), 1e-9 * h(0));
}

// The isotropic rule's scale is the median distance from the converged spatial median: against a
// reference minimiser from 20000 plain Weiszfeld steps (linear convergence, to rounding here), the
// bandwidth agrees to 1e-12 (Weiszfeld stopped by its step size alone was ~1e-8 off).
TEST(SelectBandwidth, IsotropicScaleUsesTheConvergedSpatialMedian) {
  std::mt19937 rng(21);
  Points e = test::addNoise(rng, Points::Zero(3, 300), 1.0);
  e.row(2) *= 0.3;
  std::uniform_real_distribution<double> wide(-100.0, 100.0);
  for (Eigen::Index i = 0; i < 300; i += 5) e.col(i) = Eigen::Vector3d(wide(rng), wide(rng), wide(rng));
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (int it = 0; it < 20000; ++it) {
    const Eigen::VectorXd inv = (e.colwise() - m).colwise().norm().cwiseInverse().transpose();
    m = (e * inv) / inv.sum();
  }
  std::vector<double> d(300);
  for (Eigen::Index i = 0; i < 300; ++i) d[static_cast<std::size_t>(i)] = (e.col(i) - m).norm();
  std::sort(d.begin(), d.end());
  const double expected = 0.5 * (d[149] + d[150]) / 1.5381722544550 * std::pow(300.0, -1.0 / 7.0);
  EXPECT_NEAR(selectBandwidth(e, DensityParams{})(0), expected, 1e-12 * expected);
}

// A minimiser on a sample (the pull of the other six unit vectors is 0.105 < 1), away from the
// coordinate-wise start: found exactly, not approached (Weiszfeld: 4e-12 off after its stop).
TEST(SelectBandwidth, SpatialMedianOnASampleIsFoundExactly) {
  Points off(3, 7);
  off << 0, 2.7, -2.1, -0.5, -1.5, -0.5, 1.6,
         0, -0.4, 1.4, -0.6, -1.4, 2.8, -1.3,
         0, -1.4, -1.6, 2.5, 2.6, -0.7, -1.1;
  const Points e = off.colwise() + Eigen::Vector3d(0.2, 0.1, -0.3);
  std::vector<double> d(7);
  for (Eigen::Index i = 0; i < 7; ++i) d[static_cast<std::size_t>(i)] = off.col(i).norm();
  std::sort(d.begin(), d.end());
  const double expected = d[3] / 1.5381722544550 * std::pow(7.0, -1.0 / 7.0);
  EXPECT_NEAR(selectBandwidth(e, DensityParams{})(0), expected, 1e-14 * expected);
}

TEST(SelectBandwidth, GrossErrorsDoNotInflateIt) {
  std::mt19937 rng(13);
  Points e = test::addNoise(rng, Points::Zero(3, 200), 1.0);
  const Eigen::Vector3d clean = selectBandwidth(e, DensityParams{});
  for (int i = 0; i < 40; ++i) e.col(i) *= 100.0;
  const Eigen::Vector3d dirty = selectBandwidth(e, DensityParams{});
  EXPECT_LT(dirty.maxCoeff(), 1.5 * clean.maxCoeff());
}

TEST(SelectBandwidth, ZeroMadFallsBackToMeanDeviationThenToTheFloor) {
  Points e = Points::Zero(3, 10);
  e(0, 9) = 1.0;  // 9 of 10 residuals identical on x: MAD = 0
  DensityParams per_axis;
  per_axis.rule = BandwidthRule::RobustScottPerAxis;
  const Eigen::Vector3d h = selectBandwidth(e, per_axis, 1e-6);
  const double scott = std::pow(10.0, -1.0 / 7.0);
  EXPECT_NEAR(h(0), 1.2533141373155 * 0.1 * scott, 1e-12);
  EXPECT_NEAR(h(1), 1e-6 * scott, 1e-18);  // all equal on y: the floor
  EXPECT_GT(h.minCoeff(), 0.0);
  // Isotropic: the spatial median is the repeated value, so the median distance is 0 and the
  // mean distance 0.1 is used.
  const Eigen::Vector3d hi = selectBandwidth(e, DensityParams{}, 1e-6);
  EXPECT_NEAR(hi(0), 0.1 / 1.5957691216057 * scott, 1e-9);
  Points all_same = Points::Zero(3, 10);
  EXPECT_NEAR(selectBandwidth(all_same, DensityParams{}, 1e-6)(0), 1e-6 * scott, 1e-18);
}

// Above 2 · kBandwidthSample residuals σ comes from a subsample; a plain stride aliased with a
// periodic input order (every 4th pair an outlier, stride 4: a sample of outliers only, a
// bandwidth ~100× too wide; found at 2e7 pairs with every 10th an outlier).
TEST(SelectBandwidth, SubsampleDoesNotAliasWithAPeriodicOrder) {
  const Eigen::Index n = 4 * kBandwidthSample + 100;  // stride 4
  std::mt19937 rng(16);
  Points e = test::addNoise(rng, Points::Zero(3, n), 1.0);
  std::uniform_real_distribution<double> wide(-300.0, 300.0);
  for (Eigen::Index i = 0; i < n; i += 4) e.col(i) = Eigen::Vector3d(wide(rng), wide(rng), wide(rng));
  const double scott = std::pow(static_cast<double>(n), -1.0 / 7.0);
  const double sigma = selectBandwidth(e, DensityParams{})(0) / scott;
  EXPECT_GT(sigma, 0.8);  // 25% outliers inflate the robust scale a little, not 100×
  EXPECT_LT(sigma, 2.0);
}

TEST(SelectBandwidth, ScaleMultipliesTheRuleOnly) {
  std::mt19937 rng(15);
  const Points e = test::addNoise(rng, Points::Zero(3, 300), 1.0);
  DensityParams p;
  const Eigen::Vector3d h1 = selectBandwidth(e, p);
  p.bandwidth_scale = 2.0;
  EXPECT_NEAR(selectBandwidth(e, p)(0), 2.0 * h1(0), 1e-15);
  p.rule = BandwidthRule::RobustScottPerAxis;
  DensityParams per_axis;
  per_axis.rule = BandwidthRule::RobustScottPerAxis;
  EXPECT_TRUE(selectBandwidth(e, p).isApprox(2.0 * selectBandwidth(e, per_axis), 1e-15));
  p.bandwidth = 0.25;  // a fixed bandwidth is used as given
  EXPECT_EQ(selectBandwidth(e, p), Eigen::Vector3d::Constant(0.25));
  p.bandwidth = 0.0;
  for (double bad : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    p.bandwidth_scale = bad;
    EXPECT_THROW(selectBandwidth(e, p), InvalidInput) << bad;
  }
}

TEST(SelectBandwidth, FixedBandwidthAndInvalidValues) {
  DensityParams p;
  p.bandwidth = 0.25;
  EXPECT_EQ(selectBandwidth(Points::Zero(3, 5), p), Eigen::Vector3d::Constant(0.25));
  p.bandwidth = -1.0;
  EXPECT_THROW(selectBandwidth(Points::Zero(3, 5), p), InvalidInput);
  p.bandwidth = std::nan("");
  EXPECT_THROW(selectBandwidth(Points::Zero(3, 5), p), InvalidInput);
  EXPECT_THROW(densityWeights(Points::Zero(3, 5), Eigen::Vector3d(1, 0, 1), true), InvalidInput);
  EXPECT_THROW(densityWeights(Points::Zero(3, 1), Eigen::Vector3d::Ones(), true), InvalidInput);
}

}  // namespace
}  // namespace kdereg

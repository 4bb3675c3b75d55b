// SPDX-License-Identifier: BSD-3-Clause
#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <random>
#include <vector>

#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "kdereg/robust_start.h"
#include "test_utils.h"

namespace kdereg {
namespace {

struct Problem {
  Eigen::Isometry3d truth;
  Points source, target;
  std::vector<Eigen::Index> outliers;
};

// Points in a cube of half-size 100, σ = 1 noise, a `fraction` of the targets replaced by points
// uniform in the targets' bounding box.
Problem makeUniformOutliers(unsigned seed, Eigen::Index n, double fraction) {
  std::mt19937 rng(seed);
  Problem p;
  p.truth = test::randomTransform(rng, 500.0);
  p.source = test::randomPoints(rng, n, 100.0);
  const Points clean = test::transformPoints(p.truth, p.source);
  p.target = test::addNoise(rng, clean, 1.0);
  std::vector<Eigen::Index> idx(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) idx[static_cast<std::size_t>(i)] = i;
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(static_cast<std::size_t>(std::lround(fraction * static_cast<double>(n))));
  const Eigen::Vector3d lo = clean.rowwise().minCoeff(), hi = clean.rowwise().maxCoeff();
  for (Eigen::Index i : idx) {
    for (int k = 0; k < 3; ++k) p.target(k, i) = std::uniform_real_distribution<double>(lo(k), hi(k))(rng);
  }
  p.outliers = idx;
  return p;
}

double medianOf(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return 0.5 * (v[(v.size() - 1) / 2] + v[v.size() / 2]);
}

TEST(ConsensusStart, FindsTheTransformAmong70PercentUniformOutliers) {
  for (unsigned seed = 0; seed < 10; ++seed) {
    const Problem p = makeUniformOutliers(seed, 150, 0.7);
    const ConsensusResult c = consensusStart(p.source, p.target, Eigen::VectorXd(), {}, 1e-7);
    EXPECT_LT(rotationAngle(c.T_target_source, p.truth), 0.01) << "seed " << seed;
    EXPECT_GE(c.accepted, 40u) << "seed " << seed;  // 45 inliers
    EXPECT_LE(c.accepted, 50u) << "seed " << seed;
  }
}

TEST(ConsensusStart, IsDeterministicForAGivenSeed) {
  const Problem p = makeUniformOutliers(3, 100, 0.5);
  const ConsensusResult a = consensusStart(p.source, p.target, Eigen::VectorXd(), {}, 1e-7);
  const ConsensusResult b = consensusStart(p.source, p.target, Eigen::VectorXd(), {}, 1e-7);
  EXPECT_EQ(a.T_target_source.matrix(), b.T_target_source.matrix());
  EXPECT_EQ(a.samples, b.samples);
}

TEST(ConsensusStart, StopsEarlyOnCleanData) {
  const Problem p = makeUniformOutliers(4, 200, 0.0);
  const ConsensusResult c = consensusStart(p.source, p.target, Eigen::VectorXd(), {}, 1e-7);
  EXPECT_EQ(c.samples, ConsensusParams{}.min_samples);
  EXPECT_GE(c.accepted, 196u);
}

TEST(ConsensusStart, RejectsBadInput) {
  const Problem p = makeUniformOutliers(5, 20, 0.0);
  EXPECT_THROW(consensusStart(p.source.leftCols(5), p.target.leftCols(5), Eigen::VectorXd(), {}, 1e-7),
               InvalidInput);
  ConsensusParams bad;
  bad.confidence = 1.0;
  EXPECT_THROW(consensusStart(p.source, p.target, Eigen::VectorXd(), bad, 1e-7), InvalidInput);
  EXPECT_THROW(consensusStart(p.source, p.target.leftCols(19), Eigen::VectorXd(), {}, 1e-7),
               InvalidInput);
}

TEST(RefitAccepted, RejectsExactlyTheFarOutliersAndEqualsLeastSquaresOnTheRest) {
  const Problem p = makeUniformOutliers(6, 150, 0.2);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(150);
  Eigen::VectorXd w = ones;
  for (Eigen::Index i : p.outliers) w(i) = 0.0;
  const AcceptanceResult a = refitAccepted(p.source, p.target, p.truth, w, Eigen::VectorXd(), {}, 1e-7);
  ASSERT_TRUE(a.converged);
  std::size_t rejected_outliers = 0;
  for (Eigen::Index i : p.outliers) rejected_outliers += !a.accepted[static_cast<std::size_t>(i)];
  EXPECT_EQ(rejected_outliers, p.outliers.size());  // uniform outliers are far from σ = 1
  EXPECT_GE(a.accepted_count, 117u);                 // 120 inliers, 0.1% expected loss
  Eigen::VectorXd acc(150);
  for (Eigen::Index i = 0; i < 150; ++i) acc(i) = a.accepted[static_cast<std::size_t>(i)] ? 1.0 : 0.0;
  EXPECT_TRUE(test::posesNear(a.T_target_source, fitRigid(p.source, p.target, acc), 1e-12, 1e-9));
  // Σ estimates the per-axis noise variance 1.
  EXPECT_NEAR(a.covariance.trace() / 3.0, 1.0, 0.25);
}

// refitAccepted() is the estimator's acceptance stage: a pair with a non-finite coordinate is
// skipped (not accepted, weight 0) and the refit on the others equals the refit without it.
TEST(RefitAccepted, SkipsNonFinitePairsAsTheEstimatorDoes) {
  const Problem p = makeUniformOutliers(6, 150, 0.2);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(150);
  Points s = p.source;
  s(1, 17) = std::numeric_limits<double>::quiet_NaN();
  const AcceptanceResult a = refitAccepted(s, p.target, p.truth, ones, Eigen::VectorXd(), {}, 1e-7);
  EXPECT_FALSE(a.accepted[17]);
  EXPECT_EQ(a.weights(17), 0.0);
  ASSERT_TRUE(a.T_target_source.matrix().allFinite());
  Points s2(3, 149), t2(3, 149);
  for (Eigen::Index i = 0, j = 0; i < 150; ++i) {
    if (i == 17) continue;
    s2.col(j) = p.source.col(i);
    t2.col(j++) = p.target.col(i);
  }
  const AcceptanceResult b =
      refitAccepted(s2, t2, p.truth, Eigen::VectorXd::Ones(149), Eigen::VectorXd(), {}, 1e-7);
  EXPECT_EQ(a.accepted_count, b.accepted_count);
  EXPECT_TRUE(test::posesNear(a.T_target_source, b.T_target_source, 1e-12, 1e-9));
}

// Round 0's Σ from a start covariance of m pairs gets the same small-sample correction as every
// later round's: passing m is the same as passing the corrected matrix with no count.
TEST(RefitAccepted, CorrectsTheStartCovarianceForItsPairCount) {
  const Problem p = makeUniformOutliers(8, 60, 0.5);
  std::vector<bool> inlier(60, true);
  for (Eigen::Index i : p.outliers) inlier[static_cast<std::size_t>(i)] = false;
  Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
  std::size_t m = 0;
  for (Eigen::Index i = 0; i < 60; ++i) {
    if (!inlier[static_cast<std::size_t>(i)]) continue;
    const Eigen::Vector3d e = p.truth * p.source.col(i) - p.target.col(i);
    s += e * e.transpose();
    ++m;
  }
  ASSERT_EQ(m, 30u);
  s /= static_cast<double>(m);
  s(2, 2) *= 0.05;  // one axis far too short, as a small sample can make it
  const AcceptanceParams params;  // shrinkage_pairs 12
  const double md = static_cast<double>(m), rho = std::min(1.0, params.shrinkage_pairs / md);
  const Eigen::Matrix3d dof = s * (md / (md - 2.0));
  const Eigen::Matrix3d corrected =
      (1.0 - rho) * dof + rho * (dof.trace() / 3.0) * Eigen::Matrix3d::Identity();
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(60);
  const AcceptanceResult given = refitAccepted(p.source, p.target, p.truth, ones, Eigen::VectorXd(),
                                               params, 1e-7, kDefaultDegeneracyRatio, s, m);
  const AcceptanceResult manual = refitAccepted(p.source, p.target, p.truth, ones, Eigen::VectorXd(),
                                                params, 1e-7, kDefaultDegeneracyRatio, corrected, 0);
  EXPECT_EQ(given.accepted, manual.accepted);
  EXPECT_EQ(given.T_target_source.matrix(), manual.T_target_source.matrix());
  EXPECT_EQ(given.covariance, manual.covariance);
  // The correction is not a no-op here: round 0 accepts a different set, so the first fit differs.
  AcceptanceParams one = params;
  one.max_rounds = 1;
  one.adaptive_loss = false;
  const AcceptanceResult g1 = refitAccepted(p.source, p.target, p.truth, ones, Eigen::VectorXd(), one,
                                            1e-7, kDefaultDegeneracyRatio, s, m);
  const AcceptanceResult r1 = refitAccepted(p.source, p.target, p.truth, ones, Eigen::VectorXd(), one,
                                            1e-7, kDefaultDegeneracyRatio, s, 0);
  EXPECT_NE(g1.T_target_source.matrix(), r1.T_target_source.matrix());
}

TEST(RefitAccepted, RejectsBadOptions) {
  const Problem p = makeUniformOutliers(7, 30, 0.0);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(30);
  AcceptanceParams bad;
  bad.threshold = 0.0;
  EXPECT_THROW(refitAccepted(p.source, p.target, p.truth, ones, Eigen::VectorXd(), bad, 1e-7), InvalidInput);
  EXPECT_THROW(refitAccepted(p.source, p.target, p.truth, Eigen::VectorXd::Zero(30), Eigen::VectorXd(), {}, 1e-7),
               InvalidInput);
}

// A quick subset of docs/ACCURACY.md's sweep as a regression check (orderings, fixed seeds).
TEST(AccuracyRegression, DefaultMatchesLeastSquaresOnCleanDataAndBeatsThePaperWithOutliers) {
  std::vector<double> lse0, def0, paper20, def20, loo20, def70, hb80;
  for (unsigned seed = 0; seed < 15; ++seed) {
    const Problem clean = makeUniformOutliers(1000 + seed, 150, 0.0);
    lse0.push_back(rotationAngle(estimate(clean.source, clean.target, Params::leastSquares()).T_target_source, clean.truth));
    def0.push_back(rotationAngle(estimate(clean.source, clean.target).T_target_source, clean.truth));
    const Problem o20 = makeUniformOutliers(2000 + seed, 150, 0.2);
    paper20.push_back(rotationAngle(estimate(o20.source, o20.target, Params::paper()).T_target_source, o20.truth));
    Params loo;
    loo.consensus.enabled = false;
    loo.acceptance.enabled = false;
    loo20.push_back(rotationAngle(estimate(o20.source, o20.target, loo).T_target_source, o20.truth));
    def20.push_back(rotationAngle(estimate(o20.source, o20.target).T_target_source, o20.truth));
    const Problem o70 = makeUniformOutliers(3000 + seed, 150, 0.7);
    def70.push_back(rotationAngle(estimate(o70.source, o70.target).T_target_source, o70.truth));
    const Problem o80 = makeUniformOutliers(4000 + seed, 150, 0.8);
    hb80.push_back(rotationAngle(estimate(o80.source, o80.target, Params::highBreakdown()).T_target_source, o80.truth));
  }
  // On clean data the default is least squares unless the acceptance rule drops a tail inlier (at
  // the 99.9% rule one seed of these 15 dropped one pair) or the adaptive loss picks a robust loss;
  // the 5% target is measured on 50 seeds per cell in docs/ACCURACY.md.
  EXPECT_LE(medianOf(def0), 1.15 * medianOf(lse0));
  EXPECT_LT(medianOf(def20), medianOf(loo20));
  EXPECT_LT(medianOf(loo20), medianOf(paper20));
  EXPECT_LT(medianOf(def70), 3.0 * medianOf(def0));
  EXPECT_LT(medianOf(hb80), 3.0 * medianOf(def0));
}

// Student-t₃ noise on every coordinate (no outliers), n = 150: the adaptive final loss picks a
// robust loss and beats least squares on the accepted pairs; on Gaussian noise it mostly stays
// least squares and costs nothing measurable. (The 1.1× target is measured on 50 seeds per cell in
// docs/ACCURACY.md.)
TEST(AccuracyRegression, AdaptiveLossHelpsHeavyTailsAndKeepsGaussianEfficiency) {
  Params ls;
  ls.acceptance.adaptive_loss = false;
  std::vector<double> t3_ls, t3_ad, g_ls, g_ad;
  int t3_robust = 0, g_robust = 0;
  for (unsigned seed = 0; seed < 40; ++seed) {
    std::mt19937 rng(5000 + seed);
    const Eigen::Isometry3d truth = test::randomTransform(rng, 500.0);
    const Points source = test::randomPoints(rng, 150, 100.0);
    Points heavy = test::transformPoints(truth, source);
    std::student_t_distribution<double> t3(3.0);
    for (Eigen::Index i = 0; i < heavy.size(); ++i) heavy.data()[i] += t3(rng);
    const Points gauss = test::addNoise(rng, test::transformPoints(truth, source), 1.0);
    const Result a = estimate(source, heavy), b = estimate(source, heavy, ls);
    t3_ad.push_back(rotationAngle(a.T_target_source, truth));
    t3_ls.push_back(rotationAngle(b.T_target_source, truth));
    t3_robust += a.final_loss != FinalLoss::LeastSquares ? 1 : 0;
    // Weights: 0 for rejected pairs, in (0, 1] for accepted ones — or 0 under Tukey's biweight,
    // whose support ends inside the acceptance radius.
    for (Eigen::Index i = 0; i < 150; ++i) {
      if (a.accepted[static_cast<std::size_t>(i)]) {
        if (a.final_loss != FinalLoss::Tukey) {
          EXPECT_GT(a.weights(i), 0.0);
        }
        EXPECT_GE(a.weights(i), 0.0);
        EXPECT_LE(a.weights(i), 1.0);
      } else {
        EXPECT_EQ(a.weights(i), 0.0);
      }
    }
    const Result c = estimate(source, gauss), e = estimate(source, gauss, ls);
    g_ad.push_back(rotationAngle(c.T_target_source, truth));
    g_ls.push_back(rotationAngle(e.T_target_source, truth));
    g_robust += c.final_loss != FinalLoss::LeastSquares ? 1 : 0;
    EXPECT_EQ(c.accepted, e.accepted) << "the outlier decision does not depend on the loss";
  }
  // 40 seeds (at 15, the median ratio of the t3 errors swung between 0.8 and 1.0 with the
  // acceptance radius; measured at radius 6: 0.81, Gaussian 1.02, robust loss 40/40 and 12/40).
  EXPECT_GE(t3_robust, 35);
  EXPECT_LT(medianOf(t3_ad), 0.85 * medianOf(t3_ls));
  EXPECT_LE(g_robust, 18);
  EXPECT_LT(medianOf(g_ad), 1.05 * medianOf(g_ls));
}

TEST(Estimate, ReportsTheOutlierDecision) {
  const Problem p = makeUniformOutliers(8, 100, 0.3);
  const Result r = estimate(p.source, p.target);
  ASSERT_EQ(r.accepted.size(), 100u);
  for (Eigen::Index i : p.outliers) EXPECT_FALSE(r.accepted[static_cast<std::size_t>(i)]) << i;
  EXPECT_EQ(r.accepted_count, static_cast<std::size_t>(std::count(r.accepted.begin(), r.accepted.end(), true)));
  for (Eigen::Index i = 0; i < 100; ++i) EXPECT_EQ(r.weights(i), r.accepted[static_cast<std::size_t>(i)] ? 1.0 : 0.0);
  EXPECT_GT(r.consensus_samples, 0);
  // The paper preset runs neither step.
  const Result paper = estimate(p.source, p.target, Params::paper());
  EXPECT_TRUE(paper.accepted.empty());
  EXPECT_EQ(paper.consensus_samples, 0);
}

}  // namespace
}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
// The estimator's one driver (src/pipeline.cpp): every preset through the same stages, the
// consensus start and the loss' choice on a sample, the decisions and fits over all pairs.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "kdereg/density.h"
#include "kdereg/estimator.h"
#include "kdereg/fast_density.h"
#include "kdereg/robust_start.h"
#include "test_utils.h"

namespace kdereg {
namespace pipeline_test {
using test::posesNear;

struct Pairs {
  Eigen::Isometry3d truth;
  Points source, target;
  std::vector<bool> outlier;
};

// n pairs in a 300-unit cube, noise sigma per axis (Student-t with `dof` degrees of freedom when
// dof > 0, Gaussian otherwise), a fraction of the targets replaced by points uniform in the cube.
Pairs makePairs(unsigned seed, Eigen::Index n, double sigma, double outliers, double dof = 0.0) {
  std::mt19937 rng(seed);
  Pairs p;
  p.truth = test::randomTransform(rng, 500.0);
  p.source = test::randomPoints(rng, n, 300.0);
  p.target = test::transformPoints(p.truth, p.source);
  std::normal_distribution<double> g(0.0, sigma);
  std::student_t_distribution<double> t(dof > 0.0 ? dof : 1.0);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  p.outlier.assign(static_cast<std::size_t>(n), false);
  const Eigen::Vector3d lo = p.target.rowwise().minCoeff(), hi = p.target.rowwise().maxCoeff();
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a) p.target(a, i) += dof > 0.0 ? sigma * t(rng) : g(rng);
    if (u(rng) < outliers) {
      p.outlier[static_cast<std::size_t>(i)] = true;
      for (int a = 0; a < 3; ++a) p.target(a, i) = lo(a) + u(rng) * (hi(a) - lo(a));
    }
  }
  return p;
}

// The spread the estimator's scale floor is taken from: RMS distance of the targets to their mean.
double targetSpread(const Points& d) {
  return std::sqrt((d.colwise() - d.rowwise().mean()).squaredNorm() /
                   static_cast<double>(d.cols()));
}

// Below 2000 pairs the driver's stages are the public steps in order: least squares, the consensus
// start, the density rounds (bandwidth from the consensus scale), refitAccepted() from the
// consensus inliers' covariance with the adaptive loss (refitAccepted() is the driver's
// acceptance stage). The density rounds here sum their fits as fitRigid() does, the driver's in
// blocks, so the transforms agree to round-off, and the decisions exactly.
TEST(Pipeline, SmallSetsEqualThePublicStepsInOrder) {
  const Params params;
  for (unsigned seed = 0; seed < 5; ++seed) {
    const Pairs p = makePairs(seed, 150, 1.0, 0.3);
    const Result r = estimate(p.source, p.target, params);

    const double floor = 1e-9 * targetSpread(p.target);
    const ConsensusResult start =
        consensusStart(p.source, p.target, Eigen::VectorXd(), params.consensus, floor);
    DensityParams density = params.density;
    density.bandwidth = std::sqrt(start.covariance.trace() / 3.0) *
                        std::pow(static_cast<double>(start.accepted), -1.0 / 7.0);
    Eigen::Isometry3d t = start.T_target_source;
    Eigen::VectorXd w;
    for (int it = 0; it < params.max_iterations; ++it) {
      Points e(3, p.source.cols());
      for (Eigen::Index i = 0; i < e.cols(); ++i) {
        e.col(i) = t.linear() * p.source.col(i) + t.translation() - p.target.col(i);
      }
      const Eigen::Vector3d h = selectBandwidth(e, density, floor);
      w = evaluateDensity(e, h, params.density);
      w /= w.maxCoeff();
      const Eigen::Isometry3d next = fitRigid(p.source, p.target, w);
      const bool small = rotationAngle(next, t) < params.tolerance &&
                         (next.translation() - t.translation()).norm() <=
                             params.tolerance * targetSpread(p.target);
      t = next;
      if (small) break;
    }
    const AcceptanceResult a =
        refitAccepted(p.source, p.target, t, w, Eigen::VectorXd(), params.acceptance, floor,
                      params.degeneracy_ratio, start.covariance, start.accepted);
    EXPECT_TRUE(posesNear(r.T_target_source, a.T_target_source, 1e-12, 1e-9)) << "seed " << seed;
    EXPECT_EQ(r.accepted, a.accepted) << "seed " << seed;
    EXPECT_EQ(r.final_loss, a.loss) << "seed " << seed;
    EXPECT_EQ(r.consensus_samples, start.samples);
  }
}

// From 2000 pairs on Params{} takes the grid's density rounds; the exact evaluator takes the
// rounds on copied pairs. Both start from the consensus and end in the same acceptance rule, so
// the accepted pairs and the transforms agree.
TEST(Pipeline, DefaultOnTheGridAgreesWithTheExactDensity) {
  const Pairs p = makePairs(7, 4000, 1.0, 0.3);
  const Result grid = estimate(p.source, p.target, Params{});
  Params exact;
  exact.density.evaluator = DensityEvaluator::Exact;
  const Result reference = estimate(p.source, p.target, exact);
  EXPECT_TRUE(posesNear(grid.T_target_source, reference.T_target_source, 1e-6, 1e-4));
  std::size_t differ = 0;
  for (std::size_t i = 0; i < grid.accepted.size(); ++i) {
    differ += grid.accepted[i] != reference.accepted[i] ? 1 : 0;
  }
  EXPECT_EQ(grid.accepted.size(), reference.accepted.size());
  EXPECT_LE(differ, 2u);
  EXPECT_TRUE(posesNear(grid.T_target_source, p.truth, 1e-3, 0.1));
}

// Above 2048 pairs the consensus start works on a stratified sample of them. With 60% uniform
// outliers least squares (and Params::icp(), which starts from it) is far off; the consensus on
// the sample finds the inliers, and the rule over all pairs separates them.
TEST(Pipeline, ConsensusOnTheSampleSurvivesMostlyOutliersAtLargeN) {
  const Pairs p = makePairs(11, 30000, 1.0, 0.6);
  const Result r = estimate(p.source, p.target, Params{});
  EXPECT_GT(r.consensus_samples, 0);
  EXPECT_TRUE(posesNear(r.T_target_source, p.truth, 2e-4, 0.05));
  std::size_t inliers = 0, inliers_accepted = 0, outliers_accepted = 0;
  for (std::size_t i = 0; i < p.outlier.size(); ++i) {
    if (p.outlier[i]) {
      outliers_accepted += r.accepted[i] ? 1 : 0;
    } else {
      ++inliers;
      inliers_accepted += r.accepted[i] ? 1 : 0;
    }
  }
  EXPECT_GE(inliers_accepted, inliers - inliers / 1000);
  EXPECT_LE(outliers_accepted, p.outlier.size() / 100);
  EXPECT_EQ(r.accepted_count, inliers_accepted + outliers_accepted);
  const Result ls = estimate(p.source, p.target, Params::leastSquares());
  EXPECT_FALSE(posesNear(ls.T_target_source, p.truth, 1e-2, 5.0));
}

// With heavy-tailed noise the adaptive loss picks Huber or Tukey from the sample's accepted pairs;
// it is fitted over all pairs: the transform is the weighted fit of the returned weights (a fixed
// point of the reweighting), rejected pairs weigh 0 and the weights lie in [0, 1].
TEST(Pipeline, AdaptiveLossIsFittedOverAllPairsAtLargeN) {
  const Pairs p = makePairs(5, 30000, 1.0, 0.1, 3.0);
  const Result r = estimate(p.source, p.target, Params{});
  EXPECT_NE(r.final_loss, FinalLoss::LeastSquares);
  EXPECT_GT(r.final_loss_k, 0.0);
  EXPECT_TRUE(posesNear(fitRigid(p.source, p.target, r.weights), r.T_target_source, 1e-8, 1e-6));
  bool below_one = false;
  for (Eigen::Index i = 0; i < r.weights.size(); ++i) {
    if (!r.accepted[static_cast<std::size_t>(i)]) {
      EXPECT_EQ(r.weights(i), 0.0);
    }
    EXPECT_GE(r.weights(i), 0.0);
    EXPECT_LE(r.weights(i), 1.0);
    below_one = below_one || (r.accepted[static_cast<std::size_t>(i)] && r.weights(i) < 0.999);
  }
  EXPECT_TRUE(below_one);
  const Eigen::VectorXd e = ((r.T_target_source * p.source) - p.target).colwise().norm();
  EXPECT_NEAR(r.rms, std::sqrt(e.squaredNorm() / static_cast<double>(e.size())), 1e-9 * r.rms);
}

// Params::sampled_rounds: with the acceptance refit, the density rounds on the stratified sample
// of 1024–2047 pairs and the acceptance over all pairs give the transform of rounds over all
// pairs within 1e-5 rad and 1e-3 of the noise scale, at 10⁴ and 10⁶ pairs, 0 % and 30 % gross
// errors, for the plugin's preset and the defaults. The sample's fit alone, without the acceptance
// over all pairs, is several times further off at 10⁶ (its n is about 1000× smaller).
TEST(Pipeline, SampledRoundsAgreeWithRoundsOverAllPairs) {
  const double sigma = 0.5;
  for (const Eigen::Index n : {Eigen::Index(10000), Eigen::Index(1000000)}) {
    for (const double outliers : {0.0, 0.3}) {
      const Pairs p = makePairs(31, n, sigma, outliers);
      for (Params params : {Params::icp(), Params{}}) {
        const Result sampled = estimate(p.source, p.target, params);
        params.sampled_rounds = false;
        const Result all = estimate(p.source, p.target, params);
        EXPECT_TRUE(posesNear(sampled.T_target_source, all.T_target_source, 1e-5, 1e-3 * sigma))
            << n << " pairs, " << outliers << " outliers, consensus " << params.consensus.enabled;
        EXPECT_NEAR(static_cast<double>(sampled.accepted_count),
                    static_cast<double>(all.accepted_count), 1e-4 * static_cast<double>(n));
      }
    }
  }
}

}  // namespace pipeline_test
}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
// Numerical stress cases for the whole estimator (kdereg::estimate with the point-pair
// defaults Params{} and the ICP preset Params::icp()): every case either returns a correct result
// within the stated tolerance or throws the documented typed error. docs/RELIABILITY.md lists them.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <vector>

#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "pass_workspace.h"
#include "test_utils.h"

namespace kdereg {
namespace {

using test::posesNear;

struct Data {
  Eigen::Isometry3d truth;
  Points source, target;
};

// n pairs in a cube of half-size `extent` around `centre`, noise σ = 1e-3 · extent, a fraction of
// gross errors of 30σ.
Data makeData(std::uint32_t seed, Eigen::Index n, double extent, const Eigen::Vector3d& centre,
              double outliers) {
  std::mt19937 rng(seed);
  Data d;
  d.truth = test::randomTransform(rng, extent);
  d.source = test::randomPoints(rng, n, extent).colwise() + centre;
  d.target = test::addNoise(rng, test::transformPoints(d.truth, d.source), 1e-3 * extent);
  test::addGrossErrors(rng, d.target, outliers, 30e-3 * extent);
  return d;
}

const Params kPresets[] = {Params{}, Params::icp()};

// n pairs in a cube of half-size `extent` about the origin, noise σ = 1e-3 · extent, a fraction
// of gross errors that bias least squares (test::addBiasedGrossErrors); `inlier` flags the rest.
struct Biased : Data {
  Eigen::VectorXd inlier;
};

Biased makeBiased(std::uint32_t seed, Eigen::Index n, double extent, double outliers) {
  std::mt19937 rng(seed);
  Biased d;
  d.truth = test::randomTransform(rng, extent);
  d.source = test::randomPoints(rng, n, extent);
  d.target = test::addNoise(rng, test::transformPoints(d.truth, d.source), 1e-3 * extent);
  d.inlier = test::addBiasedGrossErrors(rng, d.source, d.target, outliers, 1e-3 * extent, extent);
  return d;
}

// The estimate's pose error (test::pointRms over the sources) within `factor` of the inlier
// oracle's (least squares on the inliers alone), where least squares on all pairs is at least 10×
// the oracle's: a check that least squares cannot pass.
::testing::AssertionResult nearTheOracle(const Eigen::Isometry3d& estimate, const Biased& d,
                                         double factor) {
  const double oracle = test::pointRms(fitRigid(d.source, d.target, d.inlier), d.truth, d.source);
  const double ls = test::pointRms(fitRigid(d.source, d.target), d.truth, d.source);
  const double err = test::pointRms(estimate, d.truth, d.source);
  if (!(ls >= 10.0 * oracle)) {
    return ::testing::AssertionFailure()
           << "least squares' error " << ls << " is below 10x the inlier oracle's " << oracle
           << ": the case cannot tell a robust estimate from least squares";
  }
  if (!(err <= factor * oracle)) {
    return ::testing::AssertionFailure() << "error " << err << " is above " << factor
                                         << "x the inlier oracle's " << oracle
                                         << " (least squares: " << ls << ")";
  }
  return ::testing::AssertionSuccess() << "error " << err / oracle << "x the oracle's";
}

// Millimetres 1e5 from the origin stored as float (a robot base frame far from the scanner's):
// the float spacing there is 0.0078 mm, the noise 0.5 mm, 20% gross errors.
TEST(Stress, FloatCoordinatesOffsetBy1e5) {
  Data d = makeData(1, 400, 500.0, Eigen::Vector3d(1e5, -1e5, 1e5), 0.2);
  d.source = d.source.cast<float>().cast<double>();
  d.target = d.target.cast<float>().cast<double>();
  for (const Params& p : kPresets) {
    const Result r = estimate(d.source, d.target, p);
    // Least squares on the 320 inliers with σ = 0.5 mm over a 500 mm cube: ~3e-5 rad.
    EXPECT_LT(rotationAngle(r.T_target_source, d.truth), 3e-4);
    const Eigen::Vector3d probe = d.source.rowwise().mean();
    EXPECT_LT((r.T_target_source * probe - d.truth * probe).norm(), 0.2);
  }
}

// Scales 2^-20 (~1e-6) and 2^20 (~1e6): multiplying every coordinate by a power of two is exact in
// floating point and every rule of the estimator is scale-equivariant, so the rotation must be
// bitwise the same and the translation exactly scaled. 1e-6 and 1e6 themselves: within 1e-9.
TEST(Stress, TinyAndHugeScalesGiveTheSameFit) {
  const Biased d = makeBiased(2, 200, 1.0, 0.2);
  for (const Params& p : kPresets) {
    const Result unit = estimate(d.source, d.target, p);
    ASSERT_TRUE(nearTheOracle(unit.T_target_source, d, 2.0));
    for (double scale : {std::ldexp(1.0, -20), std::ldexp(1.0, 20)}) {
      const Result r = estimate(scale * d.source, scale * d.target, p);
      EXPECT_EQ(r.T_target_source.linear(), unit.T_target_source.linear()) << scale;
      EXPECT_EQ(r.T_target_source.translation(), scale * unit.T_target_source.translation()) << scale;
      EXPECT_EQ(r.accepted, unit.accepted) << scale;
    }
    for (double scale : {1e-6, 1e6}) {
      const Result r = estimate(scale * d.source, scale * d.target, p);
      EXPECT_LT(rotationAngle(r.T_target_source, unit.T_target_source), 1e-9) << scale;
      EXPECT_LT((r.T_target_source.translation() / scale - unit.T_target_source.translation()).norm(),
                1e-9)
          << scale;
    }
  }
}

// Points on a line with 1e-9 of perpendicular jitter: rotation about the line is undetermined,
// so the documented DegenerateInput, not a guess.
TEST(Stress, NearCollinearSetIsRejected) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Points s(3, 100);
  for (Eigen::Index i = 0; i < s.cols(); ++i) {
    const double t = u(rng);
    s.col(i) = Eigen::Vector3d(t, 2.0 * t, -t) + 1e-9 * Eigen::Vector3d(u(rng), u(rng), u(rng));
  }
  const Eigen::Isometry3d truth = test::randomTransform(rng);
  const Points d = test::transformPoints(truth, s);
  for (const Params& p : kPresets) {
    EXPECT_THROW(estimate(s, d, p), DegenerateInput);
  }
}

// Exactly coplanar points (z = 0) fix the rotation: a correct result, with 20% gross errors.
TEST(Stress, CoplanarSetIsSolved) {
  Biased d = makeBiased(4, 200, 1.0, 0.0);
  d.source.row(2).setZero();
  std::mt19937 rng(4);
  d.target = test::addNoise(rng, test::transformPoints(d.truth, d.source), 1e-3);
  d.inlier = test::addBiasedGrossErrors(rng, d.source, d.target, 0.2, 1e-3, 1.0);
  for (const Params& p : kPresets) {
    EXPECT_TRUE(nearTheOracle(estimate(d.source, d.target, p).T_target_source, d, 2.0));
  }
}

// Every pair given twice (a common export bug): the same quality as the pairs once.
TEST(Stress, DuplicatedPairs) {
  const Biased d = makeBiased(5, 150, 1.0, 0.2);
  Biased twice_d = d;
  twice_d.source.resize(3, 300);
  twice_d.target.resize(3, 300);
  twice_d.inlier.resize(300);
  twice_d.source << d.source, d.source;
  twice_d.target << d.target, d.target;
  twice_d.inlier << d.inlier, d.inlier;
  for (const Params& p : kPresets) {
    const Result once = estimate(d.source, d.target, p);
    const Result twice = estimate(twice_d.source, twice_d.target, p);
    EXPECT_TRUE(nearTheOracle(once.T_target_source, d, 2.0));
    EXPECT_TRUE(nearTheOracle(twice.T_target_source, twice_d, 2.0));
    // The duplicates change the bandwidth (n is doubled), not the accepted set: the same fit.
    EXPECT_LT(test::pointRms(twice.T_target_source, once.T_target_source, d.source),
              0.1 * test::pointRms(once.T_target_source, d.truth, d.source));
  }
}

// 3, 4 and 5 noise-free pairs: below min_pairs_for_density the estimate is least squares, exact.
TEST(Stress, ThreeToFivePairsAreExact) {
  std::mt19937 rng(6);
  for (Eigen::Index n = 3; n <= 5; ++n) {
    const Points s = test::randomPoints(rng, n);
    const Eigen::Isometry3d truth = test::randomTransform(rng);
    for (const Params& p : kPresets) {
      const Result r = estimate(s, test::transformPoints(truth, s), p);
      EXPECT_TRUE(posesNear(r.T_target_source, truth, 1e-9, 1e-9)) << n;
      EXPECT_EQ(r.termination, Termination::TooFewPairs) << n;
    }
  }
}

// All pairs identical: no rotation is defined, DegenerateInput.
TEST(Stress, AllPairsIdenticalIsRejected) {
  const Points s = Points::Constant(3, 50, 0.25);
  const Points d = Points::Constant(3, 50, -1.5);
  for (const Params& p : kPresets) {
    EXPECT_THROW(estimate(s, d, p), DegenerateInput);
  }
}

// 1e6 pairs with one NaN and 10% gross errors: the NaN pair is skipped and counted, the rest is
// used, as well as by the inlier oracle.
TEST(Stress, MillionPairsWithOneNaN) {
  const Biased d = makeBiased(7, 1000000, 1.0, 0.1);
  Points source = d.source;
  source(1, 123456) = std::numeric_limits<double>::quiet_NaN();
  const Result r = estimate(source, d.target, Params::icp());
  EXPECT_EQ(r.skipped_nonfinite, 1u);
  EXPECT_EQ(r.used_pairs, 999999u);
  EXPECT_TRUE(std::isnan(r.residuals(123456)));
  EXPECT_EQ(r.weights(123456), 0.0);
  ASSERT_EQ(r.accepted.size(), 1000000u);
  EXPECT_FALSE(r.accepted[123456]);
  EXPECT_TRUE(nearTheOracle(r.T_target_source, d, 2.0));
}

// 1e6 pairs with 30% gross errors, the ICP preset (the large-n passes) and the defaults (the
// general path: consensus start, binned density): within 3x the inlier oracle's error.
TEST(Stress, MillionPairsWith30PercentGrossErrors) {
  const Biased d = makeBiased(12, 1000000, 1.0, 0.3);
  for (const Params& p : kPresets) {
    const Result r = estimate(d.source, d.target, p);
    EXPECT_TRUE(nearTheOracle(r.T_target_source, d, 3.0));
    EXPECT_EQ(r.used_pairs, 1000000u);
  }
}

// 10⁶ pairs of which 99 % have a NaN coordinate; of the 10⁴ finite ones 20 % are displaced by a
// common 100 σ (least squares follows them) and 5 % carry a zero prior and lie 1000 σ off. The
// subsample of the bandwidth rule and of the grid is drawn from the finite pairs with a positive
// prior, so it has its full size: the estimate is that of the 10⁴ finite pairs alone, the first
// bandwidth that of the positive-prior pairs alone, and the transform is as close to the truth as
// least squares on the inliers, where least squares on all finite pairs is 100× off. With a
// sample drawn over all 10⁶ pairs it would hold about 40 residuals (bandwidths off by percent), or
// none (InvalidInput).
TEST(Stress, MillionPairsMostlyNonFiniteStillEstimate) {
  constexpr Eigen::Index kPairs = 1000000, kFinite = 10000;
  const double sigma = 1e-3;
  std::mt19937 rng(11);
  const Eigen::Isometry3d truth = test::randomTransform(rng, 1.0);
  const Points fs = test::randomPoints(rng, kFinite);
  Points ft = test::addNoise(rng, test::transformPoints(truth, fs), sigma);
  Eigen::VectorXd fprior = Eigen::VectorXd::Ones(kFinite);
  std::vector<Eigen::Index> inliers;
  for (Eigen::Index j = 0; j < kFinite; ++j) {
    if (j % 20 == 7) {
      ft.col(j) += Eigen::Vector3d(0.0, 1.0, 0.0);
      fprior(j) = 0.0;
    } else if (j % 5 == 1) {
      ft.col(j) += Eigen::Vector3d(0.1, 0.0, 0.0);
    } else {
      inliers.push_back(j);
    }
  }
  // Finite pair j at position 100 j + (37 j mod 100), every other coordinate NaN.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  Points s = Points::Constant(3, kPairs, nan), t = Points::Constant(3, kPairs, nan);
  Eigen::VectorXd prior = Eigen::VectorXd::Ones(kPairs);
  for (Eigen::Index j = 0; j < kFinite; ++j) {
    const Eigen::Index k = 100 * j + (37 * j) % 100;
    s.col(k) = fs.col(j);
    t.col(k) = ft.col(j);
    prior(k) = fprior(j);
  }
  Points is(3, static_cast<Eigen::Index>(inliers.size())), it = is;
  for (std::size_t j = 0; j < inliers.size(); ++j) {
    is.col(static_cast<Eigen::Index>(j)) = fs.col(inliers[j]);
    it.col(static_cast<Eigen::Index>(j)) = ft.col(inliers[j]);
  }
  const Eigen::Isometry3d oracle = fitRigid(is, it);
  const Eigen::Isometry3d ls = fitRigid(fs, ft, fprior);
  const double oracle_t = test::translationError(oracle, truth);
  ASSERT_GT(test::translationError(ls, truth), 100.0 * oracle_t);
  // The positive-prior pairs alone, for the first round's bandwidth.
  Points ps(3, (fprior.array() > 0.0).count()), pt(3, ps.cols());
  for (Eigen::Index j = 0, c = 0; j < kFinite; ++j) {
    if (fprior(j) == 0.0) continue;
    ps.col(c) = fs.col(j);
    pt.col(c++) = ft.col(j);
  }
  for (double fixed : {0.0, 2.0 * sigma}) {
    Params p = Params::icp();
    p.density.bandwidth = fixed;
    const Result r = estimate(s, t, p, prior);
    EXPECT_EQ(r.skipped_nonfinite, static_cast<std::size_t>(kPairs - kFinite));
    EXPECT_EQ(r.used_pairs, static_cast<std::size_t>(kFinite));
    const Result alone = estimate(fs, ft, p, fprior);
    ASSERT_EQ(r.bandwidths.size(), alone.bandwidths.size());
    for (std::size_t k = 0; k < r.bandwidths.size(); ++k) {
      EXPECT_LT((r.bandwidths[k] - alone.bandwidths[k]).norm(), 1e-9 * alone.bandwidths[k].norm())
          << "round " << k << ", bandwidth " << fixed;
    }
    EXPECT_TRUE(posesNear(r.T_target_source, alone.T_target_source, 1e-9, 1e-9)) << fixed;
    if (fixed == 0.0) {
      // With every round over all pairs (the sampled rounds draw their sample from the usable
      // pairs, zero priors included, so their bandwidth sample differs from the positive pairs').
      Params all = p;
      all.sampled_rounds = false;
      const Result r_all = estimate(s, t, all, prior);
      const Result positive = estimate(ps, pt, all);
      EXPECT_LT((r_all.bandwidths[0] - positive.bandwidths[0]).norm(),
                1e-9 * positive.bandwidths[0].norm());
    }
    EXPECT_LT(test::translationError(r.T_target_source, truth), 3.0 * oracle_t) << fixed;
    EXPECT_LT(rotationAngle(r.T_target_source, truth), 3.0 * rotationAngle(oracle, truth))
        << fixed;
  }
}

// Pairs whose density weights concentrate on a collinear subset after the first round. The
// inliers' sources lie on the x axis (noise σ = 1e-3 on their targets); the outliers' residuals
// under the truth are the points g of a lattice of spacing `spacing` (|index| ≤ half on x and z, ≤ levels
// on y, none within 2 spacings of 0), noise-free, and follow a rotation by κ about y, g = κ y × s
// on x and z, so least squares tilts about y and spreads the inliers' residuals along z. Round 1's
// bandwidth is then wider than the lattice and the outliers weigh in (their sources span 3-D);
// under round 1's fit the bandwidth falls to the noise's, every outlier is alone, its weight 0
// (leave-one-out), and round 2's weighted sources are collinear: DegenerateWeights.
struct Collinear : Data {
  Eigen::Index line = 0;  // the inliers are pairs 0..line-1
};

Collinear collinearAfterRoundOne(std::uint32_t seed, Eigen::Index line, int half, int levels,
                                 double spacing) {
  constexpr double sigma = 1e-3;
  const double kappa = half * spacing;  // so that the outliers' sources span [-1, 1] on x and z
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Collinear c;
  c.line = line;
  c.truth = test::randomTransform(rng, 1.0);
  std::vector<Eigen::Vector3d> src, off;
  for (Eigen::Index k = 0; k < line; ++k) {
    src.emplace_back(u(rng), 0.0, 0.0);
    off.emplace_back(Eigen::Vector3d::Zero());
  }
  for (int i = -half; i <= half; ++i) {
    for (int j = -levels; j <= levels; ++j) {
      for (int k = -half; k <= half; ++k) {
        if (std::max({std::abs(i), std::abs(j), std::abs(k)}) <= 2) continue;
        const Eigen::Vector3d g = spacing * Eigen::Vector3d(i, j, k);
        src.emplace_back(-g.z() / kappa, u(rng), g.x() / kappa);  // κ y × s = (g.x, 0, g.z)
        off.push_back(g);
      }
    }
  }
  const auto n = static_cast<Eigen::Index>(src.size());
  c.source.resize(3, n);
  for (Eigen::Index k = 0; k < n; ++k) c.source.col(k) = src[static_cast<std::size_t>(k)];
  c.target = test::transformPoints(c.truth, c.source);
  const Points noisy = test::addNoise(rng, c.target.leftCols(line), sigma);
  c.target.leftCols(line) = noisy;
  for (Eigen::Index k = line; k < n; ++k) {  // residual R s + t − d = R g
    c.target.col(k) -= c.truth.linear() * off[static_cast<std::size_t>(k)];
  }
  return c;
}

// A round whose weights are degenerate ends the rounds with the previous one kept; with the
// acceptance refit on, the refit starts from the kept round's acceptance start, so the result is
// the one of the same problem stopped after that round (max_iterations = the kept rounds), bit for
// bit. In the large-n passes (2.1e5 pairs) the kept round's start is summed again (its pass did not
// sum it); the general path (1.6e3 pairs) keeps the round's weights. The outliers are rejected and
// the inliers accepted.
TEST(Stress, DegenerateWeightsRefitFromTheKeptRound) {
  struct Size {
    Eigen::Index line;
    int half, levels;
    double spacing;
  };
  for (const Size& size : {Size{170000, 20, 12, 5e-3}, Size{1000, 5, 2, 2e-2}}) {
    const Collinear c = collinearAfterRoundOne(13, size.line, size.half, size.levels, size.spacing);
    const Eigen::Index n = c.source.cols();
    {
      const Params p = Params::icp();
      const Result r = estimate(c.source, c.target, p);
      ASSERT_EQ(r.termination, Termination::DegenerateWeights) << n;
      ASSERT_GE(r.iterations, 1) << n;
      Params stopped = p;
      stopped.max_iterations = r.iterations;
      const Result ref = estimate(c.source, c.target, stopped);
      EXPECT_EQ(r.T_target_source.matrix(), ref.T_target_source.matrix()) << n;
      EXPECT_EQ(r.accepted, ref.accepted) << n;
      EXPECT_EQ(r.residual_covariance, ref.residual_covariance) << n;
      EXPECT_EQ(r.weights, ref.weights) << n;
      ASSERT_EQ(r.accepted.size(), static_cast<std::size_t>(n));
      // The flags are the rule e' Σ⁻¹ e ≤ c² under the returned transform and covariance (up to
      // round-off at the boundary); nearly all inliers pass, nearly no outlier (the rotation about
      // the line is set by the outliers' small weights in round 1, so one may fit by chance).
      const Eigen::Matrix3d inv = r.residual_covariance.inverse();
      const Points e = test::transformPoints(r.T_target_source, c.source) - c.target;
      std::size_t line_accepted = 0, outliers_accepted = 0, off_rule = 0;
      for (Eigen::Index k = 0; k < n; ++k) {
        const bool accepted = r.accepted[static_cast<std::size_t>(k)];
        (k < c.line ? line_accepted : outliers_accepted) += accepted ? 1 : 0;
        const double d2 = e.col(k).dot(inv * e.col(k));
        const double c2 = p.acceptance.threshold * p.acceptance.threshold;
        off_rule += accepted != (d2 <= c2) && std::abs(d2 - c2) > 1e-9 * c2 ? 1 : 0;
      }
      EXPECT_EQ(off_rule, 0u) << n;
      EXPECT_LE(outliers_accepted, static_cast<std::size_t>(1e-3 * static_cast<double>(n - c.line)))
          << n;
      EXPECT_GE(line_accepted, static_cast<std::size_t>(0.98 * static_cast<double>(c.line))) << n;
      EXPECT_EQ(r.accepted_count, line_accepted + outliers_accepted) << n;
    }
  }
}

// The large-n passes keep their buffers across the calls of one thread, but a call whose density
// grid outgrew the keep limit frees it on return: what a thread holds afterwards is bounded as
// src/pass_workspace.h states. A small fixed bandwidth makes the grid above 2^20 nodes.
TEST(Stress, PassWorkspaceIsBoundedAfterALargeGrid) {
  constexpr Eigen::Index kPairs = 1500000;
  const double sigma = 1e-3;
  std::mt19937 rng(5);
  const Eigen::Isometry3d truth = test::randomTransform(rng, 1.0);
  const Points s = test::randomPoints(rng, kPairs);
  const Points t = test::addNoise(rng, test::transformPoints(truth, s), sigma);
  Params p = Params::icp();
  p.density.bandwidth = sigma / 10.0;
  const Result r = estimate(s, t, p);
  EXPECT_LT(test::translationError(r.T_target_source, truth), 10.0 * sigma);
  const detail::PassWorkspace& ws = detail::passWorkspace();
  ASSERT_GT(ws.largest_grid, detail::kKeptGridNodes) << "the test no longer makes a large grid";
  const std::size_t bound = detail::kKeptStateBytes +
                            (ws.counts.size() + 2) * sizeof(double) * detail::kKeptGridNodes +
                            detail::kKeptGridNodes;
  EXPECT_LE(ws.bytes(), bound);
}

// The order of the pairs does not matter beyond round-off: a random permutation gives the same
// transform (the consensus start draws by index, so it may visit other samples, but it must end
// at the same accepted set) and the same per-pair decisions.
TEST(Stress, OrderOfThePairsDoesNotMatter) {
  const Data d = makeData(8, 300, 1.0, Eigen::Vector3d::Zero(), 0.3);
  std::vector<Eigen::Index> perm(300);
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), std::mt19937(9));
  Points s(3, 300), t(3, 300);
  for (Eigen::Index i = 0; i < 300; ++i) {
    s.col(i) = d.source.col(perm[static_cast<std::size_t>(i)]);
    t.col(i) = d.target.col(perm[static_cast<std::size_t>(i)]);
  }
  for (const Params& p : kPresets) {
    const Result a = estimate(d.source, d.target, p);
    const Result b = estimate(s, t, p);
    EXPECT_LT(rotationAngle(a.T_target_source, b.T_target_source), 1e-12);
    EXPECT_LT((a.T_target_source.translation() - b.T_target_source.translation()).norm(), 1e-12);
    ASSERT_EQ(b.accepted.size(), 300u);
    for (Eigen::Index i = 0; i < 300; ++i) {
      EXPECT_EQ(b.accepted[static_cast<std::size_t>(i)],
                a.accepted[static_cast<std::size_t>(perm[static_cast<std::size_t>(i)])]);
    }
  }
}

}  // namespace
}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
// The fast density evaluators against the exact sum, and determinism across thread counts.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "kdereg/density.h"
#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "fixed_point.h"
#include "kdereg/fast_density.h"
#include "test_utils.h"

namespace kdereg {
namespace {

struct Pairs {
  Points source, target;
  Eigen::Isometry3d truth;
  double sigma;
};

// n pairs in a 2 m cube, isotropic noise sigma, a fraction replaced by targets uniform in the
// targets' cube (gross errors up to metres, i.e. ~100 sigma and more).
Pairs makePairs(std::uint32_t seed, Eigen::Index n, double outlier_fraction, double sigma = 0.01) {
  std::mt19937 rng(seed);
  Pairs p;
  p.sigma = sigma;
  p.truth = test::randomTransform(rng, 2.0);
  p.source = test::randomPoints(rng, n, 1.0);
  p.target = test::addNoise(rng, test::transformPoints(p.truth, p.source), sigma);
  const Points junk = test::transformPoints(p.truth, test::randomPoints(rng, n, 1.0));
  std::uniform_real_distribution<double> coin(0.0, 1.0);
  for (Eigen::Index i = 0; i < n; ++i) {
    if (coin(rng) < outlier_fraction) p.target.col(i) = junk.col(i);
  }
  return p;
}

Points residualsOf(const Eigen::Isometry3d& t, const Pairs& p) {
  return (t.linear() * p.source).colwise() + t.translation() - p.target;
}

struct Case {
  double outliers;
  bool leave_one_out;
};

class BinnedVsExact : public ::testing::TestWithParam<Case> {};

// The binned evaluator's accuracy bound: at n = 10⁴, max |f_binned − f_exact| ≤ 1% of
// max f_exact, on the residuals of the least-squares start (what the first round sees) and at
// the truth.
TEST_P(BinnedVsExact, WeightsWithinOnePercentOfTheMaximum) {
  const Case c = GetParam();
  const Pairs p = makePairs(5, 10000, c.outliers);
  for (const Eigen::Isometry3d& t : {fitRigid(p.source, p.target), p.truth}) {
    const Points e = residualsOf(t, p);
    const Eigen::Vector3d h = selectBandwidth(e, DensityParams{});
    const Eigen::VectorXd exact = densityWeights(e, h, c.leave_one_out);
    BinnedDensityStats stats;
    const Eigen::VectorXd binned =
        densityWeightsBinned(e, h, c.leave_one_out, BinnedDensityOptions{}, &stats);
    const double err = (binned - exact).cwiseAbs().maxCoeff() / exact.maxCoeff();
    EXPECT_LE(err, 0.01) << "grid " << stats.grid_nodes[0] << "x" << stats.grid_nodes[1] << "x"
                         << stats.grid_nodes[2] << ", exact path " << stats.exact;
    EXPECT_EQ(stats.interpolated + stats.exact, e.cols());
    // Trilinear (the estimator's rounds): the error the header states, about 1.1% of the peak.
    BinnedDensityOptions linear;
    linear.cubic_interpolation = false;
    const Eigen::VectorXd lin = densityWeightsBinned(e, h, c.leave_one_out, linear);
    EXPECT_LE((lin - exact).cwiseAbs().maxCoeff() / exact.maxCoeff(), 0.015);
  }
}

// The resulting transforms: < 1e-5 rad and < 1e-3 of the noise scale apart, for the paper's
// density iteration (where the weights enter the fit directly), the defaults, and the ICP preset.
// Binned weights with the paper's and the ICP preset take the large-n passes (estimate(const
// PairView&)), whose density is trilinear and leaves residuals outside the grid unsummed.
TEST_P(BinnedVsExact, TransformsAgree) {
  const Case c = GetParam();
  const Pairs p = makePairs(6, 10000, c.outliers);
  for (Params params : {Params::paper(), Params(), Params::icp()}) {
    params.density.leave_one_out = c.leave_one_out;
    params.density.evaluator = DensityEvaluator::Exact;
    const Result exact = estimate(p.source, p.target, params);
    params.density.evaluator = DensityEvaluator::Binned;
    const Result binned = estimate(p.source, p.target, params);
    EXPECT_TRUE(test::posesNear(binned.T_target_source, exact.T_target_source, 1e-5,
                                1e-3 * p.sigma));
  }
}

// A density round that converges before the last one ends the rounds early; the acceptance rule
// then starts from that round's selection, which the large-n passes sum in a second pass over the
// same grid. A loose tolerance makes the second round converge; with one refit round the accepted
// set is the rule's second decision, one refit from that start. The rounds over all pairs
// (sampled_rounds off), where the exact path sees the same residuals.
TEST(FastDensity, EarlyStopInTheLargeNPassesStartsTheAcceptanceAsTheExactPath) {
  const Pairs p = makePairs(7, 10000, 0.2);
  Params params = Params::icp();
  params.tolerance = 1e-2;
  params.acceptance.max_rounds = 1;
  params.sampled_rounds = false;
  params.density.evaluator = DensityEvaluator::Exact;
  const Result exact = estimate(p.source, p.target, params);
  params.density.evaluator = DensityEvaluator::Binned;
  const Result binned = estimate(p.source, p.target, params);
  ASSERT_EQ(binned.termination, Termination::Converged);
  EXPECT_LT(binned.iterations, params.max_iterations);
  EXPECT_EQ(binned.iterations, exact.iterations);
  EXPECT_TRUE(test::posesNear(binned.T_target_source, exact.T_target_source, 1e-5,
                              1e-3 * p.sigma));
  EXPECT_NEAR(static_cast<double>(binned.accepted_count),
              static_cast<double>(exact.accepted_count), 1e-3 * 10000);
}

INSTANTIATE_TEST_SUITE_P(
    FastDensity, BinnedVsExact,
    ::testing::Values(Case{0.0, true}, Case{0.0, false}, Case{0.3, true}, Case{0.3, false}),
    [](const ::testing::TestParamInfo<Case>& param_info) {
      return std::string(param_info.param.outliers > 0 ? "Outliers30" : "Clean") +
             (param_info.param.leave_one_out ? "LeaveOneOut" : "SelfInclusive");
    });

// Gross errors far from the bulk are summed exactly and do not enlarge the grid.
TEST(FastDensity, FarOutliersGoToTheExactPathAndKeepTheGridSmall) {
  std::mt19937 rng(7);
  Points e = test::addNoise(rng, Points::Zero(3, 20000), 1.0);
  std::uniform_real_distribution<double> far(-1e4, 1e4);
  for (Eigen::Index i = 0; i < 2000; ++i) e.col(i) = Eigen::Vector3d(far(rng), far(rng), far(rng));
  e.col(1) = e.col(0) + Eigen::Vector3d(0.1, 0.0, 0.0);  // two outliers close to each other
  const Eigen::Vector3d h = selectBandwidth(e, DensityParams{});
  for (bool loo : {true, false}) {
    BinnedDensityStats stats;
    const Eigen::VectorXd f = densityWeightsBinned(e, h, loo, BinnedDensityOptions{}, &stats);
    EXPECT_GE(stats.exact, 2000);
    EXPECT_LT(stats.exact, 2100);
    EXPECT_LT(stats.grid_nodes[0] * stats.grid_nodes[1] * stats.grid_nodes[2], 1 << 20);
    const Eigen::VectorXd ref = densityWeights(e, h, loo);
    EXPECT_LE((f - ref).cwiseAbs().maxCoeff(), 0.01 * ref.maxCoeff());
    // The two close outliers see each other exactly.
    EXPECT_NEAR(f(0), ref(0), 1e-9 * ref(0));
    // An isolated outlier: 0 without its own kernel, exactly 1/(n (2π)^{3/2} h³) with it.
    const double self = 1.0 / (static_cast<double>(e.cols()) * std::pow(2.0 * M_PI, 1.5) * h.prod());
    EXPECT_NEAR(f(5), loo ? 0.0 : self, 1e-6 * self);
  }
}

// A dense cluster displaced beyond the MAD box (inside ICP: a surface patch the misalignment moved
// as a whole) is binned by the grown box instead of summed exactly: 3% of 10⁵ residuals, 12 σ off
// on one axis, with a bandwidth for which the MAD box's grid has fewer nodes than residuals. With
// growth off every one of them takes the exact path, whose cost is quadratic in the cluster's
// size. The weights agree with brute-force sums at sampled residuals either way.
TEST(FastDensity, DenseDisplacedClusterIsBinnedNotSummedExactly) {
  std::mt19937 rng(11);
  const Eigen::Index n = 100000, cluster = 3000;
  Points e = test::addNoise(rng, Points::Zero(3, n), 1.0);
  for (Eigen::Index i = 0; i < cluster; ++i) e(0, i) += 12.0;
  const Eigen::Vector3d h = Eigen::Vector3d::Constant(0.6);
  BinnedDensityOptions off;
  off.grow_nodes_per_residual = 0.0;
  BinnedDensityStats grown_stats, off_stats;
  const Eigen::VectorXd grown = densityWeightsBinned(e, h, true, BinnedDensityOptions{},
                                                     &grown_stats);
  const Eigen::VectorXd fixed = densityWeightsBinned(e, h, true, off, &off_stats);
  EXPECT_GE(off_stats.exact, cluster);
  // Left on the exact path: the cluster's tail beyond the subsample's 99.5% quantile (~1/6 of it).
  EXPECT_LT(grown_stats.exact, cluster / 4);
  EXPECT_LE(grown_stats.grid_nodes[0] * grown_stats.grid_nodes[1] * grown_stats.grid_nodes[2], n);
  const double scale = 1.0 / (static_cast<double>(n - 1) * std::pow(2.0 * M_PI, 1.5) * h.prod());
  const double tolerance = 0.01 * grown.maxCoeff();
  for (Eigen::Index i = 0; i < n; i += 1999) {  // 12 in the cluster, 39 in the bulk
    double sum = 0.0;
    for (Eigen::Index j = 0; j < n; ++j) {
      if (j != i) sum += std::exp(-0.5 * ((e.col(j) - e.col(i)).array() / h.array()).square().sum());
    }
    EXPECT_NEAR(grown(i), sum * scale, tolerance) << "residual " << i;
    EXPECT_NEAR(fixed(i), sum * scale, tolerance) << "residual " << i;
  }
}

// The residuals off the grid (and, tricubic, those whose stencil leaves it) are summed exactly
// against every residual within the cut-off (4 bandwidths per axis), including the binned ones
// near the grid's edge: at least stats.exact residuals carry the truncated sum to 1e-9 of its
// value, with either interpolation. A bulk of 5000 Gaussian residuals with 5% gross errors over
// ±30 σ; with the default grid (the gross errors off it) and with a grid of 4096 nodes, which
// cuts through the bulk (thousands of residuals off it, each with neighbours on it).
TEST(FastDensity, ResidualsOffTheGridGetTheirExactSums) {
  std::mt19937 rng(12);
  const Eigen::Index n = 5000;
  Points e = test::addNoise(rng, Points::Zero(3, n), 1.0);
  std::uniform_real_distribution<double> far(-30.0, 30.0);
  for (Eigen::Index i = 0; i < n / 20; ++i) e.col(i) = Eigen::Vector3d(far(rng), far(rng), far(rng));
  const Eigen::Vector3d h = selectBandwidth(e, DensityParams{});
  const double scale = 1.0 / (static_cast<double>(n - 1) * std::pow(2.0 * M_PI, 1.5) * h.prod());
  Eigen::VectorXd truncated(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    double sum = 0.0;
    for (Eigen::Index j = 0; j < n; ++j) {
      const Eigen::Array3d d = ((e.col(j) - e.col(i)).array() / h.array()).abs();
      if (j != i && (d <= 4.0).all()) sum += std::exp(-0.5 * d.square().sum());
    }
    truncated(i) = sum * scale;
  }
  const double peak = truncated.maxCoeff();
  for (Eigen::Index max_nodes : {Eigen::Index(1) << 22, Eigen::Index(4096)}) {
    for (bool cubic : {true, false}) {
      BinnedDensityOptions o;
      o.cubic_interpolation = cubic;
      o.max_grid_nodes = max_nodes;
      o.grow_nodes_per_residual = 0.0;
      BinnedDensityStats stats;
      const Eigen::VectorXd f = densityWeightsBinned(e, h, true, o, &stats);
      Eigen::Index exact_match = 0, near_bulk = 0;
      for (Eigen::Index i = 0; i < n; ++i) {
        const bool same = std::abs(f(i) - truncated(i)) <= 1e-9 * truncated(i);
        exact_match += same ? 1 : 0;
        near_bulk += same && truncated(i) > 1e-2 * peak ? 1 : 0;  // neighbours in the bulk
      }
      const std::string where = std::string(cubic ? "tricubic" : "trilinear") + ", " +
                                std::to_string(max_nodes) + " nodes";
      ASSERT_GE(stats.exact, n / 25) << where;
      EXPECT_GE(exact_match, stats.exact) << where;
      if (max_nodes == 4096) {
        EXPECT_GT(near_bulk, 300) << where;
      }
    }
  }
}

// With linear binning and linear interpolation at the same point the self contribution is
// Π_k [(1 − f_k)² + f_k² + 2 f_k (1 − f_k) κ_k]; removing it exactly makes a lone residual in the
// bulk box get exactly its self term (inclusive) or nothing (leave-one-out).
TEST(FastDensity, SelfContributionIsRemovedExactly) {
  Points e(3, 3);
  e << 0.0, 0.37, 1000.0,  //
      0.0, 0.61, 1000.0,   //
      0.0, 0.13, 1000.0;
  const Eigen::Vector3d h(0.05, 0.05, 0.05);  // the first two are 13 bandwidths apart
  const double n3 = 3.0 * std::pow(2.0 * M_PI, 1.5) * h.prod();
  const Eigen::VectorXd loo = densityWeightsBinned(e, h, true);
  const Eigen::VectorXd inc = densityWeightsBinned(e, h, false);
  for (Eigen::Index i = 0; i < 3; ++i) {
    EXPECT_NEAR(loo(i) * 2.0 / 3.0 * n3, 0.0, 1e-12);
    EXPECT_NEAR(inc(i) * n3, 1.0, 1e-12);
  }
}

// The reference: eq. 20 summed directly with libm's exp, in the order of the indices.
Eigen::VectorXd libmSum(const Points& e, const Eigen::Vector3d& h, bool loo) {
  const Eigen::Index n = e.cols();
  Eigen::VectorXd f(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    double s = 0.0;
    for (Eigen::Index j = 0; j < n; ++j) {
      if (loo && i == j) continue;
      s += std::exp(-0.5 * (e.col(i) - e.col(j)).cwiseQuotient(h).squaredNorm());
    }
    f(i) = s / (static_cast<double>(loo ? n - 1 : n) * std::pow(2.0 * M_PI, 1.5) * h.prod());
  }
  return f;
}

// Both paths of the exact evaluator (symmetric below kParallelExactRows = 2048 residuals, full
// rows from there), with a tail of residuals far enough out for the kernel's underflow cut.
TEST(FastDensity, ExactEvaluatorMatchesTheLibmSum) {
  std::mt19937 rng(3);
  for (Eigen::Index n : {150, 2500}) {
    Points e = test::randomPoints(rng, n, 1.0);
    for (Eigen::Index i = 0; i < n / 10; ++i) e.col(i) *= 1.0 + 0.5 * static_cast<double>(i);
    const Eigen::Vector3d h(0.1, 0.2, 0.15);
    for (bool loo : {true, false}) {
      const Eigen::VectorXd a = densityWeightsExact(e, h, loo);
      const Eigen::VectorXd b = libmSum(e, h, loo);
      for (Eigen::Index i = 0; i < n; ++i) {
        // Relative to each weight, not to the largest: exp(−q/2) turns the rounding of q (scaled
        // before or after the difference) into a relative error of up to q/2 ulp, ≤ 708 ulp.
        ASSERT_LE(std::abs(a(i) - b(i)), 1e-12 * b(i) + 1e-300) << "n " << n << " i " << i;
      }
    }
  }
}

// The kernel value itself (two residuals: f = K(q) / ((2π)^{3/2} h³)), against libm's exp, on a
// fine sweep of q up to the underflow cut at q = 1416 and beyond it.
TEST(FastDensity, KernelIsWithinAFewUlpOfLibmExp) {
  const Eigen::Vector3d h = Eigen::Vector3d::Ones();
  const double norm = 1.0 / std::pow(2.0 * M_PI, 1.5);
  double worst = 0.0;
  for (int step = 0; step <= 30000; ++step) {
    const double q = 1416.0 * step / 30000.0 * (1.0 + 1e-9 * (step % 7));
    Points e = Points::Zero(3, 2);
    e(0, 1) = std::sqrt(q);
    const double actual = densityWeightsExact(e, h, true)(0);
    const double sq = e(0, 1) * e(0, 1);
    const double expected = std::exp(-0.5 * sq) * norm;
    if (sq >= 1416.0) {
      EXPECT_EQ(actual, 0.0) << "q " << sq;
      continue;
    }
    if (expected < 1e-290) continue;  // near the cut: libm's exp itself loses bits there
    worst = std::max(worst, std::abs(actual - expected) / expected);
  }
  EXPECT_LT(worst, 1e-15);  // 3 ulp of the kernel and one rounding of the normaliser
}

TEST(FastDensity, AutoSwitchesAtTheDocumentedSize) {
  std::mt19937 rng(4);
  const Points small = test::randomPoints(rng, kBinnedDensityMinResiduals - 1, 1.0);
  const Points large = test::randomPoints(rng, kBinnedDensityMinResiduals, 1.0);
  const Eigen::Vector3d h = Eigen::Vector3d::Constant(0.1);
  DensityParams p;
  EXPECT_EQ(evaluateDensity(small, h, p), densityWeightsExact(small, h, true));
  EXPECT_EQ(evaluateDensity(large, h, p), densityWeightsBinned(large, h, true));
}

TEST(FastDensity, RejectsBadArguments) {
  const Points e = Points::Zero(3, 5);
  EXPECT_THROW(densityWeightsBinned(e, Eigen::Vector3d(0.0, 1.0, 1.0), true), InvalidInput);
  EXPECT_THROW(densityWeightsExact(e, Eigen::Vector3d(-1.0, 1.0, 1.0), true), InvalidInput);
  EXPECT_THROW(densityWeightsBinned(Points::Zero(3, 1), Eigen::Vector3d::Ones(), true),
               InvalidInput);
  BinnedDensityOptions bad;
  bad.cells_per_bandwidth = 0.1;
  EXPECT_THROW(densityWeightsBinned(e, Eigen::Vector3d::Ones(), true, bad), InvalidInput);
  for (double tail : {-0.1, 0.5, std::nan("")}) {
    BinnedDensityOptions o;
    o.grow_tail = tail;
    EXPECT_THROW(densityWeightsBinned(e, Eigen::Vector3d::Ones(), true, o), InvalidInput);
  }
  for (double budget : {-1.0, HUGE_VAL, std::nan("")}) {
    BinnedDensityOptions o;
    o.grow_nodes_per_residual = budget;
    EXPECT_THROW(densityWeightsBinned(e, Eigen::Vector3d::Ones(), true, o), InvalidInput);
  }
}

// The grid's fixed-point node counts: n deposits of at most 2^shift each stay below 2⁶³ for every
// size the estimator accepts, with the most precision that allows (the function for any largest
// shift); the grid keeps 2³² parts per unit up to 9.3·10⁸ residuals.
TEST(FastDensity, FixedPointCountsCannotOverflow) {
  const std::uint64_t sizes[] = {1,           2000,        1000000,     930000000,
                                 931322574,   std::uint64_t(1) << 31,  PairView::kMaxPairs,
                                 std::uint64_t(1) << 40};
  for (const int max_shift : {32, 52}) {
    for (const std::uint64_t n : sizes) {
      const int shift = detail::fixedPointShift(n, max_shift);
      ASSERT_GE(shift, 0);
      ASSERT_LE(shift, max_shift);
      // The largest possible node count, n full deposits n · 2^shift, fits an int64.
      const auto int64_max = static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
      EXPECT_LE(n, int64_max >> shift) << n << " pairs, shift " << shift;
      if (shift < max_shift) {  // one bit more would pass the bound
        EXPECT_GE(static_cast<double>(n) * std::ldexp(1.0, shift + 1), 4e18) << n;
      }
    }
  }
  EXPECT_EQ(detail::fixedPointShift(930000000, 32), 32);
  EXPECT_EQ(detail::fixedPointShift(1000000, 52), 41);
  EXPECT_LT(detail::fixedPointShift(PairView::kMaxPairs, 32), 32);
}

#ifdef _OPENMP
// Threads only split independent outputs and every sum has a fixed order: bitwise the same
// weights and transforms with 1 and 2 threads. 70,000 pairs: the loops run on threads from
// kParallelMinItems = 2¹⁶ items on (src/parallel.h).
TEST(FastDensity, DeterministicAcrossThreadCounts) {
  const Pairs p = makePairs(8, 70000, 0.1);
  const Points e = residualsOf(fitRigid(p.source, p.target), p);
  const Eigen::Vector3d h = selectBandwidth(e, DensityParams{});
  const int saved = omp_get_max_threads();
  Eigen::VectorXd binned[2], exact[2];
  Eigen::Matrix4d t[2], t_icp[2];
  Eigen::VectorXd w_icp[2];
  for (int k = 0; k < 2; ++k) {
    omp_set_num_threads(k + 1);
    binned[k] = densityWeightsBinned(e, h, true);
    exact[k] = densityWeightsExact(e.leftCols(4000), h, false);
    Params params = Params::paper();
    t[k] = estimate(p.source, p.target, params).T_target_source.matrix();
    // Params::icp(): the acceptance refit's passes run in blocks over both threads.
    const Result icp = estimate(p.source, p.target, Params::icp());
    t_icp[k] = icp.T_target_source.matrix();
    w_icp[k] = icp.weights;
  }
  omp_set_num_threads(saved);
  EXPECT_EQ(binned[0], binned[1]);
  EXPECT_EQ(exact[0], exact[1]);
  EXPECT_EQ(t[0], t[1]);
  EXPECT_EQ(t_icp[0], t_icp[1]);
  EXPECT_EQ(w_icp[0], w_icp[1]);
}

// With at least 2 residuals per grid node the grid is binned by several threads in fixed point
// (from kParallelMinItems = 2¹⁶ residuals): bitwise the same with 1 and 2 threads, and when
// called concurrently from the threads of a caller's parallel region (where the nested region
// gets one thread).
TEST(FastDensity, ParallelFixedPointBinningIsDeterministic) {
  const Pairs p = makePairs(9, 80000, 0.1);
  const Points e = residualsOf(fitRigid(p.source, p.target), p);
  const Eigen::Vector3d h = 6.0 * selectBandwidth(e, DensityParams{});
  BinnedDensityOptions o;  // no growth of the bulk box: keeps the grid below n / 2 nodes
  o.grow_nodes_per_residual = 0.0;
  BinnedDensityStats stats;
  const Eigen::VectorXd reference = densityWeightsBinned(e, h, true, o, &stats);
  ASSERT_GE(stats.binned, 2 * stats.grid_nodes[0] * stats.grid_nodes[1] * stats.grid_nodes[2]);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  EXPECT_EQ(densityWeightsBinned(e, h, true, o), reference);
  omp_set_num_threads(2);
  EXPECT_EQ(densityWeightsBinned(e, h, true, o), reference);
  omp_set_num_threads(saved);
  const int dynamic = omp_get_dynamic();
  omp_set_dynamic(0);  // the team below must have the 2 threads it asks for
  Eigen::VectorXd nested[2];
  int team = 0;
#pragma omp parallel num_threads(2)
  {
    const int t = omp_get_thread_num();
    if (t == 0) team = omp_get_num_threads();
    if (t < 2) nested[t] = densityWeightsBinned(e, h, true, o);
  }
  omp_set_dynamic(dynamic);
  ASSERT_EQ(team, 2) << "the caller's parallel region did not run two threads";
  EXPECT_EQ(nested[0], reference);
  EXPECT_EQ(nested[1], reference);
}
#else
TEST(FastDensity, ParallelFixedPointBinningIsDeterministic) {
  GTEST_SKIP() << "built without OpenMP: the density has no threads to compare";
}
#endif

}  // namespace
}  // namespace kdereg

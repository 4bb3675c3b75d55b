// SPDX-License-Identifier: BSD-3-Clause
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numeric>
#include <vector>

#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "test_utils.h"

namespace kdereg {
namespace {
using test::posesNear;

struct Problem {
  Eigen::Isometry3d truth;
  Points source, target;
};

Problem makeProblem(unsigned seed, Eigen::Index n, double sigma, double outlier_fraction = 0.0,
                    double outlier_sigmas = 30.0) {
  std::mt19937 rng(seed);
  Problem p;
  p.truth = test::randomTransform(rng, 500.0);
  p.source = test::randomPoints(rng, n, 300.0);
  p.target = test::addNoise(rng, test::transformPoints(p.truth, p.source), sigma);
  test::addGrossErrors(rng, p.target, outlier_fraction, outlier_sigmas * sigma);
  return p;
}

TEST(Estimate, MaxIterationsZeroIsPlainLeastSquares) {
  const Problem p = makeProblem(20, 80, 1.0, 0.2);
  const Result r = estimate(p.source, p.target, Params::leastSquares());
  EXPECT_EQ(r.termination, Termination::LeastSquares);
  EXPECT_EQ(r.iterations, 0);
  EXPECT_TRUE(posesNear(r.T_target_source, fitRigid(p.source, p.target), 1e-15, 1e-12));
  EXPECT_EQ(r.weights, Eigen::VectorXd::Ones(80));
  EXPECT_NEAR(r.rms, r.weighted_rms, 1e-12);
}

TEST(Estimate, RecoversNoiseFreeTransformsExactly) {
  for (unsigned seed = 0; seed < 20; ++seed) {
    const Problem p = makeProblem(seed, 50, 0.0);
    const Result r = estimate(p.source, p.target);
    EXPECT_TRUE(posesNear(r.T_target_source, p.truth, 1e-10, 1e-8)) << "seed " << seed;
    // Round-off residuals are no distribution: the floor makes the weights uniform.
    EXPECT_GT(r.weights.minCoeff(), 0.99) << "seed " << seed;
  }
}

TEST(Estimate, FloatPrecisionInputRecoversTheTransform) {
  const Problem p = makeProblem(21, 100, 0.0);
  const Result r = estimate(p.source.cast<float>().cast<double>(),
                            p.target.cast<float>().cast<double>());
  EXPECT_TRUE(posesNear(r.T_target_source, p.truth, 1e-5, 1e-3));
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return 0.5 * (v[(v.size() - 1) / 2] + v[v.size() / 2]);
}

TEST(Estimate, HalvesTheErrorOfLeastSquaresWith20PercentGrossOutliers) {
  // 20 seeds, 150 pairs, σ = 1, 20% of the targets offset by 30σ in random directions.
  // Per seed least squares can get lucky (random offsets partly cancel), so the halving is asserted
  // on the medians over seeds, and "better than least squares" on every seed.
  std::vector<double> rot_lse, rot_kde, tr_lse, tr_kde;
  for (unsigned seed = 100; seed < 120; ++seed) {
    const Problem p = makeProblem(seed, 150, 1.0, 0.2, 30.0);
    const Result lse = estimate(p.source, p.target, Params::leastSquares());
    const Result kde = estimate(p.source, p.target);
    rot_lse.push_back(rotationAngle(lse.T_target_source, p.truth));
    rot_kde.push_back(rotationAngle(kde.T_target_source, p.truth));
    tr_lse.push_back(test::translationError(lse.T_target_source, p.truth));
    tr_kde.push_back(test::translationError(kde.T_target_source, p.truth));
    EXPECT_LT(rot_kde.back(), rot_lse.back()) << "seed " << seed;
    EXPECT_LT(tr_kde.back(), tr_lse.back()) << "seed " << seed;
  }
  EXPECT_LT(median(rot_kde), 0.5 * median(rot_lse));
  EXPECT_LT(median(tr_kde), 0.5 * median(tr_lse));
  std::printf("[ measured ] median rotation error (rad): KDE %.3g, LSE %.3g; translation: KDE %.3g,"
              " LSE %.3g\n", median(rot_kde), median(rot_lse), median(tr_kde), median(tr_lse));
}

TEST(Estimate, OutliersGetSmallWeights) {
  std::mt19937 rng(22);
  Problem p = makeProblem(22, 120, 1.0);
  const auto bad = test::addGrossErrors(rng, p.target, 0.2, 30.0);
  const Result r = estimate(p.source, p.target);
  double worst_outlier = 0.0;
  for (Eigen::Index i : bad) worst_outlier = std::max(worst_outlier, r.weights(i));
  EXPECT_LT(worst_outlier, 1e-6);
  EXPECT_DOUBLE_EQ(r.weights.maxCoeff(), 1.0);
}

TEST(Estimate, IsInvariantToThePairOrder) {
  const Problem p = makeProblem(23, 90, 1.0, 0.2);
  std::vector<Eigen::Index> perm(90);
  std::iota(perm.begin(), perm.end(), 0);
  std::mt19937 rng(23);
  std::shuffle(perm.begin(), perm.end(), rng);
  Points s(3, 90), d(3, 90);
  for (Eigen::Index k = 0; k < 90; ++k) {
    s.col(k) = p.source.col(perm[static_cast<std::size_t>(k)]);
    d.col(k) = p.target.col(perm[static_cast<std::size_t>(k)]);
  }
  const Result a = estimate(p.source, p.target);
  const Result b = estimate(s, d);
  EXPECT_TRUE(posesNear(a.T_target_source, b.T_target_source, 1e-10, 1e-8));
  for (Eigen::Index k = 0; k < 90; ++k) {
    EXPECT_NEAR(b.weights(k), a.weights(perm[static_cast<std::size_t>(k)]), 1e-9);
  }
}

TEST(Estimate, IsEquivariantUnderRigidChangesOfEitherFrame) {
  const Problem p = makeProblem(24, 100, 1.0, 0.2);
  std::mt19937 rng(24);
  const Eigen::Isometry3d a = test::randomTransform(rng, 1000.0);  // new target frame
  const Eigen::Isometry3d b = test::randomTransform(rng, 1000.0);  // new source frame
  const Result r0 = estimate(p.source, p.target);
  const Result r1 = estimate(test::transformPoints(b, p.source), test::transformPoints(a, p.target));
  EXPECT_TRUE(posesNear(r1.T_target_source, a * r0.T_target_source * b.inverse(), 1e-9, 1e-6));
  // The per-axis rule is invariant only to changes of the source frame (residuals unchanged).
  Params per_axis;
  per_axis.density.rule = BandwidthRule::RobustScottPerAxis;
  const Result r2 = estimate(test::transformPoints(b, p.source), p.target, per_axis);
  const Result r3 = estimate(p.source, p.target, per_axis);
  EXPECT_TRUE(posesNear(r2.T_target_source, r3.T_target_source * b.inverse(), 1e-9, 1e-6));
}

TEST(Estimate, PaperPresetDoesExactlyThreeSelfInclusiveRounds) {
  const Problem p = makeProblem(25, 150, 1.0, 0.1);
  const Params paper = Params::paper();
  EXPECT_FALSE(paper.density.leave_one_out);
  const Result r = estimate(p.source, p.target, paper);
  EXPECT_EQ(r.iterations, 3);
  EXPECT_EQ(r.bandwidths.size(), 3u);
  EXPECT_EQ(r.termination, Termination::MaxIterations);
  EXPECT_DOUBLE_EQ(r.bandwidths[0](0), r.bandwidths[0](2));  // one isotropic h
}


// The tools' --preset and the Python module pick presets by these names.
TEST(Estimate, PresetsByNameAreTheNamedFunctions) {
  const Problem p = makeProblem(28, 80, 1.0, 0.2);
  const std::pair<const char*, Params> named[] = {{"default", Params{}},
                                                  {"paper", Params::paper()},
                                                  {"least-squares", Params::leastSquares()},
                                                  {"icp", Params::icp()},
                                                  {"high-breakdown", Params::highBreakdown()}};
  for (const auto& [name, params] : named) {
    SCOPED_TRACE(name);
    const Result a = estimate(p.source, p.target, Params::preset(name));
    const Result b = estimate(p.source, p.target, params);
    EXPECT_TRUE(a.T_target_source.isApprox(b.T_target_source, 0.0));
    EXPECT_EQ(a.iterations, b.iterations);
    EXPECT_EQ(a.consensus_samples, b.consensus_samples);
  }
  try {
    (void)Params::preset("robust");
    ADD_FAILURE() << "no exception";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("not 'robust'"), std::string::npos) << e.what();
  }
}
TEST(Estimate, EarlyStopEndsWhenTheTransformStopsChanging) {
  const Problem p = makeProblem(26, 150, 1.0, 0.2);
  Params many;
  many.max_iterations = 100;
  const Result r = estimate(p.source, p.target, many);
  EXPECT_EQ(r.termination, Termination::Converged);
  EXPECT_TRUE(r.converged);
  EXPECT_LT(r.iterations, 100);
  EXPECT_EQ(static_cast<int>(r.bandwidths.size()), r.iterations);
}

TEST(Estimate, SkipsNonFinitePairsAndReportsThem) {
  Problem p = makeProblem(27, 60, 1.0);
  p.source(0, 5) = std::nan("");
  p.target(2, 17) = std::numeric_limits<double>::infinity();
  const Result r = estimate(p.source, p.target);
  EXPECT_EQ(r.skipped_nonfinite, 2u);
  EXPECT_EQ(r.used_pairs, 58u);
  ASSERT_EQ(r.weights.size(), 60);
  EXPECT_EQ(r.weights(5), 0.0);
  EXPECT_EQ(r.weights(17), 0.0);
  EXPECT_TRUE(std::isnan(r.residuals(5)));
  EXPECT_TRUE(posesNear(r.T_target_source, p.truth, 0.01, 1.0));
  Points few = p.source.leftCols(4);
  few(0, 0) = few(0, 1) = std::nan("");
  try {
    estimate(few, p.target.leftCols(4));
    FAIL() << "2 usable pairs accepted";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("2 usable pairs"), std::string::npos) << e.what();
  }
}

TEST(Estimate, ThreeToFivePairsFallBackToLeastSquares) {
  for (Eigen::Index n = 3; n <= 5; ++n) {
    const Problem p = makeProblem(28, n, 0.5);
    const Result r = estimate(p.source, p.target);
    EXPECT_EQ(r.termination, Termination::TooFewPairs);
    EXPECT_TRUE(posesNear(r.T_target_source, fitRigid(p.source, p.target), 1e-15, 1e-12));
  }
  const Problem p6 = makeProblem(28, 6, 0.5);
  EXPECT_EQ(estimate(p6.source, p6.target).iterations > 0, true);
}

TEST(Estimate, MoreThanHalfExactPairsDoNotDivideByZero) {
  Problem p = makeProblem(29, 40, 0.0);
  std::mt19937 rng(29);
  test::addGrossErrors(rng, p.target, 0.3, 50.0);
  const Result r = estimate(p.source, p.target);
  EXPECT_TRUE(r.weights.allFinite());
  EXPECT_TRUE(posesNear(r.T_target_source, p.truth, 1e-8, 1e-6));
}

TEST(Estimate, AllWeightsZeroIsATypedError) {
  const Problem p = makeProblem(30, 50, 10.0);
  Params tiny;
  tiny.density.bandwidth = 1e-9;
  EXPECT_THROW(estimate(p.source, p.target, tiny), DegenerateInput);
}

TEST(Estimate, RejectsBadSizesAndParams) {
  const Problem p = makeProblem(31, 20, 1.0);
  EXPECT_THROW(estimate(p.source, p.target.leftCols(19)), InvalidInput);
  EXPECT_THROW(estimate(p.source, p.target, Params{}, Eigen::VectorXd::Ones(3)), InvalidInput);
  Params bad;
  bad.max_iterations = -1;
  EXPECT_THROW(estimate(p.source, p.target, bad), InvalidInput);
  bad = Params{};
  bad.density.bandwidth = -2.0;
  EXPECT_THROW(estimate(p.source, p.target, bad), InvalidInput);
  bad = Params{};
  bad.min_pairs_for_density = 2;
  EXPECT_THROW(estimate(p.source, p.target, bad), InvalidInput);
  Points line(3, 10);
  for (int i = 0; i < 10; ++i) line.col(i) = Eigen::Vector3d(i, 2 * i, 3 * i);
  EXPECT_THROW(estimate(line, line), DegenerateInput);
}

TEST(Estimate, PriorWeightsMultiplyIn) {
  Problem p = makeProblem(32, 60, 1.0);
  Eigen::VectorXd prior = Eigen::VectorXd::Ones(60);
  for (int i = 0; i < 15; ++i) {
    p.target.col(i) += Eigen::Vector3d(3, 3, 3);  // small bias that the density would not catch
    prior(i) = 0.0;
  }
  const Result r = estimate(p.source, p.target, Params::leastSquares(), prior);
  const Result ref = estimate(p.source.rightCols(45), p.target.rightCols(45), Params::leastSquares());
  EXPECT_TRUE(posesNear(r.T_target_source, ref.T_target_source, 1e-12, 1e-9));
}

TEST(Estimate, WeightCapGivesInliersFullWeightAndStillRejectsGrossErrors) {
  std::mt19937 rng(23);
  Problem p = makeProblem(23, 120, 1.0);
  const auto bad = test::addGrossErrors(rng, p.target, 0.2, 30.0);
  Params capped;
  capped.weight_cap = 0.2;
  const Result r = estimate(p.source, p.target, capped);
  std::vector<bool> is_bad(static_cast<std::size_t>(p.target.cols()), false);
  for (Eigen::Index i : bad) is_bad[static_cast<std::size_t>(i)] = true;
  int inliers_at_one = 0, inliers = 0;
  double worst_outlier = 0.0;
  for (Eigen::Index i = 0; i < p.target.cols(); ++i) {
    if (is_bad[static_cast<std::size_t>(i)]) {
      worst_outlier = std::max(worst_outlier, r.weights(i));
    } else {
      ++inliers;
      inliers_at_one += r.weights(i) == 1.0 ? 1 : 0;
    }
  }
  EXPECT_LT(worst_outlier, 1e-6);
  // Uncapped, only the densest residual has weight 1; capped, most inliers do.
  EXPECT_GT(inliers_at_one, inliers / 2);
  EXPECT_TRUE(posesNear(r.T_target_source, p.truth, 0.01, 1.0));
  capped.weight_cap = -1.0;
  EXPECT_THROW(estimate(p.source, p.target, capped), InvalidInput);
}


// ------------------------------------------------------------------ pairs read in place (PairView)

// Float pairs in PCL's layout (x, y, z, pad), read through index lists, give exactly the result of
// the same values copied into 3×N doubles (the large-n passes convert each coordinate the same way).
TEST(PairViewEstimate, StridedIndexedFloatsEqualTheDoubleCopy) {
  const Problem p = makeProblem(31, 6000, 0.5, 0.1);
  const Eigen::Index n = p.source.cols();
  std::vector<float> src(4 * static_cast<std::size_t>(n)), tgt(4 * static_cast<std::size_t>(n));
  std::vector<std::int32_t> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  std::reverse(order.begin(), order.end());  // pair k reads source position n − 1 − k
  Points s(3, n), d(3, n);
  for (Eigen::Index i = 0; i < n; ++i) {  // source point i stored at position n − 1 − i
    const auto at = static_cast<std::size_t>(n - 1 - i);
    for (int a = 0; a < 3; ++a) {
      src[4 * at + a] = static_cast<float>(p.source(a, i));
      tgt[4 * static_cast<std::size_t>(i) + a] = static_cast<float>(p.target(a, i));
    }
  }
  for (Eigen::Index k = 0; k < n; ++k) {
    const auto a = static_cast<std::size_t>(order[static_cast<std::size_t>(k)]);
    for (int c = 0; c < 3; ++c) {
      s(c, k) = src[4 * a + c];
      d(c, k) = tgt[4 * static_cast<std::size_t>(k) + c];
    }
  }
  PairView v;
  v.type = PairView::Type::Float;
  v.size = static_cast<std::size_t>(n);
  v.source = src.data();
  v.target = tgt.data();
  v.source_stride = v.target_stride = 4;
  v.source_points = v.target_points = static_cast<std::size_t>(n);
  v.source_index = order.data();
  for (const Params& params : {Params::icp(), Params::paper(), Params::leastSquares()}) {
    const Result a = estimate(v, params);
    const Result b = estimate(s, d, params);
    EXPECT_TRUE(a.T_target_source.isApprox(b.T_target_source, 0.0));
    EXPECT_EQ(a.weights, b.weights);
    EXPECT_EQ(a.accepted, b.accepted);
    EXPECT_EQ(a.iterations, b.iterations);
  }
  // The large-n default recovers the transform through the 10 % gross errors.
  const Result r = estimate(v, Params::icp());
  EXPECT_TRUE(posesNear(r.T_target_source, p.truth, 1e-3, 0.05));
  EXPECT_GT(r.accepted_count, 5000u);
  EXPECT_LT(r.accepted_count, 5600u);
}

// The large-n passes write into the caller's Result: the per-pair vectors keep their storage
// when their size matches (the same data pointers and capacities), and every field is the fresh
// estimate's, whatever the Result held before (here: values no estimate gives).
TEST(PairViewEstimate, ResultStorageIsReusedAndFullyOverwritten) {
  const Problem p = makeProblem(32, 5000, 0.5, 0.2);
  const Problem q = makeProblem(33, 5000, 0.5, 0.0);
  for (const Params& params : {Params::icp(), Params::paper()}) {
    Result r;
    estimate(PairView::of(p.source, p.target), params, r);
    ASSERT_EQ(r.weights.size(), 5000);
    ASSERT_EQ(r.residuals.size(), 5000);
    const double* weights = r.weights.data();
    const double* residuals = r.residuals.data();
    const std::size_t accepted_capacity = r.accepted.capacity();
    const std::size_t bandwidths_capacity = r.bandwidths.capacity();
    // Stale values in every field.
    r.T_target_source = Eigen::Isometry3d(Eigen::Translation3d(1.0, 2.0, 3.0));
    r.weights.setConstant(-1.0);
    r.residuals.setConstant(-2.0);
    r.iterations = -5;
    r.converged = !r.converged;
    r.termination = Termination::DegenerateWeights;
    r.rms = r.weighted_rms = -3.0;
    r.skipped_nonfinite = r.used_pairs = 77;
    r.accepted.flip();
    r.accepted_count = 123456;
    r.residual_covariance = -Eigen::Matrix3d::Identity();
    r.final_loss = FinalLoss::Tukey;
    r.final_loss_k = -4.0;
    r.consensus_samples = -6;
    estimate(PairView::of(q.source, q.target), params, r);
    EXPECT_EQ(r.weights.data(), weights);
    EXPECT_EQ(r.residuals.data(), residuals);
    EXPECT_EQ(r.accepted.capacity(), accepted_capacity);
    EXPECT_GE(r.bandwidths.capacity(), bandwidths_capacity);
    const Result fresh = estimate(q.source, q.target, params);
    EXPECT_EQ(r.T_target_source.matrix(), fresh.T_target_source.matrix());
    EXPECT_EQ(r.weights, fresh.weights);
    EXPECT_EQ(r.residuals, fresh.residuals);
    EXPECT_EQ(r.bandwidths, fresh.bandwidths);
    EXPECT_EQ(r.iterations, fresh.iterations);
    EXPECT_EQ(r.converged, fresh.converged);
    EXPECT_EQ(r.termination, fresh.termination);
    EXPECT_EQ(r.rms, fresh.rms);
    EXPECT_EQ(r.weighted_rms, fresh.weighted_rms);
    EXPECT_EQ(r.skipped_nonfinite, fresh.skipped_nonfinite);
    EXPECT_EQ(r.used_pairs, fresh.used_pairs);
    EXPECT_EQ(r.accepted, fresh.accepted);
    EXPECT_EQ(r.accepted_count, fresh.accepted_count);
    EXPECT_EQ(r.residual_covariance, fresh.residual_covariance);
    EXPECT_EQ(r.final_loss, fresh.final_loss);
    EXPECT_EQ(r.final_loss_k, fresh.final_loss_k);
    EXPECT_EQ(r.consensus_samples, fresh.consensus_samples);
  }
}

// Non-finite pairs in the large-n passes: skipped, counted, weight 0, residual NaN, flag false.
TEST(PairViewEstimate, LargeNSkipsNonFinitePairs) {
  Problem p = makeProblem(34, 5000, 0.5, 0.1);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  p.source(1, 10) = nan;
  p.target(2, 4000) = std::numeric_limits<double>::infinity();
  const Result r = estimate(p.source, p.target, Params::icp());
  EXPECT_EQ(r.skipped_nonfinite, 2u);
  EXPECT_EQ(r.used_pairs, 4998u);
  EXPECT_EQ(r.weights(10), 0.0);
  EXPECT_TRUE(std::isnan(r.residuals(4000)));
  EXPECT_FALSE(r.accepted[10]);
  EXPECT_TRUE(r.T_target_source.matrix().allFinite());
  EXPECT_TRUE(posesNear(r.T_target_source, p.truth, 1e-3, 0.05));
}

TEST(PairViewEstimate, RejectsBadViews) {
  const Problem p = makeProblem(35, 3000, 0.5);
  PairView v = PairView::of(p.source, p.target);
  v.source_stride = 2;
  EXPECT_THROW(estimate(v), InvalidInput);
  v = PairView::of(p.source, p.target);
  v.source = nullptr;
  EXPECT_THROW(estimate(v), InvalidInput);
  std::vector<std::int32_t> idx(3000, 0);
  idx[2999] = 3000;  // one past the end
  v = PairView::of(p.source, p.target);
  v.target_index = idx.data();
  EXPECT_THROW(estimate(v, Params::icp()), InvalidInput);
  idx[2999] = -1;
  EXPECT_THROW(estimate(v, Params::icp()), InvalidInput);
  Params bad = Params::icp();
  bad.acceptance.settled_fraction = 1.0;
  EXPECT_THROW(estimate(p.source, p.target, bad), InvalidInput);
}

// A view describes the memory it reads: PairView::of() checks its three arguments, and estimate()
// rejects a view whose size exceeds the points it reads without an index list, or whose fields
// reach beyond what they describe, before reading a coordinate.
TEST(PairViewEstimate, MismatchedViewSizesThrowInvalidInput) {
  const Problem p = makeProblem(36, 3000, 0.5);
  const Points shorter = p.target.leftCols(2999);
  EXPECT_THROW(estimate(PairView::of(p.source, shorter)), InvalidInput);
  EXPECT_THROW(estimate(p.source, shorter, Params::icp()), InvalidInput);
  EXPECT_THROW(PairView::of(p.source, p.target, Eigen::VectorXd::Ones(2999)), InvalidInput);
  EXPECT_THROW(estimate(p.source, p.target, Params{}, Eigen::VectorXd::Ones(3001)), InvalidInput);
  for (const Params& params : {Params::icp(), Params{}, Params::leastSquares()}) {
    PairView v = PairView::of(p.source, p.target);
    v.size = 3001;  // one pair more than either cloud holds
    EXPECT_THROW(estimate(v, params), InvalidInput);
    v = PairView::of(p.source, p.target);
    v.target_points = 2000;
    EXPECT_THROW(estimate(v, params), InvalidInput);
    v = PairView::of(p.source, p.target);
    v.source_points = 0;  // 0 is no point, not "unknown"
    EXPECT_THROW(estimate(v, params), InvalidInput);
  }
  // With index lists the size is the lists', bounded by the indices: 3000 pairs into 100 points.
  std::vector<std::int32_t> idx(3000);
  for (std::size_t k = 0; k < idx.size(); ++k) idx[k] = static_cast<std::int32_t>(k % 100);
  PairView v = PairView::of(p.source, p.target);
  v.source_points = 100;
  v.source_index = idx.data();
  EXPECT_NO_THROW(estimate(v, Params::leastSquares()));
  v.source_points = 99;  // index 99 is now outside
  EXPECT_THROW(estimate(v, Params::leastSquares()), InvalidInput);
  // Fields that reach beyond the address space or the cap, rejected before any read.
  v = PairView::of(p.source, p.target);
  v.size = PairView::kMaxPairs + 1;
  v.source_points = v.target_points = v.size;
  EXPECT_THROW(estimate(v), InvalidInput);
  v = PairView::of(p.source, p.target);
  v.source_points = static_cast<std::size_t>(std::numeric_limits<std::ptrdiff_t>::max() / 3) + 1;
  EXPECT_THROW(estimate(v), InvalidInput);
  Eigen::VectorXd prior = Eigen::VectorXd::Ones(3000);
  v = PairView::of(p.source, p.target, prior);
  v.prior_stride = 0;
  EXPECT_THROW(estimate(v), InvalidInput);
  v = PairView::of(p.source, p.target);
  v.type = static_cast<PairView::Type>(7);
  EXPECT_THROW(estimate(v), InvalidInput);
}

}  // namespace
}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
// kdereg::IcpProbe: when it starts, what it returns while probing, when it goes back to the kept
// pose, reset() and its options.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "kdereg/errors.h"
#include "kdereg/icp_probe.h"
#include "kdereg/rigid_fit.h"
#include "test_utils.h"

namespace {

using kdereg::IcpProbe;
using kdereg::ProbePhase;
using kdereg::ProbeStep;

// n pairs on a noisy cube's surface, target = source; `outliers` of them get targets moved by
// 0.5–1.5 × `shift` along x and up to 0.3 across (a group that pulls least squares, as the
// non-overlap pairs of a partial overlap do at the true pose).
struct ProbePairs {
  kdereg::Points source, target;
};
ProbePairs makeProbePairs(int n, int outliers, double shift, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1e-3);
  ProbePairs p{kdereg::Points(3, n), kdereg::Points(3, n)};
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3d s(u(rng), u(rng), u(rng));
    s(i % 3) = (i % 2) ? 1.0 : -1.0;
    p.source.col(i) = s;
    p.target.col(i) = s + Eigen::Vector3d(g(rng), g(rng), g(rng));
    if (i < outliers) {
      // Spread, not a tight cluster (a tight group of 15 % would be a second mode of the density).
      p.target.col(i) += Eigen::Vector3d(shift * (1.0 + 0.5 * u(rng)), 0.3 * u(rng), 0.3 * u(rng));
    }
  }
  return p;
}

// The same pairs with the source moved by `x` (what ICP passes after applying a step).
ProbePairs movedPairs(const ProbePairs& p, const Eigen::Isometry3d& x) {
  ProbePairs out = p;
  for (Eigen::Index i = 0; i < p.source.cols(); ++i) out.source.col(i) = x * p.source.col(i);
  return out;
}

TEST(IcpProbe, ProbesAtARobustFixedPointAndReturnsWhenLeastSquaresScoresLower) {
  // 15 % of the pairs pulled by 0.5: the robust fit stays at the identity (settled), least
  // squares moves about 0.075 along x.
  const ProbePairs at_truth = makeProbePairs(400, 60, 0.5, 1);
  IcpProbe probe;
  kdereg::Result result;
  const kdereg::Params params = kdereg::Params::icp();

  const Eigen::Isometry3d first = probe.step(kdereg::PairView::of(at_truth.source, at_truth.target),
                                             400, params, result);
  ASSERT_EQ(probe.lastStep(), ProbeStep::LeastSquares);
  EXPECT_EQ(probe.phase(), ProbePhase::Probing);
  const Eigen::Isometry3d ls = kdereg::fitRigid(at_truth.source, at_truth.target);
  EXPECT_TRUE(kdereg::test::posesNear(first, ls, 1e-9, 1e-9));
  EXPECT_GT(first.translation().x(), 0.05);
  EXPECT_GT(probe.keptScore(), 0.4);  // the inliers, at distances about δ (the median)

  // After least squares' step the inliers are off by ~0.075 (50 δ): the score collapses and the
  // probe goes back to the kept pose, exactly undoing the step.
  const ProbePairs after = movedPairs(at_truth, first);
  const Eigen::Isometry3d back =
      probe.step(kdereg::PairView::of(after.source, after.target), 400, params, result);
  EXPECT_EQ(probe.lastStep(), ProbeStep::ReturnToKept);
  EXPECT_EQ(probe.phase(), ProbePhase::Kept);
  EXPECT_LT(probe.lastScore(), 0.9 * probe.keptScore());
  EXPECT_TRUE(kdereg::test::posesNear(back * first, Eigen::Isometry3d::Identity(), 1e-12, 1e-12));

  // From the kept pose on the steps are robust and no second probe starts.
  const ProbePairs again = movedPairs(after, back);
  probe.step(kdereg::PairView::of(again.source, again.target), 400, params, result);
  EXPECT_EQ(probe.lastStep(), ProbeStep::Robust);
  EXPECT_EQ(probe.phase(), ProbePhase::Kept);

  probe.reset();
  EXPECT_EQ(probe.phase(), ProbePhase::Robust);
  EXPECT_TRUE(std::isnan(probe.keptScore()));
}

TEST(IcpProbe, StaysWithLeastSquaresWhileItScoresAtLeastAsWell) {
  // Clean pairs off by a small rotation: least squares' step reaches the truth, where every pair
  // scores 1, more than at the kept pose; the probe keeps following least squares.
  ProbePairs clean = makeProbePairs(300, 0, 0.0, 2);
  Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
  off.linear() = Eigen::AngleAxisd(0.002, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  clean = movedPairs(clean, off);
  kdereg::ProbeParams options;
  options.trigger_ratio = 1.0;
  IcpProbe probe(options);
  kdereg::Params params = kdereg::Params::icp();
  kdereg::Result result;
  // Robust step settled (the rotation is below 0.25°) and, with ratio 1, "shorter than least
  // squares' step" holds whenever it is not longer.
  const Eigen::Isometry3d s1 =
      probe.step(kdereg::PairView::of(clean.source, clean.target), 300, params, result);
  if (probe.lastStep() == ProbeStep::LeastSquares) {
    const ProbePairs next = movedPairs(clean, s1);
    probe.step(kdereg::PairView::of(next.source, next.target), 300, params, result);
    EXPECT_EQ(probe.lastStep(), ProbeStep::LeastSquares);
    EXPECT_EQ(probe.phase(), ProbePhase::Probing);
    EXPECT_GE(probe.lastScore(), probe.keptScore());
  } else {
    EXPECT_EQ(probe.phase(), ProbePhase::Robust);
  }
}

TEST(IcpProbe, DoesNotStartWhileTheRobustStepStillMoves) {
  // A 5° offset: the robust step is far above the settled bound, so every step is robust.
  ProbePairs p = makeProbePairs(300, 30, 0.5, 3);
  Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
  off.linear() = Eigen::AngleAxisd(5.0 * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  p = movedPairs(p, off);
  IcpProbe probe;
  kdereg::Result result;
  const Eigen::Isometry3d step =
      probe.step(kdereg::PairView::of(p.source, p.target), 300, kdereg::Params::icp(), result);
  EXPECT_EQ(probe.lastStep(), ProbeStep::Robust);
  EXPECT_EQ(probe.phase(), ProbePhase::Robust);
  EXPECT_TRUE(kdereg::test::posesNear(step, result.T_target_source, 1e-12, 1e-12));
  // Disabled, or with plain least squares as the estimator, it never starts.
  kdereg::ProbeParams off_params;
  off_params.enabled = false;
  IcpProbe disabled(off_params);
  const ProbePairs at_truth = makeProbePairs(400, 60, 0.5, 1);
  disabled.step(kdereg::PairView::of(at_truth.source, at_truth.target), 400,
                kdereg::Params::icp(), result);
  EXPECT_EQ(disabled.lastStep(), ProbeStep::Robust);
  IcpProbe ls;
  ls.step(kdereg::PairView::of(at_truth.source, at_truth.target), 400,
          kdereg::Params::leastSquares(), result);
  EXPECT_EQ(ls.lastStep(), ProbeStep::Robust);
}

// While probing, step() scores the pairs itself before any estimate: a view that would read
// outside its clouds is InvalidInput there too, and the probe's state is unchanged.
TEST(IcpProbe, RejectsViewsOutsideTheirCloudsWhileProbing) {
  const ProbePairs at_truth = makeProbePairs(400, 60, 0.5, 1);
  IcpProbe probe;
  kdereg::Result result;
  probe.step(kdereg::PairView::of(at_truth.source, at_truth.target), 400, kdereg::Params::icp(),
             result);
  ASSERT_EQ(probe.phase(), ProbePhase::Probing);
  kdereg::PairView v = kdereg::PairView::of(at_truth.source, at_truth.target);
  v.target_points = 399;  // pair 399 would read one point past the end
  EXPECT_THROW(probe.step(v, 400, kdereg::Params::icp(), result), kdereg::InvalidInput);
  std::vector<std::int32_t> idx(400, 0);
  idx[399] = 1 << 30;  // far outside: a read there faults
  v = kdereg::PairView::of(at_truth.source, at_truth.target);
  v.target_index = idx.data();
  EXPECT_THROW(probe.step(v, 400, kdereg::Params::icp(), result), kdereg::InvalidInput);
  EXPECT_EQ(probe.phase(), ProbePhase::Probing);
}

TEST(IcpProbe, RejectsOptionsOutsideTheirRanges) {
  kdereg::ProbeParams p;
  p.trigger_ratio = 0.0;
  EXPECT_THROW(IcpProbe{p}, kdereg::InvalidInput);
  p = {};
  p.score_drop = 1.5;
  EXPECT_THROW(IcpProbe{p}, kdereg::InvalidInput);
  p = {};
  p.settled_rotation = -1.0;
  EXPECT_THROW(IcpProbe{p}, kdereg::InvalidInput);
  p = {};
  p.settled_translation = std::nan("");
  EXPECT_THROW(IcpProbe{p}, kdereg::InvalidInput);
}

}  // namespace

// SPDX-License-Identifier: BSD-3-Clause
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "kdereg/errors.h"
#include "kdereg/rigid_fit.h"
#include "test_utils.h"

namespace kdereg {
namespace {
using test::posesNear;

TEST(FitRigid, RecoversRandomTransformsExactlyWithoutNoise) {
  std::mt19937 rng(1);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::Isometry3d truth = test::randomTransform(rng);
    const Points s = test::randomPoints(rng, 20);
    const Points d = test::transformPoints(truth, s);
    EXPECT_TRUE(posesNear(fitRigid(s, d), truth, 1e-10, 1e-10)) << "trial " << trial;
  }
}

TEST(FitRigid, FloatInputWithLargeOffsetKeepsPrecision) {
  // Millimetre coordinates 1e5 away from the origin, stored as float.
  std::mt19937 rng(2);
  const Eigen::Isometry3d truth = test::randomTransform(rng, 100.0);
  Points s = test::randomPoints(rng, 200, 500.0).colwise() + Eigen::Vector3d(1e5, -1e5, 1e5);
  Points d = test::transformPoints(truth, s);
  s = s.cast<float>().cast<double>();
  d = d.cast<float>().cast<double>();
  // float spacing at 1e5 is 0.0078; over a 500 mm spread the rotation is good to ~1e-5 rad.
  const Eigen::Isometry3d est = fitRigid(s, d);
  EXPECT_LT(rotationAngle(est, truth), 2e-5);
  const Eigen::Vector3d probe = s.rowwise().mean();
  EXPECT_LT((est * probe - truth * probe).norm(), 0.01);
}

TEST(FitRigid, NeverReturnsAReflection) {
  // A planar set and its mirror image: the best rotation, not the reflection, must come back.
  std::mt19937 rng(3);
  Points s = test::randomPoints(rng, 30);
  s.row(2).setZero();
  Points d = s;
  d.row(0) *= -1.0;
  const Eigen::Isometry3d est = fitRigid(s, d);
  EXPECT_NEAR(est.linear().determinant(), 1.0, 1e-12);
  EXPECT_TRUE(est.linear().isUnitary(1e-12));
}

TEST(FitRigid, WeightsSelectThePairsThatCount) {
  std::mt19937 rng(4);
  const Eigen::Isometry3d truth = test::randomTransform(rng);
  const Points s = test::randomPoints(rng, 40);
  Points d = test::transformPoints(truth, s);
  Eigen::VectorXd w = Eigen::VectorXd::Ones(40);
  for (int i = 0; i < 10; ++i) {
    d.col(i) += Eigen::Vector3d(5, -3, 2);
    w(i) = 0.0;
  }
  EXPECT_TRUE(posesNear(fitRigid(s, d, w), truth, 1e-10, 1e-10));
  // Scaling every weight changes nothing.
  EXPECT_TRUE(posesNear(fitRigid(s, d, 1e-200 * w), truth, 1e-10, 1e-10));
}

TEST(FitRigid, RejectsBadInputWithTypedErrors) {
  std::mt19937 rng(5);
  const Points s = test::randomPoints(rng, 10);
  EXPECT_THROW(fitRigid(s, test::randomPoints(rng, 9)), InvalidInput);
  EXPECT_THROW(fitRigid(s.leftCols(2), s.leftCols(2)), InvalidInput);
  Eigen::VectorXd w = Eigen::VectorXd::Ones(10);
  w(3) = -1.0;
  EXPECT_THROW(fitRigid(s, s, w), InvalidInput);
  w(3) = std::nan("");
  EXPECT_THROW(fitRigid(s, s, w), InvalidInput);
  EXPECT_THROW(fitRigid(s, s, Eigen::VectorXd::Zero(10)), DegenerateInput);
  Eigen::VectorXd two = Eigen::VectorXd::Zero(10);
  two(0) = two(1) = 1.0;
  EXPECT_THROW(fitRigid(s, s, two), DegenerateInput);
  Points bad = s;
  bad(1, 4) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(fitRigid(bad, s), InvalidInput);
}

// The moment pass checks coordinates only when a block's sums come out non-finite (then the block
// is summed again with checks): the error still names the first bad pair, in whichever block of
// 16384 pairs it sits, a zero weight still hides a bad pair, and the result is unchanged when a
// finite fit follows.
TEST(FitRigid, ReportsTheFirstBadPairInAnyBlock) {
  std::mt19937 rng(8);
  const Eigen::Index n = 40000;
  const Points s = test::randomPoints(rng, n);
  const Eigen::Isometry3d truth = test::randomTransform(rng);
  const Points d = test::transformPoints(truth, s);
  const auto message = [&](const Points& a, const Points& b, const Eigen::VectorXd& w) {
    try {
      fitRigid(a, b, w);
    } catch (const InvalidInput& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  Eigen::VectorXd w = Eigen::VectorXd::Ones(n);
  Points bad = d;
  bad(2, 35000) = std::nan("");
  bad(0, 36000) = std::numeric_limits<double>::infinity();
  EXPECT_NE(message(s, bad, w).find("pair 35000 has a non-finite"), std::string::npos)
      << message(s, bad, w);
  w(20000) = -1.0;  // an earlier bad weight in another block is reported first
  EXPECT_NE(message(s, bad, w).find("weight 20000 is -1"), std::string::npos) << message(s, bad, w);
  w(20000) = 1.0;
  w(35000) = 0.0;  // a bad pair with weight zero does not count
  EXPECT_NE(message(s, bad, w).find("pair 36000 has a non-finite"), std::string::npos)
      << message(s, bad, w);
  w(36000) = 0.0;
  EXPECT_TRUE(posesNear(fitRigid(s, bad, w), truth, 1e-9, 1e-9));
}

TEST(FitRigid, RejectsCoincidentAndCollinearPoints) {
  const Points same = Eigen::Vector3d(1, 2, 3).replicate(1, 8);
  try {
    fitRigid(same, same);
    FAIL() << "coincident points accepted";
  } catch (const DegenerateInput& e) {
    EXPECT_NE(std::string(e.what()).find("coincident"), std::string::npos) << e.what();
  }
  Points line(3, 8);
  for (int i = 0; i < 8; ++i) line.col(i) = Eigen::Vector3d(1, 2, 3) + i * Eigen::Vector3d(0.3, -1, 2);
  try {
    fitRigid(line, line);
    FAIL() << "collinear points accepted";
  } catch (const DegenerateInput& e) {
    EXPECT_NE(std::string(e.what()).find("collinear"), std::string::npos) << e.what();
  }
  // Nearly collinear: 1e-9 off the line relative to its length.
  Points near = line;
  near(0, 3) += 1e-9;
  EXPECT_THROW(fitRigid(near, near), DegenerateInput);
  // A thin but genuine triangle is accepted.
  Points thin = line;
  thin(0, 3) += 1e-3;
  EXPECT_NO_THROW(fitRigid(thin, thin));
}

// The spread test's decisions (its fast path for clearly spread sets, the eigen solver otherwise)
// match the stated rule λ₂ > r² λ₁ on sets swept across the threshold: 20 points along a line,
// spread off it by a thickness from 10⁻⁹ to 10⁻³ of its length, plus flat and full sets far from
// it. Sets within 0.1% of the threshold are skipped (there the test's own covariance rounds
// differently from fitRigid's).
TEST(FitRigid, SpreadDecisionsFollowTheEigenvalueRule) {
  std::mt19937 rng(31);
  std::normal_distribution<double> g(0.0, 1.0);
  int accepted = 0, rejected = 0;
  for (int k = 0; k <= 60; ++k) {
    const double thickness = std::pow(10.0, -9.0 + 0.1 * k);
    for (int trial = 0; trial < 5; ++trial) {
      const Eigen::Vector3d base(g(rng), g(rng), g(rng)), dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
      Points p(3, 20);
      for (int i = 0; i < 20; ++i) {
        p.col(i) = base + 3.0 * g(rng) * dir +
                   thickness * Eigen::Vector3d(g(rng), g(rng), trial % 2 ? g(rng) : 0.0);
      }
      const Eigen::Matrix3Xd r = p.colwise() - p.rowwise().mean();
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(r * r.transpose() / 20.0);
      const double ratio = eig.eigenvalues()(1) / eig.eigenvalues()(2) / (kDefaultDegeneracyRatio * kDefaultDegeneracyRatio);
      if (std::abs(ratio - 1.0) < 1e-3) continue;
      if (ratio > 1.0) {
        EXPECT_NO_THROW(fitRigid(p, p)) << "thickness " << thickness;
        ++accepted;
      } else {
        EXPECT_THROW(fitRigid(p, p), DegenerateInput) << "thickness " << thickness;
        ++rejected;
      }
    }
  }
  EXPECT_GT(accepted, 100);
  EXPECT_GT(rejected, 100);
}

// The closed-form three-pair fit is the least-squares fit: random noisy triangles far from the
// origin, every third with two target points swapped (the target's vertex order reversed).
TEST(FitThreePairs, EqualsTheGeneralFit) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> noise(0.0, 0.5);
  for (int trial = 0; trial < 3000; ++trial) {
    const Points s = test::randomPoints(rng, 3, 1.0).colwise() + Eigen::Vector3d(1e3, -2e3, 5e2);
    Points t = test::addNoise(rng, test::transformPoints(test::randomTransform(rng), s), noise(rng));
    if (trial % 3 == 0) t.col(0).swap(t.col(1));
    const Eigen::Isometry3d general = fitRigid(s, t);
    const Eigen::Isometry3d closed = fitThreePairs(s, t);
    ASSERT_LT((closed.linear() - general.linear()).norm(), 1e-9) << "trial " << trial;
    ASSERT_LT((closed.translation() - general.translation()).norm(), 1e-6) << "trial " << trial;
    ASSERT_NEAR(closed.linear().determinant(), 1.0, 1e-12);
  }
}

// The same degeneracy decisions as the general fit, on triangles whose height spans the
// threshold (second principal spread 1e-6 of the first) by a factor 30 either way.
TEST(FitThreePairs, SameDegeneracyDecisionsAsTheGeneralFit) {
  std::mt19937 rng(22);
  std::uniform_real_distribution<double> log_height(-9.0, -3.5);
  int refused = 0, accepted = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    const double height = std::pow(10.0, log_height(rng));
    Points s(3, 3);
    s << 0.0, 1.0, 0.3, 0.0, 0.0, height, 0.0, 0.0, 0.0;
    const Eigen::Isometry3d pose = test::randomTransform(rng);
    const Points p = test::transformPoints(pose, s);
    // The spread ratio of this triangle is about 0.76 · height; skip the band around 1e-6.
    if (height > 1e-6 / 30.0 && height < 30e-6) continue;
    bool general_ok = true, closed_ok = true;
    try {
      fitRigid(p, p);
    } catch (const DegenerateInput&) {
      general_ok = false;
    }
    try {
      fitThreePairs(p, p);
    } catch (const DegenerateInput&) {
      closed_ok = false;
    }
    ASSERT_EQ(general_ok, closed_ok) << "height " << height;
    (closed_ok ? accepted : refused) += 1;
  }
  EXPECT_GT(refused, 100);
  EXPECT_GT(accepted, 100);
  const Eigen::Matrix3d same = Eigen::Vector3d(1, 2, 3).replicate(1, 3);
  EXPECT_THROW(fitThreePairs(same, same), DegenerateInput);
  Eigen::Matrix3d bad = Eigen::Matrix3d::Identity();
  bad(1, 1) = std::nan("");
  EXPECT_THROW(fitThreePairs(bad, Eigen::Matrix3d::Identity()), InvalidInput);
}

}  // namespace
}  // namespace kdereg

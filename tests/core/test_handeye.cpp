// SPDX-License-Identifier: BSD-3-Clause
// Hand-eye solvers (pairs and poses, both mountings), pose conventions and the evaluation helpers.
#include <gtest/gtest.h>

#include <algorithm>

#include <cmath>
#include <random>
#include <string>

#include "kdereg/errors.h"
#include "kdereg/handeye.h"
#include "kdereg/pose.h"
#include "test_utils.h"

namespace kdereg {
namespace {

using test::posesNear;

constexpr double kPi = 3.14159265358979323846;

// Robot poses with rotations up to `max_angle` about random axes around a nominal tool-down
// orientation, inside a workspace of ±300 mm about (500, 0, 400).
std::vector<Eigen::Isometry3d> randomPoses(std::mt19937& rng, int n, double max_angle = 0.6) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  const Eigen::Matrix3d nominal = Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitX()).toRotationMatrix();
  std::vector<Eigen::Isometry3d> poses;
  for (int i = 0; i < n; ++i) {
    Eigen::Isometry3d a = Eigen::Isometry3d::Identity();
    const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    a.linear() = Eigen::AngleAxisd(max_angle * u(rng), axis).toRotationMatrix() * nominal;
    a.translation() = Eigen::Vector3d(500, 0, 400) + 300.0 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    poses.push_back(a);
  }
  return poses;
}

struct Simulated {
  HandEyeData data;
  Eigen::Isometry3d truth;
  std::map<int, Eigen::Vector3d> offsets;
  std::vector<Eigen::Index> gross;  ///< observations with a gross error
};

// Every pose sees every marker; camera noise sigma (mm), then `outliers` fraction of the
// observations moved by 40 mm in a random direction.
Simulated simulatePoses(std::uint32_t seed, Mounting mounting, int poses, double sigma = 0.0,
                        double outliers = 0.0, double max_angle = 0.6) {
  std::mt19937 rng(seed);
  Simulated s;
  s.data.mounting = mounting;
  s.data.poses = randomPoses(rng, poses, max_angle);
  s.truth = test::randomTransform(rng, 100.0);
  if (mounting == Mounting::EyeToHand) {
    // Camera 1.2 m in front of the workspace looking back at it.
    s.truth.translation() = Eigen::Vector3d(1700, 0, 600);
    s.offsets = {{10, Eigen::Vector3d(20, -30, 80)}, {14, Eigen::Vector3d(-25, 15, 95)}};
  } else {
    s.truth.translation() = Eigen::Vector3d(60, -20, 90);
    s.offsets = {{3, Eigen::Vector3d(600, 100, -50)}, {7, Eigen::Vector3d(550, -120, -40)}};
  }
  std::vector<Eigen::Vector3d> cams;
  for (std::size_t i = 0; i < s.data.poses.size(); ++i) {
    const Eigen::Isometry3d& a = s.data.poses[i];
    const Eigen::Isometry3d b = mounting == Mounting::EyeToHand ? a : a.inverse();
    for (const auto& [id, o] : s.offsets) {
      cams.push_back(s.truth.inverse() * (b * o));
      s.data.pose_index.push_back(i);
      s.data.marker_id.push_back(id);
    }
  }
  s.data.camera.resize(3, static_cast<Eigen::Index>(cams.size()));
  for (std::size_t k = 0; k < cams.size(); ++k) s.data.camera.col(static_cast<Eigen::Index>(k)) = cams[k];
  if (sigma > 0.0) s.data.camera = test::addNoise(rng, s.data.camera, sigma);
  if (outliers > 0.0) s.gross = test::addGrossErrors(rng, s.data.camera, outliers, 40.0);
  return s;
}

double worstOffsetError(const HandEyeResult& r, const std::map<int, Eigen::Vector3d>& truth) {
  double worst = 0.0;
  for (const auto& [id, o] : truth) worst = std::max(worst, (r.marker_offsets.at(id) - o).norm());
  return worst;
}

// ------------------------------------------------------------------ pose conventions

class PoseRoundTrip : public ::testing::TestWithParam<std::tuple<PoseFormat, EulerOrder>> {};

TEST_P(PoseRoundTrip, ValuesGiveThePoseBack) {
  const auto [format, order] = GetParam();
  std::mt19937 rng(11);
  for (int k = 0; k < 50; ++k) {
    const Eigen::Isometry3d t = test::randomTransform(rng, 500.0);
    const std::vector<double> v = poseToValues(t, format, order);
    ASSERT_EQ(static_cast<int>(v.size()), poseColumns(format));
    EXPECT_TRUE(posesNear(poseFromValues(v, format, order), t, 1e-12, 1e-9));
  }
}

INSTANTIATE_TEST_SUITE_P(
    AllFormats, PoseRoundTrip,
    ::testing::Combine(::testing::Values(PoseFormat::XyzRpy, PoseFormat::XyzRpyDeg,
                                         PoseFormat::XyzQuat, PoseFormat::Matrix,
                                         PoseFormat::XyzRvec),
                       ::testing::Values(EulerOrder::ZYX, EulerOrder::ZXY, EulerOrder::YXZ,
                                         EulerOrder::YZX, EulerOrder::XYZ, EulerOrder::XZY)),
    [](const auto& param_info) {
      std::string f = toString(std::get<0>(param_info.param));
      for (char& c : f) c = c == '-' ? '_' : c;
      return f + "_" + toString(std::get<1>(param_info.param));
    });

TEST(Pose, ZyxIsYawPitchRollProduct) {
  const double r = 0.3, p = -0.7, y = 2.1;
  const Eigen::Matrix3d expected = Eigen::AngleAxisd(y, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                                   Eigen::AngleAxisd(p, Eigen::Vector3d::UnitY()).toRotationMatrix() *
                                   Eigen::AngleAxisd(r, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_LT((rotationFromRpy(r, p, y, EulerOrder::ZYX) - expected).norm(), 1e-15);
  EXPECT_LT((rpyFromRotation(expected) - Eigen::Vector3d(r, p, y)).norm(), 1e-12);
  EXPECT_EQ(describe(EulerOrder::ZYX), "R = Rz(yaw)·Ry(pitch)·Rx(roll)");
  // The orders differ: XYZ of the same angles is another rotation.
  EXPECT_GT((rotationFromRpy(r, p, y, EulerOrder::XYZ) - expected).norm(), 0.1);
}

TEST(Pose, DegreesAndRadiansAgree) {
  const auto rad = poseFromValues({1, 2, 3, 0.5, -0.25, 1.0}, PoseFormat::XyzRpy);
  const double d = 180.0 / kPi;
  const auto deg = poseFromValues({1, 2, 3, 0.5 * d, -0.25 * d, 1.0 * d}, PoseFormat::XyzRpyDeg);
  EXPECT_TRUE(posesNear(rad, deg, 1e-12, 1e-12));
}

TEST(Pose, QuaternionOrderIsXyzw) {
  // 90° about z: qx qy qz qw = 0 0 sin45 cos45.
  const double s = std::sqrt(0.5);
  const auto t = poseFromValues({0, 0, 0, 0, 0, s, s}, PoseFormat::XyzQuat);
  EXPECT_LT((t * Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitY()).norm(), 1e-12);
}

TEST(Pose, MatrixIsRowMajor) {
  const auto t = poseFromValues({0, -1, 0, 10, 1, 0, 0, 20, 0, 0, 1, 30, 0, 0, 0, 1},
                                PoseFormat::Matrix);
  EXPECT_LT((t.translation() - Eigen::Vector3d(10, 20, 30)).norm(), 1e-15);
  EXPECT_LT((t * Eigen::Vector3d::UnitX() - Eigen::Vector3d(10, 21, 30)).norm(), 1e-12);
}

TEST(Pose, RotationVectorIsAxisTimesAngleInRadians) {
  // OpenCV's rvec: 90° about z is (0, 0, π/2).
  const auto t = poseFromValues({1, 2, 3, 0, 0, kPi / 2}, PoseFormat::XyzRvec);
  EXPECT_LT((t * Eigen::Vector3d::UnitX() - Eigen::Vector3d(1, 3, 3)).norm(), 1e-12);
  EXPECT_EQ(parsePoseFormat("rvec"), PoseFormat::XyzRvec);
  // Near the identity the values come back to the last bits.
  const auto small = poseFromValues({0, 0, 0, 1e-9, -2e-9, 3e-9}, PoseFormat::XyzRvec);
  const auto v = poseToValues(small, PoseFormat::XyzRvec);
  EXPECT_NEAR(v[4], -2e-9, 1e-20);
}

TEST(Pose, BadValuesAreRejectedWithTheirPlace) {
  const auto expectThrow = [](const std::vector<double>& v, PoseFormat f, const std::string& part) {
    try {
      poseFromValues(v, f, EulerOrder::ZYX, "poses.txt:7");
      ADD_FAILURE() << "no exception for " << part;
    } catch (const InvalidInput& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("poses.txt:7"), std::string::npos) << what;
      EXPECT_NE(what.find(part), std::string::npos) << what;
    }
  };
  expectThrow({1, 2, 3, 4, 5}, PoseFormat::XyzRpy, "expected 6 numbers");
  expectThrow({1, 2, 3, 0, 0, 0, 0.5}, PoseFormat::XyzQuat, "norm");
  expectThrow({1, 2, 3, 0, 0, 0, 0}, PoseFormat::XyzQuat, "norm");
  expectThrow({1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1}, PoseFormat::Matrix, "last row");
  expectThrow({2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}, PoseFormat::Matrix, "not a rotation");
  expectThrow({-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}, PoseFormat::Matrix, "not a rotation");
  expectThrow({1, 2, NAN, 0, 0, 0}, PoseFormat::XyzRpy, "not finite");
  // Orthonormal within 1e-4, not 1e-3; the determinant must be +1.
  expectThrow({1.0005, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}, PoseFormat::Matrix, "not a rotation");
  expectThrow({1e200, 2, 3, 1e300, 1e300, 0}, PoseFormat::XyzRvec, "non-finite length");
  EXPECT_THROW(parsePoseFormat("xyzabc"), InvalidInput);
  EXPECT_THROW(parseEulerOrder("zyz"), InvalidInput);
  EXPECT_EQ(parseEulerOrder("XYZ"), EulerOrder::XYZ);
}

// ------------------------------------------------------------------ pose-mode solver

class PoseSolver : public ::testing::TestWithParam<Mounting> {};

TEST_P(PoseSolver, RecoversTruthExactlyWithoutNoise) {
  for (std::uint32_t seed : {1u, 2u, 3u}) {
    const Simulated s = simulatePoses(seed, GetParam(), 20);
    for (const Params& params : {Params::leastSquares(), Params{}, Params::paper()}) {
      const HandEyeResult r = calibratePoses(s.data, params);
      EXPECT_TRUE(posesNear(r.transform, s.truth, 1e-9, 1e-6)) << "seed " << seed;
      EXPECT_LT(worstOffsetError(r, s.offsets), 1e-6);
      EXPECT_LT(r.rms, 1e-6);
      EXPECT_EQ(r.residuals.size(), s.data.camera.cols());
    }
  }
}

TEST_P(PoseSolver, KdeResistsGrossErrorsWhereLeastSquaresDoesNot) {
  const Simulated s = simulatePoses(21, GetParam(), 40, 0.3, 0.15);
  const HandEyeResult lse = calibratePoses(s.data, Params::leastSquares());
  const HandEyeResult kde = calibratePoses(s.data, Params{});
  const double lse_t = test::translationError(lse.transform, s.truth);
  const double kde_t = test::translationError(kde.transform, s.truth);
  const double lse_r = rotationAngle(lse.transform, s.truth);
  const double kde_r = rotationAngle(kde.transform, s.truth);
  EXPECT_LT(kde_t, 0.5 * lse_t) << "kde " << kde_t << " lse " << lse_t;
  EXPECT_LT(kde_r, 0.5 * lse_r);
  EXPECT_LT(worstOffsetError(kde, s.offsets), 0.5 * worstOffsetError(lse, s.offsets));
  EXPECT_TRUE(posesNear(kde.transform, s.truth, 0.2 * kPi / 180.0, 1.0));
  // The gross errors carry the smallest weights.
  const double thr = outlierThreshold(kde.residuals);
  int flagged = 0;
  for (Eigen::Index i = 0; i < kde.residuals.size(); ++i) flagged += kde.residuals(i) > thr;
  EXPECT_GE(flagged, static_cast<int>(0.1 * static_cast<double>(kde.residuals.size())));
}

// The default runs the pipeline of estimate(): its acceptance rule rejects exactly the gross
// errors (40 mm against 0.15 mm of noise), and the result is then the fit of the clean
// observations, as close to their least-squares fit as the final loss allows.
TEST_P(PoseSolver, DefaultRejectsTheGrossErrorsAndFitsTheRest) {
  const Simulated s = simulatePoses(22, GetParam(), 40, 0.2, 0.15);
  const HandEyeResult kde = calibratePoses(s.data, Params{});
  ASSERT_EQ(kde.accepted.size(), s.data.size());
  std::vector<bool> expected(s.data.size(), true);
  for (Eigen::Index i : s.gross) expected[static_cast<std::size_t>(i)] = false;
  EXPECT_EQ(kde.accepted, expected);
  EXPECT_EQ(kde.accepted_count, s.data.size() - s.gross.size());
  EXPECT_GE(kde.pipeline_rounds, 2);  // a round that repeats the accepted set ends the rounds
  EXPECT_TRUE(kde.converged);
  for (std::size_t i = 0; i < expected.size(); ++i) {
    if (!expected[i]) {
      EXPECT_EQ(kde.weights(static_cast<Eigen::Index>(i)), 0.0);
    }
  }
  std::vector<std::size_t> clean;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    if (expected[i]) clean.push_back(i);
  }
  const HandEyeResult oracle = calibratePoses(s.data.subset(clean), Params::leastSquares());
  EXPECT_TRUE(posesNear(kde.transform, oracle.transform, 0.01 * kPi / 180.0, 0.05));
  EXPECT_LT(worstOffsetError(kde, oracle.marker_offsets), 0.05);
  PoseSolverOptions bad;
  bad.pipeline_rounds = 0;
  EXPECT_THROW(calibratePoses(s.data, Params{}, bad), InvalidInput);
}

// Another weight rule through the same loop: weights that zero the gross errors (known here)
// give the least-squares fit of the clean samples; all ones give least squares; bad weights are
// typed errors.
TEST_P(PoseSolver, TakesAnyWeightRule) {
  const Simulated s = simulatePoses(23, GetParam(), 40, 0.3, 0.15);
  const HandEyeResult lse = calibratePoses(s.data, Params::leastSquares());
  Params irls = Params::leastSquares();
  irls.max_iterations = 5;
  const HandEyeResult ones = calibratePoses(s.data, irls, {}, [](const Points& e, int) {
    return Eigen::VectorXd::Constant(e.cols(), 2.0);
  });
  EXPECT_TRUE(posesNear(ones.transform, lse.transform, 1e-12, 1e-9));
  EXPECT_EQ(ones.termination, Termination::Converged);
  EXPECT_TRUE(ones.bandwidths.empty());
  // Huber-like rule with a scale from the median residual: far better than least squares.
  int rounds_seen = 0;
  const HandEyeResult huber = calibratePoses(s.data, irls, {}, [&](const Points& e, int round) {
    EXPECT_EQ(round, rounds_seen++);
    Eigen::VectorXd r = e.colwise().norm().transpose();
    std::vector<double> v(r.data(), r.data() + r.size());
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    const double k = 2.0 * v[v.size() / 2];
    return Eigen::VectorXd(r.unaryExpr([k](double x) { return x <= k ? 1.0 : k / x; }));
  });
  EXPECT_GE(rounds_seen, 2);
  EXPECT_LT(rotationAngle(huber.transform, s.truth), 0.5 * rotationAngle(lse.transform, s.truth));
  const auto bad = [&](Eigen::VectorXd w) {
    return [w](const Points&, int) { return w; };
  };
  const Eigen::Index n = s.data.camera.cols();
  EXPECT_THROW(calibratePoses(s.data, irls, {}, bad(Eigen::VectorXd::Ones(n - 1))), InvalidInput);
  EXPECT_THROW(calibratePoses(s.data, irls, {}, bad(-Eigen::VectorXd::Ones(n))), InvalidInput);
  EXPECT_THROW(calibratePoses(s.data, irls, {}, bad(Eigen::VectorXd::Constant(n, NAN))),
               InvalidInput);
  EXPECT_THROW(calibratePoses(s.data, irls, {}, bad(Eigen::VectorXd::Zero(n))), DegenerateInput);
  EXPECT_THROW(calibratePoses(s.data, irls, {}, SampleWeighting{}), InvalidInput);
}

TEST_P(PoseSolver, RejectsPosesRotatingAboutOneAxis) {
  Simulated s = simulatePoses(5, GetParam(), 12);
  // Replace the rotations by rotations about z only: the offsets' z is then undetermined.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (auto& a : s.data.poses) a.linear() = Eigen::AngleAxisd(u(rng), Eigen::Vector3d::UnitZ()).toRotationMatrix();
  try {
    calibratePoses(s.data);
    FAIL() << "no exception";
  } catch (const DegenerateInput& e) {
    EXPECT_NE(std::string(e.what()).find("do not rotate enough"), std::string::npos) << e.what();
  }
}

INSTANTIATE_TEST_SUITE_P(Mountings, PoseSolver,
                         ::testing::Values(Mounting::EyeToHand, Mounting::EyeInHand),
                         [](const auto& param_info) {
                           return param_info.param == Mounting::EyeToHand ? "EyeToHand" : "EyeInHand";
                         });

TEST(PoseSolverInput, TooFewPosesPerMarker) {
  Simulated s = simulatePoses(7, Mounting::EyeToHand, 10);
  // Marker 99 seen at poses 0 and 1 only.
  const Eigen::Index n = s.data.camera.cols();
  s.data.camera.conservativeResize(3, n + 2);
  s.data.camera.col(n) = s.data.camera.col(0);
  s.data.camera.col(n + 1) = s.data.camera.col(1);
  s.data.pose_index.insert(s.data.pose_index.end(), {0, 1});
  s.data.marker_id.insert(s.data.marker_id.end(), {99, 99});
  try {
    calibratePoses(s.data);
    FAIL() << "no exception";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("marker 99 is seen in 2 pose(s)"), std::string::npos)
        << e.what();
  }
}

TEST(PoseSolverInput, TooFewSamplesBadIndexNonFinite) {
  Simulated s = simulatePoses(8, Mounting::EyeToHand, 10);
  EXPECT_THROW(calibratePoses(s.data.subset({0, 1})), InvalidInput);
  HandEyeData bad = s.data;
  bad.pose_index[3] = 10;
  EXPECT_THROW(calibratePoses(bad), InvalidInput);
  bad = s.data;
  bad.camera(1, 4) = INFINITY;
  EXPECT_THROW(calibratePoses(bad), InvalidInput);
  bad = s.data;
  bad.marker_id.pop_back();
  EXPECT_THROW(calibratePoses(bad), InvalidInput);
  Params p;
  p.density.bandwidth = -1.0;
  EXPECT_THROW(calibratePoses(s.data, p), InvalidInput);
}

TEST(PoseSolverInput, PosesWithoutMarkersAreAllowed) {
  Simulated s = simulatePoses(9, Mounting::EyeInHand, 15);
  Simulated extra = s;
  std::mt19937 rng(1);
  extra.data.poses.push_back(test::randomTransform(rng, 100.0));
  const HandEyeResult a = calibratePoses(s.data);
  const HandEyeResult b = calibratePoses(extra.data);
  EXPECT_TRUE(posesNear(a.transform, b.transform, 1e-12, 1e-9));
}

// ------------------------------------------------------------------ pairs and evaluation

TEST(PairSolver, EqualsEstimateAndRejectsCollinearPoints) {
  std::mt19937 rng(4);
  const Eigen::Isometry3d truth = test::randomTransform(rng, 500.0);
  Points cam = test::randomPoints(rng, 30, 200.0);
  Points base = test::addNoise(rng, test::transformPoints(truth, cam), 0.5);
  const HandEyeResult r = calibratePairs(cam, base);
  const Result e = estimate(cam, base);
  EXPECT_TRUE(posesNear(r.transform, e.T_target_source, 1e-12, 1e-9));
  EXPECT_LT((r.residual_vectors.colwise().norm().transpose() - e.residuals).norm(), 1e-9);
  Points line(3, 10);
  for (int i = 0; i < 10; ++i) line.col(i) = Eigen::Vector3d(i, 2.0 * i, 3.0 * i);
  EXPECT_THROW(calibratePairs(line, line), DegenerateInput);
}

TEST(Evaluation, OutlierThresholdIsMedianPlusThreeRobustSigma) {
  Eigen::VectorXd r(5);
  r << 1, 2, 3, 4, 100;
  EXPECT_NEAR(outlierThreshold(r), 3.0 + 3.0 * 1.4826, 1e-12);
  const ErrorStats s = errorStats(r);
  EXPECT_EQ(s.count, 5u);
  EXPECT_DOUBLE_EQ(s.mean, 22.0);
  EXPECT_DOUBLE_EQ(s.mean_squared, (1 + 4 + 9 + 16 + 10000) / 5.0);
  EXPECT_DOUBLE_EQ(s.median, 3.0);
  EXPECT_DOUBLE_EQ(s.max, 100.0);
}

TEST(Evaluation, ReconstructionErrorsOfTheTruthAreZero) {
  const Simulated s = simulatePoses(12, Mounting::EyeToHand, 10);
  HandEyeResult truth;
  truth.transform = s.truth;
  truth.marker_offsets = s.offsets;
  EXPECT_LT(reconstructionErrors(s.data, truth).maxCoeff(), 1e-9);
  truth.marker_offsets.erase(14);
  EXPECT_THROW(reconstructionErrors(s.data, truth), InvalidInput);
}

TEST(Evaluation, CrossValidationOfNoiseFreeDataIsExact) {
  const Simulated s = simulatePoses(13, Mounting::EyeInHand, 20);
  const CrossValidation cv = crossValidate(s.data, Params{}, 5, 1);
  EXPECT_EQ(cv.failed_folds, 0);
  EXPECT_EQ(cv.errors.count, s.data.size());
  EXPECT_LT(cv.errors.max, 1e-6);
  EXPECT_THROW(crossValidate(s.data, Params{}, 21, 1), InvalidInput);
  EXPECT_THROW(crossValidate(s.data, Params{}, 1, 1), InvalidInput);
}

// The calibrator overload sees the same folds: the params overload is one of its calibrators.
TEST(Evaluation, CrossValidationOfAnyCalibratorUsesTheSameFolds) {
  const Simulated s = simulatePoses(16, Mounting::EyeToHand, 30, 1.0);
  const CrossValidation a = crossValidate(s.data, Params{}, 5, 7);
  int calls = 0;
  const CrossValidation b = crossValidate(s.data, 5, 7, [&](const HandEyeData& train) {
    ++calls;
    EXPECT_LT(train.size(), s.data.size());
    return calibrate(train, Params{});
  });
  EXPECT_EQ(calls, 5);
  EXPECT_EQ(a.errors.mean, b.errors.mean);
  EXPECT_EQ(a.errors.count, b.errors.count);
  const CrossValidation failing = crossValidate(s.data, 5, 7, [](const HandEyeData&) -> HandEyeResult {
    throw DegenerateInput("test");
  });
  EXPECT_EQ(failing.failed_folds, 5);
  EXPECT_THROW(crossValidate(s.data, 5, 7, Calibrator{}), InvalidInput);
}

TEST(Evaluation, CrossValidationSeesTheNoise) {
  const Simulated s = simulatePoses(14, Mounting::EyeToHand, 30, 1.0);
  const CrossValidation cv = crossValidate(s.data, Params::leastSquares(), 5, 1);
  // Held-out residuals of 3-D Gaussian noise of σ = 1: mean ≈ 1.6, and above the training rms.
  EXPECT_GT(cv.errors.mean, 1.2);
  EXPECT_LT(cv.errors.mean, 2.5);
}

// Over 20 sets of 30 noisy poses the bootstrap's standard errors agree with the actual errors of X:
// the RMS of either over the sets within 0.7–1.3 of the RMS of the other, in rotation and in
// translation. Measured over 400 such sets: per 20 sets 0.82–1.16 (mean 0.97, σ 0.095), 0.96
// (translation) and 0.94 (rotation) over all 400; one set alone spreads from 0.43 to 5.0 (1 % and
// 99 % quantiles), too wide to test.
TEST(Evaluation, BootstrapSpreadMatchesTheActualError) {
  double se_t = 0.0, err_t = 0.0, se_r = 0.0, err_r = 0.0;
  for (std::uint32_t set = 0; set < 20; ++set) {
    const Simulated s = simulatePoses(1000 + set, Mounting::EyeToHand, 30, 1.0);
    const HandEyeResult r = calibratePoses(s.data, Params::leastSquares());
    const Uncertainty u = bootstrap(s.data, Params::leastSquares(), r, 40, 7);
    EXPECT_EQ(u.replicates + u.failed, 40);
    EXPECT_EQ(u.marker_offsets.size(), 2u);
    se_t += u.translation_norm * u.translation_norm;
    err_t += (r.transform.translation() - s.truth.translation()).squaredNorm();
    const double angle = rotationAngle(r.transform, s.truth) * 180.0 / kPi;
    se_r += u.rotation_deg * u.rotation_deg;
    err_r += angle * angle;
  }
  const double ratio_t = std::sqrt(se_t / err_t), ratio_r = std::sqrt(se_r / err_r);
  EXPECT_GT(ratio_t, 0.7);
  EXPECT_LT(ratio_t, 1.3);
  EXPECT_GT(ratio_r, 0.7);
  EXPECT_LT(ratio_r, 1.3);
  // Seeded: the same seed gives the same answer.
  const Simulated s = simulatePoses(15, Mounting::EyeToHand, 30, 1.0);
  const HandEyeResult r = calibratePoses(s.data, Params::leastSquares());
  const Uncertainty u = bootstrap(s.data, Params::leastSquares(), r, 40, 7);
  const Uncertainty again = bootstrap(s.data, Params::leastSquares(), r, 40, 7);
  EXPECT_EQ(again.rotation_deg, u.rotation_deg);
  EXPECT_EQ(again.translation_norm, u.translation_norm);
  EXPECT_THROW(bootstrap(s.data, Params{}, r, 1, 7), InvalidInput);
}

}  // namespace
}  // namespace kdereg

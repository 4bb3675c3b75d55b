// SPDX-License-Identifier: BSD-3-Clause
// Hand-eye from calibration-target poses (A X = Y B): the closed-form start, the residual and its
// Jacobian, OpenCV's accuracy tests re-expressed for both mountings, the faults of real data, the
// identifiability check and the cross-validation.
#include <gtest/gtest.h>

#include <Eigen/SVD>

#include <cmath>
#include <random>
#include <string>

#include "kdereg/errors.h"
#include "kdereg/handeye_target.h"
#include "test_utils.h"

namespace kdereg {
namespace {

using test::posesNear;
constexpr double kPi = 3.14159265358979323846;

// OpenCV's generatePose(): rotation vector θ · a with a uniform in [−1, 1]³ (not normalised) and
// θ uniform in [min, max] with a random sign; translation components uniform in [min, max], each
// with a random sign.
Eigen::Isometry3d generatePose(std::mt19937& rng, double min_deg, double max_deg, double min_t,
                               double max_t) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const auto sign = [&] { return u(rng) < 0.0 ? -1.0 : 1.0; };
  const Eigen::Vector3d axis(u(rng), u(rng), u(rng));
  const double theta = std::uniform_real_distribution<double>(min_deg, max_deg)(rng) * kPi / 180.0 * sign();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d rv = theta * axis;
  if (rv.norm() > 0.0) t.linear() = Eigen::AngleAxisd(rv.norm(), rv.normalized()).toRotationMatrix();
  std::uniform_real_distribution<double> ut(min_t, max_t);
  for (int i = 0; i < 3; ++i) t.translation()(i) = ut(rng) * sign();
  return t;
}

// Adds Gaussian noise to the rotation vector (σ_r, rad) and the translation (σ_t) of a pose.
Eigen::Isometry3d perturb(std::mt19937& rng, const Eigen::Isometry3d& t, double sigma_r, double sigma_t) {
  std::normal_distribution<double> gr(0.0, sigma_r), gt(0.0, sigma_t);
  const Eigen::AngleAxisd aa(t.linear());
  Eigen::Vector3d rv = aa.angle() * aa.axis() + Eigen::Vector3d(gr(rng), gr(rng), gr(rng));
  Eigen::Isometry3d out = t;
  out.linear() = Eigen::AngleAxisd(rv.norm(), rv.normalized()).toRotationMatrix();
  out.translation() += Eigen::Vector3d(gt(rng), gt(rng), gt(rng));
  return out;
}

struct Simulated {
  TargetPoseData data;
  Eigen::Isometry3d X, Y;
};

// OpenCV's simulateData() (test_calibration_hand_eye.cpp): eye-in-hand X = T_tool_camera (10–50°,
// 0.05–0.5), Y = T_base_target (5–85°, 0.5–3.5), robot poses 5–45°, 0.5–1.5. Eye-to-hand swaps the
// roles: X = T_base_camera (5–85°, 0.5–3.5), Y = T_tool_target (10–50°, 0.05–0.5). Noise as
// OpenCV's: target pose rotation vector σ 0.002, translation σ 0.005; robot pose σ 0.001 both.
Simulated simulateOpenCv(std::mt19937& rng, Mounting mounting, int poses, bool noise) {
  Simulated s;
  s.data.mounting = mounting;
  const Eigen::Isometry3d near = generatePose(rng, 10, 50, 0.05, 0.5);
  const Eigen::Isometry3d far = generatePose(rng, 5, 85, 0.5, 3.5);
  s.X = mounting == Mounting::EyeInHand ? near : far;
  s.Y = mounting == Mounting::EyeInHand ? far : near;
  for (int i = 0; i < poses; ++i) {
    const Eigen::Isometry3d robot = generatePose(rng, 5, 45, 0.5, 1.5);
    Eigen::Isometry3d target = predictTargetPose(s.X, s.Y, robot, mounting);
    Eigen::Isometry3d measured_robot = robot;
    if (noise) {
      target = perturb(rng, target, 0.002, 0.005);
      measured_robot = perturb(rng, robot, 0.001, 0.001);
    }
    s.data.robot.push_back(measured_robot);
    s.data.target.push_back(target);
  }
  return s;
}

double rvecDiff(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::AngleAxisd x(a.linear()), y(b.linear());
  return (x.angle() * x.axis() - y.angle() * y.axis()).norm();
}

class TargetPoses : public ::testing::TestWithParam<Mounting> {};

TEST_P(TargetPoses, ClosedFormAndEveryMethodRecoverNoiseFreeDataWithin1e8) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    const Simulated s = simulateOpenCv(rng, GetParam(), 10, false);
    Eigen::Isometry3d X, Y;
    closedFormTargetPoses(s.data, Eigen::VectorXd::Ones(10), X, Y);
    EXPECT_TRUE(posesNear(X, s.X, 1e-8, 1e-8)) << "trial " << trial;
    EXPECT_TRUE(posesNear(Y, s.Y, 1e-8, 1e-8)) << "trial " << trial;
    for (const Params& p : {Params::leastSquares(), Params{}}) {
      const TargetPoseResult r = calibrateTargetPoses(s.data, p);
      EXPECT_LT(rvecDiff(r.transform, s.X), 1e-8) << "trial " << trial;
      EXPECT_LT((r.transform.translation() - s.X.translation()).norm(), 1e-8);
      EXPECT_TRUE(posesNear(r.target_pose, s.Y, 1e-8, 1e-8));
      EXPECT_LT(r.residuals.maxCoeff(), 1e-8);
    }
  }
}

// OpenCV's Calib3d_CalibrateHandEye.regression with noise: 100 trials of 10 poses, the rotation
// vector within 2e-2 and the translation within 5e-2 of the truth.
TEST_P(TargetPoses, OpenCvAccuracyTestWithItsNoiseModel) {
  std::mt19937 rng(7);
  double worst_r = 0.0, worst_t = 0.0;
  for (int trial = 0; trial < 100; ++trial) {
    const Simulated s = simulateOpenCv(rng, GetParam(), 10, true);
    for (const Params& p : {Params::leastSquares(), Params{}}) {
      const TargetPoseResult r = calibrateTargetPoses(s.data, p);
      worst_r = std::max(worst_r, rvecDiff(r.transform, s.X));
      worst_t = std::max(worst_t, (r.transform.translation() - s.X.translation()).norm());
    }
  }
  EXPECT_LE(worst_r, 2e-2);
  EXPECT_LE(worst_t, 5e-2);
}

TEST_P(TargetPoses, JacobianMatchesFiniteDifferences) {
  // The solver's Gauss-Newton uses the analytic Jacobian; a wrong one would still converge on
  // noise-free data but stop short of the least-squares minimum on noisy data. Check the
  // minimum: the gradient of the cost is zero under central differences.
  std::mt19937 rng(3);
  const Simulated s = simulateOpenCv(rng, GetParam(), 12, true);
  const TargetPoseResult r = calibrateTargetPoses(s.data, Params::leastSquares());
  const auto cost = [&](const Eigen::Isometry3d& X, const Eigen::Isometry3d& Y) {
    double c = 0.0;
    for (std::size_t k = 0; k < s.data.size(); ++k) {
      c += targetResidual(X, Y, s.data.robot[k], s.data.target[k], GetParam(), r.rotation_scale)
               .squaredNorm();
    }
    return c;
  };
  const double c0 = cost(r.transform, r.target_pose);
  ASSERT_GT(c0, 0.0);
  for (int param = 0; param < 12; ++param) {
    const double h = 1e-6;
    double grad = 0.0;
    for (double sgn : {1.0, -1.0}) {
      Eigen::Isometry3d X = r.transform, Y = r.target_pose;
      Eigen::Isometry3d& T = param < 6 ? X : Y;
      const int q = param % 6;
      if (q < 3) {
        T.linear() = Eigen::AngleAxisd(sgn * h, Eigen::Vector3d::Unit(q)).toRotationMatrix() * T.linear();
      } else {
        T.translation()(q - 3) += sgn * h;
      }
      grad += sgn * cost(X, Y) / (2.0 * h);
    }
    EXPECT_LT(std::abs(grad), 1e-6 * c0 / 1e-3) << "parameter " << param;
  }
}

TEST_P(TargetPoses, ResidualIsTheStatedSixVector) {
  std::mt19937 rng(5);
  const Simulated s = simulateOpenCv(rng, GetParam(), 3, false);
  Eigen::Isometry3d bad = s.data.target[0];
  bad.linear() = Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitX()).toRotationMatrix() * bad.linear();
  bad.translation() += Eigen::Vector3d(0, 0.2, 0);
  const auto e = targetResidual(s.X, s.Y, s.data.robot[0], bad, GetParam(), 100.0);
  // Predicted R̂ = Rx(−0.01) R: rotation part s · (−0.01, 0, 0); translation t̂ − t = −(0, 0.2, 0).
  EXPECT_NEAR(e(0), -1.0, 1e-9);
  EXPECT_NEAR(e.segment<2>(1).norm(), 0.0, 1e-9);
  EXPECT_NEAR(e(4), -0.2, 1e-12);
}

INSTANTIATE_TEST_SUITE_P(Mountings, TargetPoses,
                         ::testing::Values(Mounting::EyeInHand, Mounting::EyeToHand),
                         [](const auto& param_info) {
                           return param_info.param == Mounting::EyeInHand ? std::string("EyeInHand")
                                                                    : std::string("EyeToHand");
                         });

// A realistic eye-in-hand set in mm: 40 poses, PnP noise 0.1° / 0.5 mm lateral, 2 mm depth; the
// faults of real data on `bad` of them: a board flip (180° about the target's z), the robot pose
// of the next image, a 2–5° bad PnP rotation.
struct Faulty {
  Simulated s;
  std::vector<bool> corrupted;
};

Faulty faultySet(std::uint32_t seed, int n, int bad) {
  std::mt19937 rng(seed);
  Faulty f;
  f.s.data.mounting = Mounting::EyeInHand;
  f.s.X = Eigen::Isometry3d::Identity();
  f.s.X.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  f.s.X.translation() = Eigen::Vector3d(40, -60, 120);
  f.s.Y = Eigen::Isometry3d::Identity();
  f.s.Y.translation() = Eigen::Vector3d(800, 0, 0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  const double deg = kPi / 180.0;
  std::vector<Eigen::Isometry3d> truth_robot;
  for (int i = 0; i < n; ++i) {
    // Camera looking down at the board from 500–700 mm, tilted up to 30°.
    Eigen::Isometry3d cam = Eigen::Isometry3d::Identity();
    cam.linear() = (Eigen::AngleAxisd(30 * deg * u(rng), Eigen::Vector3d::UnitX()) *
                    Eigen::AngleAxisd(30 * deg * u(rng), Eigen::Vector3d::UnitY()) *
                    Eigen::AngleAxisd(kPi * u(rng), Eigen::Vector3d::UnitZ()) *
                    Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitX()))
                       .toRotationMatrix();
    cam.translation() = f.s.Y.translation() + Eigen::Vector3d(100 * u(rng), 100 * u(rng), 0) -
                        cam.linear() * Eigen::Vector3d(0, 0, 600 + 100 * u(rng));
    // T_base_camera = robot · X, so robot = T_base_camera · X⁻¹.
    truth_robot.push_back(cam * f.s.X.inverse());
  }
  f.corrupted.assign(static_cast<std::size_t>(n), false);
  for (int i = 0; i < n; ++i) {
    Eigen::Isometry3d c = predictTargetPose(f.s.X, f.s.Y, truth_robot[static_cast<std::size_t>(i)], Mounting::EyeInHand);
    const Eigen::Vector3d dr(g(rng), g(rng), g(rng));
    c.linear() = Eigen::AngleAxisd(0.1 * deg * dr.norm(), dr.normalized()).toRotationMatrix() * c.linear();
    c.translation() += Eigen::Vector3d(0.5 * g(rng), 0.5 * g(rng), 2.0 * g(rng));
    f.s.data.target.push_back(c);
    f.s.data.robot.push_back(truth_robot[static_cast<std::size_t>(i)]);
  }
  for (int b = 0; b < bad; ++b) {
    const auto i = static_cast<std::size_t>(b * n / bad);
    f.corrupted[i] = true;
    Eigen::Isometry3d& c = f.s.data.target[i];
    switch (b % 3) {
      case 0: c.linear() = c.linear() * Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitZ()).toRotationMatrix(); break;
      case 1: f.s.data.robot[i] = truth_robot[(i + 1) % static_cast<std::size_t>(n)]; break;
      default: {
        const Eigen::Vector3d axis(g(rng), g(rng), g(rng));
        c.linear() = Eigen::AngleAxisd((2.0 + 3.0 * (u(rng) + 1.0) / 2.0) * deg, axis.normalized()).toRotationMatrix() * c.linear();
      }
    }
  }
  return f;
}

TEST(TargetPoseFaults, KdeFlagsTheFaultyPosesWholeAndKeepsTheCalibration) {
  for (int bad : {4, 8, 12}) {
    const Faulty f = faultySet(21, 40, bad);
    const TargetPoseResult kde = calibrateTargetPoses(f.s.data);
    const TargetPoseResult lse = calibrateTargetPoses(f.s.data, Params::leastSquares());
    int flagged_bad = 0, flagged_clean = 0;
    for (std::size_t k = 0; k < f.corrupted.size(); ++k) {
      (f.corrupted[k] ? flagged_bad : flagged_clean) += static_cast<int>(kde.outlier[k]);
    }
    EXPECT_EQ(flagged_bad, bad);
    EXPECT_LE(flagged_clean, 1);
    EXPECT_TRUE(posesNear(kde.transform, f.s.X, 0.2 * kPi / 180.0, 2.0)) << bad << " faulty";
    EXPECT_FALSE(posesNear(lse.transform, f.s.X, 0.2 * kPi / 180.0, 2.0)) << bad << " faulty";
  }
}

TEST(TargetPoseInput, RejectsRotationsAboutOneAxisWithTheNumbers) {
  TargetPoseData d;
  for (int i = 0; i < 6; ++i) {
    Eigen::Isometry3d r = Eigen::Isometry3d::Identity();
    r.linear() = Eigen::AngleAxisd(0.2 * i, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    r.translation() = Eigen::Vector3d(100.0 * i, 20, 0);
    d.robot.push_back(r);
    d.target.push_back(r.inverse());
  }
  try {
    calibrateTargetPoses(d);
    FAIL() << "no exception";
  } catch (const DegenerateInput& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("one axis"), std::string::npos) << what;
    EXPECT_NE(what.find("sigma2 = 0 deg"), std::string::npos) << what;
  }
}

// The identifiability condition is two non-parallel rotation axes, not three: robot rotations
// about the tool's x and y axes only (relative rotation vectors in a plane, σ₃ = 0, a set a
// 3-D span rule would reject) determine X and Y exactly.
TEST_P(TargetPoses, TwoRotationAxesDetermineXAndY) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Simulated s = simulateOpenCv(rng, GetParam(), 10, false);
  const Eigen::Isometry3d first = s.data.robot[0];
  Eigen::Matrix3Xd w(3, 9);
  for (std::size_t k = 0; k < s.data.size(); ++k) {
    Eigen::Isometry3d robot = first;
    if (k > 0) {
      const Eigen::Vector3d axis = k % 2 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
      robot.linear() = first.linear() * Eigen::AngleAxisd(0.5 * u(rng), axis).toRotationMatrix();
      robot.translation() += Eigen::Vector3d(u(rng), u(rng), u(rng));
      const Eigen::AngleAxisd relative(first.linear().transpose() * robot.linear());
      w.col(static_cast<Eigen::Index>(k - 1)) = relative.angle() * relative.axis();
    }
    s.data.robot[k] = robot;
    s.data.target[k] = predictTargetPose(s.X, s.Y, robot, GetParam());
  }
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3Xd>(w).singularValues();
  EXPECT_LT(sv(2), 1e-12 * sv(0));
  EXPECT_NO_THROW(checkRotationSpan(s.data, 1e-2));
  for (const Params& p : {Params::leastSquares(), Params{}}) {
    const TargetPoseResult r = calibrateTargetPoses(s.data, p);
    EXPECT_LT(rvecDiff(r.transform, s.X), 1e-8);
    EXPECT_LT((r.transform.translation() - s.X.translation()).norm(), 1e-8);
    EXPECT_TRUE(posesNear(r.target_pose, s.Y, 1e-8, 1e-8));
  }
}

TEST(TargetPoseInput, MismatchedCountsAndTooFewSamples) {
  std::mt19937 rng(1);
  Simulated s = simulateOpenCv(rng, Mounting::EyeInHand, 5, false);
  TargetPoseData d = s.data;
  d.target.pop_back();
  EXPECT_THROW(calibrateTargetPoses(d), InvalidInput);
  EXPECT_THROW(calibrateTargetPoses(s.data.subset({0, 1})), InvalidInput);
  d = s.data;
  d.robot[2].translation().x() = std::nan("");
  EXPECT_THROW(calibrateTargetPoses(d), InvalidInput);
}

TEST(TargetPoseEvaluation, BootstrapSpreadMatchesTheActualError) {
  // Over 20 OpenCV-style noisy sets of 30 poses, the bootstrap's standard error and the actual
  // error of X agree in size (RMS over the sets, within a factor 2).
  std::mt19937 rng(9);
  double se_sq = 0.0, err_sq = 0.0;
  for (int set = 0; set < 20; ++set) {
    const Simulated s = simulateOpenCv(rng, Mounting::EyeInHand, 30, true);
    const TargetPoseResult r = calibrateTargetPoses(s.data);
    const Uncertainty u = bootstrapTargetPoses(s.data, Params{}, r.transform, 30, 1);
    EXPECT_EQ(u.replicates + u.failed, 30);
    se_sq += u.translation_norm * u.translation_norm;
    err_sq += (r.transform.translation() - s.X.translation()).squaredNorm();
  }
  const double ratio = std::sqrt(se_sq / err_sq);
  EXPECT_GT(ratio, 0.5);
  EXPECT_LT(ratio, 2.0);
  std::mt19937 rng2(1);
  const Simulated s = simulateOpenCv(rng2, Mounting::EyeInHand, 10, true);
  EXPECT_THROW(bootstrapTargetPoses(s.data, Params{}, s.X, 1, 1), InvalidInput);
}

TEST(TargetPoseEvaluation, CrossValidationOfNoiseFreeDataIsExactAndMasksSamples) {
  std::mt19937 rng(2);
  const Simulated s = simulateOpenCv(rng, Mounting::EyeToHand, 20, false);
  const auto calibrator = [](const TargetPoseData& train) {
    const TargetPoseResult r = calibrateTargetPoses(train);
    return std::make_pair(r.transform, r.target_pose);
  };
  const TargetCrossValidation cv = crossValidateTargetPoses(s.data, 5, 1, calibrator);
  EXPECT_EQ(cv.rotation_deg.count, 20u);
  EXPECT_LT(cv.rotation_deg.max, 1e-7);
  EXPECT_LT(cv.translation.max, 1e-8);
  std::vector<bool> mask(20, false);
  mask[3] = mask[4] = true;
  EXPECT_EQ(crossValidateTargetPoses(s.data, 5, 1, calibrator, mask).translation.count, 2u);
  EXPECT_THROW(crossValidateTargetPoses(s.data, 21, 1, calibrator), InvalidInput);
}

}  // namespace
}  // namespace kdereg

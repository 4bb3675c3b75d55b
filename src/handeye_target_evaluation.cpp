// SPDX-License-Identifier: BSD-3-Clause
// How good a target-pose calibration is: errors on held-out samples, K-fold cross-validation of
// any calibrator, and the bootstrap's spread of calibrateTargetPoses().
#include "kdereg/handeye_target.h"

#include <limits>
#include <numeric>
#include <string>
#include <vector>

#include "kdereg/errors.h"
#include "bootstrap_spread.h"
#include "handeye_target_detail.h"
#include "random.h"

namespace kdereg {
namespace {

using detail::kRadToDeg;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

}  // namespace

TargetPoseErrors targetPoseErrors(const TargetPoseData& test, const Eigen::Isometry3d& X,
                                  const Eigen::Isometry3d& Y) {
  if (test.robot.size() != test.target.size()) {
    throw InvalidInput("kdereg::targetPoseErrors: " + std::to_string(test.robot.size()) +
                       " robot poses but " + std::to_string(test.target.size()) + " target poses");
  }
  const auto n = static_cast<Eigen::Index>(test.size());
  TargetPoseErrors out;
  out.rotation_deg.resize(n);
  out.translation.resize(n);
  for (Eigen::Index k = 0; k < n; ++k) {
    const auto i = static_cast<std::size_t>(k);
    const Eigen::Isometry3d pred = predictTargetPose(X, Y, test.robot[i], test.mounting);
    out.rotation_deg(k) = rotationAngle(pred, test.target[i]) * kRadToDeg;
    out.translation(k) = (pred.translation() - test.target[i].translation()).norm();
  }
  return out;
}

TargetCrossValidation crossValidateTargetPoses(const TargetPoseData& data, int k,
                                               std::uint32_t seed,
                                               const TargetCalibrator& calibrator,
                                               const std::vector<bool>& held_out) {
  if (!calibrator) throw InvalidInput("kdereg::crossValidateTargetPoses: no calibrator given");
  const std::size_t n = data.size();
  if (k < 2 || static_cast<std::size_t>(k) > n) {
    throw InvalidInput("kdereg::crossValidateTargetPoses: " + std::to_string(k) + " folds for " +
                       std::to_string(n) + " samples; need 2 <= K <= that number");
  }
  if (!held_out.empty() && held_out.size() != n) {
    throw InvalidInput("kdereg::crossValidateTargetPoses: held_out has " +
                       std::to_string(held_out.size()) + " entries for " + std::to_string(n) +
                       " samples");
  }
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  detail::Xoshiro256 rng(seed);
  detail::shuffle(order.begin(), order.size(), rng);
  TargetCrossValidation cv;
  cv.folds = k;
  cv.errors.rotation_deg = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(n), kNaN);
  cv.errors.translation = cv.errors.rotation_deg;
  for (int f = 0; f < k; ++f) {
    std::vector<std::size_t> train, test;
    for (std::size_t g = 0; g < n; ++g) {
      (static_cast<int>(g % static_cast<std::size_t>(k)) == f ? test : train).push_back(order[g]);
    }
    try {
      const auto xy = calibrator(data.subset(train));
      const TargetPoseErrors e = targetPoseErrors(data.subset(test), xy.first, xy.second);
      for (std::size_t t = 0; t < test.size(); ++t) {
        const auto i = static_cast<Eigen::Index>(test[t]);
        cv.errors.rotation_deg(i) = e.rotation_deg(static_cast<Eigen::Index>(t));
        cv.errors.translation(i) = e.translation(static_cast<Eigen::Index>(t));
      }
    } catch (const Error&) {
      ++cv.failed_folds;
    }
  }
  Eigen::VectorXd rot = cv.errors.rotation_deg, tr = cv.errors.translation;
  for (std::size_t i = 0; i < n; ++i) {
    if (!held_out.empty() && !held_out[i]) {
      rot(static_cast<Eigen::Index>(i)) = kNaN;
      tr(static_cast<Eigen::Index>(i)) = kNaN;
    }
  }
  cv.rotation_deg = errorStats(rot);
  cv.translation = errorStats(tr);
  return cv;
}

Uncertainty bootstrapTargetPoses(const TargetPoseData& data, const Params& params,
                                 const Eigen::Isometry3d& estimate, int replicates,
                                 std::uint32_t seed, const TargetSolverOptions& options) {
  if (replicates < 2) {
    throw InvalidInput("kdereg::bootstrapTargetPoses: " + std::to_string(replicates) +
                       " replicates; at least 2 are needed");
  }
  if (data.size() == 0) throw InvalidInput("kdereg::bootstrapTargetPoses: no samples");
  detail::Xoshiro256 rng(seed);
  Uncertainty u;
  detail::TransformSpread spread(estimate);
  for (int b = 0; b < replicates; ++b) {
    std::vector<std::size_t> samples(data.size());
    for (auto& s : samples) s = rng.index(data.size());
    TargetPoseResult r;
    try {
      r = calibrateTargetPoses(data.subset(samples), params, options);
    } catch (const Error&) {
      ++u.failed;
      continue;
    }
    ++u.replicates;
    spread.add(r.transform);
  }
  spread.finish(u, "kdereg::bootstrapTargetPoses", replicates);
  return u;
}

}  // namespace kdereg

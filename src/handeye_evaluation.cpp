// SPDX-License-Identifier: BSD-3-Clause
// How good a hand-eye calibration is: reconstruction errors on held-out data and their
// statistics, the outlier rule, K-fold cross-validation of any calibrator (folds of whole poses in
// pose mode) and the bootstrap's spread.
#include "kdereg/handeye.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include "kdereg/errors.h"
#include "bootstrap_spread.h"
#include "random.h"
#include "robust_stats.h"

namespace kdereg {
namespace {

using detail::medianOrNaN;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

}  // namespace

Eigen::VectorXd reconstructionErrors(const HandEyeData& test, const HandEyeResult& calibration) {
  const Eigen::Index n = test.camera.cols();
  Eigen::VectorXd r(n);
  if (!test.poseMode()) {
    if (test.base.cols() != n) {
      throw InvalidInput("kdereg::reconstructionErrors: " + std::to_string(n) +
                         " camera points but " + std::to_string(test.base.cols()) + " base points");
    }
    for (Eigen::Index i = 0; i < n; ++i) {
      r(i) = (calibration.transform * Eigen::Vector3d(test.camera.col(i)) - test.base.col(i)).norm();
    }
    return r;
  }
  if (calibration.marker_offsets.empty()) {
    throw InvalidInput("kdereg::reconstructionErrors: pose-mode test data needs a pose-mode calibration");
  }
  for (Eigen::Index j = 0; j < n; ++j) {
    const auto k = static_cast<std::size_t>(j);
    const auto it = calibration.marker_offsets.find(test.marker_id[k]);
    if (it == calibration.marker_offsets.end()) {
      throw InvalidInput("kdereg::reconstructionErrors: test marker " +
                         std::to_string(test.marker_id[k]) + " has no estimated offset");
    }
    if (test.pose_index[k] >= test.poses.size()) {
      throw InvalidInput("kdereg::reconstructionErrors: pose index out of range");
    }
    const Eigen::Isometry3d& a = test.poses[test.pose_index[k]];
    const Eigen::Isometry3d b = test.mounting == Mounting::EyeToHand ? a : a.inverse();
    r(j) = (calibration.transform * Eigen::Vector3d(test.camera.col(j)) - b * it->second).norm();
  }
  return r;
}

ErrorStats errorStats(const Eigen::VectorXd& errors) {
  ErrorStats s;
  std::vector<double> v;
  for (Eigen::Index i = 0; i < errors.size(); ++i) {
    if (std::isfinite(errors(i))) v.push_back(errors(i));
  }
  s.count = v.size();
  if (v.empty()) {
    s.mean = s.mean_squared = s.median = s.max = kNaN;
    return s;
  }
  for (double x : v) {
    s.mean += x;
    s.mean_squared += x * x;
    s.max = std::max(s.max, x);
  }
  s.mean /= static_cast<double>(v.size());
  s.mean_squared /= static_cast<double>(v.size());
  s.median = medianOrNaN(v);
  return s;
}

double outlierThreshold(const Eigen::VectorXd& residuals) {
  std::vector<double> v;
  for (Eigen::Index i = 0; i < residuals.size(); ++i) {
    if (std::isfinite(residuals(i))) v.push_back(residuals(i));
  }
  const double med = medianOrNaN(v);
  for (double& x : v) x = std::abs(x - med);
  return med + 3.0 * detail::kMadToSigmaStated * medianOrNaN(v);
}

const char* outlierRule() { return "residual > median(r) + 3 * 1.4826 * MAD(r)"; }

namespace {

// Sample indices of each group, groups in order of first appearance.
std::vector<std::vector<std::size_t>> groupsOf(const HandEyeData& data) {
  std::map<std::size_t, std::size_t> slot;
  std::vector<std::vector<std::size_t>> groups;
  for (std::size_t i = 0; i < data.size(); ++i) {
    const std::size_t g = data.group(i);
    auto it = slot.find(g);
    if (it == slot.end()) it = slot.emplace(g, groups.size()).first, groups.emplace_back();
    groups[it->second].push_back(i);
  }
  return groups;
}

}  // namespace

CrossValidation crossValidate(const HandEyeData& data, const Params& params, int k,
                              std::uint32_t seed, const PoseSolverOptions& options) {
  return crossValidate(data, k, seed,
                       [&](const HandEyeData& train) { return calibrate(train, params, options); });
}

CrossValidation crossValidate(const HandEyeData& data, int k, std::uint32_t seed,
                              const Calibrator& calibrator) {
  if (!calibrator) throw InvalidInput("kdereg::crossValidate: no calibrator given");
  const auto groups = groupsOf(data);
  if (k < 2 || static_cast<std::size_t>(k) > groups.size()) {
    throw InvalidInput("kdereg::crossValidate: " + std::to_string(k) + " folds for " +
                       std::to_string(groups.size()) + (data.poseMode() ? " poses" : " pairs") +
                       "; need 2 <= K <= that number");
  }
  std::vector<std::size_t> order(groups.size());
  std::iota(order.begin(), order.end(), 0);
  detail::Xoshiro256 rng(seed);
  detail::shuffle(order.begin(), order.size(), rng);
  CrossValidation cv;
  cv.folds = k;
  Eigen::VectorXd all = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(data.size()), kNaN);
  for (int f = 0; f < k; ++f) {
    std::vector<std::size_t> train, test;
    for (std::size_t g = 0; g < order.size(); ++g) {
      auto& dst = static_cast<int>(g % static_cast<std::size_t>(k)) == f ? test : train;
      dst.insert(dst.end(), groups[order[g]].begin(), groups[order[g]].end());
    }
    try {
      const HandEyeResult r = calibrator(data.subset(train));
      const Eigen::VectorXd e = reconstructionErrors(data.subset(test), r);
      for (std::size_t t = 0; t < test.size(); ++t) all(static_cast<Eigen::Index>(test[t])) = e(static_cast<Eigen::Index>(t));
    } catch (const Error&) {
      ++cv.failed_folds;
    }
  }
  cv.errors = errorStats(all);
  return cv;
}

Uncertainty bootstrap(const HandEyeData& data, const Params& params,
                      const HandEyeResult& estimate, int replicates, std::uint32_t seed,
                      const PoseSolverOptions& options) {
  if (replicates < 2) {
    throw InvalidInput("kdereg::bootstrap: " + std::to_string(replicates) +
                       " replicates; at least 2 are needed");
  }
  const auto groups = groupsOf(data);
  detail::Xoshiro256 rng(seed);
  Uncertainty u;
  detail::TransformSpread spread(estimate.transform);
  std::map<int, Eigen::Vector3d> offset_sq;
  for (int b = 0; b < replicates; ++b) {
    std::vector<std::size_t> samples;
    for (std::size_t g = 0; g < groups.size(); ++g) {
      const auto& chosen = groups[rng.index(groups.size())];
      samples.insert(samples.end(), chosen.begin(), chosen.end());
    }
    HandEyeResult r;
    try {
      r = calibrate(data.subset(samples), params, options);
    } catch (const Error&) {
      ++u.failed;
      continue;
    }
    ++u.replicates;
    spread.add(r.transform);
    for (const auto& [id, o] : r.marker_offsets) {
      const auto ref = estimate.marker_offsets.find(id);
      if (ref == estimate.marker_offsets.end()) continue;
      auto& acc = offset_sq.emplace(id, Eigen::Vector3d::Zero()).first->second;
      acc += (o - ref->second).cwiseAbs2();
    }
  }
  spread.finish(u, "kdereg::bootstrap", replicates);
  for (const auto& [id, acc] : offset_sq) {
    u.marker_offsets[id] = (acc / static_cast<double>(u.replicates)).cwiseSqrt();
  }
  return u;
}

}  // namespace kdereg

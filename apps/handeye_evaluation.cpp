// SPDX-License-Identifier: BSD-3-Clause
// kdereg_handeye's calibration and evaluation of one method.
#include "handeye_evaluation.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "handeye_format.h"

namespace kdereg::apps::handeye {

TargetSolverOptions targetOptions(const Options& o) {
  TargetSolverOptions t;
  t.rotation_scale = o.rotation_scale;
  return t;
}

namespace {

void countOutliers(Evaluated& ev, const Eigen::VectorXd& residuals) {
  ev.outliers = static_cast<std::size_t>(std::count(ev.outlier.begin(), ev.outlier.end(), true));
  ev.threshold = outlierThreshold(residuals);
  for (Eigen::Index i = 0; i < residuals.size(); ++i) ev.above_threshold += residuals(i) > ev.threshold;
}

void evaluateTargets(Evaluated& ev, const Options& o, const Input& in, const std::vector<Input>& tests) {
  const TargetSolverOptions options = targetOptions(o);
  ev.target = calibrateTargetPoses(in.targets, ev.params, options);
  const TargetPoseResult& t = ev.target;
  ev.result.transform = t.transform;
  ev.result.residuals = t.residuals;
  ev.result.weights = t.weights;
  ev.result.iterations = t.iterations;
  ev.result.converged = t.converged;
  ev.result.termination = t.termination;
  ev.result.rms = t.rms;
  for (double b : t.bandwidths) ev.result.bandwidths.push_back(Eigen::Vector3d::Constant(b));
  double wsq = 0.0, ws = 0.0;
  for (Eigen::Index i = 0; i < t.residuals.size(); ++i) {
    wsq += t.weights(i) * t.residuals(i) * t.residuals(i);
    ws += t.weights(i);
  }
  ev.result.weighted_rms = ws > 0.0 ? std::sqrt(wsq / ws) : 0.0;
  ev.outlier = t.outlier;
  ev.outlier_rule = t.accepted_count > 0
                        ? "rejected by the acceptance rule: e^T P^-1 e > " +
                              fixed(ev.params.acceptance.threshold, 2) +
                              "^2, P the pose's prediction covariance (weight 0)"
                        : "none rejected: method " + ev.method + " has no rejection rule";
  countOutliers(ev, t.residuals);
  for (const auto& test : tests) {
    ev.target_tests.push_back(targetPoseErrors(test.targets, t.transform, t.target_pose));
    ev.tests.push_back(errorStats(ev.target_tests.back().translation));
  }
  if (o.cv >= 2) {
    const Params params = ev.params;
    ev.target_cv = crossValidateTargetPoses(in.targets, o.cv, o.seed, [&](const TargetPoseData& d) {
      const TargetPoseResult r = calibrateTargetPoses(d, params, options);
      return std::make_pair(r.transform, r.target_pose);
    });
    ev.has_cv = true;
  }
}

}  // namespace

Evaluated evaluate(const std::string& method, const Options& o, const Input& in,
                   const std::vector<Input>& tests) {
  Evaluated ev;
  ev.method = method;
  ev.params = paramsFor(method, o);
  if (o.target_mode) {
    evaluateTargets(ev, o, in, tests);
    return ev;
  }
  ev.result = calibrate(in.data, ev.params);
  ev.outlier.assign(in.data.size(), false);
  for (std::size_t i = 0; i < ev.result.accepted.size(); ++i) ev.outlier[i] = !ev.result.accepted[i];
  ev.outlier_rule = !ev.result.accepted.empty()
                        ? "rejected by the acceptance rule: e^T S^-1 e > " +
                              fixed(ev.params.acceptance.threshold, 2) +
                              "^2, S the accepted residuals' covariance (weight 0)"
                        : "none rejected: method " + ev.method + " has no rejection rule";
  countOutliers(ev, ev.result.residuals);
  for (const auto& t : tests) ev.tests.push_back(errorStats(reconstructionErrors(t.data, ev.result)));
  if (o.cv >= 2) {
    ev.cv = crossValidate(in.data, ev.params, o.cv, o.seed);
    ev.has_cv = true;
  }
  return ev;
}

}  // namespace kdereg::apps::handeye

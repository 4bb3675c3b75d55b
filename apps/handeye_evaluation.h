// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// kdereg_handeye's calibration of one method on the input: the result, the outlier decisions and
// the report statistic, the --test errors and the cross-validation.

#include <string>
#include <vector>

#include "handeye_input.h"
#include "handeye_options.h"
#include "kdereg/handeye.h"
#include "kdereg/handeye_target.h"

namespace kdereg::apps::handeye {

struct Evaluated {
  std::string method;
  Params params;
  HandEyeResult result;
  // The outlier decision is the estimator's: rejected by its acceptance rule (weight 0); nothing
  // is rejected when the rule did not run. The median + 3 MAD threshold is a report statistic.
  std::vector<bool> outlier;
  std::string outlier_rule;
  std::size_t outliers = 0;
  double threshold = 0.0;           // outlierThreshold() of the residuals
  std::size_t above_threshold = 0;  // residuals above it
  std::vector<ErrorStats> tests;
  CrossValidation cv;
  bool has_cv = false;
  // --target-poses mode: `result` carries X, the 6-D residual norms and the weights.
  TargetPoseResult target;
  std::vector<TargetPoseErrors> target_tests;
  TargetCrossValidation target_cv;
};

/// The solver options of the --target-poses mode.
TargetSolverOptions targetOptions(const Options& o);

/// Calibrates `in` with `method`, then evaluates on `tests` and cross-validates with --cv.
/// \throws InvalidInput, DegenerateInput from the core
Evaluated evaluate(const std::string& method, const Options& o, const Input& in,
                   const std::vector<Input>& tests);

}  // namespace kdereg::apps::handeye

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// kdereg_handeye's human-readable summary on stderr: the calibration, its residuals and outliers,
// tests, cross-validation and bootstrap, and the --compare table.

#include <vector>

#include "handeye_evaluation.h"
#include "handeye_input.h"
#include "handeye_options.h"
#include "kdereg/handeye.h"

namespace kdereg::apps::handeye {

/// The summary of `ev` on stderr; `u` the bootstrap's standard errors, or null.
void printSummary(const Options& o, const Input& in, const Evaluated& ev,
                  const std::vector<Input>& tests, const Uncertainty* u);
/// The --compare table of every method on stderr.
void printCompare(const Options& o, const std::vector<Evaluated>& all);

}  // namespace kdereg::apps::handeye

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// kdereg_handeye's output files: the JSON report, the ROS calibration files, the residual plot
// and the weights cloud.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "handeye_evaluation.h"
#include "handeye_input.h"
#include "handeye_options.h"
#include "kdereg/handeye.h"

namespace kdereg::apps::handeye {

/// The --output .json report of `ev` (with the --compare methods and the bootstrap `u`, or null).
nlohmann::json reportJson(const Options& o, const Input& in, const Evaluated& ev,
                          const std::vector<Evaluated>& compared, const Uncertainty* u);
/// The text of a .yaml (easy_handeye, ROS 1) or .calib (easy_handeye2, ROS 2) file at `path`.
std::string rosText(const Options& o, const HandEyeResult& r, const std::string& path);
/// The --plot image (.png or .svg) by gnuplot. \throws InvalidInput when plotting fails
void writePlot(const std::string& path, const Options& o, const Evaluated& ev);
/// The --weights-pcd cloud: the camera points in the parent frame, weight as intensity.
void writeWeightsPcd(const std::string& path, const Input& in, const HandEyeResult& r);

}  // namespace kdereg::apps::handeye

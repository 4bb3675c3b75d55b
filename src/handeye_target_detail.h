// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What the files of the target-pose solver share (private to src/): the robot's term A_k of
// A_k X = Y B_k for a mounting, and degrees per radian for the rotation errors they report.
#include <Eigen/Geometry>

#include "kdereg/handeye.h"

namespace kdereg::detail {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

/// A_k from the robot pose T_base_tool: itself eye-in-hand, T_tool_base eye-to-hand.
inline Eigen::Isometry3d robotTerm(const Eigen::Isometry3d& robot, Mounting mounting) {
  return mounting == Mounting::EyeInHand ? robot : robot.inverse();
}

}  // namespace kdereg::detail

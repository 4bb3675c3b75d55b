// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// kdereg_handeye's command line: the options, their parsing and checks, and the names and units
// they select.

#include <cstdint>
#include <string>
#include <vector>

#include "kdereg/estimator.h"
#include "kdereg/handeye.h"
#include "kdereg/pose.h"

namespace kdereg::apps::handeye {

inline constexpr const char* kTool = "kdereg_handeye";
inline constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

struct Options {
  std::string pairs, camera_pcd, robot_pcd, poses, markers, target_poses;
  std::string mounting_name = "eye-to-hand", pose_format_name = "xyzrpy", euler_name = "zyx";
  std::string target_pose_format_name;  // empty: the --pose-format
  bool invert_poses = false, invert_target_poses = false;
  double rotation_scale = 0.0;  // length per radian; 0: the median camera-to-target distance
  std::string method = "kde", preset;
  int iterations = -1;  // -1: the method's own
  double bandwidth = 0.0;
  std::string leave_one_out = "default", bandwidth_rule = "isotropic";
  double tolerance = Params{}.tolerance;
  std::vector<std::string> outputs, tests;
  std::string plot, weights_pcd;
  // tf frames of the ROS outputs (easy_handeye's launch-file defaults) and the calibration's name.
  std::string robot_base_frame = "base_link", robot_effector_frame = "tool0";
  std::string tracking_base_frame = "tracking_origin", tracking_marker_frame = "tracking_target";
  std::string calibration_name;  // empty: the output file's stem
  std::string units;             // empty: not given (lengths are in the input's unit)
  int cv = 0, bootstrap = 0;
  std::uint32_t seed = 1;
  bool compare = false, verbose = false;

  Mounting mounting = Mounting::EyeToHand;
  PoseFormat pose_format = PoseFormat::XyzRpy, target_pose_format = PoseFormat::XyzRpy;
  EulerOrder euler = EulerOrder::ZYX;
  bool pose_mode = false;    // robot poses + markers
  bool target_mode = false;  // robot poses + target poses
  bool robot_poses() const { return pose_mode || target_mode; }
};

/// Parses and checks the command line into `o`; false when --help or --version was answered.
/// \throws UsageError for a wrong command line
bool parseOptions(int argc, char** argv, Options& o);

/// The estimator options of `method` with the command line's overrides (none for lse).
Params paramsFor(const std::string& method, const Options& o);

/// The length unit of the summary and the JSON ("input units" when --units is not given).
std::string lengthUnit(const Options& o);
/// The name of the solved transform: T_tool_camera eye-in-hand with robot poses, else T_base_camera.
const char* transformName(const Options& o);
/// The name of the target pose solved with X in the --target-poses mode.
const char* targetPoseName(const Options& o);

}  // namespace kdereg::apps::handeye

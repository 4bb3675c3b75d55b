// SPDX-License-Identifier: BSD-3-Clause
// kdereg_handeye's command line: usage text, parsing and checks.
#include "handeye_options.h"

#include <cmath>
#include <iostream>
#include <string>

#include "cli.h"
#include "estimator_options.h"
#include "kdereg/errors.h"

namespace kdereg::apps::handeye {
namespace {

const char* const kUsage =
    "kdereg_handeye: robot hand-eye calibration, robust to bad samples by kernel-density\n"
    "weighting of residuals (Zhang, Qu, Xu, Zou 2017).\n\n"
    "Usage:\n"
    "  kdereg_handeye PAIRS.txt [options]\n"
    "      PAIRS.txt: 6 numbers per row, camera x y z then robot-base x y z (commas, blanks or\n"
    "      tabs; '#' comments and one header row allowed). Result: T_base_camera,\n"
    "      p_base = R p_camera + t.\n"
    "  kdereg_handeye --camera CAM.pcd --robot ROBOT.pcd [options]\n"
    "      the same from two clouds paired by point index.\n"
    "  kdereg_handeye --poses POSES.txt --markers MARKERS.txt --mounting eye-to-hand|eye-in-hand\n"
    "                 --pose-format xyzrpy|xyzrpy-deg|xyzq|matrix [--euler ORDER] [options]\n"
    "      POSES.txt: one robot pose T_base_tool per row; MARKERS.txt: rows\n"
    "      'pose_index marker_id x y z' (camera frame, pose_index = 0-based row of POSES.txt).\n"
    "      eye-to-hand: camera fixed, markers on the tool; solves T_base_camera and each\n"
    "      marker's offset in the tool frame. eye-in-hand: camera on the tool, markers fixed;\n"
    "      solves T_tool_camera and each marker's position in the base frame.\n"
    "  kdereg_handeye --poses POSES.txt --target-poses TARGETS.txt --mounting eye-in-hand|eye-to-hand\n"
    "                 [--target-pose-format FORMAT] [--invert-poses] [--invert-target-poses] [options]\n"
    "      TARGETS.txt: the calibration target's pose T_camera_target per row (e.g. from PnP on a\n"
    "      chessboard), row k with row k of POSES.txt. Solves A X = Y B: eye-in-hand X =\n"
    "      T_tool_camera, Y = T_base_target; eye-to-hand X = T_base_camera, Y = T_tool_target.\n"
    "      Each pose is one sample: a bad image or a robot pose out of sync is flagged whole.\n\n"
    "Pose formats (p_base = R p_tool + t; target poses p_camera = R p_target + t):\n"
    "  xyzrpy      x y z roll pitch yaw, radians     xyzrpy-deg  the same in degrees\n"
    "  xyzq        x y z qx qy qz qw (unit quaternion, w last)\n"
    "  matrix      16 numbers, the 4x4 row-major\n"
    "  rvec        x y z rx ry rz: rotation vector, angle = norm in radians (OpenCV rvec, ViSP tu)\n"
    "Euler orders (--euler): roll is about x, pitch about y, yaw about z; ORDER names the product\n"
    "  from left to right. zyx (default): R = Rz(yaw)*Ry(pitch)*Rx(roll) (ROS/URDF rpy, fixed axes\n"
    "  x then y then z). Also zxy, yxz, yzx, xyz (R = Rx(roll)*Ry(pitch)*Rz(yaw)), xzy.\n\n"
    "Outputs: the 4x4 on stdout (one row per line), a summary on stderr; --output by extension:\n"
    "  .json full report; .yaml easy_handeye (ROS 1) and .calib easy_handeye2 (ROS 2) calibration\n"
    "  files (metres, quaternion; they need --units); .txt bare 4x4.\n"
    "Exit codes: 0 success, 1 bad data (message names file:line), 2 usage error.\n";

}  // namespace

bool parseOptions(int argc, char** argv, Options& o) {
  po::options_description desc("Options");
  desc.add_options()
      ("help,h", "show this help")
      ("camera", po::value(&o.camera_pcd), "camera-frame points (.pcd), paired by index with --robot")
      ("robot", po::value(&o.robot_pcd), "robot-base-frame points (.pcd)")
      ("poses", po::value(&o.poses), "robot poses T_base_tool, one per row (pose mode)")
      ("markers", po::value(&o.markers), "marker observations 'pose_index marker_id x y z' (pose mode)")
      ("mounting", po::value(&o.mounting_name)->default_value(o.mounting_name),
       "eye-to-hand (camera fixed) or eye-in-hand (camera on the tool)")
      ("pose-format", po::value(&o.pose_format_name)->default_value(o.pose_format_name),
       "xyzrpy | xyzrpy-deg | xyzq | matrix | rvec")
      ("target-poses", po::value(&o.target_poses),
       "calibration-target poses T_camera_target, one per row, paired with --poses")
      ("target-pose-format", po::value(&o.target_pose_format_name)->default_value("", "--pose-format"),
       "format of --target-poses: xyzrpy | xyzrpy-deg | xyzq | matrix | rvec")
      ("invert-poses", po::bool_switch(&o.invert_poses),
       "--poses stores T_tool_base (the inverse), e.g. Tabb's robot_cali.txt")
      ("invert-target-poses", po::bool_switch(&o.invert_target_poses),
       "--target-poses stores T_target_camera (the inverse)")
      ("rotation-scale", po::value(&o.rotation_scale)->default_value(0.0, "0"),
       "target poses: length per radian putting rotation and translation residuals on one scale; "
       "0 = the median camera-to-target distance")
      ("euler", po::value(&o.euler_name)->default_value(o.euler_name),
       "Euler order of xyzrpy poses: zyx = Rz(yaw)*Ry(pitch)*Rx(roll), zxy, yxz, yzx, xyz, xzy")
      ("method", po::value(&o.method)->default_value(o.method),
       "lse (least squares) | kde (kernel-density weighting, the core defaults) | paper (the "
       "paper's exact variant: self-inclusive density, 3 rounds); the presets default, paper and "
       "least-squares of --preset")
      ("preset", po::value(&o.preset),
       "default | paper | least-squares | high-breakdown | icp: the kdereg::Params preset, instead "
       "of --method (given together they must agree); high-breakdown for > 80% bad point pairs "
       "(docs/ACCURACY.md; in pose mode it equals default, which has no consensus start there)")
      ("iterations", po::value(&o.iterations)->default_value(o.iterations, "method's"),
       "weighting rounds (0 = least squares); default 3 for kde and paper")
      ("bandwidth", po::value(&o.bandwidth)->default_value(0.0, "0"),
       "fixed kernel bandwidth in the data's units; 0 = automatic (robust Scott rule)")
      ("bandwidth-rule", po::value(&o.bandwidth_rule)->default_value(o.bandwidth_rule),
       "automatic bandwidth: isotropic (rotation invariant) or per-axis")
      ("leave-one-out", po::value(&o.leave_one_out)->default_value(o.leave_one_out),
       "on | off: leave each residual's own kernel out of its density (default: on for kde, off "
       "for paper)")
      ("tolerance", po::value(&o.tolerance)->default_value(o.tolerance),
       "stop the rounds when the rotation changes by less (rad), translation by less x spread")
      ("output,o", po::value(&o.outputs)->composing(),
       "write the calibration: .json (report), .yaml (easy_handeye, ROS 1), .calib (easy_handeye2, "
       "ROS 2), .txt (4x4); repeatable")
      ("units", po::value(&o.units),
       "length unit of the inputs: mm, cm or m; required for .yaml/.calib (written in metres), "
       "stated in the JSON and the summary")
      ("robot-base-frame", po::value(&o.robot_base_frame)->default_value(o.robot_base_frame),
       "ROS outputs: the robot's base frame (the parent of an eye-to-hand calibration)")
      ("robot-effector-frame", po::value(&o.robot_effector_frame)->default_value(o.robot_effector_frame),
       "ROS outputs: the robot's effector frame (the parent of an eye-in-hand calibration)")
      ("tracking-base-frame", po::value(&o.tracking_base_frame)->default_value(o.tracking_base_frame),
       "ROS outputs: the camera's frame (the calibration's child frame)")
      ("tracking-marker-frame", po::value(&o.tracking_marker_frame)->default_value(o.tracking_marker_frame),
       "ROS outputs: the marker / calibration target's frame")
      ("calibration-name", po::value(&o.calibration_name)->default_value("", "the output's stem"),
       "ROS outputs: easy_handeye's namespace (/NAME/) and easy_handeye2's name")
      ("plot", po::value(&o.plot), "residual/weight plot, .png or .svg (needs gnuplot)")
      ("weights-pcd", po::value(&o.weights_pcd),
       "the samples' camera points in the parent frame, weight as intensity (.pcd)")
      ("test", po::value(&o.tests)->composing(),
       "held-out data, repeatable: a pairs file, or POSES.txt,MARKERS.txt in pose mode; prints the "
       "mean (and mean squared) reconstruction error")
      ("cv", po::value(&o.cv)->default_value(0), "K-fold cross-validated reconstruction error (K >= 2)")
      ("compare", po::bool_switch(&o.compare), "run lse, kde and paper (and the --preset if none of them) and print a table")
      ("bootstrap", po::value(&o.bootstrap)->default_value(0),
       "bootstrap replicates for standard errors of rotation and translation (>= 2)")
      ("seed", po::value(&o.seed)->default_value(1), "seed of --cv folds and --bootstrap")
      ("verbose,v", po::bool_switch(&o.verbose), "timings and per-round bandwidths on stderr");
  declareVersion(desc);
  po::options_description hidden;
  hidden.add_options()("pairs", po::value(&o.pairs));
  po::positional_options_description positional;
  positional.add("pairs", 1);
  po::variables_map vm;
  // The positional is optional here, so parseCommandLine's positional check is not used.
  po::options_description all;
  all.add(desc).add(hidden);
  po::store(po::command_line_parser(argc, argv).options(all).positional(positional).run(), vm);
  if (vm.count("help") != 0) {
    std::cout << kUsage << "\n" << desc << "\n";
    return false;
  }
  if (printVersionIfAsked(vm, argv[0])) return false;
  po::notify(vm);

  const bool pcd = !o.camera_pcd.empty() || !o.robot_pcd.empty();
  o.target_mode = !o.target_poses.empty();
  o.pose_mode = !o.target_mode && (!o.poses.empty() || !o.markers.empty());
  if (o.target_mode && !o.markers.empty()) {
    throw UsageError("--markers and --target-poses are two different inputs; give one");
  }
  if (o.target_mode && o.poses.empty()) throw UsageError("--target-poses needs --poses");
  const int modes = (o.pairs.empty() ? 0 : 1) + (pcd ? 1 : 0) + (o.robot_poses() ? 1 : 0);
  if (modes == 0) {
    throw UsageError("no input: give PAIRS.txt, --camera/--robot, --poses/--markers or "
                     "--poses/--target-poses");
  }
  if (modes > 1) {
    throw UsageError("give only one input: PAIRS.txt, --camera/--robot, --poses/--markers or "
                     "--poses/--target-poses");
  }
  if (pcd && (o.camera_pcd.empty() || o.robot_pcd.empty())) {
    throw UsageError("--camera and --robot go together");
  }
  if (o.pose_mode && (o.poses.empty() || o.markers.empty())) {
    throw UsageError("--poses and --markers go together");
  }
  if (o.mounting_name == "eye-to-hand") {
    o.mounting = Mounting::EyeToHand;
  } else if (o.mounting_name == "eye-in-hand") {
    o.mounting = Mounting::EyeInHand;
  } else {
    throw UsageError("--mounting must be eye-to-hand or eye-in-hand, not '" + o.mounting_name + "'");
  }
  if (!o.robot_poses() && (vm["mounting"].defaulted() == false || !vm["pose-format"].defaulted() ||
                           !vm["euler"].defaulted() || o.invert_poses)) {
    throw UsageError("--mounting, --pose-format, --euler and --invert-poses apply to --poses only");
  }
  if (!o.target_mode &&
      (!o.target_pose_format_name.empty() || o.invert_target_poses || !vm["rotation-scale"].defaulted())) {
    throw UsageError("--target-pose-format, --invert-target-poses and --rotation-scale apply to "
                     "--target-poses only");
  }
  if (!(o.rotation_scale >= 0.0) || !std::isfinite(o.rotation_scale)) {
    throw UsageError("--rotation-scale must be >= 0");
  }
  if (o.target_mode && !o.weights_pcd.empty()) {
    throw UsageError("--weights-pcd needs camera points; --target-poses has none");
  }
  try {
    o.pose_format = parsePoseFormat(o.pose_format_name);
    o.target_pose_format = o.target_pose_format_name.empty() ? o.pose_format
                                                             : parsePoseFormat(o.target_pose_format_name);
    o.euler = parseEulerOrder(o.euler_name);
  } catch (const InvalidInput& e) {
    throw UsageError(std::string("--pose-format/--target-pose-format/--euler: ") + e.what());
  }
  o.method = methodName(resolveMethodAndPreset(o.method, !vm["method"].defaulted(), o.preset,
                                                vm.count("preset") != 0));
  if (o.iterations < -1) throw UsageError("--iterations must be >= 0");
  if (!(o.bandwidth >= 0.0) || !std::isfinite(o.bandwidth)) throw UsageError("--bandwidth must be >= 0");
  if (!(o.tolerance >= 0.0) || !std::isfinite(o.tolerance)) throw UsageError("--tolerance must be >= 0");
  if (o.leave_one_out != "on" && o.leave_one_out != "off" && o.leave_one_out != "default") {
    throw UsageError("--leave-one-out must be on or off, not '" + o.leave_one_out + "'");
  }
  if (o.bandwidth_rule != "isotropic" && o.bandwidth_rule != "per-axis") {
    throw UsageError("--bandwidth-rule must be isotropic or per-axis, not '" + o.bandwidth_rule + "'");
  }
  if (!o.units.empty() && o.units != "mm" && o.units != "cm" && o.units != "m") {
    throw UsageError("--units must be mm, cm or m, not '" + o.units + "'");
  }
  if (vm.count("cv") && o.cv != 0 && o.cv < 2) throw UsageError("--cv must be >= 2");
  if (o.bootstrap != 0 && o.bootstrap < 2) throw UsageError("--bootstrap must be >= 2");
  for (const auto& out : o.outputs) {
    const auto dot = out.find_last_of('.');
    const std::string ext = dot == std::string::npos ? "" : out.substr(dot);
    if (ext != ".json" && ext != ".yaml" && ext != ".yml" && ext != ".calib" && ext != ".txt") {
      throw UsageError("--output " + out + ": extension must be .json, .yaml, .yml, .calib or .txt");
    }
    if ((ext == ".yaml" || ext == ".yml" || ext == ".calib") && o.units.empty()) {
      throw UsageError("--output " + out + " is written in metres: give --units mm, cm or m, the "
                       "length unit of the inputs");
    }
  }
  if (!o.plot.empty()) {
    const auto dot = o.plot.find_last_of('.');
    const std::string ext = dot == std::string::npos ? "" : o.plot.substr(dot);
    if (ext != ".png" && ext != ".svg") throw UsageError("--plot " + o.plot + ": must end in .png or .svg");
  }
  return true;
}

Params paramsFor(const std::string& method, const Options& o) {
  Params p = presetParams(presetOfMethod(method));
  if (method != "lse") {
    if (o.iterations >= 0) p.max_iterations = o.iterations;
    if (o.leave_one_out != "default") p.density.leave_one_out = o.leave_one_out == "on";
    p.density.bandwidth = o.bandwidth;
    p.density.rule = o.bandwidth_rule == "isotropic" ? BandwidthRule::RobustScottIsotropic
                                                     : BandwidthRule::RobustScottPerAxis;
    p.tolerance = o.tolerance;
  }
  return p;
}

std::string lengthUnit(const Options& o) { return o.units.empty() ? "input units" : o.units; }

const char* transformName(const Options& o) {
  return o.mounting == Mounting::EyeInHand && o.robot_poses() ? "T_tool_camera" : "T_base_camera";
}

const char* targetPoseName(const Options& o) {
  return o.mounting == Mounting::EyeInHand ? "T_base_target" : "T_tool_target";
}

}  // namespace kdereg::apps::handeye

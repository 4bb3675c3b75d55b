// SPDX-License-Identifier: BSD-3-Clause
// kdereg_simulate: a synthetic eye-to-hand point-pair dataset with known ground truth, like the
// experiment of Zhang, Qu, Xu, Zou (2017): a fixed camera measures a marker that the robot carries
// to random points of its workspace; 150 pairs = 110 for calibration + 4 test sets of 10.
//
//   kdereg_simulate --out-dir DIR [--seed S] [--outlier-fraction 0.1] [--outlier-kind offsets] ...
//
// Writes DIR/calib.txt, DIR/test1.txt .. DIR/testK.txt (rows: camera x y z, base x y z) and
// DIR/truth.txt (T_base_camera, 4x4). Depth noise (along the camera's z) is larger than lateral.
//
//   kdereg_simulate --target-poses --out-dir DIR [--mounting eye-in-hand] [--fault-fraction 0.2] ...
//
// Writes a calibration-target set instead: DIR/poses.txt (T_base_tool, 4x4 row-major per row),
// DIR/targets.txt (T_camera_target as x y z rx ry rz, OpenCV's tvec/rvec), DIR/truth.txt (X),
// DIR/truth_target.txt (Y) and DIR/faults.txt (the corrupted rows and their fault).
//
//   kdereg_simulate --markers --out-dir DIR [--poses 55] [--marker-count 2] [--outlier-fraction 0.1] ...
//
// Writes a pose-mode set (robot poses + camera-measured markers with unknown offsets, eye-to-hand):
// DIR/poses.txt (T_base_tool, 4x4 row-major per row), DIR/markers.txt (pose_index marker_id x y z),
// DIR/pairs.txt (the same observations paired with the markers' true base-frame positions: the
// point-pair view of the set), DIR/truth.txt (T_base_camera), DIR/truth_offsets.txt and
// DIR/outliers.txt (the rows of markers.txt / pairs.txt with a gross error).

#include <sys/stat.h>

#include <Eigen/Geometry>
#include <cmath>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "cli.h"
#include "kdereg/errors.h"
#include "kdereg/handeye_target.h"
#include "kdereg/pose.h"
#include "output_file.h"

namespace kdereg::apps {
namespace {

struct Options {
  std::string out_dir;
  std::uint32_t seed = 1;
  int calib = 110, test_sets = 4, test_size = 10;
  double size = 400.0, distance = 1000.0;
  double lateral = 0.2, depth = 0.6;
  double fraction = 0.1, magnitude = 20.0;
  std::string kind = "offsets";
  bool test_outliers = false;
  // --target-poses
  bool target_poses = false;
  std::string mounting = "eye-in-hand";
  int poses = 40;
  double fault_fraction = 0.2, rotation_noise_deg = 0.1, robot_noise = 0.05;
  // --markers
  bool markers = false;
  int marker_count = 2;
};

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

Eigen::Matrix3d randomRotation(std::mt19937& rng, double angle) {
  std::normal_distribution<double> g(0.0, 1.0);
  const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  return Eigen::AngleAxisd(angle, axis).toRotationMatrix();
}

// One view of the target: the camera 400–800 mm from the target's origin (±100 mm off its
// centre), looking at it with a tilt of up to 30° about each in-plane axis and a roll of up to
// 45° about its axis, the spread of a calibration routine (with rolls of any angle, OpenCV 4.6's
// TSAI, HORAUD and DANIILIDIS returned rotations 90-180° off on the eye-to-hand sets). Returns
// T_target_camera.
Eigen::Isometry3d targetView(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Isometry3d cam = Eigen::Isometry3d::Identity();
  cam.linear() = (Eigen::AngleAxisd(30 * kDeg * u(rng), Eigen::Vector3d::UnitX()) *
                  Eigen::AngleAxisd(30 * kDeg * u(rng), Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(0.25 * kPi * u(rng), Eigen::Vector3d::UnitZ()) *
                  Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitX()))
                     .toRotationMatrix();
  cam.translation() = Eigen::Vector3d(100 * u(rng), 100 * u(rng), 0) -
                      cam.linear() * Eigen::Vector3d(0, 0, 600 + 200 * u(rng));
  return cam;
}

// The faults of real target-pose data, applied in turn to a `fault_fraction` of the samples:
// "flip" (the target pose rotated 180° about its own z: a symmetric board's PnP ambiguity),
// "next" (the robot pose of the next image: a log out of sync), "pnp" (the target rotation off by
// 2–5° about a random axis through its origin).
std::string targetPoseText(const Options& o) {
  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  const Mounting mounting = o.mounting == "eye-in-hand" ? Mounting::EyeInHand : Mounting::EyeToHand;
  // Truth. Eye-in-hand: camera 120 mm off the flange, board on the table 800 mm in front of the
  // base. Eye-to-hand: camera 1.5 m in front of the base looking back at the workspace, board
  // 100 mm off the flange.
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity(), Y = Eigen::Isometry3d::Identity();
  if (mounting == Mounting::EyeInHand) {
    X.linear() = randomRotation(rng, 0.3);
    X.translation() = Eigen::Vector3d(40, -60, 120);
    Y.linear() = Eigen::AngleAxisd(kPi * u(rng), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    Y.translation() = Eigen::Vector3d(800, 0, 0);
  } else {
    // Looking at the workspace centre (500, 0, 300) with a random roll about its axis.
    X.translation() = Eigen::Vector3d(1500, 200 * u(rng), 600);
    const Eigen::Vector3d z = (Eigen::Vector3d(500, 0, 300) - X.translation()).normalized();
    const Eigen::Vector3d x = Eigen::AngleAxisd(0.5 * u(rng), z) * z.cross(Eigen::Vector3d::UnitZ()).normalized();
    X.linear().col(0) = x;
    X.linear().col(1) = z.cross(x);
    X.linear().col(2) = z;
    Y.linear() = randomRotation(rng, 0.5);
    Y.translation() = Eigen::Vector3d(0, 30, 100);
  }
  std::vector<Eigen::Isometry3d> robot, target;
  for (int i = 0; i < o.poses; ++i) {
    const Eigen::Isometry3d T_target_camera = targetView(rng);
    // Eye-in-hand: T_base_tool = Y · T_target_camera · X⁻¹. Eye-to-hand: the camera sees the
    // target from the same relative view, so T_base_tool = X · T_target_camera⁻¹ · Y⁻¹.
    robot.push_back(mounting == Mounting::EyeInHand ? Y * T_target_camera * X.inverse()
                                                    : X * T_target_camera.inverse() * Y.inverse());
  }
  for (int i = 0; i < o.poses; ++i) {
    Eigen::Isometry3d c = predictTargetPose(X, Y, robot[static_cast<std::size_t>(i)], mounting);
    c.linear() = randomRotation(rng, o.rotation_noise_deg * kDeg * std::abs(g(rng))) * c.linear();
    c.translation() += Eigen::Vector3d(o.lateral * g(rng), o.lateral * g(rng), o.depth * g(rng));
    target.push_back(c);
  }
  std::vector<Eigen::Isometry3d> measured = robot;
  for (auto& r : measured) {
    r.linear() = r.linear() * randomRotation(rng, 0.01 * kDeg * std::abs(g(rng)));
    r.translation() += o.robot_noise * Eigen::Vector3d(g(rng), g(rng), g(rng));
  }
  std::vector<std::size_t> idx(static_cast<std::size_t>(o.poses));
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(static_cast<std::size_t>(std::lround(o.fault_fraction * o.poses)));
  std::sort(idx.begin(), idx.end());
  std::ostringstream faults;
  faults << "# row fault (0-based rows of poses.txt / targets.txt)\n";
  for (std::size_t k = 0; k < idx.size(); ++k) {
    const std::size_t i = idx[k];
    const char* kind = k % 3 == 0 ? "flip" : k % 3 == 1 ? "next" : "pnp";
    if (k % 3 == 0) {
      target[i].linear() = target[i].linear() * Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    } else if (k % 3 == 1) {
      measured[i] = measured[(i + 1) % measured.size()];
    } else {
      target[i].linear() = randomRotation(rng, (3.5 + 1.5 * u(rng)) * kDeg) * target[i].linear();
    }
    faults << i << " " << kind << "\n";
  }
  std::ostringstream poses, targets;
  poses.precision(12);
  targets.precision(12);
  poses << "# kdereg_simulate --target-poses: T_base_tool, 4x4 row-major (mm), seed " << o.seed << "\n";
  targets << "# kdereg_simulate --target-poses: T_camera_target as x y z (mm) rx ry rz (rad), "
          << "rotation noise " << o.rotation_noise_deg << " deg, lateral " << o.lateral
          << " mm, depth " << o.depth << " mm\n";
  for (int i = 0; i < o.poses; ++i) {
    const auto k = static_cast<std::size_t>(i);
    for (double v : poseToValues(measured[k], PoseFormat::Matrix)) poses << v << " ";
    poses << "\n";
    for (double v : poseToValues(target[k], PoseFormat::XyzRvec)) targets << v << " ";
    targets << "\n";
  }
  const std::string dir = o.out_dir + "/";
  const std::string x_name = mounting == Mounting::EyeInHand ? "T_tool_camera" : "T_base_camera";
  const std::string y_name = mounting == Mounting::EyeInHand ? "T_base_target" : "T_tool_target";
  const std::vector<std::pair<std::string, std::string>> files = {
      {dir + "poses.txt", poses.str()},
      {dir + "targets.txt", targets.str()},
      {dir + "faults.txt", faults.str()},
      {dir + "truth.txt", "# ground truth X = " + x_name + ", mm\n" + formatMatrix(X.matrix())},
      {dir + "truth_target.txt", "# ground truth Y = " + y_name + ", mm\n" + formatMatrix(Y.matrix())}};
  for (const auto& [path, content] : files) writeFileAtomically(path, content);
  std::ostringstream what;
  what << o.poses << " " << o.mounting << " poses, " << idx.size() << " corrupted";
  return what.str();
}

// Camera 'distance' from the workspace centre (600, 0, 300) mm, looking at it from the side and
// above, with a seeded random roll about its axis.
Eigen::Isometry3d groundTruth(std::mt19937& rng, const Options& o) {
  const Eigen::Vector3d centre(600, 0, 300);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d dir = Eigen::Vector3d(-0.2 * u(rng), -1.0, 0.6 + 0.1 * u(rng)).normalized();
  const Eigen::Vector3d position = centre + o.distance * dir;
  const Eigen::Vector3d z = (centre - position).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const double roll = 0.3 * u(rng);
  x = Eigen::AngleAxisd(roll, z) * x;
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear().col(0) = x;
  t.linear().col(1) = z.cross(x);
  t.linear().col(2) = z;
  t.translation() = position;
  return t;
}

struct PairSet {
  std::vector<Eigen::Vector3d> camera, base;
};

PairSet samplePairs(std::mt19937& rng, const Options& o, const Eigen::Isometry3d& T_base_camera,
                    int n) {
  std::uniform_real_distribution<double> u(-0.5 * o.size, 0.5 * o.size);
  std::normal_distribution<double> lat(0.0, o.lateral), dep(0.0, o.depth);
  PairSet s;
  const Eigen::Isometry3d T_camera_base = T_base_camera.inverse();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d b = Eigen::Vector3d(600, 0, 300) + Eigen::Vector3d(u(rng), u(rng), u(rng));
    const Eigen::Vector3d c = T_camera_base * b + Eigen::Vector3d(lat(rng), lat(rng), dep(rng));
    s.base.push_back(b);
    s.camera.push_back(c);
  }
  return s;
}

// Replaces a fraction of the camera measurements by gross errors of the chosen kind.
int addGrossErrors(std::mt19937& rng, const Options& o, const Eigen::Isometry3d& T_base_camera,
                   PairSet& s) {
  std::vector<std::size_t> idx(s.camera.size());
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(static_cast<std::size_t>(std::lround(o.fraction * static_cast<double>(idx.size()))));
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(-0.5 * o.size, 0.5 * o.size);
  const Eigen::Vector3d common = o.magnitude * Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  for (std::size_t i : idx) {
    if (o.kind == "offsets") {
      s.camera[i] += o.magnitude * Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    } else if (o.kind == "uniform") {
      s.camera[i] = T_base_camera.inverse() *
                    (Eigen::Vector3d(600, 0, 300) + Eigen::Vector3d(u(rng), u(rng), u(rng)));
    } else {
      s.camera[i] += common + 0.1 * o.magnitude * Eigen::Vector3d(g(rng), g(rng), g(rng));
    }
  }
  return static_cast<int>(idx.size());
}

std::string pairsText(const PairSet& s, const std::string& what);

// The pose-mode set: the ground truth of the point-pair set (groundTruth()), `marker_count`
// markers on the tool 60–100 mm from the flange, and per pose the tool at a uniform point of the
// workspace, turned up to 40° about a random axis from a common orientation; every marker is seen
// in every pose with the point-pair set's camera noise, and --outlier-fraction of the observations
// get the point-pair set's gross errors (addGrossErrors()). Robot poses carry 0.05 mm / 0.01° of
// noise.
std::string markerText(const Options& o) {
  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> g(0.0, 1.0);
  const Eigen::Isometry3d truth = groundTruth(rng, o);
  std::vector<Eigen::Vector3d> offsets;
  for (int m = 0; m < o.marker_count; ++m) {
    offsets.push_back(Eigen::Vector3d(40 * u(rng), 40 * u(rng), 80 + 20 * u(rng)));
  }
  const Eigen::Matrix3d base_orientation = randomRotation(rng, kPi * u(rng));
  std::vector<Eigen::Isometry3d> robot, measured;
  PairSet obs;
  std::vector<std::pair<int, int>> rows;  // pose, marker
  const Eigen::Isometry3d T_camera_base = truth.inverse();
  for (int i = 0; i < o.poses; ++i) {
    Eigen::Isometry3d a = Eigen::Isometry3d::Identity();
    a.linear() = randomRotation(rng, 40 * kDeg * std::abs(u(rng))) * base_orientation;
    a.translation() = Eigen::Vector3d(600, 0, 300) + 0.5 * o.size * Eigen::Vector3d(u(rng), u(rng), u(rng));
    robot.push_back(a);
    Eigen::Isometry3d r = a;
    r.linear() = r.linear() * randomRotation(rng, 0.01 * kDeg * std::abs(g(rng)));
    r.translation() += o.robot_noise * Eigen::Vector3d(g(rng), g(rng), g(rng));
    measured.push_back(r);
    for (int m = 0; m < o.marker_count; ++m) {
      const Eigen::Vector3d b = a * offsets[static_cast<std::size_t>(m)];
      obs.base.push_back(b);
      obs.camera.push_back(T_camera_base * b +
                           Eigen::Vector3d(o.lateral * g(rng), o.lateral * g(rng), o.depth * g(rng)));
      rows.emplace_back(i, m);
    }
  }
  const PairSet clean = obs;
  const int bad = addGrossErrors(rng, o, truth, obs);
  std::ostringstream poses, markers, outliers, truth_offsets;
  poses.precision(12);
  markers.precision(12);
  truth_offsets.precision(12);
  poses << "# kdereg_simulate --markers: T_base_tool, 4x4 row-major (mm), seed " << o.seed << "\n";
  for (const auto& r : measured) {
    for (double v : poseToValues(r, PoseFormat::Matrix)) poses << v << " ";
    poses << "\n";
  }
  markers << "# kdereg_simulate --markers: pose_index marker_id x y z (camera frame, mm), lateral "
          << "noise " << o.lateral << " mm, depth " << o.depth << " mm, " << bad
          << " gross errors (" << o.kind << ", " << o.magnitude << " mm)\n";
  outliers << "# row (0-based data rows of markers.txt and pairs.txt) with a gross error\n";
  for (std::size_t k = 0; k < rows.size(); ++k) {
    markers << rows[k].first << " " << rows[k].second << " " << obs.camera[k].x() << " "
            << obs.camera[k].y() << " " << obs.camera[k].z() << "\n";
    if (obs.camera[k] != clean.camera[k]) outliers << k << "\n";
  }
  truth_offsets << "# marker_id x y z: true marker offsets in the tool frame, mm\n";
  for (std::size_t m = 0; m < offsets.size(); ++m) {
    truth_offsets << m << " " << offsets[m].x() << " " << offsets[m].y() << " " << offsets[m].z()
                  << "\n";
  }
  const std::string dir = o.out_dir + "/";
  const std::vector<std::pair<std::string, std::string>> files = {
      {dir + "poses.txt", poses.str()},
      {dir + "markers.txt", markers.str()},
      {dir + "pairs.txt", pairsText(obs, "the observations of markers.txt with the markers' true "
                                         "base-frame positions")},
      {dir + "outliers.txt", outliers.str()},
      {dir + "truth_offsets.txt", truth_offsets.str()},
      {dir + "truth.txt", "# ground truth T_base_camera (p_base = R p_camera + t), mm\n" +
                              formatMatrix(truth.matrix())}};
  for (const auto& [path, content] : files) writeFileAtomically(path, content);
  std::cout << formatMatrix(truth.matrix());
  std::ostringstream what;
  what << o.poses << " eye-to-hand poses, " << o.marker_count << " markers, " << bad
       << " gross errors of " << rows.size() << " observations";
  return what.str();
}

std::string pairsText(const PairSet& s, const std::string& what) {
  std::ostringstream out;
  out.precision(10);
  out << "# kdereg_simulate: " << what << "\n# cam_x cam_y cam_z base_x base_y base_z (mm)\n";
  for (std::size_t i = 0; i < s.camera.size(); ++i) {
    out << s.camera[i].x() << " " << s.camera[i].y() << " " << s.camera[i].z() << " "
        << s.base[i].x() << " " << s.base[i].y() << " " << s.base[i].z() << "\n";
  }
  return out.str();
}

int run(int argc, char** argv) {
  Options o;
  po::options_description desc("Options");
  desc.add_options()
      ("help,h", "show this help")
      ("out-dir", po::value(&o.out_dir)->required(), "directory to write into (created if missing)")
      ("seed", po::value(&o.seed)->default_value(o.seed), "seed of std::mt19937")
      ("calib", po::value(&o.calib)->default_value(o.calib), "calibration pairs")
      ("test-sets", po::value(&o.test_sets)->default_value(o.test_sets), "held-out test sets")
      ("test-size", po::value(&o.test_size)->default_value(o.test_size), "pairs per test set")
      ("workspace", po::value(&o.size)->default_value(o.size), "edge of the cubic workspace (mm)")
      ("distance", po::value(&o.distance)->default_value(o.distance), "camera to workspace centre (mm)")
      ("lateral-noise", po::value(&o.lateral)->default_value(o.lateral), "camera x, y noise sigma (mm)")
      ("depth-noise", po::value(&o.depth)->default_value(o.depth), "camera z (depth) noise sigma (mm)")
      ("outlier-fraction", po::value(&o.fraction)->default_value(o.fraction),
       "fraction of calibration pairs with a gross error")
      ("outlier-kind", po::value(&o.kind)->default_value(o.kind),
       "offsets (random direction, --outlier-magnitude), uniform (anywhere in the workspace), "
       "clustered (one common offset)")
      ("outlier-magnitude", po::value(&o.magnitude)->default_value(o.magnitude), "gross error size (mm)")
      ("test-outliers", po::bool_switch(&o.test_outliers), "put gross errors into the test sets too")
      ("target-poses", po::bool_switch(&o.target_poses),
       "write a calibration-target set (robot poses + T_camera_target) instead of point pairs")
      ("mounting", po::value(&o.mounting)->default_value(o.mounting),
       "target-pose set: eye-in-hand or eye-to-hand")
      ("poses", po::value(&o.poses)->default_value(o.poses), "target-pose set: robot poses")
      ("fault-fraction", po::value(&o.fault_fraction)->default_value(o.fault_fraction),
       "target-pose set: fraction of samples corrupted, in turn by a board flip (180 deg about "
       "the target's z), the next image's robot pose, a 2-5 deg bad PnP rotation")
      ("rotation-noise", po::value(&o.rotation_noise_deg)->default_value(o.rotation_noise_deg),
       "target-pose set: PnP rotation noise (deg, half-normal angle about a random axis); "
       "--lateral-noise / --depth-noise give its translation noise")
      ("robot-noise", po::value(&o.robot_noise)->default_value(o.robot_noise),
       "target-pose and marker sets: robot translation noise sigma (mm; rotation 0.01 deg)")
      ("markers", po::bool_switch(&o.markers),
       "write a pose-mode set (eye-to-hand robot poses + markers with unknown offsets; --poses, "
       "--marker-count, camera noise and gross errors as the point-pair set) instead of point pairs")
      ("marker-count", po::value(&o.marker_count)->default_value(o.marker_count),
       "marker set: markers on the tool, each seen in every pose");
  po::variables_map vm;
  if (!parseCommandLine(argc, argv,
                        "kdereg_simulate: synthetic eye-to-hand point pairs with known T_base_camera\n"
                        "Usage: kdereg_simulate --out-dir DIR [options]",
                        desc, po::options_description(), po::positional_options_description(), vm)) {
    return 0;
  }
  if (o.calib < 3 || o.test_sets < 0 || o.test_size < 1) throw UsageError("--calib >= 3, --test-size >= 1");
  if (!(o.fraction >= 0.0 && o.fraction < 1.0)) throw UsageError("--outlier-fraction must be in [0, 1)");
  if (!(o.lateral >= 0.0 && o.depth >= 0.0 && o.size > 0.0 && o.distance > 0.0 && o.magnitude >= 0.0)) {
    throw UsageError("noise, workspace, distance and magnitude must be positive");
  }
  if (o.kind != "offsets" && o.kind != "uniform" && o.kind != "clustered") {
    throw UsageError("--outlier-kind must be offsets, uniform or clustered, not '" + o.kind + "'");
  }
  ::mkdir(o.out_dir.c_str(), 0755);
  const std::string dir = o.out_dir + "/";
  checkWritable(dir + "truth.txt");
  if (o.target_poses) {
    if (o.poses < 3) throw UsageError("--poses must be >= 3");
    if (!(o.fault_fraction >= 0.0 && o.fault_fraction < 1.0)) {
      throw UsageError("--fault-fraction must be in [0, 1)");
    }
    if (o.mounting != "eye-in-hand" && o.mounting != "eye-to-hand") {
      throw UsageError("--mounting must be eye-in-hand or eye-to-hand, not '" + o.mounting + "'");
    }
    if (!(o.rotation_noise_deg >= 0.0 && o.robot_noise >= 0.0)) {
      throw UsageError("--rotation-noise and --robot-noise must be >= 0");
    }
    std::cerr << "kdereg_simulate: wrote 5 files to " << o.out_dir << " (" << targetPoseText(o) << ")\n";
    return 0;
  }

  if (o.markers) {
    if (o.target_poses) throw UsageError("--markers and --target-poses exclude each other");
    if (o.poses < 3 || o.marker_count < 1) throw UsageError("--poses >= 3, --marker-count >= 1");
    std::cerr << "kdereg_simulate: wrote 6 files to " << o.out_dir << " (" << markerText(o) << ")\n";
    return 0;
  }

  std::mt19937 rng(o.seed);
  const Eigen::Isometry3d truth = groundTruth(rng, o);
  PairSet calib = samplePairs(rng, o, truth, o.calib);
  const int bad = addGrossErrors(rng, o, truth, calib);
  std::ostringstream what;
  what << "seed " << o.seed << ", lateral noise " << o.lateral << " mm, depth noise " << o.depth
       << " mm, " << bad << " gross errors (" << o.kind << ", " << o.magnitude << " mm)";
  std::vector<std::pair<std::string, std::string>> files;
  files.emplace_back(dir + "calib.txt", pairsText(calib, "calibration set, " + what.str()));
  for (int k = 1; k <= o.test_sets; ++k) {
    PairSet t = samplePairs(rng, o, truth, o.test_size);
    if (o.test_outliers) addGrossErrors(rng, o, truth, t);
    files.emplace_back(dir + "test" + std::to_string(k) + ".txt",
                       pairsText(t, "test set " + std::to_string(k) + ", seed " + std::to_string(o.seed)));
  }
  files.emplace_back(dir + "truth.txt", "# ground truth T_base_camera (p_base = R p_camera + t), mm\n" +
                                            formatMatrix(truth.matrix()));
  for (const auto& [path, content] : files) writeFileAtomically(path, content);
  std::cout << formatMatrix(truth.matrix());
  std::cerr << "kdereg_simulate: wrote " << files.size() << " files to " << o.out_dir << " ("
            << what.str() << ")\n";
  return 0;
}

}  // namespace
}  // namespace kdereg::apps

int main(int argc, char** argv) {
  return kdereg::apps::runTool("kdereg_simulate", [&] { return kdereg::apps::run(argc, argv); });
}

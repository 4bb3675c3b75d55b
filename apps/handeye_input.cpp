// SPDX-License-Identifier: BSD-3-Clause
// kdereg_handeye's input files.
#include "handeye_input.h"

#include <cmath>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "cli.h"
#include "cloud_io.h"
#include "kdereg/errors.h"
#include "kdereg/table_reader.h"

namespace kdereg::apps::handeye {
namespace {

TableOptions numericTable(int columns) {
  TableOptions t;
  t.columns = columns;
  t.require_finite = true;
  t.allow_header = true;
  return t;
}

bool isInteger(double v) { return std::floor(v) == v && std::abs(v) < 1e9; }

// One pose per row in `format`, inverted when the file stores the inverse; "file:line" of each.
std::vector<Eigen::Isometry3d> readPoseFile(const std::string& path, PoseFormat format,
                                            EulerOrder euler, bool invert,
                                            std::vector<std::string>* where = nullptr) {
  Table pt;
  try {
    pt = readTableFile(path, numericTable(poseColumns(format)));
  } catch (const InvalidInput& e) {
    const std::string what = e.what();
    if (what.find("expected") != std::string::npos) {
      throw InvalidInput(what + " (pose format " + toString(format) + ")");
    }
    throw;
  }
  std::vector<Eigen::Isometry3d> poses;
  for (std::size_t i = 0; i < pt.rows.size(); ++i) {
    const std::string at = path + ":" + std::to_string(pt.lines[i]);
    const Eigen::Isometry3d p = poseFromValues(pt.rows[i], format, euler, at);
    poses.push_back(invert ? p.inverse() : p);
    if (where) where->push_back(at);
  }
  if (poses.size() < 3) {
    throw InvalidInput(path + ": " + std::to_string(poses.size()) +
                       " poses; at least 3 (rotated about two different axes) are needed");
  }
  return poses;
}

}  // namespace

Input readPairs(const std::string& path) {
  const Table t = readTableFile(path, numericTable(6));
  Input in;
  const auto n = static_cast<Eigen::Index>(t.rows.size());
  in.data.camera.resize(3, n);
  in.data.base.resize(3, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const auto& r = t.rows[static_cast<std::size_t>(i)];
    in.data.camera.col(i) = Eigen::Vector3d(r[0], r[1], r[2]);
    in.data.base.col(i) = Eigen::Vector3d(r[3], r[4], r[5]);
    in.where.push_back(path + ":" + std::to_string(t.lines[static_cast<std::size_t>(i)]));
  }
  if (n < 3) {
    throw InvalidInput(path + ": " + std::to_string(n) +
                       " point pairs; at least 3 rows of 'camera x y z, base x y z' are needed");
  }
  in.description = std::to_string(n) + " point pairs from " + path;
  return in;
}

Input readPcdPairs(const std::string& camera, const std::string& robot) {
  const LoadedCloud c = loadCloud(camera);
  const LoadedCloud r = loadCloud(robot);
  if (c.size() != r.size()) {
    throw InvalidInput(robot + ": " + std::to_string(r.size()) + " points, but " + camera +
                       " has " + std::to_string(c.size()) + "; the clouds are paired by index");
  }
  Input in;
  in.data.camera = c.points;
  in.data.base = r.points;
  for (std::size_t i = 0; i < c.size(); ++i) in.where.push_back(camera + ":point " + std::to_string(i));
  std::size_t finite = 0;
  for (std::size_t i = 0; i < c.size(); ++i) finite += c.isFinite(i) && r.isFinite(i);
  if (finite < 3) {
    throw InvalidInput(camera + ": " + std::to_string(finite) +
                       " pairs with finite coordinates in both clouds; at least 3 are needed");
  }
  in.description = std::to_string(c.size()) + " point pairs from " + camera + " and " + robot;
  if (finite < c.size()) {
    in.description += " (" + std::to_string(c.size() - finite) + " non-finite pairs skipped)";
  }
  return in;
}

Input readTargetPoses(const std::string& poses_path, const std::string& targets_path,
                      const Options& o) {
  Input in;
  in.targets.mounting = o.mounting;
  in.targets.robot = readPoseFile(poses_path, o.pose_format, o.euler, o.invert_poses);
  in.targets.target = readPoseFile(targets_path, o.target_pose_format, o.euler,
                                   o.invert_target_poses, &in.where);
  if (in.targets.robot.size() != in.targets.target.size()) {
    throw InvalidInput(targets_path + ": " + std::to_string(in.targets.target.size()) +
                       " target poses, but " + poses_path + " has " +
                       std::to_string(in.targets.robot.size()) +
                       " robot poses; row k of one pairs with row k of the other");
  }
  in.description = std::to_string(in.targets.size()) + " robot poses with target poses (" +
                   poses_path + ", " + targets_path + ")";
  return in;
}

Input readPoses(const std::string& poses_path, const std::string& markers_path, const Options& o) {
  Input in;
  in.data.mounting = o.mounting;
  in.data.poses = readPoseFile(poses_path, o.pose_format, o.euler, o.invert_poses);
  const Table mt = readTableFile(markers_path, numericTable(5));
  const auto n = static_cast<Eigen::Index>(mt.rows.size());
  in.data.camera.resize(3, n);
  for (Eigen::Index j = 0; j < n; ++j) {
    const auto k = static_cast<std::size_t>(j);
    const auto& r = mt.rows[k];
    const std::string where = markers_path + ":" + std::to_string(mt.lines[k]);
    if (!isInteger(r[0]) || r[0] < 0 || r[0] >= static_cast<double>(in.data.poses.size())) {
      std::ostringstream msg;
      msg << where << ": pose_index " << r[0] << " is not a row of " << poses_path
          << " (expected an integer 0.." << in.data.poses.size() - 1 << ")";
      throw InvalidInput(msg.str());
    }
    if (!isInteger(r[1])) {
      std::ostringstream msg;
      msg << where << ": marker_id " << r[1] << " is not an integer";
      throw InvalidInput(msg.str());
    }
    in.data.pose_index.push_back(static_cast<std::size_t>(r[0]));
    in.data.marker_id.push_back(static_cast<int>(r[1]));
    in.data.camera.col(j) = Eigen::Vector3d(r[2], r[3], r[4]);
    in.where.push_back(where);
  }
  if (n < 3) {
    throw InvalidInput(markers_path + ": " + std::to_string(n) +
                       " marker observations; at least 3 rows 'pose_index marker_id x y z' are needed");
  }
  std::map<int, int> ids;
  for (int id : in.data.marker_id) ++ids[id];
  in.description = std::to_string(n) + " observations of " + std::to_string(ids.size()) +
                   " marker(s) at " + std::to_string(in.data.poses.size()) + " poses (" +
                   poses_path + ", " + markers_path + ")";
  return in;
}

Input readTest(const std::string& spec, const Options& o) {
  if (!o.robot_poses()) return readPairs(spec);
  const auto comma = spec.find(',');
  if (comma == std::string::npos) {
    throw UsageError("--test " + spec + ": give POSES.txt," +
                     (o.target_mode ? "TARGETS.txt" : "MARKERS.txt"));
  }
  if (o.target_mode) return readTargetPoses(spec.substr(0, comma), spec.substr(comma + 1), o);
  return readPoses(spec.substr(0, comma), spec.substr(comma + 1), o);
}

}  // namespace kdereg::apps::handeye

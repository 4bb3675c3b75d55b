// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file problems.h
/// \brief The ICP basin study's problems: the data sets, the conditions (clean, +30 % outliers,
/// 60 % overlap, two scans), the seeded start of every (data set, condition, bin, start), and the
/// success criterion every row is judged by.

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <string>
#include <vector>

namespace kdereg_bench {
namespace study {

using Point = pcl::PointXYZ;
using Cloud = pcl::PointCloud<Point>;
using Mask = std::shared_ptr<const std::vector<char>>;

struct DataSet {
  std::string name;
  Cloud::Ptr source, target;        // target in its own frame
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  bool resample = false;            // draw a random subset of `points` per start
  bool croppable = true;            // the 60 % overlap condition applies
  double diagonal = 0.0;
  // Distance within which a point's true image counts as having a counterpart in the other cloud
  // (the oracle's and --diagnose's masks): round-off for a cloud paired with its own copy, twice the
  // target's median point spacing for bun0 -> bun4 (two scans; see docs/ICP.md for its caveat).
  double counterpart_tol = 0.0;
};

/// The data set `name` (bun0_bun0, bun0_bun4, milk, cturtle, office1) from the .pcd files in `dir`;
/// throws std::invalid_argument for an unknown name, std::runtime_error for an unreadable file.
DataSet makeDataSet(const std::string& name, const std::string& dir);

struct Trial {
  Cloud::Ptr source, target;
  Eigen::Isometry3d truth;  // T_target_source
  Eigen::Isometry3d guess;  // truth perturbed by the offset
  double diagonal;
  // Success: final rotation error < max_rot_deg and translation error < max_trans of the diagonal
  // (1° / 1 %; 2° / 2 % for two scans, whose point-to-point optimum is off the truth).
  double max_rot_deg = 1.0, max_trans = 0.01;
  // Which points have a true counterpart in the other cloud (oracle, --diagnose).
  Mask source_inlier, target_inlier;
};

/// The problem of one start, deterministic in (data set, condition, bin, start): every row and
/// rejector setting sees the same clouds and the same start. `points`: subset size of the
/// resampled data sets; `scan_points`, `scan_noise`: the two-scans condition's subset size and
/// target noise (x the target subset's median point spacing).
Trial makeTrial(const DataSet& d, const std::string& condition, int bin, int bins, int start,
                int points, int scan_points, double scan_noise);

/// Whether the condition applies to the data set (60 % overlap needs a full cloud, two scans a
/// resampled one).
bool conditionApplies(const DataSet& d, const std::string& condition);

struct Outcome {
  bool success = false;
  double rot_deg = 0.0;     // final rotation error
  double trans_pct = 0.0;   // final translation error, % of the diagonal
  int iterations = 0;       // ICP iterations until it stopped
};

/// The outcome of a registration that ended at `T_target_source` after `iterations` ICP
/// iterations, against the trial's truth and tolerances.
Outcome judge(const Trial& t, const Eigen::Matrix4f& T_target_source, int iterations);

}  // namespace study
}  // namespace kdereg_bench

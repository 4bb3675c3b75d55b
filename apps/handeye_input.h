// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// kdereg_handeye's inputs: point pairs (text or two .pcd files), robot poses with marker
// observations or with calibration-target poses, and the --test files.

#include <string>
#include <vector>

#include "handeye_options.h"
#include "kdereg/handeye.h"
#include "kdereg/handeye_target.h"

namespace kdereg::apps::handeye {

struct Input {
  HandEyeData data;
  TargetPoseData targets;          // --target-poses mode
  std::vector<std::string> where;  // "file:line" (or "file:point N") of each sample
  std::string description;
};

/// PAIRS.txt: rows 'camera x y z, base x y z'. \throws InvalidInput naming file:line
Input readPairs(const std::string& path);
/// Two clouds paired by point index. \throws InvalidInput
Input readPcdPairs(const std::string& camera, const std::string& robot);
/// Robot poses with the calibration target's poses, row k with row k. \throws InvalidInput
Input readTargetPoses(const std::string& poses_path, const std::string& targets_path,
                      const Options& o);
/// Robot poses with marker observations 'pose_index marker_id x y z'. \throws InvalidInput
Input readPoses(const std::string& poses_path, const std::string& markers_path, const Options& o);
/// One --test: a pairs file, or POSES.txt,MARKERS.txt / POSES.txt,TARGETS.txt with robot poses.
/// \throws UsageError for a spec without the comma, InvalidInput for bad files
Input readTest(const std::string& spec, const Options& o);

}  // namespace kdereg::apps::handeye

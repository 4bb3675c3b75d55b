// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file problem_export.h
/// \brief `icp_basin --export DIR`: the study's problems for a peer outside PCL
/// (bench/icp_basin/open3d_peer.py), so that it runs on the same clouds, normals and starts.
///
/// Per applicable (data set, condition) one JSON file `DIR/<dataset>.<condition>.json`:
///
///     {"format": "icp_basin problems 1", "dataset": ..., "condition": ..., "bins": B,
///      "starts": S,
///      "normals": {"estimator": "pcl::NormalEstimation", "k": K},
///      "icp": {"max_iterations": N, "transformation_epsilon": E,
///              "max_correspondence_factor": F, "rejectors": [0, 1]},
///      "problems": [{"bin": b, "start": s, "source": "<dataset>.<condition>/b<b>_s<s>_source.npy",
///                    "target": "...target.npy", "diagonal": D, "max_correspondence_distance": F*D,
///                    "max_rot_deg": ..., "max_trans": ...,
///                    "T_target_source": [16 numbers, row-major], "guess": [16, row-major]}, ...]}
///
/// Each cloud is a NumPy .npy file, float32, shape (n, 6): x, y, z, normal_x, normal_y, normal_z,
/// the source in the source frame and the target in the target frame, exactly as the point-to-plane
/// rows receive them (the normals of withNormals()). `guess` is the start (the initial
/// T_target_source); `T_target_source` the ground truth. A run succeeds when its final rotation
/// error is below max_rot_deg degrees and its translation error below max_trans x the diagonal.
/// `rejectors` lists the rejector settings of the run: the problems are the same for each.

#include <vector>

#include "problems.h"
#include "study_options.h"

namespace kdereg_bench {
namespace study {

/// Writes the problems of `sets` × o.conditions × o.bins × o.starts into o.export_dir (created if
/// missing), each file through a temporary and a rename; throws std::runtime_error when a file
/// cannot be written. Returns the number of problems written.
std::size_t exportProblems(const std::vector<DataSet>& sets, const Options& o);

}  // namespace study
}  // namespace kdereg_bench

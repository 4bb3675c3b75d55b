// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file point_to_plane.h
/// \brief The ICP basin study's point-to-plane rows: pcl::IterativeClosestPointWithNormals with
/// PCL's TransformationEstimationPointToPlaneLLS (`lls`), its symmetric objective (`symmetric`,
/// TransformationEstimationSymmetricPointToPlaneLLS) or kdereg's
/// TransformationEstimationPointToPlaneKDE with Params::icp() (`plane_kde`), each in the same
/// configuration, on clouds whose normals pcl::NormalEstimation computes from each cloud itself;
/// with the suffix `:reject=kde` (`lls:reject=kde`, `symmetric:reject=kde`)
/// pcl::registration::CorrespondenceRejectorKDE (kdereg::Params::icp()) runs after the other
/// rejectors. `icp_plane_kde`: the two-phase pcl::IterativeClosestPointKDE with
/// TransformationEstimationPointToPlaneKDE in the robust phase and PCL's
/// TransformationEstimationPointToPlaneLLS in the refinement, the better-scoring pose kept.

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <string>

#include "problems.h"
#include "study_options.h"

namespace kdereg_bench {
namespace study {

using NormalPoint = pcl::PointNormal;
using NormalCloud = pcl::PointCloud<NormalPoint>;

/// `c` with the normals pcl::NormalEstimation fits to each point's `k` nearest neighbours (the
/// point itself among them), oriented towards PCL's default viewpoint, the origin: the plugin's
/// estimateNormalsForIcp (icp_normals.h), which kdereg_icp's point-to-plane metrics use too.
NormalCloud::Ptr withNormals(const Cloud& c, int k);

/// Whether `row` (with its optional ":reject=kde" and ":it=N") names a point-to-plane row: lls,
/// symmetric, plane_kde or icp_plane_kde.
bool isPointToPlaneRow(const std::string& row);

/// Runs ICP once for the point-to-plane row `row` on the trial: the source's normals from the
/// source cloud, the target's from the target cloud, k = o.normals_k.
Outcome runPointToPlane(const Trial& t, const std::string& row, bool rejectors, const Options& o);

}  // namespace study
}  // namespace kdereg_bench

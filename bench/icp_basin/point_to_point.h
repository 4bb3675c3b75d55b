// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file point_to_point.h
/// \brief The ICP basin study's point-to-point rows: pcl::IterativeClosestPoint with SVD, the
/// Welsch re-implementation, the KDE estimator and its study variants, the oracle, and
/// pcl::IterativeClosestPointKDE.

#include <pcl/registration/transformation_estimation.h>

#include <array>
#include <string>

#include "problems.h"
#include "study_options.h"

namespace kdereg_bench {
namespace study {

using Estimation = pcl::registration::TransformationEstimation<Point, Point, float>;

/// The point-to-point estimator named `spec` (svd, welsch, kde[:key=value:...]; `icp_basin --help`
/// lists the keys); throws std::invalid_argument for an unknown name. "oracle"
/// needs the trial's masks and is built in runPointToPoint().
Estimation::Ptr makeEstimator(const std::string& spec);

/// Throws std::invalid_argument unless `row` (with its optional ":it=N") names a point-to-point
/// row.
void checkPointToPointRow(const std::string& row);

/// Runs ICP once for the point-to-point row `row` on the trial; with `counts` (KDE rows under
/// --diagnose) adds the kept-pair counts to it, with `trace` appends the per-call lines of a KDE
/// row, each prefixed by `trace_prefix`.
Outcome runPointToPoint(const Trial& t, const std::string& row, bool rejectors, const Options& o,
                        std::array<long, 4>* counts, std::string* trace,
                        const std::string& trace_prefix);

}  // namespace study
}  // namespace kdereg_bench

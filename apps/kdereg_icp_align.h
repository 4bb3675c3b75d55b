// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// kdereg_icp's ICP runs: point-to-point (pcl::IterativeClosestPoint or IterativeClosestPointKDE
// with the KDE or SVD estimator) and point-to-plane / symmetric
// (pcl::IterativeClosestPointWithNormals with TransformationEstimationPointToPlaneKDE or PCL's
// linear least-squares estimators), with the
// correspondence rejectors of --reject and a log of every iteration. See docs/TOOLS.md.

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/correspondence_rejection.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "cli.h"
#include "estimator_options.h"

namespace kdereg::apps {

using Point = pcl::PointXYZ;
using Cloud = pcl::PointCloud<Point>;
using NormalPoint = pcl::PointNormal;
using NormalCloud = pcl::PointCloud<NormalPoint>;

/// --metric: what ICP minimises.
enum class Metric {
  PointToPoint,  ///< Σ ‖T s − d‖² (or its KDE-weighted form): --estimator kde | svd
  PointToPlane,  ///< Σ (n_d · (T s − d))² (or its KDE-weighted form): TransformationEstimation-
                 ///< PointToPlaneKDE (--estimator kde) | PointToPlaneLLS (--estimator svd)
  Symmetric,  ///< Σ ((n_s + n_d) · (T s − d))²: TransformationEstimationSymmetricPointToPlaneLLS
};
/// "point-to-point", "point-to-plane" or "symmetric".
const char* metricName(Metric metric);
/// \throws UsageError naming the accepted values
Metric parseMetric(const std::string& name);

struct IcpSettings {
  int max_iterations = 50;
  double max_correspondence_distance = 0.0;
  double transformation_epsilon = 1e-8;
  double euclidean_fitness_epsilon = 0.0;
  std::string initial_guess;
  double voxel_leaf = 0.0;
  std::vector<std::string> rejectors;
  bool reciprocal = false;
  bool two_phase = false;
  std::string metric_name = "point-to-point";
  Metric metric = Metric::PointToPoint;
};

/// One ICP iteration as seen from the visualisation callback, which PCL calls after each estimate.
struct IterationLog {
  std::size_t correspondences = 0;
  double fitness = 0.0;  // mean squared correspondence distance after this iteration's update
  double ms = 0.0;
  bool has_kde = false;
  bool refinement = false;  // --two-phase: an iteration of the least-squares refinement
  Eigen::Vector3d bandwidth = Eigen::Vector3d::Zero();
  int kde_rounds = 0;
  std::string termination;
  std::string step;  // the estimator's step: robust, least_squares (probe), return_to_kept
  // --reject kde: what the rejector was given and kept in this iteration.
  bool has_rejector = false;
  bool rejector_applied = false;
  std::size_t rejector_input = 0, rejector_kept = 0;
  Eigen::Vector3d rejector_bandwidth = Eigen::Vector3d::Zero();
};

/// What one ICP run found.
struct IcpOutcome {
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  bool converged = false;
  std::string convergence;  // the convergence criteria's state, e.g. transformation_epsilon
  double fitness_score = 0.0;
  double icp_ms = 0.0;
  std::vector<IterationLog> log;
  /// Per point of the source cloud ICP ran on: its weight in the last (robust) iteration, 0 where
  /// it had no correspondence, 1 for every paired point without KDE weights.
  std::vector<float> weights;
  /// --two-phase: the pcl::IterativeClosestPointKDE report (empty otherwise).
  nlohmann::json two_phase;
  std::string two_phase_summary;
};

/// The rejectors of --reject, in order: one-to-one, median[:F], trimmed:R, kde (the KDE settings
/// `params`). \throws UsageError for an unknown or malformed spec, or kde given twice
std::vector<pcl::registration::CorrespondenceRejector::Ptr> makeRejectors(
    const std::vector<std::string>& specs, const kdereg::Params& params);

/// Point-to-point ICP of `src` to `tgt` with the estimator of `est` (and --two-phase).
/// \throws kdereg::InvalidInput when an iteration finds too few correspondences or a KDE estimate
///         fails
IcpOutcome alignPointToPoint(
    const Cloud::Ptr& src, const Cloud::Ptr& tgt, const IcpSettings& s, const EstimatorOptions& est,
    const std::vector<pcl::registration::CorrespondenceRejector::Ptr>& rejectors,
    const Eigen::Matrix4d& guess, const Progress& say);

/// Point-to-plane or symmetric ICP (s.metric) of `src` to `tgt`, whose normals must be finite;
/// point-to-plane with the KDE estimator when usesPlaneKde().
/// \throws kdereg::InvalidInput when an iteration finds too few correspondences or a KDE estimate
///         fails
IcpOutcome alignWithNormals(
    const NormalCloud::Ptr& src, const NormalCloud::Ptr& tgt, const IcpSettings& s,
    const EstimatorOptions& est,
    const std::vector<pcl::registration::CorrespondenceRejector::Ptr>& rejectors,
    const Eigen::Matrix4d& guess, const Progress& say);
/// Whether the point-to-plane metric runs TransformationEstimationPointToPlaneKDE (--estimator kde,
/// the default) rather than PCL's PointToPlaneLLS (--estimator svd: least squares).
bool usesPlaneKde(const IcpSettings& s, const EstimatorOptions& est);

}  // namespace kdereg::apps

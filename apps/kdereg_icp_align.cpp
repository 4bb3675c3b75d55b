// SPDX-License-Identifier: BSD-3-Clause
// kdereg_icp's ICP runs (kdereg_icp_align.h): one loop for every metric, PCL's ICP classes inside.
#include "kdereg_icp_align.h"

#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/registration/correspondence_rejection_kde.h>
#include <pcl/registration/correspondence_rejection_median_distance.h>
#include <pcl/registration/correspondence_rejection_one_to_one.h>
#include <pcl/registration/correspondence_rejection_trimmed.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/icp_kde.h>
#include <pcl/registration/transformation_estimation_kde.h>
#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>
#include <pcl/registration/transformation_estimation_svd.h>

#include <cmath>
#include <functional>
#include <memory>
#include <sstream>

#include "kdereg/errors.h"

namespace kdereg::apps {
namespace {

using Criteria = pcl::registration::DefaultConvergenceCriteria<float>;
using RejectorKde = pcl::registration::CorrespondenceRejectorKDE;
using Rejectors = std::vector<pcl::registration::CorrespondenceRejector::Ptr>;

// The estimator (point-to-point or point-to-plane KDE) with a count of its ICP calls, so that the
// log tells the two phases of --two-phase apart (the refinement's estimator is another object).
template <typename P, typename Base>
class Counted : public Base {
 public:
  using Base::Base;
  using Base::estimateRigidTransformation;
  void estimateRigidTransformation(const pcl::PointCloud<P>& src, const pcl::PointCloud<P>& tgt,
                                   const pcl::Correspondences& c,
                                   typename Base::Matrix4& m) const override {
    ++calls;
    Base::estimateRigidTransformation(src, tgt, c, m);
  }
  mutable std::size_t calls = 0;
};
template <typename P>
using CountedKde = Counted<P, pcl::registration::TransformationEstimationKDE<P, P>>;
template <typename P>
using CountedPlaneKde = Counted<P, pcl::registration::TransformationEstimationPointToPlaneKDE<P, P>>;

const char* stateName(Criteria::ConvergenceState s) {
  switch (s) {
    case Criteria::CONVERGENCE_CRITERIA_NOT_CONVERGED: return "not_converged";
    case Criteria::CONVERGENCE_CRITERIA_ITERATIONS: return "max_iterations";
    case Criteria::CONVERGENCE_CRITERIA_TRANSFORM: return "transformation_epsilon";
    case Criteria::CONVERGENCE_CRITERIA_ABS_MSE: return "absolute_mse";
    case Criteria::CONVERGENCE_CRITERIA_REL_MSE: return "euclidean_fitness_epsilon";
    case Criteria::CONVERGENCE_CRITERIA_NO_CORRESPONDENCES: return "no_correspondences";
    case Criteria::CONVERGENCE_CRITERIA_FAILURE_AFTER_MAX_ITERATIONS:
      return "failure_after_max_iterations";
  }
  return "unknown";
}

// "one-to-one", "median[:FACTOR]", "trimmed:RATIO", "kde" → a PCL correspondence rejector.
pcl::registration::CorrespondenceRejector::Ptr makeRejector(const std::string& spec,
                                                            const kdereg::Params& params) {
  const std::size_t colon = spec.find(':');
  const std::string name = spec.substr(0, colon);
  const bool has_arg = colon != std::string::npos;
  double arg = 0.0;
  if (has_arg) {
    const std::string text = spec.substr(colon + 1);
    std::size_t used = 0;
    try {
      arg = std::stod(text, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != text.size() || text.empty()) {
      throw UsageError("--reject " + spec + ": '" + text + "' is not a number");
    }
  }
  if (name == "one-to-one" || name == "kde") {
    if (has_arg) throw UsageError("--reject " + name + " takes no value");
    if (name == "kde") {
      if (!params.acceptance.enabled || params.max_iterations < 1) {
        throw UsageError(
            "--reject kde keeps the pairs the acceptance rule accepts: it needs "
            "--acceptance on and --kde-iterations >= 1");
      }
      return pcl::make_shared<RejectorKde>(params);
    }
    return pcl::make_shared<pcl::registration::CorrespondenceRejectorOneToOne>();
  }
  if (name == "median") {
    const double factor = has_arg ? arg : 3.0;
    if (!(factor > 0.0)) throw UsageError("--reject median:FACTOR needs FACTOR > 0");
    auto r = pcl::make_shared<pcl::registration::CorrespondenceRejectorMedianDistance>();
    r->setMedianFactor(factor);
    return r;
  }
  if (name == "trimmed") {
    if (!has_arg || !(arg > 0.0 && arg <= 1.0)) {
      throw UsageError("--reject trimmed:RATIO needs 0 < RATIO <= 1");
    }
    auto r = pcl::make_shared<pcl::registration::CorrespondenceRejectorTrimmed>();
    r->setOverlapRatio(static_cast<float>(arg));
    return r;
  }
  throw UsageError("--reject " + spec +
                   ": unknown rejector (one-to-one, median[:F], trimmed:R, kde)");
}

template <typename P>
double meanSquaredDistance(const pcl::PointCloud<P>& src, const pcl::Indices& si,
                           const pcl::PointCloud<P>& tgt, const pcl::Indices& ti) {
  double sum = 0.0;
  for (std::size_t k = 0; k < si.size(); ++k) {
    sum += (src[static_cast<std::size_t>(si[k])].getVector3fMap() -
            tgt[static_cast<std::size_t>(ti[k])].getVector3fMap())
               .squaredNorm();
  }
  return si.empty() ? 0.0 : sum / static_cast<double>(si.size());
}

// Runs `icp` (configured here with the settings and rejectors) and logs every iteration. `kde` is
// its KDE estimator if it has one, `two_phase` the object itself if it is IterativeClosestPointKDE.
template <typename P, typename Kde>
IcpOutcome runIcp(pcl::IterativeClosestPoint<P, P>& icp,
                  const typename pcl::PointCloud<P>::Ptr& src,
                  const typename pcl::PointCloud<P>::Ptr& tgt, const IcpSettings& s,
                  const Rejectors& rejectors, const Eigen::Matrix4d& guess, const Progress& say,
                  const Kde* kde, const pcl::IterativeClosestPointKDE<P, P>* two_phase) {
  using PointCloud = pcl::PointCloud<P>;
  Stopwatch step;
  auto tree = pcl::make_shared<pcl::search::KdTree<P>>();
  tree->setInputCloud(tgt);
  say("target k-d tree built in %.1f ms", step.ms());

  icp.setInputSource(src);
  icp.setInputTarget(tgt);
  icp.setSearchMethodTarget(tree, /*force_no_recompute=*/true);
  icp.setMaximumIterations(s.max_iterations);
  if (s.max_correspondence_distance > 0.0) {
    icp.setMaxCorrespondenceDistance(s.max_correspondence_distance);
  }
  icp.setTransformationEpsilon(s.transformation_epsilon);
  icp.setEuclideanFitnessEpsilon(s.euclidean_fitness_epsilon);
  icp.setUseReciprocalCorrespondences(s.reciprocal);
  std::shared_ptr<const RejectorKde> rejector_kde;
  for (const auto& r : rejectors) {
    icp.addCorrespondenceRejector(r);
    if (auto k = std::dynamic_pointer_cast<const RejectorKde>(r)) rejector_kde = k;
  }

  // PCL calls this after every iteration's estimate with the moved source and the pairs used, in
  // the order they were passed to the estimator (and once on registration, with no pairs).
  IcpOutcome out;
  pcl::Indices last_sources;
  Eigen::VectorXd last_weights;
  std::size_t kde_calls_seen = 0;
  Stopwatch iteration_clock;
  std::function<typename pcl::IterativeClosestPoint<P, P>::UpdateVisualizerCallbackSignature>
      callback = [&](const PointCloud& moved, const pcl::Indices& si,
                     const PointCloud& target_cloud, const pcl::Indices& ti) {
        if (si.empty()) return;
        IterationLog entry;
        entry.correspondences = si.size();
        entry.fitness = meanSquaredDistance(moved, si, target_cloud, ti);
        // With --two-phase an iteration in which the KDE estimator was not called is one of the
        // least-squares refinement; the weights written are the robust phase's last.
        entry.refinement = two_phase != nullptr && kde->calls == kde_calls_seen;
        if (kde) kde_calls_seen = kde->calls;
        if (kde && !entry.refinement) {
          if (!kde->lastEstimateSucceeded()) {
            throw kdereg::InvalidInput("ICP iteration " + std::to_string(out.log.size() + 1) +
                                       ": the KDE estimate failed: " + kde->getLastError());
          }
          const kdereg::Result r = kde->getLastResult();
          entry.kde_rounds = r.iterations;
          entry.termination = kdereg::toString(r.termination);
          entry.step = kdereg::toString(kde->getLastStep());
          if (!r.bandwidths.empty()) {
            entry.has_kde = true;
            entry.bandwidth = r.bandwidths.back();
          }
          last_weights = r.weights;
        }
        if (rejector_kde) {
          entry.has_rejector = true;
          entry.rejector_applied = rejector_kde->lastRejectionApplied();
          entry.rejector_bandwidth = rejector_kde->getLastBandwidth();
          entry.rejector_input = rejector_kde->getLastResult().accepted.size();
          entry.rejector_kept = rejector_kde->getLastResult().accepted_count;
        }
        if (!entry.refinement) last_sources = si;
        entry.ms = iteration_clock.ms();
        iteration_clock.reset();
        out.log.push_back(entry);
        std::string rejected;
        if (entry.has_rejector && entry.rejector_applied) {
          rejected = ", KDE rejector kept " + std::to_string(entry.rejector_kept) + " of " +
                     std::to_string(entry.rejector_input);
        } else if (entry.has_rejector) {
          rejected = ", KDE rejector passed the pairs through";
        }
        if (entry.refinement) {
          say("iteration %zu (least-squares refinement): %zu correspondences, fitness %.6g "
              "(%.1f ms)",
              out.log.size(), entry.correspondences, entry.fitness, entry.ms);
        } else if (entry.has_kde) {
          say("iteration %zu: %zu correspondences%s, fitness %.6g, bandwidth %.4g, %d KDE rounds "
              "(%.1f ms)",
              out.log.size(), entry.correspondences, rejected.c_str(), entry.fitness,
              entry.bandwidth.maxCoeff(), entry.kde_rounds, entry.ms);
        } else {
          say("iteration %zu: %zu correspondences%s, fitness %.6g (%.1f ms)", out.log.size(),
              entry.correspondences, rejected.c_str(), entry.fitness, entry.ms);
        }
      };
  icp.registerVisualizationCallback(callback);

  PointCloud aligned;
  step.reset();
  iteration_clock.reset();
  icp.align(aligned, guess.cast<float>());
  out.icp_ms = step.ms();
  const auto state = icp.getConvergeCriteria()->getConvergenceState();
  if (state == Criteria::CONVERGENCE_CRITERIA_NO_CORRESPONDENCES) {
    std::ostringstream msg;
    msg << "ICP iteration " << out.log.size() + 1 << " found fewer than 3 usable correspondences";
    if (s.max_correspondence_distance > 0.0) {
      msg << " within --max-correspondence-distance " << s.max_correspondence_distance;
    }
    if (!rejectors.empty()) msg << " after the rejectors";
    throw kdereg::InvalidInput(msg.str());
  }
  out.T_target_source.matrix() = icp.getFinalTransformation().template cast<double>();
  out.converged = icp.hasConverged();
  out.convergence = stateName(state);
  step.reset();
  out.fitness_score = icp.getFitnessScore();
  say("ICP %zu iterations in %.1f ms, fitness score %.6g (%.1f ms)", out.log.size(), out.icp_ms,
      out.fitness_score, step.ms());

  out.weights.assign(src->size(), 0.0f);
  for (std::size_t k = 0; k < last_sources.size(); ++k) {
    const auto w = kde && k < static_cast<std::size_t>(last_weights.size())
                       ? static_cast<float>(last_weights(static_cast<Eigen::Index>(k)))
                       : 1.0f;
    out.weights[static_cast<std::size_t>(last_sources[k])] = w;
  }
  if (two_phase) {
    const char* kept =
        two_phase->getChosenPhase() == pcl::IterativeClosestPointKDE<P, P>::Phase::Refined
            ? "refined"
            : "robust";
    const auto number = [](double v) {
      return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json();
    };
    out.two_phase = {{"kept", kept},
                     {"robust_iterations", two_phase->getRobustIterations()},
                     {"refinement_iterations", two_phase->getRefinementIterations()},
                     {"robust_score", number(two_phase->getRobustScore())},
                     {"refined_score", number(two_phase->getRefinedScore())},
                     {"score_scale", number(two_phase->getLastScoreScale())}};
    std::ostringstream summary;
    summary << "two-phase: " << two_phase->getRobustIterations() << " robust + "
            << two_phase->getRefinementIterations() << " refinement iterations, alignment score "
            << two_phase->getRobustScore() << " robust / " << two_phase->getRefinedScore()
            << " refined (scale " << two_phase->getLastScoreScale() << "); kept the " << kept
            << " pose";
    out.two_phase_summary = summary.str();
  }
  return out;
}

}  // namespace

const char* metricName(Metric metric) {
  switch (metric) {
    case Metric::PointToPoint: return "point-to-point";
    case Metric::PointToPlane: return "point-to-plane";
    case Metric::Symmetric: return "symmetric";
  }
  return "unknown";
}

Metric parseMetric(const std::string& name) {
  for (Metric m : {Metric::PointToPoint, Metric::PointToPlane, Metric::Symmetric}) {
    if (name == metricName(m)) return m;
  }
  throw UsageError("--metric must be point-to-point, point-to-plane or symmetric, not '" + name +
                   "'");
}

Rejectors makeRejectors(const std::vector<std::string>& specs, const kdereg::Params& params) {
  Rejectors out;
  bool kde = false;
  for (const std::string& spec : specs) {
    out.push_back(makeRejector(spec, params));
    if (std::dynamic_pointer_cast<RejectorKde>(out.back())) {
      if (kde) throw UsageError("--reject kde is given twice");
      kde = true;
    }
  }
  return out;
}

IcpOutcome alignPointToPoint(const Cloud::Ptr& src, const Cloud::Ptr& tgt, const IcpSettings& s,
                             const EstimatorOptions& est, const Rejectors& rejectors,
                             const Eigen::Matrix4d& guess, const Progress& say) {
  using IcpKde = pcl::IterativeClosestPointKDE<Point, Point>;
  const std::unique_ptr<pcl::IterativeClosestPoint<Point, Point>> icp =
      s.two_phase ? std::make_unique<IcpKde>()
                  : std::make_unique<pcl::IterativeClosestPoint<Point, Point>>();
  pcl::shared_ptr<CountedKde<Point>> kde;
  if (est.kind() == EstimatorKind::Kde) {
    kde = pcl::make_shared<CountedKde<Point>>(est.params());
    icp->setTransformationEstimation(kde);
  } else {
    icp->setTransformationEstimation(
        pcl::make_shared<pcl::registration::TransformationEstimationSVD<Point, Point>>());
  }
  return runIcp<Point, CountedKde<Point>>(*icp, src, tgt, s, rejectors, guess, say, kde.get(),
                       dynamic_cast<const IcpKde*>(icp.get()));
}

IcpOutcome alignWithNormals(const NormalCloud::Ptr& src, const NormalCloud::Ptr& tgt,
                            const IcpSettings& s, const EstimatorOptions& est,
                            const Rejectors& rejectors, const Eigen::Matrix4d& guess,
                            const Progress& say) {
  // TransformationEstimationPointToPlaneKDE, TransformationEstimationPointToPlaneLLS or its
  // symmetric objective (PCL 1.13).
  pcl::IterativeClosestPointWithNormals<NormalPoint, NormalPoint> icp;
  icp.setUseSymmetricObjective(s.metric == Metric::Symmetric);
  pcl::shared_ptr<CountedPlaneKde<NormalPoint>> kde;
  if (usesPlaneKde(s, est)) {
    kde = pcl::make_shared<CountedPlaneKde<NormalPoint>>(est.params());
    icp.setTransformationEstimation(kde);
  }
  return runIcp<NormalPoint, CountedPlaneKde<NormalPoint>>(icp, src, tgt, s, rejectors, guess,
                                                           say, kde.get(), nullptr);
}

bool usesPlaneKde(const IcpSettings& s, const EstimatorOptions& est) {
  return s.metric == Metric::PointToPlane && est.kind() == EstimatorKind::Kde;
}

}  // namespace kdereg::apps

// SPDX-License-Identifier: BSD-3-Clause
// The ICP basin study's point-to-point rows (point_to_point.h).
#include "point_to_point.h"

#include <pcl/registration/icp.h>
#include <pcl/registration/icp_kde.h>
#include <pcl/registration/transformation_estimation_kde.h>
#include <pcl/registration/transformation_estimation_svd.h>

#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <vector>

#include "oracle_estimator.h"
#include "study_kde.h"
#include "welsch_estimator.h"

namespace kdereg_bench {
namespace study {
namespace {

// PCL's ICP with its iteration count readable.
class CountingIcp : public pcl::IterativeClosestPoint<Point, Point> {
 public:
  int iterations() const { return nr_iterations_; }
};

// "icp_kde[:kde options]": pcl::IterativeClosestPointKDE (robust phase, least-squares refinement,
// the better-scoring pose kept), its robust phase the estimator "kde[:kde options]".
bool isIcpKde(const std::string& spec) { return spec.rfind("icp_kde", 0) == 0; }
std::string robustSpecOf(const std::string& spec) { return "kde" + spec.substr(7); }

}  // namespace

Estimation::Ptr makeEstimator(const std::string& spec) {
  if (spec == "svd") return pcl::make_shared<pcl::registration::TransformationEstimationSVD<Point, Point>>();
  if (spec == "welsch") return pcl::make_shared<kdereg_bench::TransformationEstimationWelsch<Point>>();
  const std::vector<std::string> parts = split(spec, ':');
  if (parts.empty() || parts[0] != "kde") throw std::invalid_argument("unknown estimator " + spec);
  kdereg::Params p = kdereg::Params::icp();  // the plugin's default
  double multiplicity_power = 0.0, anneal = 1.0, decay = 0.7, narrow = 0.0;
  bool anneal_threshold = false;
  int aa_depth = 0, aa_guard = 1;
  kdereg::ProbeParams probe;
  for (std::size_t i = 1; i < parts.size(); ++i) {
    const std::string& kv = parts[i];
    const std::size_t eq = kv.find('=');
    const std::string key = kv.substr(0, eq);
    const double value = eq == std::string::npos ? 0.0 : std::atof(kv.c_str() + eq + 1);
    if (key == "paper") {
      p = kdereg::Params::paper();
    } else if (key == "handeye") {
      p = kdereg::Params{};
    } else if (key == "norefit") {
      p.acceptance.enabled = false;
    } else if (key == "peraxis") {
      p.density.rule = kdereg::BandwidthRule::RobustScottPerAxis;
    } else if (key == "iters") {
      p.max_iterations = static_cast<int>(value);
    } else if (key == "loo") {
      p.density.leave_one_out = value != 0.0;
    } else if (key == "cap") {
      p.weight_cap = value;
    } else if (key == "hscale") {
      p.density.bandwidth_scale = value;
    } else if (key == "rounds") {
      p.acceptance.max_rounds = static_cast<int>(value);
    } else if (key == "mult") {
      multiplicity_power = value;
    } else if (key == "anneal") {
      anneal = value;
    } else if (key == "decay") {
      decay = value;
    } else if (key == "narrow") {
      narrow = value;
    } else if (key == "athr") {
      anneal_threshold = value != 0.0;
    } else if (key == "thr") {
      p.acceptance.threshold = value;
    } else if (key == "noprobe") {
      probe.enabled = false;
    } else if (key == "probe") {
      probe.trigger_ratio = value;
    } else if (key == "drop") {
      probe.score_drop = value;
    } else if (key == "settled") {
      probe.settled_trigger = value != 0.0;
    } else if (key == "aa") {
      aa_depth = static_cast<int>(value);
    } else if (key == "aaguard") {
      aa_guard = static_cast<int>(value);
    } else if (key == "allpairs") {
      // Every density round over all correspondences instead of the stratified sample
      // (Params::sampled_rounds = false), the reference for the sampled rounds (docs/ICP.md).
      p.sampled_rounds = false;
    } else if (key == "exact") {
      // The exact O(n²) density (the density rounds on copied pairs), the reference for the
      // large-n passes' binned density (docs/ICP.md).
      p.density.evaluator = kdereg::DensityEvaluator::Exact;
    } else {
      throw std::invalid_argument("unknown kde option " + kv + " in " + spec);
    }
  }
  if (!(decay > 0.0 && decay <= 1.0)) throw std::invalid_argument("decay must be in (0, 1] in " + spec);
  auto e = pcl::make_shared<StudyKDE>(p, multiplicity_power, anneal, decay, narrow);
  e->anneal_threshold_ = anneal_threshold;
  e->aa_depth_ = aa_depth;
  e->aa_guard_ = aa_guard;
  e->setProbe(probe);
  return e;
}

void checkPointToPointRow(const std::string& row) {
  int budget = 0;
  const std::string spec = withoutBudget(row, budget);
  if (spec != "oracle") makeEstimator(isIcpKde(spec) ? robustSpecOf(spec) : spec);
}

Outcome runPointToPoint(const Trial& t, const std::string& row, bool rejectors, const Options& o,
                        std::array<long, 4>* counts, std::string* trace,
                        const std::string& trace_prefix) {
  int budget = o.icp_iterations;
  const std::string estimator = withoutBudget(row, budget);
  CountingIcp plain_icp;
  pcl::IterativeClosestPointKDE<Point, Point> kde_icp;
  const bool two_phase = isIcpKde(estimator);
  pcl::IterativeClosestPoint<Point, Point>& icp =
      two_phase ? static_cast<pcl::IterativeClosestPoint<Point, Point>&>(kde_icp) : plain_icp;
  std::shared_ptr<StudyKDE> kde;
  if (estimator == "oracle") {
    icp.setTransformationEstimation(pcl::make_shared<kdereg_bench::TransformationEstimationOracle<Point>>(
        t.source_inlier, t.target_inlier));
  } else {
    const Estimation::Ptr e = makeEstimator(two_phase ? robustSpecOf(estimator) : estimator);
    kde = std::dynamic_pointer_cast<StudyKDE>(e);
    if (kde && counts) kde->setMasks(t.source_inlier, t.target_inlier);
    if (kde && trace) kde->setTrace(trace, trace_prefix, t.guess, t.truth, t.diagonal);
    icp.setTransformationEstimation(e);
  }
  configureIcp<Point>(icp, budget, t.diagonal, rejectors, o);
  icp.setInputSource(t.source);
  icp.setInputTarget(t.target);
  Cloud aligned;
  icp.align(aligned, t.guess.matrix().cast<float>());
  if (kde && counts) {
    const std::array<long, 4> c = kde->counts();
    for (std::size_t k = 0; k < 4; ++k) (*counts)[k] += c[k];
  }
  return judge(t, icp.getFinalTransformation(),
               two_phase ? kde_icp.getFinalNumIterations() : plain_icp.iterations());
}

}  // namespace study
}  // namespace kdereg_bench

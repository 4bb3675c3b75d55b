// SPDX-License-Identifier: BSD-3-Clause
#include "estimator_options.h"

#include <cmath>
#include <set>
#include <sstream>

#include "kdereg/errors.h"
#include "output_file.h"

namespace kdereg::apps {
namespace {

const char* ruleName(BandwidthRule rule) {
  return rule == BandwidthRule::RobustScottIsotropic ? "isotropic" : "per-axis";
}

const char* evaluatorName(DensityEvaluator e) {
  switch (e) {
    case DensityEvaluator::Exact: return "exact";
    case DensityEvaluator::Binned: return "binned";
    case DensityEvaluator::Auto: break;
  }
  return "auto";
}

const char* onOff(bool v) { return v ? "on" : "off"; }

std::string number(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

EstimatorOptions::EstimatorOptions(const kdereg::Params& defaults)
    : params_(defaults),
      rule_name_(ruleName(defaults.density.rule)),
      leave_one_out_(defaults.density.leave_one_out),
      consensus_(defaults.consensus.enabled),
      acceptance_(defaults.acceptance.enabled),
      adaptive_loss_(defaults.acceptance.adaptive_loss),
      evaluator_name_(evaluatorName(defaults.density.evaluator)) {}

void EstimatorOptions::declare(po::options_description& desc) {
  desc.add_options()
      ("estimator", po::value<std::string>(&kind_name_)->default_value(kind_name_),
       "rigid estimator: kde (kernel-density weighted, robust to outlier pairs) or svd (plain "
       "least squares, PCL's TransformationEstimationSVD)")
      ("kde-iterations", po::value<int>(&params_.max_iterations)->default_value(params_.max_iterations),
       "KDE reweighting rounds per estimate (0 = least squares)")
      ("bandwidth", po::value<double>(&params_.density.bandwidth)
           ->default_value(params_.density.bandwidth, number(params_.density.bandwidth)),
       "fixed KDE kernel bandwidth in the clouds' units; 0 = chosen from the residuals")
      ("bandwidth-rule", po::value<std::string>(&rule_name_)->default_value(rule_name_),
       "automatic bandwidth rule: isotropic (robust Scott, rotation invariant) or per-axis")
      ("leave-one-out", po::value<bool>(&leave_one_out_)
           ->default_value(leave_one_out_, leave_one_out_ ? "on" : "off"),
       "leave each residual's own kernel out of its density (on|off)")
      ("bandwidth-scale", po::value<double>(&params_.density.bandwidth_scale)
           ->default_value(params_.density.bandwidth_scale, number(params_.density.bandwidth_scale)),
       "factor on the automatic bandwidth (> 0; larger = weights closer to least squares)")
      ("density-evaluator", po::value<std::string>(&evaluator_name_)->default_value(evaluator_name_),
       "kernel density evaluation: auto (exact below 2000 pairs, binned above), exact or binned")
      ("weight-cap", po::value<double>(&params_.weight_cap)
           ->default_value(params_.weight_cap, number(params_.weight_cap)),
       "weight capping c: w = min(1, f / (c * median f)); 0 = off")
      ("consensus", po::value<bool>(&consensus_)->default_value(consensus_, onOff(consensus_)),
       "high-breakdown density-consensus start before the rounds (on|off)")
      ("acceptance", po::value<bool>(&acceptance_)->default_value(acceptance_, onOff(acceptance_)),
       "least-squares refit on the pairs the chi-square rule accepts, after the rounds (on|off); "
       "off is better for partial overlap without correspondence rejectors (docs/ICP.md)")
      ("acceptance-threshold", po::value<double>(&params_.acceptance.threshold)
           ->default_value(params_.acceptance.threshold, number(params_.acceptance.threshold)),
       "acceptance radius in residual standard deviations (Mahalanobis; > 0)")
      ("adaptive-loss", po::value<bool>(&adaptive_loss_)
           ->default_value(adaptive_loss_, onOff(adaptive_loss_)),
       "fit the accepted pairs by the loss of smallest estimated variance: least squares, Huber or "
       "Tukey (on|off; off = least squares)");
}

void EstimatorOptions::finish() {
  if (kind_name_ == "kde") {
    kind_ = EstimatorKind::Kde;
  } else if (kind_name_ == "svd") {
    kind_ = EstimatorKind::Svd;
  } else {
    throw UsageError("--estimator must be kde or svd, not '" + kind_name_ + "'");
  }
  if (rule_name_ == "isotropic") {
    params_.density.rule = BandwidthRule::RobustScottIsotropic;
  } else if (rule_name_ == "per-axis") {
    params_.density.rule = BandwidthRule::RobustScottPerAxis;
  } else {
    throw UsageError("--bandwidth-rule must be isotropic or per-axis, not '" + rule_name_ + "'");
  }
  params_.density.leave_one_out = leave_one_out_;
  params_.consensus.enabled = consensus_;
  params_.acceptance.enabled = acceptance_;
  params_.acceptance.adaptive_loss = adaptive_loss_;
  if (evaluator_name_ == "auto") {
    params_.density.evaluator = DensityEvaluator::Auto;
  } else if (evaluator_name_ == "exact") {
    params_.density.evaluator = DensityEvaluator::Exact;
  } else if (evaluator_name_ == "binned") {
    params_.density.evaluator = DensityEvaluator::Binned;
  } else {
    throw UsageError("--density-evaluator must be auto, exact or binned, not '" + evaluator_name_ +
                     "'");
  }
  if (!(params_.density.bandwidth_scale > 0.0) || !std::isfinite(params_.density.bandwidth_scale)) {
    throw UsageError("--bandwidth-scale must be > 0, not " + number(params_.density.bandwidth_scale));
  }
  if (!(params_.weight_cap >= 0.0) || !std::isfinite(params_.weight_cap)) {
    throw UsageError("--weight-cap must be >= 0, not " + number(params_.weight_cap));
  }
  if (!(params_.acceptance.threshold > 0.0) || !std::isfinite(params_.acceptance.threshold)) {
    throw UsageError("--acceptance-threshold must be > 0, not " +
                     number(params_.acceptance.threshold));
  }
  if (params_.max_iterations < 0) {
    throw UsageError("--kde-iterations must be >= 0, not " + std::to_string(params_.max_iterations));
  }
  if (!(params_.density.bandwidth >= 0.0) || !std::isfinite(params_.density.bandwidth)) {
    throw UsageError("--bandwidth must be >= 0, not " + number(params_.density.bandwidth));
  }
}

nlohmann::json EstimatorOptions::json() const {
  nlohmann::json j = {{"name", name()}};
  if (kind_ == EstimatorKind::Kde) {
    j["kde_iterations"] = params_.max_iterations;
    j["bandwidth"] = params_.density.bandwidth;
    j["bandwidth_rule"] = ruleName(params_.density.rule);
    j["leave_one_out"] = params_.density.leave_one_out;
    j["bandwidth_scale"] = params_.density.bandwidth_scale;
    j["density_evaluator"] = evaluatorName(params_.density.evaluator);
    j["weight_cap"] = params_.weight_cap;
    j["consensus"] = params_.consensus.enabled;
    j["acceptance"] = params_.acceptance.enabled;
    j["acceptance_threshold"] = params_.acceptance.threshold;
    j["adaptive_loss"] = params_.acceptance.adaptive_loss;
  }
  return j;
}

void OutputOptions::declare(po::options_description& desc) {
  desc.add_options()
      ("output,o", po::value<std::string>(&output),
       "write the source moved into the target frame (same fields as the input, binary .pcd)")
      ("matrix", po::value<std::string>(&matrix), "write the final 4x4 (4 lines of 4 numbers)")
      ("json", po::value<std::string>(&json), "write the JSON report")
      ("weights-pcd", po::value<std::string>(&weights_pcd),
       "write the aligned source points with each one's final weight as intensity (binary .pcd)")
      ("verbose,v", po::bool_switch(&verbose), "progress and timings on stderr");
}

void OutputOptions::checkWritable() const {
  std::set<std::string> seen;
  for (const std::string* path : {&output, &matrix, &json, &weights_pcd}) {
    if (path->empty()) continue;
    if (!seen.insert(*path).second) {
      throw InvalidInput(*path + ": named by two output options");
    }
    apps::checkWritable(*path);
  }
}

bool RegistrationCommandLine::parse(int argc, char** argv, const std::string& usage,
                                    const po::options_description& tool) {
  po::options_description est_opts("Estimator");
  estimator.declare(est_opts);
  po::options_description out_opts("Output");
  output.declare(out_opts);
  po::options_description visible;
  visible.add(tool).add(est_opts).add(out_opts);
  po::options_description hidden;
  hidden.add_options()("source", po::value<std::string>(&source)->required(), "")(
      "target", po::value<std::string>(&target)->required(), "");
  po::positional_options_description positional;
  positional.add("source", 1).add("target", 1);
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, usage, visible, hidden, positional, vm)) return false;
  estimator.finish();
  output.checkWritable();
  return true;
}

}  // namespace kdereg::apps

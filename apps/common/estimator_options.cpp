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

namespace {

struct PresetEntry {
  Preset preset;
  const char* name;
  const char* method;  // kdereg_handeye's --method name, or nullptr
};

constexpr PresetEntry kPresets[] = {
    {Preset::Default, "default", "kde"},
    {Preset::Paper, "paper", "paper"},
    {Preset::LeastSquares, "least-squares", "lse"},
    {Preset::HighBreakdown, "high-breakdown", nullptr},
    {Preset::Icp, "icp", nullptr},
};

const PresetEntry& entry(Preset preset) {
  for (const PresetEntry& e : kPresets) {
    if (e.preset == preset) return e;
  }
  return kPresets[0];
}

}  // namespace

const char* presetName(Preset preset) { return entry(preset).name; }

Preset parsePreset(const std::string& name) {
  for (const PresetEntry& e : kPresets) {
    if (name == e.name) return e.preset;
  }
  throw UsageError("--preset must be default, paper, least-squares, high-breakdown or icp, not '" +
                   name + "'");
}

kdereg::Params presetParams(Preset preset) { return kdereg::Params::preset(presetName(preset)); }

std::string presetHelp(Preset tool_default) {
  return std::string("kdereg::Params preset the estimator options start from (this tool's "
                     "default: ") + presetName(tool_default) +
         "): default (Params{}: consensus start, density rounds, acceptance refit; up to 80% "
         "outliers), high-breakdown (all 10000 consensus samples; up to 90% outliers, slower), "
         "paper (the paper's exact variant), least-squares (plain SVD least squares), icp "
         "(Params::icp(), for the estimator inside ICP). Options given explicitly override the "
         "preset's values; docs/TOOLS.md";
}

Preset resolveMethodAndPreset(const std::string& method, bool method_given,
                              const std::string& preset, bool preset_given) {
  if (method != "lse" && method != "kde" && method != "paper") {
    throw UsageError("--method must be lse, kde or paper, not '" + method + "'");
  }
  const Preset from_method = presetOfMethod(method);
  if (!preset_given) return from_method;
  const Preset chosen = parsePreset(preset);
  if (method_given && chosen != from_method) {
    throw UsageError("--method " + method + " is the preset " + presetName(from_method) +
                     ", which contradicts --preset " + preset + "; give one of them");
  }
  return chosen;
}

const char* methodName(Preset preset) {
  const PresetEntry& e = entry(preset);
  return e.method != nullptr ? e.method : e.name;
}

Preset presetOfMethod(const std::string& method) {
  for (const PresetEntry& e : kPresets) {
    if (method == methodName(e.preset)) return e.preset;
  }
  throw UsageError("unknown method '" + method + "'");
}

EstimatorOptions::EstimatorOptions(Preset tool_default)
    : tool_default_(tool_default),
      preset_(tool_default),
      given_(presetParams(tool_default)),
      params_(given_),
      preset_name_(presetName(tool_default)),
      rule_name_(ruleName(given_.density.rule)),
      leave_one_out_(given_.density.leave_one_out),
      consensus_(given_.consensus.enabled),
      acceptance_(given_.acceptance.enabled),
      adaptive_loss_(given_.acceptance.adaptive_loss),
      evaluator_name_(evaluatorName(given_.density.evaluator)) {}

void EstimatorOptions::declare(po::options_description& desc) {
  kdereg::Params& g = given_;
  desc.add_options()
      ("estimator", po::value<std::string>(&kind_name_)->default_value(kind_name_),
       "rigid estimator: kde (kernel-density weighted, robust to outlier pairs) or svd (plain "
       "least squares, PCL's TransformationEstimationSVD)")
      ("preset", po::value<std::string>(&preset_name_)->default_value(preset_name_),
       presetHelp(tool_default_).c_str())
      ("kde-iterations", po::value<int>(&g.max_iterations)->default_value(g.max_iterations),
       "KDE reweighting rounds per estimate (0 = least squares)")
      ("bandwidth", po::value<double>(&g.density.bandwidth)
           ->default_value(g.density.bandwidth, number(g.density.bandwidth)),
       "fixed KDE kernel bandwidth in the clouds' units; 0 = chosen from the residuals")
      ("bandwidth-rule", po::value<std::string>(&rule_name_)->default_value(rule_name_),
       "automatic bandwidth rule: isotropic (robust Scott, rotation invariant) or per-axis")
      ("leave-one-out", po::value<bool>(&leave_one_out_)
           ->default_value(leave_one_out_, onOff(leave_one_out_)),
       "leave each residual's own kernel out of its density (on|off)")
      ("bandwidth-scale", po::value<double>(&g.density.bandwidth_scale)
           ->default_value(g.density.bandwidth_scale, number(g.density.bandwidth_scale)),
       "factor on the automatic bandwidth (> 0; larger = weights closer to least squares)")
      ("density-evaluator", po::value<std::string>(&evaluator_name_)->default_value(evaluator_name_),
       "kernel density evaluation: auto (exact below 2000 pairs, binned above), exact or binned")
      ("weight-cap", po::value<double>(&g.weight_cap)
           ->default_value(g.weight_cap, number(g.weight_cap)),
       "weight capping c: w = min(1, f / (c * median f)); 0 = off")
      ("consensus", po::value<bool>(&consensus_)->default_value(consensus_, onOff(consensus_)),
       "high-breakdown density-consensus start before the rounds (on|off)")
      ("acceptance", po::value<bool>(&acceptance_)->default_value(acceptance_, onOff(acceptance_)),
       "least-squares refit on the pairs the chi-square rule accepts, after the rounds (on|off); "
       "off is better for partial overlap without correspondence rejectors (docs/ICP.md)")
      ("acceptance-threshold", po::value<double>(&g.acceptance.threshold)
           ->default_value(g.acceptance.threshold, number(g.acceptance.threshold)),
       "acceptance radius in residual standard deviations (Mahalanobis; > 0)")
      ("adaptive-loss", po::value<bool>(&adaptive_loss_)
           ->default_value(adaptive_loss_, onOff(adaptive_loss_)),
       "fit the accepted pairs by the loss of smallest estimated variance: least squares, Huber or "
       "Tukey (on|off; off = least squares)");
}

void EstimatorOptions::finish(const po::variables_map& vm) {
  if (kind_name_ == "kde") {
    kind_ = EstimatorKind::Kde;
  } else if (kind_name_ == "svd") {
    kind_ = EstimatorKind::Svd;
  } else {
    throw UsageError("--estimator must be kde or svd, not '" + kind_name_ + "'");
  }
  const auto given = [&vm](const char* name) {
    return vm.count(name) != 0 && !vm[name].defaulted();
  };
  kind_given_ = given("estimator");
  settings_given_ = false;
  for (const char* name : {"preset", "kde-iterations", "bandwidth", "bandwidth-rule",
                           "leave-one-out", "bandwidth-scale", "density-evaluator", "weight-cap",
                           "consensus", "acceptance", "acceptance-threshold", "adaptive-loss"}) {
    settings_given_ = settings_given_ || given(name);
  }
  preset_ = parsePreset(preset_name_);
  const bool used_elsewhere = settings_used_elsewhere && settings_used_elsewhere();
  if (kind_ == EstimatorKind::Svd && given("preset") && !used_elsewhere) {
    throw UsageError("--preset " + preset_name_ + " selects settings of --estimator kde; "
                     "--estimator svd has none (for least squares inside kdereg use --preset "
                     "least-squares without --estimator svd)");
  }
  params_ = presetParams(preset_);
  if (given("kde-iterations")) params_.max_iterations = given_.max_iterations;
  if (given("bandwidth")) params_.density.bandwidth = given_.density.bandwidth;
  if (given("bandwidth-scale")) params_.density.bandwidth_scale = given_.density.bandwidth_scale;
  if (given("weight-cap")) params_.weight_cap = given_.weight_cap;
  if (given("acceptance-threshold")) params_.acceptance.threshold = given_.acceptance.threshold;
  if (given("leave-one-out")) params_.density.leave_one_out = leave_one_out_;
  if (given("consensus")) params_.consensus.enabled = consensus_;
  if (given("acceptance")) params_.acceptance.enabled = acceptance_;
  if (given("adaptive-loss")) params_.acceptance.adaptive_loss = adaptive_loss_;
  if (rule_name_ != "isotropic" && rule_name_ != "per-axis") {
    throw UsageError("--bandwidth-rule must be isotropic or per-axis, not '" + rule_name_ + "'");
  }
  if (given("bandwidth-rule")) {
    params_.density.rule = rule_name_ == "isotropic" ? BandwidthRule::RobustScottIsotropic
                                                     : BandwidthRule::RobustScottPerAxis;
  }
  DensityEvaluator evaluator = DensityEvaluator::Auto;
  if (evaluator_name_ == "exact") {
    evaluator = DensityEvaluator::Exact;
  } else if (evaluator_name_ == "binned") {
    evaluator = DensityEvaluator::Binned;
  } else if (evaluator_name_ != "auto") {
    throw UsageError("--density-evaluator must be auto, exact or binned, not '" + evaluator_name_ +
                     "'");
  }
  if (given("density-evaluator")) params_.density.evaluator = evaluator;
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
  if (kind_ == EstimatorKind::Kde) j.update(settingsJson());
  return j;
}

nlohmann::json EstimatorOptions::settingsJson() const {
  nlohmann::json j;
  j["preset"] = presetName(preset_);
  j["kde_iterations"] = params_.max_iterations;
  j["bandwidth"] = params_.density.bandwidth;
  j["bandwidth_rule"] = ruleName(params_.density.rule);
  j["leave_one_out"] = params_.density.leave_one_out;
  j["bandwidth_scale"] = params_.density.bandwidth_scale;
  j["density_evaluator"] = evaluatorName(params_.density.evaluator);
  j["weight_cap"] = params_.weight_cap;
  j["sampled_rounds"] = params_.sampled_rounds;
  j["consensus"] = params_.consensus.enabled;
  j["consensus_min_samples"] = params_.consensus.min_samples;
  j["acceptance"] = params_.acceptance.enabled;
  j["acceptance_threshold"] = params_.acceptance.threshold;
  j["adaptive_loss"] = params_.acceptance.adaptive_loss;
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
                                    const po::options_description& tool,
                                    po::variables_map* vm_out) {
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
  estimator.finish(vm);
  output.checkWritable();
  if (vm_out != nullptr) *vm_out = vm;
  return true;
}

}  // namespace kdereg::apps

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The estimator and output options that kdereg_icp and kdereg_estimate share, with one place that
// declares them for --help, validates them and describes them in the JSON output.

#include <functional>
#include <nlohmann/json.hpp>
#include <string>

#include "cli.h"
#include "kdereg/estimator.h"

namespace kdereg::apps {

/// The kdereg::Params presets, selectable by name on every tool's command line (--preset).
enum class Preset {
  Default,        ///< Params{}: consensus start, density rounds, acceptance refit
  Paper,          ///< Params::paper(): the seed paper's exact variant
  LeastSquares,   ///< Params::leastSquares(): plain least squares
  HighBreakdown,  ///< Params::highBreakdown(): the default with all 10000 consensus samples
  Icp,            ///< Params::icp(): the PCL plugin's default, for the estimator inside ICP
};

/// "default", "paper", "least-squares", "high-breakdown" or "icp".
const char* presetName(Preset preset);
/// The preset of a --preset value. \throws UsageError naming the accepted values
Preset parsePreset(const std::string& name);
/// The kdereg::Params of `preset`.
kdereg::Params presetParams(Preset preset);
/// The --preset help text, with `tool_default` as the tool's default.
std::string presetHelp(Preset tool_default);

/// kdereg_handeye's --method (lse | kde | paper) and --preset as one choice: lse, kde and paper
/// are the presets least-squares, default and paper. Either alone selects; given together they
/// must name the same preset.
/// \param[in] method_given, preset_given whether each was on the command line
/// \throws UsageError on an unknown name or two options that contradict each other
Preset resolveMethodAndPreset(const std::string& method, bool method_given,
                              const std::string& preset, bool preset_given);
/// The --method name of `preset` (lse, kde, paper), or the preset's name if no method has it.
const char* methodName(Preset preset);
/// The preset of a methodName() value. \throws UsageError for an unknown name
Preset presetOfMethod(const std::string& method);

/// Which rigid estimator runs.
enum class EstimatorKind {
  Kde,  ///< kernel-density weighted (TransformationEstimationKDE / kdereg::estimate)
  Svd,  ///< plain least squares (PCL's TransformationEstimationSVD / kdereg::Params::leastSquares())
};

/// --estimator, --preset, --kde-iterations, --bandwidth, --bandwidth-rule, --leave-one-out,
/// --bandwidth-scale, --density-evaluator, --weight-cap, --consensus, --acceptance,
/// --acceptance-threshold, --adaptive-loss. The KDE settings start from the preset; each KDE
/// option given on the command line overrides its field. --preset with --estimator svd is a usage
/// error (svd has no KDE settings).
class EstimatorOptions {
 public:
  /// \param[in] tool_default the preset a tool starts from; its values are the defaults in --help
  explicit EstimatorOptions(Preset tool_default);

  /// Declares the options in `desc`.
  void declare(po::options_description& desc);
  /// Converts and validates the parsed values; throws UsageError.
  void finish(const po::variables_map& vm);

  /// Set by a tool in which another part also takes the KDE settings (kdereg_icp's --reject kde)
  /// before parsing; when it returns true, finish() allows --preset with --estimator svd.
  std::function<bool()> settings_used_elsewhere;

  EstimatorKind kind() const { return kind_; }
  /// Whether --estimator was on the command line (after finish()).
  bool kindGiven() const { return kind_given_; }
  /// Whether any KDE setting (--preset, --kde-iterations, ...) was on the command line.
  bool settingsGiven() const { return settings_given_; }
  const char* name() const { return kind_ == EstimatorKind::Kde ? "kde" : "svd"; }
  /// The KDE options after finish() (meaningless for Svd).
  const kdereg::Params& params() const { return params_; }
  /// {"name": ..., and for kde the preset and the KDE settings}.
  nlohmann::json json() const;
  /// The preset and the KDE settings alone (what a KDE rejector uses).
  nlohmann::json settingsJson() const;

 private:
  Preset tool_default_;
  Preset preset_;
  kdereg::Params given_;   // the values parsed from the command line (the defaults if not given)
  kdereg::Params params_;  // the preset with the given values applied
  std::string preset_name_;
  EstimatorKind kind_ = EstimatorKind::Kde;
  bool kind_given_ = false;
  bool settings_given_ = false;
  std::string kind_name_ = "kde";
  std::string rule_name_;
  bool leave_one_out_ = true;
  bool consensus_ = true;
  bool acceptance_ = true;
  bool adaptive_loss_ = true;
  std::string evaluator_name_;
};

/// --output, --matrix, --json, --weights-pcd, --verbose.
struct OutputOptions {
  std::string output;       ///< source cloud moved into the target frame, same fields, binary
  std::string matrix;       ///< the 4×4 as text
  std::string json;         ///< the JSON report
  std::string weights_pcd;  ///< per source point weight as intensity
  bool verbose = false;

  /// Declares the options in `desc`.
  void declare(po::options_description& desc);
  /// Fails up front (kdereg::InvalidInput) if a requested output cannot be created, or two outputs
  /// name the same file, so no time is spent on a result that cannot be saved.
  void checkWritable() const;
};

/// The command line both registration tools share: `TOOL SOURCE.pcd TARGET.pcd [options]` with
/// the tool's own options, the estimator options and the output options.
struct RegistrationCommandLine {
  explicit RegistrationCommandLine(Preset tool_default) : estimator(tool_default) {}

  /// Parses, validates the estimator options and checks the outputs can be written. Returns false
  /// after printing --help. Throws UsageError or kdereg::InvalidInput.
  /// `vm`, if given, receives the parsed values (the tool's own options' "given or defaulted").
  bool parse(int argc, char** argv, const std::string& usage, const po::options_description& tool,
             po::variables_map* vm = nullptr);

  std::string source, target;
  EstimatorOptions estimator;
  OutputOptions output;
};

}  // namespace kdereg::apps

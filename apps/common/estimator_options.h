// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The estimator and output options that kdereg_icp and kdereg_estimate share, with one place that
// declares them for --help, validates them and describes them in the JSON output.

#include <nlohmann/json.hpp>
#include <string>

#include "cli.h"
#include "kdereg/estimator.h"

namespace kdereg::apps {

/// Which rigid estimator runs.
enum class EstimatorKind {
  Kde,  ///< kernel-density weighted (TransformationEstimationKDE / kdereg::estimate)
  Svd,  ///< plain least squares (PCL's TransformationEstimationSVD / kdereg::Params::leastSquares())
};

/// --estimator, --kde-iterations, --bandwidth, --bandwidth-rule, --leave-one-out,
/// --bandwidth-scale, --density-evaluator, --weight-cap, --consensus, --acceptance,
/// --acceptance-threshold, --adaptive-loss.
class EstimatorOptions {
 public:
  /// \param[in] defaults the KDE options a tool starts from; shown as the defaults in --help
  explicit EstimatorOptions(const kdereg::Params& defaults);

  /// Declares the options in `desc`.
  void declare(po::options_description& desc);
  /// Converts and validates the parsed values; throws UsageError.
  void finish();

  EstimatorKind kind() const { return kind_; }
  const char* name() const { return kind_ == EstimatorKind::Kde ? "kde" : "svd"; }
  /// The KDE options after finish() (meaningless for Svd).
  const kdereg::Params& params() const { return params_; }
  /// {"name": ..., and the KDE settings for kde}.
  nlohmann::json json() const;

 private:
  kdereg::Params params_;
  EstimatorKind kind_ = EstimatorKind::Kde;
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
  explicit RegistrationCommandLine(const kdereg::Params& kde_defaults) : estimator(kde_defaults) {}

  /// Parses, validates the estimator options and checks the outputs can be written. Returns false
  /// after printing --help. Throws UsageError or kdereg::InvalidInput.
  bool parse(int argc, char** argv, const std::string& usage, const po::options_description& tool);

  std::string source, target;
  EstimatorOptions estimator;
  OutputOptions output;
};

}  // namespace kdereg::apps

// SPDX-License-Identifier: BSD-3-Clause
// kdereg_estimate: one rigid transform from known point correspondences between two .pcd files,
// by the kernel-density estimator or plain least squares. See docs/TOOLS.md.
#include <pcl/console/print.h>

#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "cli.h"
#include "cloud_io.h"
#include "estimator_options.h"
#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "kdereg/table_reader.h"
#include "output_file.h"

namespace {

using namespace kdereg::apps;

constexpr const char* kTool = "kdereg_estimate";
constexpr const char* kUsage =
    "Usage: kdereg_estimate SOURCE.pcd TARGET.pcd [--correspondences FILE] [options]\n"
    "Estimates the rigid T_target_source (maps source points into the target frame) from known\n"
    "pairs and prints it as the last four lines of stdout. Without --correspondences point i of\n"
    "SOURCE is paired with point i of TARGET; FILE has one pair 'src_index tgt_index' per line\n"
    "(0-based indices into the files' points; '#' comments, one header line allowed).\n"
    "Pairs with a NaN or infinite coordinate are skipped.";

struct Pairs {
  std::vector<std::size_t> src, tgt;
};

Pairs pairsFromFile(const std::string& path, const LoadedCloud& source, const LoadedCloud& target) {
  kdereg::TableOptions options;
  options.columns = 2;
  options.require_finite = true;
  const kdereg::Table table = kdereg::readTableFile(path, options);
  Pairs pairs;
  for (std::size_t r = 0; r < table.rows.size(); ++r) {
    const std::string where = path + ":" + std::to_string(table.lines[r]) + ": ";
    std::size_t idx[2];
    for (int k = 0; k < 2; ++k) {
      const double v = table.rows[r][static_cast<std::size_t>(k)];
      const LoadedCloud& cloud = k == 0 ? source : target;
      const char* role = k == 0 ? "source" : "target";
      if (v != std::floor(v) || v < 0.0) {
        std::ostringstream msg;
        msg << where << role << " index " << v << " is not a non-negative integer";
        throw kdereg::InvalidInput(msg.str());
      }
      if (v >= static_cast<double>(cloud.size())) {
        std::ostringstream msg;
        msg << where << role << " index " << static_cast<long long>(v) << " is outside "
            << cloud.path << " (" << cloud.size() << " points, indices 0.." << cloud.size() - 1
            << ")";
        throw kdereg::InvalidInput(msg.str());
      }
      idx[k] = static_cast<std::size_t>(v);
    }
    pairs.src.push_back(idx[0]);
    pairs.tgt.push_back(idx[1]);
  }
  if (pairs.src.empty()) throw kdereg::InvalidInput(path + ": no correspondences");
  return pairs;
}

int run(int argc, char** argv) {
  RegistrationCommandLine cl{Preset::Default};
  std::string correspondences_path;

  po::options_description in_opts("Input");
  in_opts.add_options()
      ("help,h", "show this help")
      ("correspondences,c", po::value<std::string>(&correspondences_path),
       "pair file 'src_index tgt_index' per line; default: pair the clouds by index");
  if (!cl.parse(argc, argv, kUsage, in_opts)) return 0;
  const EstimatorOptions& est = cl.estimator;
  const OutputOptions& out = cl.output;
  pcl::console::setVerbosityLevel(out.verbose ? pcl::console::L_WARN : pcl::console::L_ALWAYS);
  const Progress say(kTool, out.verbose);

  Stopwatch total, step;
  const LoadedCloud source = loadCloud(cl.source);
  const LoadedCloud target = loadCloud(cl.target);
  Pairs pairs;
  if (correspondences_path.empty()) {
    if (source.size() != target.size()) {
      std::ostringstream msg;
      msg << source.path << " has " << source.size() << " points and " << target.path << " "
          << target.size() << "; without --correspondences the clouds are paired by index and "
          << "must have equal sizes";
      throw kdereg::InvalidInput(msg.str());
    }
    for (std::size_t i = 0; i < source.size(); ++i) {
      pairs.src.push_back(i);
      pairs.tgt.push_back(i);
    }
  } else {
    pairs = pairsFromFile(correspondences_path, source, target);
  }
  const std::size_t n = pairs.src.size();
  kdereg::Points s(3, static_cast<Eigen::Index>(n)), d(3, static_cast<Eigen::Index>(n));
  std::size_t usable = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const auto k = static_cast<Eigen::Index>(i);
    s.col(k) = source.points.col(static_cast<Eigen::Index>(pairs.src[i]));
    d.col(k) = target.points.col(static_cast<Eigen::Index>(pairs.tgt[i]));
    if (s.col(k).allFinite() && d.col(k).allFinite()) ++usable;
  }
  if (usable < 3) {
    std::ostringstream msg;
    msg << "only " << usable << " usable pairs (" << n << " given, " << n - usable
        << " with a NaN or infinite point); at least 3 are needed";
    throw kdereg::InvalidInput(msg.str());
  }
  if (usable < n) {
    std::cerr << kTool << ": skipped " << n - usable << " of " << n
              << " pairs with a NaN or infinite point\n";
  }
  say("loaded %zu + %zu points and %zu pairs in %.1f ms", source.size(), target.size(), n,
      step.ms());

  step.reset();
  const kdereg::Params params =
      est.kind() == EstimatorKind::Kde ? est.params() : kdereg::Params::leastSquares();
  const kdereg::Result result = kdereg::estimate(s, d, params);
  const double estimate_ms = step.ms();
  for (std::size_t r = 0; r < result.bandwidths.size(); ++r) {
    const Eigen::Vector3d& h = result.bandwidths[r];
    say("round %zu: bandwidth (%.4g, %.4g, %.4g)", r + 1, h.x(), h.y(), h.z());
  }
  say("estimate in %.1f ms: %s, rms %.6g, weighted rms %.6g", estimate_ms,
      kdereg::toString(result.termination), result.rms, result.weighted_rms);

  step.reset();
  const Eigen::Isometry3d& T = result.T_target_source;
  const std::string matrix_text = formatMatrix(T.matrix());
  if (!out.output.empty()) saveTransformedCloud(out.output, source, T);
  if (!out.weights_pcd.empty()) {
    // Each finite source point with the largest weight of its pairs (0 if it is in none).
    std::vector<std::size_t> file_index;
    const auto points = finitePoints(source, &file_index);
    std::vector<float> by_file(source.size(), 0.0f);
    for (std::size_t i = 0; i < n; ++i) {
      float& w = by_file[pairs.src[i]];
      w = std::max(w, static_cast<float>(result.weights(static_cast<Eigen::Index>(i))));
    }
    std::vector<float> weights(points->size());
    for (std::size_t k = 0; k < weights.size(); ++k) weights[k] = by_file[file_index[k]];
    saveIntensityCloud(out.weights_pcd, *points, T, weights);
  }
  if (!out.matrix.empty()) writeFileAtomically(out.matrix, matrix_text);
  if (!out.json.empty()) {
    nlohmann::json doc;
    stampReport(doc, kTool);
    doc["transform"] = matrixJson(T.matrix());
    doc["converged"] = result.converged;
    doc["termination"] = kdereg::toString(result.termination);
    doc["iterations"] = result.iterations;
    doc["accepted_pairs"] = result.accepted_count;
    doc["final_loss"] = kdereg::toString(result.final_loss);
    doc["final_loss_constant"] = result.final_loss_k;
    doc["fitness"] = result.rms * result.rms;
    doc["rms"] = result.rms;
    doc["weighted_rms"] = result.weighted_rms;
    doc["estimator"] = est.json();
    doc["source"] = cloudJson(source);
    doc["target"] = cloudJson(target);
    doc["correspondences"] = correspondences_path.empty() ? nlohmann::json("by index")
                                                          : nlohmann::json(correspondences_path);
    doc["pairs_given"] = n;
    doc["pairs_used"] = result.used_pairs;
    doc["pairs_skipped_nonfinite"] = result.skipped_nonfinite;
    nlohmann::json rounds = nlohmann::json::array();
    for (const Eigen::Vector3d& h : result.bandwidths) rounds.push_back(vectorJson(h));
    doc["bandwidths"] = rounds;
    nlohmann::json per_pair = nlohmann::json::array();
    for (std::size_t i = 0; i < n; ++i) {
      const auto k = static_cast<Eigen::Index>(i);
      const double r = result.residuals(k);
      per_pair.push_back({{"source_index", pairs.src[i]},
                          {"target_index", pairs.tgt[i]},
                          {"residual", std::isfinite(r) ? nlohmann::json(r) : nlohmann::json()},
                          {"weight", result.weights(k)}});
    }
    doc["pairs"] = per_pair;
    doc["time_ms"] = {{"estimate", estimate_ms}, {"total", total.ms()}};
    writeJsonFile(out.json, doc);
  }
  say("outputs written in %.1f ms; total %.1f ms", step.ms(), total.ms());
  std::cerr << kTool << ": " << est.name() << ": " << result.used_pairs << " pairs, "
            << result.iterations << " reweighting rounds (" << kdereg::toString(result.termination)
            << "), rms " << result.rms << "\n";
  std::cout << matrix_text << std::flush;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return runTool(kTool, [&] { return run(argc, argv); });
}

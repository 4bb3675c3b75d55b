// SPDX-License-Identifier: BSD-3-Clause
// kdereg_icp: pcl::IterativeClosestPoint between two .pcd files with the kernel-density estimator
// (TransformationEstimationKDE) or PCL's SVD estimator inside, or point-to-plane ICP with the
// point-to-plane KDE estimator (TransformationEstimationPointToPlaneKDE) or PCL's linear
// least-squares estimators; optionally with the KDE correspondence rejector. See
// docs/TOOLS.md.
#include <pcl/common/io.h>
#include <pcl/console/print.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <string>
#include <vector>

#include "cli.h"
#include "cloud_io.h"
#include "estimator_options.h"
#include "kdereg/errors.h"
#include "kdereg_icp_align.h"
#include "kdereg_icp_clouds.h"
#include "output_file.h"

namespace {

using namespace kdereg::apps;

constexpr const char* kTool = "kdereg_icp";
constexpr const char* kUsage =
    "Usage: kdereg_icp SOURCE.pcd TARGET.pcd [options]\n"
    "Aligns SOURCE to TARGET with pcl::IterativeClosestPoint and prints the 4x4 T_target_source\n"
    "(maps source points into the target frame) as the last four lines of stdout.\n"
    "Any .pcd point type with x y z fields is accepted; non-finite points are dropped.\n"
    "--metric point-to-plane runs the KDE point-to-plane estimator (--estimator kde, the\n"
    "default) or PCL's TransformationEstimationPointToPlaneLLS (--estimator svd); --metric\n"
    "symmetric runs PCL's symmetric LLS (--reject kde works with every metric).";

const char* const kSymmetricNote = "a KDE symmetric estimator is not available";

// The option combinations --metric, --normals*, --estimator, --two-phase and the KDE settings
// allow. \throws UsageError
void checkCombinations(const IcpSettings& s, const NormalOptions& normals,
                       const po::variables_map& vm, const EstimatorOptions& est,
                       bool kde_rejector) {
  const auto given = [&vm](const char* name) {
    return vm.count(name) != 0 && !vm[name].defaulted();
  };
  const bool planes = s.metric != Metric::PointToPoint;
  const std::string metric = std::string("--metric ") + metricName(s.metric);
  for (const char* name : {"normals", "normals-k", "normals-radius"}) {
    if (!planes && given(name)) {
      throw UsageError(std::string("--") + name + " applies to --metric point-to-plane and "
                       "symmetric (point-to-point ICP uses no normals)");
    }
  }
  if (given("normals-k") && given("normals-radius")) {
    throw UsageError("give --normals-k or --normals-radius, not both");
  }
  if (normals.mode != "auto" && normals.mode != "file" && normals.mode != "estimate") {
    throw UsageError("--normals must be auto, file or estimate, not '" + normals.mode + "'");
  }
  if (normals.k < 3) throw UsageError("--normals-k must be >= 3 (a plane needs 3 points)");
  if (!(normals.radius >= 0.0) || !std::isfinite(normals.radius)) {
    throw UsageError("--normals-radius must be >= 0 (0 = use --normals-k)");
  }
  if (planes && normals.mode == "file" && (given("normals-k") || given("normals-radius"))) {
    throw UsageError("--normals-k and --normals-radius set estimated normals; --normals file "
                     "reads them");
  }
  const bool symmetric = s.metric == Metric::Symmetric;
  if (symmetric && est.kindGiven()) {
    throw UsageError("--estimator " + std::string(est.name()) + " applies to point-to-point and "
                     "point-to-plane; " + metric + " runs PCL's "
                     "TransformationEstimationSymmetricPointToPlaneLLS (" + kSymmetricNote +
                     "; add --reject kde to drop gross correspondences)");
  }
  if (planes && s.two_phase) {
    throw UsageError("--two-phase is point-to-point only (pcl::IterativeClosestPointKDE's "
                     "refinement is point-to-point least squares)");
  }
  const bool plane_kde = s.metric == Metric::PointToPlane && est.kind() == EstimatorKind::Kde;
  if (planes && !plane_kde && !kde_rejector && est.settingsGiven()) {
    throw UsageError("the KDE settings (--preset, --kde-iterations, ...) configure the KDE "
                     "estimator and --reject kde; with " + metric +
                     " and no --reject kde nothing uses them");
  }
}

int run(int argc, char** argv) {
  IcpSettings s;
  NormalOptions normals;
  RegistrationCommandLine cl(Preset::Icp);  // Params::icp(), the plugin's default
  const auto kdeRejector = [&s] {
    return std::find(s.rejectors.begin(), s.rejectors.end(), "kde") != s.rejectors.end();
  };
  cl.estimator.settings_used_elsewhere = kdeRejector;

  po::options_description icp_opts("ICP (PCL's meanings)");
  icp_opts.add_options()
      ("help,h", "show this help")
      ("max-iterations", po::value<int>(&s.max_iterations)->default_value(s.max_iterations),
       "ICP iterations at most (setMaximumIterations)")
      ("max-correspondence-distance", po::value<double>(&s.max_correspondence_distance)
           ->default_value(s.max_correspondence_distance, "0"),
       "pairs farther apart are not used (setMaxCorrespondenceDistance); 0 = no limit, PCL's "
       "default")
      ("transformation-epsilon", po::value<double>(&s.transformation_epsilon)
           ->default_value(s.transformation_epsilon, "1e-08"),
       "stop when an iteration's squared translation change is below this and its rotation "
       "change cos(angle) above 1 - this (setTransformationEpsilon); 0 = off")
      ("euclidean-fitness-epsilon", po::value<double>(&s.euclidean_fitness_epsilon)
           ->default_value(s.euclidean_fitness_epsilon, "0"),
       "stop when the relative change of the mean squared correspondence distance is below "
       "this (setEuclideanFitnessEpsilon); 0 = off")
      ("initial-guess", po::value<std::string>(&s.initial_guess),
       "initial T_target_source: 16 numbers row-major (quoted), or a file of 4x4; default "
       "identity")
      ("voxel-leaf", po::value<double>(&s.voxel_leaf)->default_value(s.voxel_leaf, "0"),
       "voxel-grid downsample both clouds with this leaf size (in the clouds' units) before "
       "ICP; 0 = off. --output still moves every source point")
      ("reject", po::value<std::vector<std::string>>(&s.rejectors)->composing(),
       "add a PCL correspondence rejector, applied in the order given (repeatable): one-to-one | "
       "median[:F] (squared distance <= F x median, F default 3) | trimmed:R (keep the best "
       "fraction R) | kde (drops the pairs whose residuals the KDE estimate's acceptance rule "
       "calls gross errors: CorrespondenceRejectorKDE with the KDE settings below; any metric)")
      ("reciprocal", po::bool_switch(&s.reciprocal),
       "use reciprocal correspondences only (setUseReciprocalCorrespondences)")
      ("two-phase", po::bool_switch(&s.two_phase),
       "pcl::IterativeClosestPointKDE: ICP with the KDE estimator, then least squares from its "
       "result within the iterations left, keeping the pose that lands more source points on "
       "the target (docs/ICP.md); needs a KDE estimator (point-to-point only)")
      ("metric", po::value<std::string>(&s.metric_name)->default_value(s.metric_name),
       "what ICP minimises: point-to-point (the --estimator) | point-to-plane "
       "(pcl::IterativeClosestPointWithNormals with TransformationEstimationPointToPlaneKDE and "
       "the KDE settings for --estimator kde, TransformationEstimationPointToPlaneLLS for "
       "--estimator svd) | symmetric (TransformationEstimationSymmetricPointToPlaneLLS; "
       "no --estimator). --two-phase is point-to-point only; --reject kde works with every "
       "metric")
      ("normals", po::value<std::string>(&normals.mode)->default_value(normals.mode),
       "point-to-plane metrics: auto (from the .pcd's normal_x normal_y normal_z when it has "
       "them, else estimated) | file | estimate (pcl::NormalEstimation)")
      ("normals-k", po::value<int>(&normals.k)->default_value(normals.k),
       "estimated normals: plane fit to the K nearest neighbours")
      ("normals-radius", po::value<double>(&normals.radius)->default_value(normals.radius, "0"),
       "estimated normals: plane fit to the neighbours within R instead of --normals-k; 0 = off");
  po::variables_map vm;
  if (!cl.parse(argc, argv, kUsage, icp_opts, &vm)) return 0;
  const EstimatorOptions& est = cl.estimator;
  const OutputOptions& out = cl.output;
  s.metric = parseMetric(s.metric_name);
  const bool planes = s.metric != Metric::PointToPoint;
  if (s.max_iterations < 1) throw UsageError("--max-iterations must be >= 1");
  if (!(s.max_correspondence_distance >= 0.0)) {
    throw UsageError("--max-correspondence-distance must be >= 0 (0 = no limit)");
  }
  if (!(s.voxel_leaf >= 0.0)) throw UsageError("--voxel-leaf must be >= 0 (0 = off)");
  if (!(s.transformation_epsilon >= 0.0) || !(s.euclidean_fitness_epsilon >= 0.0)) {
    throw UsageError("--transformation-epsilon and --euclidean-fitness-epsilon must be >= 0");
  }
  if (s.two_phase && !planes && est.kind() != EstimatorKind::Kde) {
    throw UsageError("--two-phase needs a KDE estimator (not --estimator svd)");
  }
  checkCombinations(s, normals, vm, est, kdeRejector());
  const auto rejectors = makeRejectors(s.rejectors, est.params());
  Eigen::Matrix4d guess = Eigen::Matrix4d::Identity();
  if (!s.initial_guess.empty()) guess = parseRigidMatrix(s.initial_guess);
  // PCL reports its own errors on stderr; the tool reports each as one line of its own.
  pcl::console::setVerbosityLevel(out.verbose ? pcl::console::L_WARN : pcl::console::L_ALWAYS);
  const Progress say(kTool, out.verbose);

  Stopwatch total, step;
  const LoadedCloud source = loadCloud(cl.source);
  const LoadedCloud target = loadCloud(cl.target);
  for (const LoadedCloud* c : {&source, &target}) {
    const std::string note = nonFiniteNote(*c);
    if (!note.empty()) std::cerr << kTool << ": " << note << "\n";
  }
  say("loaded %zu + %zu points in %.1f ms", source.size(), target.size(), step.ms());

  step.reset();
  Cloud::Ptr src, tgt;  // the points ICP runs on (x y z of the normal clouds for the plane metrics)
  NormalCloud::Ptr src_n, tgt_n;
  NormalsReport src_report, tgt_report;
  if (planes) {
    src_n = cloudWithNormals(source, s.voxel_leaf, normals, src_report);
    tgt_n = cloudWithNormals(target, s.voxel_leaf, normals, tgt_report);
    src = pcl::make_shared<Cloud>();
    tgt = pcl::make_shared<Cloud>();
    pcl::copyPointCloud(*src_n, *src);
    pcl::copyPointCloud(*tgt_n, *tgt);
    std::cerr << kTool << ": " << source.path << ": " << src_report.describe() << "\n"
              << kTool << ": " << target.path << ": " << tgt_report.describe() << "\n";
  } else {
    src = downsample(finitePoints(source), s.voxel_leaf);
    tgt = downsample(finitePoints(target), s.voxel_leaf);
  }
  if (s.voxel_leaf > 0.0) {
    say("voxel leaf %g: source %zu -> %zu, target %zu -> %zu points in %.1f ms", s.voxel_leaf,
        source.finite, src->size(), target.finite, tgt->size(), step.ms());
  } else if (planes) {
    say("normals in %.1f ms", step.ms());
  }

  const IcpOutcome r = planes ? alignWithNormals(src_n, tgt_n, s, est, rejectors, guess, say)
                              : alignPointToPoint(src, tgt, s, est, rejectors, guess, say);
  const Eigen::Isometry3d& T_target_source = r.T_target_source;

  step.reset();
  const std::string matrix_text = formatMatrix(T_target_source.matrix());
  if (!out.output.empty()) saveTransformedCloud(out.output, source, T_target_source);
  if (!out.weights_pcd.empty()) {
    saveIntensityCloud(out.weights_pcd, *src, T_target_source, r.weights);
  }
  if (!out.matrix.empty()) writeFileAtomically(out.matrix, matrix_text);
  const bool plane_kde = usesPlaneKde(s, est);
  const std::string estimator_name = !planes || plane_kde ? est.name()
                                     : s.metric == Metric::Symmetric ? "symmetric_lls"
                                                                     : "lls";
  if (!out.json.empty()) {
    nlohmann::json doc;
    stampReport(doc, kTool);
    doc["transform"] = matrixJson(T_target_source.matrix());
    doc["converged"] = r.converged;
    doc["convergence"] = r.convergence;
    doc["iterations"] = r.log.size();
    doc["fitness_score"] = r.fitness_score;
    doc["metric"] = metricName(s.metric);
    if (planes && !plane_kde) {
      doc["estimator"] = {{"name", estimator_name},
                          {"class", s.metric == Metric::Symmetric
                                        ? "TransformationEstimationSymmetricPointToPlaneLLS"
                                        : "TransformationEstimationPointToPlaneLLS"}};
      if (s.metric == Metric::Symmetric) doc["estimator"]["note"] = kSymmetricNote;
    } else {
      doc["estimator"] = est.json();
      if (planes) doc["estimator"]["class"] = "TransformationEstimationPointToPlaneKDE";
    }
    if (planes) doc["normals"] = {{"source", src_report.json()}, {"target", tgt_report.json()}};
    if (kdeRejector()) doc["kde_rejector"] = est.settingsJson();
    doc["source"] = cloudJson(source);
    doc["source"]["used"] = src->size();
    doc["target"] = cloudJson(target);
    doc["target"]["used"] = tgt->size();
    nlohmann::json settings = {{"max_iterations", s.max_iterations},
                               {"max_correspondence_distance", s.max_correspondence_distance},
                               {"transformation_epsilon", s.transformation_epsilon},
                               {"euclidean_fitness_epsilon", s.euclidean_fitness_epsilon},
                               {"initial_guess", matrixJson(guess)},
                               {"voxel_leaf", s.voxel_leaf},
                               {"rejectors", s.rejectors},
                               {"reciprocal", s.reciprocal},
                               {"metric", metricName(s.metric)}};
    if (planes) {
      settings["normals"] = normals.mode;
      settings["normals_k"] = normals.k;
      settings["normals_radius"] = normals.radius;
    }
    doc["settings"] = settings;
    if (!r.two_phase.is_null()) doc["two_phase"] = r.two_phase;
    nlohmann::json entries = nlohmann::json::array();
    for (std::size_t i = 0; i < r.log.size(); ++i) {
      const IterationLog& e = r.log[i];
      nlohmann::json j = {{"iteration", i + 1},
                          {"correspondences", e.correspondences},
                          {"fitness", e.fitness},
                          {"time_ms", e.ms}};
      j["bandwidth"] = e.has_kde ? vectorJson(e.bandwidth) : nlohmann::json();
      if (!r.two_phase.is_null()) j["phase"] = e.refinement ? "refinement" : "robust";
      if ((!planes || plane_kde) && est.kind() == EstimatorKind::Kde && !e.refinement) {
        j["kde_rounds"] = e.kde_rounds;
        j["kde_termination"] = e.termination;
        j["kde_step"] = e.step;
      }
      if (e.has_rejector) {
        j["kde_rejector"] = {{"applied", e.rejector_applied},
                             {"input", e.rejector_input},
                             {"kept", e.rejector_kept},
                             {"bandwidth", e.rejector_applied ? vectorJson(e.rejector_bandwidth)
                                                              : nlohmann::json()}};
      }
      entries.push_back(j);
    }
    doc["log"] = entries;
    doc["time_ms"] = {{"icp", r.icp_ms}, {"total", total.ms()}};
    writeJsonFile(out.json, doc);
  }
  say("outputs written in %.1f ms; total %.1f ms", step.ms(), total.ms());
  if (!r.two_phase_summary.empty()) std::cerr << kTool << ": " << r.two_phase_summary << "\n";
  std::cerr << kTool << ": " << estimator_name;
  if (planes) {
    std::cerr << " (" << metricName(s.metric)
              << (plane_kde ? ": TransformationEstimationPointToPlaneKDE" : "") << ")";
  }
  std::cerr << ": " << (r.converged ? "converged" : "did not converge") << " (" << r.convergence
            << ") after " << r.log.size() << " iterations, fitness score " << r.fitness_score
            << "\n";
  std::cout << matrix_text << std::flush;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return runTool(kTool, [&] { return run(argc, argv); });
}

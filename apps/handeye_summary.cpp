// SPDX-License-Identifier: BSD-3-Clause
// kdereg_handeye's summary and --compare table on stderr.
#include "handeye_summary.h"

#include <iomanip>
#include <iostream>
#include <string>

#include "handeye_format.h"

namespace kdereg::apps::handeye {
namespace {

void printTargetSummary(const Options& o, const Evaluated& ev, const std::vector<Input>& tests) {
  std::ostream& e = std::cerr;
  const TargetPoseResult& t = ev.target;
  const std::string un = lengthUnit(o);
  const Eigen::Vector3d rpy = rpyFromRotation(t.target_pose.linear(), o.euler) * kRadToDeg;
  e << targetPoseName(o) << ": translation " << vec3(t.target_pose.translation()) << " " << un
    << ", roll pitch yaw " << vec3(rpy) << " deg\n";
  const ErrorStats rot = errorStats(t.rotation_residuals * kRadToDeg);
  const ErrorStats tr = errorStats(t.translation_residuals);
  e << "target-pose residuals: rotation median " << fixed(rot.median, 4) << ", max "
    << fixed(rot.max, 4) << " deg; translation median " << fixed(tr.median) << ", max "
    << fixed(tr.max) << " " << un << "; rotation scale " << fixed(t.rotation_scale, 1) << " " << un
    << "/rad\n";
  e << ev.outliers << " of " << t.outlier.size() << " poses flagged (" << ev.outlier_rule << ")";
  bool first = true;
  for (std::size_t k = 0; k < t.outlier.size(); ++k) {
    if (!t.outlier[k]) continue;
    e << (first ? ": " : ", ") << k;
    first = false;
  }
  e << "\nreport statistic (" << outlierRule() << " = " << fixed(ev.threshold) << " " << un
    << ", r the 6-D residual norm): " << ev.above_threshold << " pose(s)\n";
  for (std::size_t k = 0; k < tests.size(); ++k) {
    const ErrorStats a = errorStats(ev.target_tests[k].rotation_deg);
    const ErrorStats b = errorStats(ev.target_tests[k].translation);
    e << "test " << o.tests[k] << ": " << a.count << " poses, mean error " << fixed(a.mean, 4)
      << " deg, " << fixed(b.mean) << " " << un << "\n";
  }
  if (ev.has_cv) {
    const TargetCrossValidation& cv = ev.target_cv;
    e << o.cv << "-fold cross-validation (held-out T_camera_target): rotation mean "
      << fixed(cv.rotation_deg.mean, 4) << " deg, median " << fixed(cv.rotation_deg.median, 4)
      << "; translation mean " << fixed(cv.translation.mean) << " " << un << ", median "
      << fixed(cv.translation.median) << " (" << cv.translation.count << " held-out poses";
    if (cv.failed_folds) e << ", " << cv.failed_folds << " degenerate fold(s) skipped";
    e << ")\n";
  }
}

}  // namespace

void printSummary(const Options& o, const Input& in, const Evaluated& ev,
                  const std::vector<Input>& tests, const Uncertainty* u) {
  std::ostream& e = std::cerr;
  const HandEyeResult& r = ev.result;
  const std::string un = lengthUnit(o);
  e << kTool << ": " << (o.robot_poses() ? toString(o.mounting) : "point pairs") << ", "
    << in.description << "\n";
  e << "method " << ev.method << ": " << r.iterations << " weighting round(s), "
    << toString(r.termination);
  if (!r.bandwidths.empty()) e << ", last bandwidth " << vec3(r.bandwidths.back()) << " " << un;
  if (r.pipeline_rounds > 0) {
    e << "; " << r.pipeline_rounds << " pipeline round(s) (offsets refitted), " << r.accepted_count
      << " of " << r.residuals.size() << " accepted, final loss " << toString(r.final_loss);
    if (r.final_loss_k > 0.0) e << " " << fixed(r.final_loss_k, 3);
  }
  e << "\n";
  const Eigen::Vector3d rpy = rpyFromRotation(r.transform.linear(), o.euler) * kRadToDeg;
  e << transformName(o) << ": translation " << vec3(r.transform.translation()) << " " << un
    << ", roll pitch yaw " << vec3(rpy) << " deg (" << describe(o.euler) << ")\n";
  if (o.target_mode) {
    printTargetSummary(o, ev, tests);
  } else {
    const ErrorStats s = errorStats(r.residuals);
    e << "residuals: rms " << fixed(r.rms) << ", weighted rms " << fixed(r.weighted_rms)
      << ", median " << fixed(s.median) << ", max " << fixed(s.max) << " " << un << "; "
      << ev.outliers << " outlier(s) of " << s.count << " (" << ev.outlier_rule << ")\n";
    e << "report statistic (" << outlierRule() << " = " << fixed(ev.threshold) << " " << un
      << "): " << ev.above_threshold << " sample(s)\n";
  }
  for (const auto& [id, off] : r.marker_offsets) {
    e << "marker " << id << " " << (o.mounting == Mounting::EyeToHand ? "offset (tool frame)" : "position (base frame)")
      << ": " << vec3(off) << " " << un << "\n";
  }
  for (std::size_t k = 0; k < tests.size() && !o.target_mode; ++k) {
    e << "test " << o.tests[k] << ": " << ev.tests[k].count << " samples, mean error "
      << fixed(ev.tests[k].mean) << " " << un << ", mean squared " << fixed(ev.tests[k].mean_squared)
      << " " << un << "^2\n";
  }
  if (ev.has_cv && !o.target_mode) {
    e << o.cv << "-fold cross-validation: mean error " << fixed(ev.cv.errors.mean) << " " << un
      << ", mean squared " << fixed(ev.cv.errors.mean_squared) << ", median "
      << fixed(ev.cv.errors.median) << " (" << ev.cv.errors.count << " held-out samples";
    if (ev.cv.failed_folds) e << ", " << ev.cv.failed_folds << " degenerate fold(s) skipped";
    e << ")\n";
  }
  if (u) {
    e << "bootstrap (" << u->replicates << " replicates, seed " << o.seed << "): standard error "
      << fixed(u->rotation_deg, 4) << " deg rotation, " << fixed(u->translation_norm) << " " << un
      << " translation (x y z " << vec3(u->translation) << ")\n";
  }
}

void printCompare(const Options& o, const std::vector<Evaluated>& all) {
  std::ostream& e = std::cerr;
  e << "\nmethod   rounds  rms       w.rms     outliers  translation (" << lengthUnit(o)
    << ")                 rpy (deg)";
  for (std::size_t k = 0; k < o.tests.size(); ++k) e << "   test" << k + 1 << " mean / mean sq";
  if (o.cv >= 2) {
    e << (o.target_mode ? "   cv" + std::to_string(o.cv) + " deg / " + lengthUnit(o)
                        : "   cv" + std::to_string(o.cv) + " mean / mean sq");
  }
  e << "\n";
  for (const auto& ev : all) {
    const auto& r = ev.result;
    const Eigen::Vector3d rpy = rpyFromRotation(r.transform.linear(), o.euler) * kRadToDeg;
    e << std::left << std::setw(9) << ev.method + " " << std::setw(8) << r.iterations << std::setw(10)
      << fixed(r.rms) << std::setw(10) << fixed(r.weighted_rms) << std::setw(10) << ev.outliers
      << std::setw(30) << vec3(r.transform.translation(), 2) << std::setw(26) << vec3(rpy, 3);
    for (const auto& t : ev.tests) e << "   " << fixed(t.mean, 4) << " / " << fixed(t.mean_squared, 4);
    if (ev.has_cv && o.target_mode) {
      e << "   " << fixed(ev.target_cv.rotation_deg.mean, 4) << " / " << fixed(ev.target_cv.translation.mean, 4);
    } else if (ev.has_cv) {
      e << "   " << fixed(ev.cv.errors.mean, 4) << " / " << fixed(ev.cv.errors.mean_squared, 4);
    }
    e << std::right << "\n";
  }
}

}  // namespace kdereg::apps::handeye

// SPDX-License-Identifier: BSD-3-Clause
// kdereg_handeye's output files.
#include "handeye_outputs.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

#include "cli.h"
#include "cloud_io.h"
#include "estimator_options.h"
#include "kdereg/errors.h"
#include "kdereg/pose.h"
#include "output_file.h"
#include "ros_calibration.h"

namespace kdereg::apps::handeye {
namespace {

nlohmann::json statsJson(const ErrorStats& s) {
  return {{"count", s.count}, {"mean", s.mean}, {"mean_squared", s.mean_squared},
          {"median", s.median}, {"max", s.max}};
}

nlohmann::json numberOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

nlohmann::json methodJson(const Evaluated& ev) {
  const Params& p = ev.params;
  const HandEyeResult& r = ev.result;
  nlohmann::json bw = nlohmann::json::array();
  for (const auto& h : r.bandwidths) bw.push_back({h.x(), h.y(), h.z()});
  nlohmann::json j = {{"name", ev.method},
                      {"preset", presetName(presetOfMethod(ev.method))},
                      {"iterations", p.max_iterations},
                      {"bandwidth", p.density.bandwidth},
                      {"bandwidth_rule", p.density.rule == BandwidthRule::RobustScottIsotropic ? "isotropic" : "per-axis"},
                      {"leave_one_out", p.density.leave_one_out},
                      {"tolerance", p.tolerance},
                      {"early_stop", p.early_stop},
                      {"rounds_done", r.iterations},
                      {"termination", toString(r.termination)},
                      {"bandwidths", bw}};
  if (r.pipeline_rounds > 0) {
    // Pose mode with the pipeline of estimate(): its rounds and the last round's decisions.
    j["pipeline_rounds"] = r.pipeline_rounds;
    j["accepted"] = r.accepted_count;
    j["final_loss"] = toString(r.final_loss);
    j["final_loss_k"] = r.final_loss_k;
    j["consensus_samples"] = r.consensus_samples;
  }
  return j;
}

nlohmann::json calibrationJson(const Options& o, const Evaluated& ev) {
  const HandEyeResult& r = ev.result;
  const Eigen::Quaterniond q(r.transform.linear());
  const Eigen::Vector3d rpy = rpyFromRotation(r.transform.linear(), o.euler);
  const Eigen::Matrix3d R = r.transform.linear();
  nlohmann::json rot = nlohmann::json::array();
  for (int i = 0; i < 3; ++i) rot.push_back({R(i, 0), R(i, 1), R(i, 2)});
  nlohmann::json j = {
      {"transform_name", transformName(o)},
      {"transform", matrixJson(r.transform.matrix())},
      {"rotation", rot},
      {"translation", {r.transform.translation().x(), r.transform.translation().y(), r.transform.translation().z()}},
      {"quaternion_xyzw", {q.x(), q.y(), q.z(), q.w()}},
      {"rpy", {{"convention", describe(o.euler)}, {"euler", toString(o.euler)},
               {"radians", {rpy.x(), rpy.y(), rpy.z()}},
               {"degrees", {rpy.x() * kRadToDeg, rpy.y() * kRadToDeg, rpy.z() * kRadToDeg}}}},
      {"units", o.units.empty() ? "input units (--units not given)" : o.units}};
  if (o.pose_mode) {
    nlohmann::json off = nlohmann::json::object();
    for (const auto& [id, v] : r.marker_offsets) off[std::to_string(id)] = {v.x(), v.y(), v.z()};
    j["marker_offsets"] = off;
    j["marker_offsets_frame"] = o.mounting == Mounting::EyeToHand ? "tool" : "base";
  }
  if (o.target_mode) {
    j["target_pose_name"] = targetPoseName(o);
    j["target_pose"] = matrixJson(ev.target.target_pose.matrix());
  }
  return j;
}

nlohmann::json targetCvJson(const Options& o, const TargetCrossValidation& cv) {
  return {{"folds", cv.folds}, {"seed", o.seed}, {"failed_folds", cv.failed_folds},
          {"rotation_deg", statsJson(cv.rotation_deg)}, {"translation", statsJson(cv.translation)}};
}

// The samples' `outlier` is the estimator's decision; `above_report_threshold` a statistic.
void outlierRulesJson(nlohmann::json& j, const Evaluated& ev) {
  j["outlier_rule"] = ev.outlier_rule;
  j["report_rule"] = outlierRule();
  j["report_threshold"] = ev.threshold;
}

// The report of the --target-poses mode: one sample per pose, flagged whole.
void targetReportJson(nlohmann::json& j, const Options& o, const Input& in, const Evaluated& ev) {
  const TargetPoseResult& t = ev.target;
  j["mounting"] = toString(o.mounting);
  j["inputs"] = {{"poses", o.poses}, {"target_poses", o.target_poses},
                 {"pose_format", toString(o.pose_format)},
                 {"target_pose_format", toString(o.target_pose_format)},
                 {"invert_poses", o.invert_poses}, {"invert_target_poses", o.invert_target_poses},
                 {"euler", toString(o.euler)}};
  j["residual"] = {
      {"definition", "e = (s * log(R_pred R_meas^T), t_pred - t_meas) in the camera frame, "
                     "T_pred = X^-1 A^-1 Y the predicted T_camera_target"},
      {"rotation_scale", t.rotation_scale},
      {"rotation_scale_units", lengthUnit(o) + " per radian"}};
  outlierRulesJson(j, ev);
  const ErrorStats rot = errorStats(t.rotation_residuals * kRadToDeg);
  const ErrorStats tr = errorStats(t.translation_residuals);
  j["summary"] = {{"samples", in.targets.size()}, {"outliers", ev.outliers},
                  {"above_report_threshold", ev.above_threshold},
                  {"accepted", t.accepted_count}, {"rms", t.rms},
                  {"rotation_residual_deg", statsJson(rot)}, {"translation_residual", statsJson(tr)}};
  nlohmann::json samples = nlohmann::json::array();
  for (std::size_t i = 0; i < in.targets.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(i);
    samples.push_back({{"index", i}, {"source", in.where[i]},
                       {"rotation_residual_deg", t.rotation_residuals(k) * kRadToDeg},
                       {"translation_residual", t.translation_residuals(k)},
                       {"residual", t.residuals(k)}, {"weight", t.weights(k)},
                       {"outlier", static_cast<bool>(ev.outlier[i])},
                       {"above_report_threshold", t.residuals(k) > ev.threshold}});
  }
  j["samples"] = samples;
  if (!ev.target_tests.empty()) {
    nlohmann::json tj = nlohmann::json::array();
    for (std::size_t k = 0; k < ev.target_tests.size(); ++k) {
      tj.push_back({{"file", o.tests[k]},
                    {"rotation_deg", statsJson(errorStats(ev.target_tests[k].rotation_deg))},
                    {"translation", statsJson(errorStats(ev.target_tests[k].translation))}});
    }
    j["test"] = tj;
  }
  if (ev.has_cv) j["cross_validation"] = targetCvJson(o, ev.target_cv);
}

// Summary, samples, tests and cross-validation of the point modes (pairs, poses + markers).
void pointReportJson(nlohmann::json& j, const Options& o, const Input& in, const Evaluated& ev) {
  const HandEyeResult& r = ev.result;
  outlierRulesJson(j, ev);
  const ErrorStats s = errorStats(r.residuals);
  j["summary"] = {{"samples", in.data.size()}, {"used", s.count}, {"outliers", ev.outliers},
                  {"above_report_threshold", ev.above_threshold},
                  {"rms", r.rms}, {"weighted_rms", r.weighted_rms}, {"residual", statsJson(s)}};
  nlohmann::json samples = nlohmann::json::array();
  for (std::size_t i = 0; i < in.data.size(); ++i) {
    const auto k = static_cast<Eigen::Index>(i);
    nlohmann::json x = {{"index", i}, {"source", in.where[i]},
                        {"residual", numberOrNull(r.residuals(k))}, {"weight", r.weights(k)},
                        {"outlier", static_cast<bool>(ev.outlier[i])},
                        {"above_report_threshold", std::isfinite(r.residuals(k)) && r.residuals(k) > ev.threshold}};
    if (o.pose_mode) {
      x["pose_index"] = in.data.pose_index[i];
      x["marker_id"] = in.data.marker_id[i];
    }
    samples.push_back(x);
  }
  j["samples"] = samples;
  if (!ev.tests.empty()) {
    nlohmann::json t = nlohmann::json::array();
    for (std::size_t k = 0; k < ev.tests.size(); ++k) {
      nlohmann::json x = statsJson(ev.tests[k]);
      x["file"] = o.tests[k];
      t.push_back(x);
    }
    j["test"] = t;
  }
  if (ev.has_cv) {
    j["cross_validation"] = {{"folds", ev.cv.folds}, {"seed", o.seed},
                             {"failed_folds", ev.cv.failed_folds}, {"errors", statsJson(ev.cv.errors)}};
  }
}

std::string gnuplotQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

}  // namespace

nlohmann::json reportJson(const Options& o, const Input& in, const Evaluated& ev,
                          const std::vector<Evaluated>& compared, const Uncertainty* u) {
  nlohmann::json j = calibrationJson(o, ev);
  stampReport(j, kTool);
  j["mode"] = o.target_mode ? "target_poses" : o.pose_mode ? "poses" : "pairs";
  j["method"] = methodJson(ev);
  if (o.target_mode) {
    targetReportJson(j, o, in, ev);
  } else {
    if (o.pose_mode) {
      j["mounting"] = toString(o.mounting);
      j["inputs"] = {{"poses", o.poses}, {"markers", o.markers},
                     {"pose_format", toString(o.pose_format)}, {"euler", toString(o.euler)},
                     {"euler_convention", describe(o.euler)}};
    } else if (!o.pairs.empty()) {
      j["inputs"] = {{"pairs", o.pairs}};
    } else {
      j["inputs"] = {{"camera", o.camera_pcd}, {"robot", o.robot_pcd}};
    }
    pointReportJson(j, o, in, ev);
  }
  if (u) {
    nlohmann::json off = nlohmann::json::object();
    for (const auto& [id, v] : u->marker_offsets) off[std::to_string(id)] = {v.x(), v.y(), v.z()};
    j["uncertainty"] = {{"method", "bootstrap"}, {"replicates", u->replicates}, {"failed", u->failed},
                        {"seed", o.seed}, {"rotation_deg", u->rotation_deg},
                        {"translation", {u->translation.x(), u->translation.y(), u->translation.z()}},
                        {"translation_norm", u->translation_norm}, {"marker_offsets", off}};
  }
  if (!compared.empty()) {
    nlohmann::json c = nlohmann::json::array();
    for (const auto& other : compared) {
      nlohmann::json x = calibrationJson(o, other);
      x["method"] = methodJson(other);
      x["rms"] = other.result.rms;
      x["weighted_rms"] = other.result.weighted_rms;
      x["outliers"] = other.outliers;
      nlohmann::json t = nlohmann::json::array();
      for (const auto& st : other.tests) t.push_back(statsJson(st));
      x["test"] = t;
      if (other.has_cv && o.target_mode) {
        x["cross_validation"] = targetCvJson(o, other.target_cv);
      } else if (other.has_cv) {
        x["cross_validation"] = statsJson(other.cv.errors);
      }
      c.push_back(x);
    }
    j["compare"] = c;
  }
  return j;
}

// The ROS calibration files: T_parent_camera in metres, parent = the robot base (pairs, markers
// or targets eye-to-hand) or the effector (eye-in-hand), child = the tracking base frame.
std::string rosText(const Options& o, const HandEyeResult& r, const std::string& path) {
  const double to_m = o.units == "mm" ? 1e-3 : o.units == "cm" ? 1e-2 : 1.0;
  RosCalibration c;
  c.name = o.calibration_name;
  if (c.name.empty()) {
    const auto slash = path.find_last_of('/');
    const std::string file = slash == std::string::npos ? path : path.substr(slash + 1);
    c.name = file.substr(0, file.find_last_of('.'));
  }
  c.eye_in_hand = o.robot_poses() && o.mounting == Mounting::EyeInHand;
  c.robot_base_frame = o.robot_base_frame;
  c.robot_effector_frame = o.robot_effector_frame;
  c.tracking_base_frame = o.tracking_base_frame;
  c.tracking_marker_frame = o.tracking_marker_frame;
  c.transform_m = r.transform;
  c.transform_m.translation() *= to_m;
  const std::string comment = std::string("kdereg_handeye: ") + transformName(o) + " (" +
                              (c.eye_in_hand ? c.robot_effector_frame : c.robot_base_frame) + " <- " +
                              c.tracking_base_frame + "); translation in metres (input in " + o.units +
                              "), rotation as unit quaternion";
  const bool ros2 = path.size() >= 6 && path.compare(path.size() - 6, 6, ".calib") == 0;
  return ros2 ? easyHandeye2Yaml(c, comment + "; easy_handeye2 (ROS 2)")
              : easyHandeyeYaml(c, comment + "; easy_handeye (ROS 1)");
}

// Runs gnuplot on a generated script; the image goes to a temporary beside the target that is
// renamed into place only when gnuplot succeeded.
void writePlot(const std::string& path, const Options& o, const Evaluated& ev) {
  const std::string dir = makeTemporaryDirectory("kdereg_plot");
  const std::string data = dir + "/samples.dat";
  const std::string script = dir + "/plot.gp";
  const std::string tmp_image = path + ".tmp." + std::to_string(::getpid()) + ".plot";
  const auto cleanup = [&] {
    std::remove(data.c_str());
    std::remove(script.c_str());
    ::rmdir(dir.c_str());
  };
  const HandEyeResult& r = ev.result;
  {
    std::ofstream d(data);
    for (Eigen::Index i = 0; i < r.residuals.size(); ++i) {
      if (std::isfinite(r.residuals(i))) d << i << " " << r.residuals(i) << " " << r.weights(i) << "\n";
    }
    std::ofstream g(script);
    const bool svg = path.size() >= 4 && path.compare(path.size() - 4, 4, ".svg") == 0;
    g << (svg ? "set terminal svg size 1000,800 dynamic background rgb 'white'\n"
              : "set terminal pngcairo size 1000,800\n");
    g << "set termoption noenhanced\nset output " << gnuplotQuote(tmp_image) << "\n"
      << "thr = " << ev.threshold << "\n"
      << "set multiplot layout 2,1 title " << gnuplotQuote(std::string(kTool) + ": " + ev.method + ", " +
                                                          std::to_string(ev.outliers) + " outlier(s)") << "\n"
      << "set xlabel 'sample (input order)'\nset ylabel 'residual (" << lengthUnit(o) << ")'\n"
      << "set cblabel 'weight'\nset cbrange [0:1]\nset palette defined (0 'red', 0.5 'orange', 1 'blue')\n"
      << "set key top left\nset grid\n"
      << "plot " << gnuplotQuote(data) << " using 1:2:3 with impulses lc palette notitle, "
      << gnuplotQuote(data) << " using 1:2:3 with points pt 7 ps 0.8 lc palette title 'residual (colour = weight)', "
      << "thr with lines dt 2 lw 2 lc rgb 'black' title sprintf('median + 3 MAD (report statistic) %.3g', thr)\n"
      << "unset colorbox\nset xlabel 'residual (" << lengthUnit(o) << ")'\nset ylabel 'samples'\n"
      << "stats " << gnuplotQuote(data) << " using 2 nooutput\n"
      << "bw = (STATS_max - STATS_min) / 30.0 + 1e-12\n"
      << "bin(x) = bw * floor(x / bw) + bw / 2\n"
      << "set boxwidth bw\nset key top right\nset style fill solid 0.6\nset arrow from thr, graph 0 to thr, graph 1 nohead dt 2 lw 2\n"
      << "plot " << gnuplotQuote(data) << " using (bin($2)):(1.0) smooth frequency with boxes lc rgb 'steelblue' title 'residual distribution'\n"
      << "unset multiplot\n";
    if (!d || !g) {
      cleanup();
      throw InvalidInput(path + ": cannot write the plot's temporary files");
    }
  }
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int devnull = ::open("/dev/null", O_WRONLY);
    if (devnull >= 0 && !o.verbose) ::dup2(devnull, STDERR_FILENO);
    ::execlp("gnuplot", "gnuplot", script.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  int status = 0;
  if (pid > 0) ::waitpid(pid, &status, 0);
  cleanup();
  const bool ok = pid > 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0;
  if (!ok || std::rename(tmp_image.c_str(), path.c_str()) != 0) {
    std::remove(tmp_image.c_str());
    throw InvalidInput(path + ": plotting failed" +
                       std::string(pid > 0 && WIFEXITED(status) && WEXITSTATUS(status) == 127
                                       ? " (gnuplot not found; install gnuplot-nox)"
                                       : " (gnuplot error; rerun with --verbose)"));
  }
}

void writeWeightsPcd(const std::string& path, const Input& in, const HandEyeResult& r) {
  pcl::PointCloud<pcl::PointXYZ> points;
  std::vector<float> w;
  for (Eigen::Index i = 0; i < in.data.camera.cols(); ++i) {
    if (!in.data.camera.col(i).allFinite() || !std::isfinite(r.residuals(i))) continue;
    const Eigen::Vector3f p = in.data.camera.col(i).cast<float>();
    points.push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
    w.push_back(static_cast<float>(r.weights(i)));
  }
  saveIntensityCloud(path, points, r.transform, w);
}

}  // namespace kdereg::apps::handeye

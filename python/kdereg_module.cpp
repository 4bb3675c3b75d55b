// SPDX-License-Identifier: BSD-3-Clause
// The Python module `kdereg`: numpy arrays in (rows = points, N×3; rotations N×3×3 or rotation
// vectors N×3, as cv2.calibrateHandEye takes them), kdereg::core called, numpy arrays out. The
// binding has no mathematics of its own: every pose is read by kdereg::poseFromValues (which
// checks it) and every result comes from the core; the only arithmetic here is inverting a pose
// whose OpenCV name is the inverse of the core's. This file holds the module, its exceptions, the
// options and hand-eye calibration; bind_estimate.cpp the estimators on point pairs, convert.h the
// conversions both use. docs/PYTHON.md describes the API.

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "convert.h"
#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "kdereg/handeye.h"
#include "kdereg/handeye_target.h"
#include "kdereg/pose.h"
#include "kdereg/version.h"

namespace py = pybind11;
using namespace py::literals;

namespace kdereg::python {

/// kdereg.Result, estimate, estimate_point_to_plane (bind_estimate.cpp).
void bindEstimators(py::module_& m);

namespace {

// ---------------------------------------------------------------- numpy -> core

// Rotations: N×3×3 matrices, or N rotation vectors as N×3, N×3×1 or N×1×3 (a list of 3×3, 3×1 or
// (3,) arrays stacks to these). Translations: N×3, N×3×1 or N×1×3.
enum class RotationForm { Matrix, Vector };

RotationForm rotationForm(const Doubles& R, const std::string& name) {
  if (R.ndim() == 3 && R.shape(1) == 3 && R.shape(2) == 3) return RotationForm::Matrix;
  if ((R.ndim() == 2 && R.shape(1) == 3) ||
      (R.ndim() == 3 && ((R.shape(1) == 3 && R.shape(2) == 1) || (R.shape(1) == 1 && R.shape(2) == 3)))) {
    return RotationForm::Vector;
  }
  throw InvalidInput(name + ": expected N rotations, as N x 3 x 3 matrices or N rotation vectors "
                     "(N x 3 or N x 3 x 1; a list of 3x3 or 3x1 arrays), got shape " + shapeOf(R));
}

void checkTranslations(const Doubles& t, const std::string& name) {
  const bool ok = (t.ndim() == 2 && t.shape(1) == 3) ||
                  (t.ndim() == 3 && ((t.shape(1) == 3 && t.shape(2) == 1) ||
                                     (t.shape(1) == 1 && t.shape(2) == 3)));
  if (!ok) {
    throw InvalidInput(name + ": expected N translations as N x 3 or N x 3 x 1 (a list of 3x1 "
                       "arrays), got shape " + shapeOf(t));
  }
}

// Poses T with p_to = R p_from + t, each checked by kdereg::poseFromValues (finite; a matrix must
// be a rotation within 1e-4, then re-orthonormalised), inverted when `invert`.
std::vector<Eigen::Isometry3d> poses(const py::handle& R_obj, const py::handle& t_obj,
                                     const std::string& R_name, const std::string& t_name,
                                     bool invert = false) {
  const Doubles R = doubles(R_obj, R_name);
  const Doubles t = doubles(t_obj, t_name);
  const RotationForm form = rotationForm(R, R_name);
  checkTranslations(t, t_name);
  if (R.shape(0) != t.shape(0)) {
    throw InvalidInput(t_name + ": " + std::to_string(t.shape(0)) + " translations, but " + R_name +
                       " has " + std::to_string(R.shape(0)) + " rotations");
  }
  const auto n = static_cast<std::size_t>(R.shape(0));
  std::vector<Eigen::Isometry3d> out;
  out.reserve(n);
  for (std::size_t k = 0; k < n; ++k) {
    const double* r = R.data() + k * (form == RotationForm::Matrix ? 9 : 3);
    const double* v = t.data() + k * 3;
    const std::string where = R_name + "[" + std::to_string(k) + "], " + t_name + "[" +
                              std::to_string(k) + "]";
    Eigen::Isometry3d T;
    if (form == RotationForm::Matrix) {
      T = poseFromValues({r[0], r[1], r[2], v[0], r[3], r[4], r[5], v[1], r[6], r[7], r[8], v[2],
                          0.0, 0.0, 0.0, 1.0},
                         PoseFormat::Matrix, EulerOrder::ZYX, where + " (as the 4x4 [R t; 0 0 0 1])");
    } else {
      T = poseFromValues({v[0], v[1], v[2], r[0], r[1], r[2]}, PoseFormat::XyzRvec, EulerOrder::ZYX,
                         where + " (as t x y z, rotation vector rx ry rz)");
    }
    out.push_back(invert ? T.inverse() : T);
  }
  return out;
}

void checkSameCount(std::size_t a, std::size_t b, const std::string& a_name,
                    const std::string& b_name) {
  if (a != b) {
    throw InvalidInput(b_name + ": " + std::to_string(b) + " poses, but " + a_name + " has " +
                       std::to_string(a) + "; pose k of one pairs with pose k of the other");
  }
}

Mounting mountingOf(const std::string& name) {
  if (name == "eye-in-hand") return Mounting::EyeInHand;
  if (name == "eye-to-hand") return Mounting::EyeToHand;
  throw InvalidInput("mounting must be 'eye-in-hand' or 'eye-to-hand', not '" + name + "'");
}

// ---------------------------------------------------------------- core -> numpy

Eigen::Vector3d column(const Eigen::Vector3d& v) { return v; }

py::dict statsDict(const ErrorStats& s) {
  return py::dict("count"_a = s.count, "mean"_a = s.mean, "mean_squared"_a = s.mean_squared,
                  "median"_a = s.median, "max"_a = s.max);
}

py::dict uncertaintyDict(const Uncertainty& u) {
  py::dict offsets;
  for (const auto& [id, v] : u.marker_offsets) offsets[py::int_(id)] = column(v);
  return py::dict("replicates"_a = u.replicates, "failed"_a = u.failed,
                  "rotation_deg"_a = u.rotation_deg, "translation"_a = column(u.translation),
                  "translation_norm"_a = u.translation_norm, "marker_offsets"_a = offsets);
}

// ---------------------------------------------------------------- reports

// calibrate_hand_eye / calibrate_robot_world_hand_eye: kdereg::calibrateTargetPoses's result.
struct TargetReport {
  TargetPoseResult r;
  std::string mounting, X_name, Y_name;
  std::vector<bool> outlier;  // rejected by the acceptance rule
  double report_threshold = 0.0;
  py::object cross_validation = py::none(), bootstrap = py::none();
};

// calibrate_markers / calibrate_point_pairs: kdereg::calibratePoses / calibratePairs's result.
struct PointReport {
  HandEyeResult r;
  std::string mode, mounting, X_name, offsets_frame;
  std::vector<bool> outlier;  // rejected by the acceptance rule
  double report_threshold = 0.0;
  py::object cross_validation = py::none(), bootstrap = py::none();
};

std::string xName(Mounting m) { return m == Mounting::EyeInHand ? "T_gripper_cam" : "T_base_cam"; }
std::string yName(Mounting m) { return m == Mounting::EyeInHand ? "T_base_target" : "T_gripper_target"; }

struct Extras {
  int cv = 0, bootstrap = 0;
  std::uint32_t seed = 1;
};

TargetReport calibrateTargets(const TargetPoseData& data, const Params& params,
                              double rotation_scale, const Extras& extras) {
  TargetReport rep;
  TargetSolverOptions options;
  options.rotation_scale = rotation_scale;
  std::optional<TargetCrossValidation> cv;
  std::optional<Uncertainty> u;
  {
    py::gil_scoped_release release;
    rep.r = calibrateTargetPoses(data, params, options);
    rep.report_threshold = outlierThreshold(rep.r.residuals);
    if (extras.cv != 0) {
      cv = crossValidateTargetPoses(data, extras.cv, extras.seed, [&](const TargetPoseData& d) {
        const TargetPoseResult r = calibrateTargetPoses(d, params, options);
        return std::make_pair(r.transform, r.target_pose);
      });
    }
    if (extras.bootstrap != 0) {
      u = bootstrapTargetPoses(data, params, rep.r.transform, extras.bootstrap, extras.seed, options);
    }
  }
  rep.outlier = rep.r.outlier;
  rep.mounting = toString(data.mounting);
  rep.X_name = xName(data.mounting);
  rep.Y_name = yName(data.mounting);
  if (cv) {
    rep.cross_validation = py::dict("folds"_a = cv->folds, "seed"_a = extras.seed,
                                    "failed_folds"_a = cv->failed_folds,
                                    "rotation_deg"_a = statsDict(cv->rotation_deg),
                                    "translation"_a = statsDict(cv->translation));
  }
  if (u) rep.bootstrap = uncertaintyDict(*u);
  return rep;
}

PointReport calibrateData(const HandEyeData& data, const Params& params, const Extras& extras) {
  PointReport rep;
  std::optional<CrossValidation> cv;
  std::optional<Uncertainty> u;
  {
    py::gil_scoped_release release;
    rep.r = calibrate(data, params);
    rep.report_threshold = outlierThreshold(rep.r.residuals);
    if (extras.cv != 0) cv = crossValidate(data, params, extras.cv, extras.seed);
    if (extras.bootstrap != 0) u = bootstrap(data, params, rep.r, extras.bootstrap, extras.seed);
  }
  rep.outlier = rejected(rep.r.accepted, data.size());
  rep.mode = data.poseMode() ? "markers" : "point_pairs";
  rep.mounting = data.poseMode() ? toString(data.mounting) : "eye-to-hand";
  rep.X_name = data.poseMode() ? xName(data.mounting) : "T_base_cam";
  rep.offsets_frame = data.poseMode() ? (data.mounting == Mounting::EyeToHand ? "gripper" : "base") : "";
  if (cv) {
    rep.cross_validation = py::dict("folds"_a = cv->folds, "seed"_a = extras.seed,
                                    "failed_folds"_a = cv->failed_folds,
                                    "errors"_a = statsDict(cv->errors));
  }
  if (u) rep.bootstrap = uncertaintyDict(*u);
  return rep;
}

std::vector<bool> aboveThreshold(const Eigen::VectorXd& residuals, double threshold) {
  std::vector<bool> out(static_cast<std::size_t>(residuals.size()));
  for (Eigen::Index k = 0; k < residuals.size(); ++k) out[static_cast<std::size_t>(k)] = residuals(k) > threshold;
  return out;
}

// What both reports have: per-sample residuals, weights and outlier flags, the report statistic,
// the rounds, and the optional cross-validation and bootstrap.
template <typename Report>
void defineSampleReport(py::class_<Report>& c) {
  c.def_property_readonly("residuals", [](const Report& r) { return r.r.residuals; },
                          "per sample: residual norm (input units), the quantity weighted")
      .def_property_readonly("weights", [](const Report& r) { return r.r.weights; },
                             "per sample: final weight, largest 1; 0 for rejected samples")
      .def_property_readonly("outlier", [](const Report& r) { return boolArray(r.outlier); },
                             "per sample: rejected by the estimator's acceptance rule (weight 0); "
                             "all False for least squares and the paper preset, which reject nothing")
      .def_property_readonly("accepted", [](const Report& r) {
            std::vector<bool> a(r.outlier.size());
            for (std::size_t k = 0; k < a.size(); ++k) a[k] = !r.outlier[k];
            return boolArray(a);
          }, "per sample: not an outlier")
      .def_property_readonly("outlier_indices", [](const Report& r) {
            std::vector<std::size_t> k;
            for (std::size_t i = 0; i < r.outlier.size(); ++i) if (r.outlier[i]) k.push_back(i);
            return k;
          })
      .def_readonly("report_threshold", &Report::report_threshold,
                    "a statistic, not the decision: median(residuals) + 3 * 1.4826 * MAD(residuals)")
      .def_property_readonly("above_report_threshold", [](const Report& r) {
            return boolArray(aboveThreshold(r.r.residuals, r.report_threshold));
          }, "residuals > report_threshold (a statistic; the decision is `outlier`)")
      .def_property_readonly("iterations", [](const Report& r) { return r.r.iterations; })
      .def_property_readonly("converged", [](const Report& r) { return r.r.converged; })
      .def_property_readonly("termination", [](const Report& r) { return std::string(toString(r.r.termination)); })
      .def_property_readonly("accepted_count", [](const Report& r) { return r.r.accepted_count; })
      .def_property_readonly("rms", [](const Report& r) { return r.r.rms; })
      .def_readonly("cross_validation", &Report::cross_validation)
      .def_readonly("bootstrap", &Report::bootstrap);
}

py::tuple split(const Eigen::Isometry3d& T) {
  return py::make_tuple(Eigen::Matrix3d(T.linear()), Eigen::Vector3d(T.translation()));
}

// ---------------------------------------------------------------- docstrings

constexpr const char* kModuleDoc = R"(kdereg: robust rigid transforms and hand-eye calibration by kernel-density weighting.

numpy in, numpy out, in OpenCV's conventions. Every transform is named T_to_from:
p_to = R p_from + t, as OpenCV's R_gripper2base maps gripper coordinates into the base frame.
Frames: base (robot base), gripper (robot flange / tool), cam (camera), target (calibration
board, OpenCV's "world" in calibrateRobotWorldHandEye).

Functions:
  estimate(source, target, *, preset="default", **overrides)      point pairs -> T_target_source
  estimate_point_to_plane(source, target, normals, *, preset="icp")  pairs + target normals -> T_target_source
  calibrate_hand_eye(R_gripper2base, t_gripper2base, R_target2cam, t_target2cam, mounting=...)
  calibrate_robot_world_hand_eye(R_world2cam, t_world2cam, R_base2gripper, t_base2gripper)
  calibrate_markers(R_gripper2base, t_gripper2base, points_cam, pose_index, marker_id, *, mounting=...)
  calibrate_point_pairs(points_cam, points_base)

Errors raise kdereg.InvalidInput (malformed input) or kdereg.DegenerateInput (input that does not
determine the result), both kdereg.Error, a ValueError, with the core's message.
Presets (kdereg.PRESETS): default, paper, least-squares, icp, high-breakdown. See docs/PYTHON.md.)";

constexpr const char* kHandEyeDoc = R"(calibrate_hand_eye(R_gripper2base, t_gripper2base, R_target2cam, t_target2cam, *, mounting="eye-in-hand", preset="default", params=None, rotation_scale=0.0, cv=0, bootstrap=0, seed=1, **overrides) -> (R, t, report)

Hand-eye calibration from robot poses and calibration-target poses, the arguments of
cv2.calibrateHandEye, robust to bad samples (kdereg::calibrateTargetPoses: A X = Y B with one
sample per pose; a bad PnP solution or a robot pose out of sync is flagged whole).

R_gripper2base, t_gripper2base: the robot pose of each sample, T_base_gripper
    (p_base = R p_gripper + t), as the robot controller reports it -- in BOTH mountings (unlike
    OpenCV's eye-to-hand recipe, do not invert them; mounting says which problem it is).
R_target2cam, t_target2cam: the board pose of each image, T_cam_target (p_cam = R p_target + t),
    e.g. from cv2.solvePnP.
    Rotations: N x 3 x 3 matrices or N rotation vectors (N x 3, N x 3 x 1), or a list of 3x3 / 3x1
    arrays; translations N x 3 or N x 3 x 1 or a list of 3x1 arrays; float32 or float64. Matrices
    must be rotations within 1e-4 (|R^T R - I|, det R = 1). At least 3 poses, rotated about two
    different axes.
mounting: "eye-in-hand" (camera on the gripper, board fixed): returns R_cam2gripper,
    t_cam2gripper = X = T_gripper_cam; report.Y = T_base_target.
    "eye-to-hand" (camera fixed, board on the gripper): returns R_cam2base, t_cam2base =
    X = T_base_cam; report.Y = T_gripper_target.
preset, params, **overrides: the estimator options (kdereg.Params; "least-squares" is the plain
    least-squares fit of the same model).
rotation_scale: length per radian putting rotation and translation residuals on one scale;
    0 = the median camera-to-target distance.
cv: K >= 2 for K-fold cross-validated held-out errors (report.cross_validation); bootstrap: N >= 2
    replicates for standard errors (report.bootstrap); seed: their seed.

Returns (R, t, report): R 3x3, t 3x1 (as cv2.calibrateHandEye), and a HandEyeReport with X, Y
(4x4), per-pose residuals, weights and outlier flags. Lengths are in the input's unit.)";

constexpr const char* kRobotWorldDoc = R"(calibrate_robot_world_hand_eye(R_world2cam, t_world2cam, R_base2gripper, t_base2gripper, *, preset="default", params=None, rotation_scale=0.0, cv=0, bootstrap=0, seed=1, **overrides) -> (R_base2world, t_base2world, R_gripper2cam, t_gripper2cam, report)

Robot-world hand-eye calibration with the arguments and results of
cv2.calibrateRobotWorldHandEye (camera on the gripper, the "world" = the calibration board fixed
in the robot's workspace), robust to bad samples (kdereg::calibrateTargetPoses, eye-in-hand).

R_world2cam, t_world2cam: T_cam_world of each image (p_cam = R p_world + t), e.g. from solvePnP.
R_base2gripper, t_base2gripper: T_gripper_base of each sample (p_gripper = R p_base + t), the
    inverse of the robot's reported pose. Same shapes and checks as calibrate_hand_eye.

Returns R_base2world, t_base2world (T_world_base = report.Y^-1), R_gripper2cam, t_gripper2cam
(T_cam_gripper = report.X^-1), and the HandEyeReport (X = T_gripper_cam, Y = T_base_target).)";

constexpr const char* kMarkersDoc = R"(calibrate_markers(R_gripper2base, t_gripper2base, points_cam, pose_index, marker_id, *, mounting="eye-to-hand", preset="default", params=None, cv=0, bootstrap=0, seed=1, **overrides) -> (R, t, report)

Hand-eye calibration from robot poses and camera-measured 3D markers whose offsets are unknown
(kdereg::calibratePoses; kdereg_handeye --poses --markers).

R_gripper2base, t_gripper2base: robot poses T_base_gripper (shapes as calibrate_hand_eye).
points_cam: M x 3, marker j's position in the camera frame; pose_index: M ints, the robot pose
    it was seen at; marker_id: M ints (each marker has its own unknown offset, seen in >= 3 poses).
mounting: "eye-to-hand" (camera fixed, markers on the gripper): returns R_cam2base, t_cam2base
    (X = T_base_cam), report.marker_offsets in the gripper frame. "eye-in-hand" (camera on the
    gripper, markers fixed): returns R_cam2gripper, t_cam2gripper (X = T_gripper_cam),
    report.marker_offsets in the base frame.

Returns (R, t, report) with a PointReport (X, per-observation residuals, weights, outlier flags).)";

constexpr const char* kPairsDoc = R"(calibrate_point_pairs(points_cam, points_base, *, preset="default", params=None, cv=0, bootstrap=0, seed=1, **overrides) -> (R_cam2base, t_cam2base, report)

Hand-eye calibration from point pairs (kdereg::calibratePairs; kdereg_handeye PAIRS.txt): the
same physical point measured in the camera frame (points_cam[i]) and in the robot base frame
(points_base[i], e.g. the tool centre point taught to a marker), N x 3 each.

Returns R_cam2base, t_cam2base (X = T_base_cam: p_base = R p_cam + t) and a PointReport.)";

}  // namespace
}  // namespace kdereg::python

PYBIND11_MODULE(kdereg, m) {
  using namespace kdereg;
  using namespace kdereg::python;
  // The docstrings start with the signature in Python's terms (keyword-only options after `*`).
  py::options options;
  options.disable_function_signatures();
  m.doc() = kModuleDoc;
  m.attr("__version__") = KDEREG_VERSION;
  m.attr("PRESETS") = py::make_tuple("default", "paper", "least-squares", "icp", "high-breakdown");

  // Exceptions: kdereg.Error(ValueError) <- InvalidInput, DegenerateInput.
  static py::exception<Error> error(m, "Error", PyExc_ValueError);
  static py::exception<InvalidInput> invalid(m, "InvalidInput", error.ptr());
  static py::exception<DegenerateInput> degenerate(m, "DegenerateInput", error.ptr());
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const InvalidInput& e) {
      PyErr_SetString(invalid.ptr(), e.what());
    } catch (const DegenerateInput& e) {
      PyErr_SetString(degenerate.ptr(), e.what());
    } catch (const Error& e) {
      PyErr_SetString(error.ptr(), e.what());
    }
  });

  // ------------------------------------------------------------ options
  py::enum_<BandwidthRule>(m, "BandwidthRule", "Automatic bandwidth rule (kdereg::BandwidthRule).")
      .value("ROBUST_SCOTT_ISOTROPIC", BandwidthRule::RobustScottIsotropic)
      .value("ROBUST_SCOTT_PER_AXIS", BandwidthRule::RobustScottPerAxis);
  py::enum_<DensityEvaluator>(m, "DensityEvaluator", "Exact or binned density (kdereg::DensityEvaluator).")
      .value("AUTO", DensityEvaluator::Auto)
      .value("EXACT", DensityEvaluator::Exact)
      .value("BINNED", DensityEvaluator::Binned);

  py::class_<DensityParams>(m, "DensityParams", "Kernel density options (kdereg::DensityParams).")
      .def(py::init<>())
      .def_readwrite("bandwidth", &DensityParams::bandwidth, "> 0: fixed bandwidth (input units); 0: automatic")
      .def_readwrite("rule", &DensityParams::rule)
      .def_readwrite("bandwidth_scale", &DensityParams::bandwidth_scale)
      .def_readwrite("leave_one_out", &DensityParams::leave_one_out)
      .def_readwrite("evaluator", &DensityParams::evaluator);
  py::class_<ConsensusParams>(m, "ConsensusParams", "Density-consensus start (kdereg::ConsensusParams).")
      .def(py::init<>())
      .def_readwrite("enabled", &ConsensusParams::enabled)
      .def_readwrite("max_samples", &ConsensusParams::max_samples)
      .def_readwrite("min_samples", &ConsensusParams::min_samples)
      .def_readwrite("confidence", &ConsensusParams::confidence)
      .def_readwrite("seed", &ConsensusParams::seed);
  py::class_<AcceptanceParams>(m, "AcceptanceParams", "Acceptance refit (kdereg::AcceptanceParams).")
      .def(py::init<>())
      .def_readwrite("enabled", &AcceptanceParams::enabled)
      .def_readwrite("threshold", &AcceptanceParams::threshold, "Mahalanobis radius of the rule")
      .def_readwrite("max_rounds", &AcceptanceParams::max_rounds)
      .def_readwrite("settled_fraction", &AcceptanceParams::settled_fraction)
      .def_readwrite("shrinkage_pairs", &AcceptanceParams::shrinkage_pairs)
      .def_readwrite("adaptive_loss", &AcceptanceParams::adaptive_loss);
  py::class_<Params>(m, "Params",
                     "Estimator options (kdereg::Params); Params() is the default preset, "
                     "Params.preset(name) any of kdereg.PRESETS.")
      .def(py::init<>())
      .def_static("preset", &Params::preset, "name"_a,
                  "preset(name) -> Params: the preset called name, one of kdereg.PRESETS")
      .def_static("paper", &Params::paper, "paper() -> Params: the seed paper's exact variant")
      .def_static("least_squares", &Params::leastSquares, "least_squares() -> Params: plain least squares")
      .def_static("icp", &Params::icp, "icp() -> Params: the estimator inside ICP (the PCL plugin's default)")
      .def_static("high_breakdown", &Params::highBreakdown,
                  "high_breakdown() -> Params: the default with all 10000 consensus samples (80-90% outliers)")
      .def_readwrite("max_iterations", &Params::max_iterations, "reweighting rounds; 0 = least squares")
      .def_readwrite("early_stop", &Params::early_stop)
      .def_readwrite("tolerance", &Params::tolerance)
      .def_readwrite("density", &Params::density)
      .def_readwrite("min_pairs_for_density", &Params::min_pairs_for_density)
      .def_readwrite("degeneracy_ratio", &Params::degeneracy_ratio)
      .def_readwrite("consensus", &Params::consensus)
      .def_readwrite("acceptance", &Params::acceptance)
      .def_readwrite("weight_cap", &Params::weight_cap)
      .def_readwrite("sampled_rounds", &Params::sampled_rounds);

  bindEstimators(m);

  // ------------------------------------------------------------ hand-eye reports
  py::class_<TargetReport> target_report(m, "HandEyeReport",
                                          "Report of calibrate_hand_eye / calibrate_robot_world_hand_eye: "
                                          "X, Y and what the calibration did to each pose (input order).");
  defineSampleReport(target_report);
  target_report
      .def_property_readonly("X", [](const TargetReport& r) { return Eigen::Matrix4d(r.r.transform.matrix()); },
                             "4x4 X: T_gripper_cam (eye-in-hand) or T_base_cam (eye-to-hand)")
      .def_property_readonly("Y", [](const TargetReport& r) { return Eigen::Matrix4d(r.r.target_pose.matrix()); },
                             "4x4 Y: T_base_target (eye-in-hand) or T_gripper_target (eye-to-hand)")
      .def_readonly("X_name", &TargetReport::X_name)
      .def_readonly("Y_name", &TargetReport::Y_name)
      .def_readonly("mounting", &TargetReport::mounting)
      .def_property_readonly("rotation_residuals_deg", [](const TargetReport& r) {
            return Eigen::VectorXd(r.r.rotation_residuals * (180.0 / 3.14159265358979323846));
          }, "per pose: angle between predicted and measured T_cam_target, degrees")
      .def_property_readonly("translation_residuals", [](const TargetReport& r) { return r.r.translation_residuals; },
                             "per pose: distance between predicted and measured target origins (input units)")
      .def_property_readonly("rotation_scale", [](const TargetReport& r) { return r.r.rotation_scale; },
                             "length per radian used in the residual (s * rotation vector, translation)")
      .def_property_readonly("bandwidths", [](const TargetReport& r) { return r.r.bandwidths; })
      .def_property_readonly("consensus_samples", [](const TargetReport& r) { return r.r.consensus_samples; })
      .def("__repr__", [](const TargetReport& r) {
        std::size_t bad = 0;
        for (bool o : r.outlier) bad += o;
        return "<kdereg.HandEyeReport " + r.mounting + ", " + std::to_string(r.outlier.size()) +
               " poses, " + std::to_string(bad) + " outlier(s), X = " + r.X_name + ", Y = " + r.Y_name + ">";
      });

  py::class_<PointReport> point_report(m, "PointReport",
                                        "Report of calibrate_markers / calibrate_point_pairs: X and what "
                                        "the calibration did to each sample (input order).");
  defineSampleReport(point_report);
  point_report
      .def_property_readonly("X", [](const PointReport& r) { return Eigen::Matrix4d(r.r.transform.matrix()); },
                             "4x4 X: T_base_cam (point pairs, markers eye-to-hand) or T_gripper_cam (markers eye-in-hand)")
      .def_readonly("X_name", &PointReport::X_name)
      .def_readonly("mode", &PointReport::mode)
      .def_readonly("mounting", &PointReport::mounting)
      .def_property_readonly("marker_offsets", [](const PointReport& r) {
            py::dict d;
            for (const auto& [id, v] : r.r.marker_offsets) d[py::int_(id)] = column(v);
            return d;
          }, "marker id -> position, in marker_offsets_frame (markers mode)")
      .def_readonly("marker_offsets_frame", &PointReport::offsets_frame)
      .def_property_readonly("residual_vectors", [](const PointReport& r) {
            return Eigen::MatrixX3d(r.r.residual_vectors.transpose());
          }, "N x 3: X c - b per sample (base frame; gripper frame for markers eye-in-hand)")
      .def_property_readonly("bandwidths", [](const PointReport& r) { return rowsOf(r.r.bandwidths); })
      .def_property_readonly("weighted_rms", [](const PointReport& r) { return r.r.weighted_rms; })
      .def_property_readonly("pipeline_rounds", [](const PointReport& r) { return r.r.pipeline_rounds; })
      .def("__repr__", [](const PointReport& r) {
        return "<kdereg.PointReport " + r.mode + ", " + std::to_string(r.outlier.size()) +
               " samples, X = " + r.X_name + ">";
      });

  // ------------------------------------------------------------ hand-eye functions
  m.def("calibrate_hand_eye",
        [](const py::handle& R_gripper2base, const py::handle& t_gripper2base,
           const py::handle& R_target2cam, const py::handle& t_target2cam, const std::string& mounting,
           const std::string& preset, const py::object& params, double rotation_scale, int cv,
           int bootstrap, std::uint32_t seed, const py::kwargs& overrides) {
          const Params p = paramsOf(preset, params, overrides);
          TargetPoseData data;
          data.mounting = mountingOf(mounting);
          data.robot = poses(R_gripper2base, t_gripper2base, "R_gripper2base", "t_gripper2base");
          data.target = poses(R_target2cam, t_target2cam, "R_target2cam", "t_target2cam");
          checkSameCount(data.robot.size(), data.target.size(), "R_gripper2base", "R_target2cam");
          TargetReport rep = calibrateTargets(data, p, rotation_scale, {cv, bootstrap, seed});
          const py::tuple X = split(rep.r.transform);
          return py::make_tuple(X[0], X[1].attr("reshape")(3, 1), rep);
        },
        kHandEyeDoc, "R_gripper2base"_a, "t_gripper2base"_a, "R_target2cam"_a, "t_target2cam"_a,
        py::kw_only(), "mounting"_a = "eye-in-hand", "preset"_a = "default", "params"_a = py::none(),
        "rotation_scale"_a = 0.0, "cv"_a = 0, "bootstrap"_a = 0, "seed"_a = 1);

  m.def("calibrate_robot_world_hand_eye",
        [](const py::handle& R_world2cam, const py::handle& t_world2cam,
           const py::handle& R_base2gripper, const py::handle& t_base2gripper,
           const std::string& preset, const py::object& params, double rotation_scale, int cv,
           int bootstrap, std::uint32_t seed, const py::kwargs& overrides) {
          const Params p = paramsOf(preset, params, overrides);
          TargetPoseData data;
          data.mounting = Mounting::EyeInHand;
          data.target = poses(R_world2cam, t_world2cam, "R_world2cam", "t_world2cam");
          // The core's robot pose is T_base_gripper, the inverse of OpenCV's base2gripper.
          data.robot = poses(R_base2gripper, t_base2gripper, "R_base2gripper", "t_base2gripper", true);
          checkSameCount(data.target.size(), data.robot.size(), "R_world2cam", "R_base2gripper");
          TargetReport rep = calibrateTargets(data, p, rotation_scale, {cv, bootstrap, seed});
          const py::tuple base2world = split(rep.r.target_pose.inverse());
          const py::tuple gripper2cam = split(rep.r.transform.inverse());
          return py::make_tuple(base2world[0], base2world[1].attr("reshape")(3, 1), gripper2cam[0],
                                gripper2cam[1].attr("reshape")(3, 1), rep);
        },
        kRobotWorldDoc, "R_world2cam"_a, "t_world2cam"_a, "R_base2gripper"_a, "t_base2gripper"_a,
        py::kw_only(), "preset"_a = "default", "params"_a = py::none(), "rotation_scale"_a = 0.0,
        "cv"_a = 0, "bootstrap"_a = 0, "seed"_a = 1);

  m.def("calibrate_markers",
        [](const py::handle& R_gripper2base, const py::handle& t_gripper2base,
           const py::handle& points_cam, const std::vector<long long>& pose_index,
           const std::vector<int>& marker_id, const std::string& mounting, const std::string& preset,
           const py::object& params, int cv, int bootstrap, std::uint32_t seed,
           const py::kwargs& overrides) {
          const Params p = paramsOf(preset, params, overrides);
          HandEyeData data;
          data.mounting = mountingOf(mounting);
          data.poses = poses(R_gripper2base, t_gripper2base, "R_gripper2base", "t_gripper2base");
          data.camera = rowsToPoints(points_cam, "points_cam");
          const auto n = static_cast<std::size_t>(data.camera.cols());
          if (pose_index.size() != n || marker_id.size() != n) {
            throw InvalidInput("pose_index, marker_id: " + std::to_string(pose_index.size()) + " and " +
                               std::to_string(marker_id.size()) + " entries, but points_cam has " +
                               std::to_string(n) + " rows; one of each per observation");
          }
          for (std::size_t j = 0; j < n; ++j) {
            if (pose_index[j] < 0 || static_cast<std::size_t>(pose_index[j]) >= data.poses.size()) {
              throw InvalidInput("pose_index[" + std::to_string(j) + "] = " + std::to_string(pose_index[j]) +
                                 " is not a pose (0.." + std::to_string(data.poses.size()) + " - 1)");
            }
            data.pose_index.push_back(static_cast<std::size_t>(pose_index[j]));
          }
          data.marker_id = marker_id;
          PointReport rep = calibrateData(data, p, {cv, bootstrap, seed});
          const py::tuple X = split(rep.r.transform);
          return py::make_tuple(X[0], X[1].attr("reshape")(3, 1), rep);
        },
        kMarkersDoc, "R_gripper2base"_a, "t_gripper2base"_a, "points_cam"_a, "pose_index"_a,
        "marker_id"_a, py::kw_only(), "mounting"_a = "eye-to-hand", "preset"_a = "default",
        "params"_a = py::none(), "cv"_a = 0, "bootstrap"_a = 0, "seed"_a = 1);

  m.def("calibrate_point_pairs",
        [](const py::handle& points_cam, const py::handle& points_base, const std::string& preset,
           const py::object& params, int cv, int bootstrap, std::uint32_t seed,
           const py::kwargs& overrides) {
          const Params p = paramsOf(preset, params, overrides);
          HandEyeData data;
          data.camera = rowsToPoints(points_cam, "points_cam");
          data.base = rowsToPoints(points_base, "points_base");
          if (data.camera.cols() != data.base.cols()) {
            throw InvalidInput("points_base: " + std::to_string(data.base.cols()) +
                               " points, but points_cam has " + std::to_string(data.camera.cols()) +
                               "; row i of one pairs with row i of the other");
          }
          PointReport rep = calibrateData(data, p, {cv, bootstrap, seed});
          const py::tuple X = split(rep.r.transform);
          return py::make_tuple(X[0], X[1].attr("reshape")(3, 1), rep);
        },
        kPairsDoc, "points_cam"_a, "points_base"_a, py::kw_only(), "preset"_a = "default",
        "params"_a = py::none(), "cv"_a = 0, "bootstrap"_a = 0, "seed"_a = 1);
}

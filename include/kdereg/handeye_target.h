// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file handeye_target.h
/// \brief Hand-eye calibration from calibration-target poses (T_camera_target per image, e.g. from
/// PnP on a chessboard) and robot poses: the robot-world hand-eye form A_k X = Y B_k, robust per
/// sample by kernel-density weighting of the samples' pose residuals (Zhang, Qu, Xu, Zou 2017,
/// carried over from point residuals to whole-pose residuals).
///
/// One sample is one robot pose with its image. Frames:
/// - eye-in-hand (camera on the tool, target fixed): X = T_tool_camera, Y = T_base_target,
///   A_k = T_base_tool, B_k = T_target_camera = T_camera_target⁻¹;
/// - eye-to-hand (camera fixed, target on the tool): X = T_base_camera, Y = T_tool_target,
///   A_k = T_tool_base = T_base_tool⁻¹, B_k = T_target_camera.
/// Either way the predicted target pose of sample k is T̂_camera_target = X⁻¹ A_k⁻¹ Y.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <vector>

#include "kdereg/estimator.h"
#include "kdereg/handeye.h"

namespace kdereg {

/// \brief Calibration data of the target-pose mode: sample k is the robot at robot[k] while the
/// camera saw the target at target[k].
struct TargetPoseData {
  Mounting mounting = Mounting::EyeInHand;
  std::vector<Eigen::Isometry3d> robot;   ///< T_base_tool of each sample
  std::vector<Eigen::Isometry3d> target;  ///< T_camera_target of each sample

  std::size_t size() const { return robot.size(); }
  /// \brief The samples given, in that order (repeats allowed).
  TargetPoseData subset(const std::vector<std::size_t>& samples) const;
};

/// \brief Options of the target-pose solver beyond the estimator Params.
struct TargetSolverOptions {
  /// Length per radian that puts rotation and translation residuals on one scale (see
  /// targetResidual()); 0 (the default) = the median camera-to-target distance median_k ‖t_k‖ of
  /// the measured target poses: a rotation error of δθ then counts as much as the displacement
  /// δθ·D of the target's origin when the camera turns by δθ at the typical distance D.
  double rotation_scale = 0.0;
  /// Gauss-Newton steps of each weighted fit at most; a fit stops when a step moves less than
  /// 1e-13 rad and 1e-13 × the scale.
  int gauss_newton_steps = 50;
  /// Smallest allowed ratio σ₂/σ₁ of the singular values of the robot's relative rotation vectors
  /// (see checkRotationSpan()); below it the poses turn about one axis only and X is not
  /// determined (about 1e-2: the second axis turns by 1 % of the first).
  double min_rotation_span = 1e-2;
};

/// \brief Why a sample was flagged and how it fitted.
struct TargetPoseResult {
  /// X: T_tool_camera (eye-in-hand) or T_base_camera (eye-to-hand).
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();
  /// Y: T_base_target (eye-in-hand) or T_tool_target (eye-to-hand).
  Eigen::Isometry3d target_pose = Eigen::Isometry3d::Identity();
  /// Per sample, input order: geodesic angle between predicted and measured T_camera_target
  /// (radians), and the distance between their translations (length units of the input).
  Eigen::VectorXd rotation_residuals;
  Eigen::VectorXd translation_residuals;
  /// ‖targetResidual()‖ of each sample (length units), the quantity the weights are taken over.
  Eigen::VectorXd residuals;
  /// Final weight of each sample, largest 1: after the acceptance refit 1 for accepted samples and
  /// 0 for rejected ones; the density weights of the last round when the refit did not run.
  Eigen::VectorXd weights;
  /// Outlier decision per sample: rejected by the acceptance rule (Params::acceptance); all false
  /// when the rule did not run (least squares, Params::paper()), which reject nothing. The report
  /// statistic outlierThreshold() on `residuals` is a separate figure, not this decision.
  std::vector<bool> outlier;
  /// The rotation scale used (length per radian).
  double rotation_scale = 0.0;
  std::vector<double> bandwidths;  ///< isotropic 6-D bandwidth of each weighting round
  int iterations = 0;              ///< weighting rounds done
  bool converged = false;
  Termination termination = Termination::LeastSquares;
  int consensus_samples = 0;       ///< minimal samples drawn by the consensus start
  std::size_t accepted_count = 0;  ///< samples accepted by the refit (0 when it did not run)
  double rms = 0.0;                ///< sqrt(mean ‖e‖²) over the samples
};

/// \brief Residual of one sample, a 6-vector in the camera frame:
///   e = (s · log(R̂ Rᵀ), t̂ − t),  T̂_camera_target = X⁻¹ A⁻¹ Y = (R̂, t̂), measured (R, t),
/// log the rotation vector (radians), s the rotation scale (length per radian). Units: length.
Eigen::Matrix<double, 6, 1> targetResidual(const Eigen::Isometry3d& X, const Eigen::Isometry3d& Y,
                                           const Eigen::Isometry3d& robot,
                                           const Eigen::Isometry3d& target, Mounting mounting,
                                           double rotation_scale);

/// \brief Predicted T_camera_target of a sample with robot pose T_base_tool.
Eigen::Isometry3d predictTargetPose(const Eigen::Isometry3d& X, const Eigen::Isometry3d& Y,
                                    const Eigen::Isometry3d& robot, Mounting mounting);

/// \brief The identifiability condition: with ω_k = log(R_A0ᵀ R_Ak) the robot's relative rotation
/// vectors (k = 1..n−1, radians) and σ₁ ≥ σ₂ ≥ σ₃ the singular values of [ω_1 … ω_n−1], X and Y are
/// determined iff the relative rotation axes are not all parallel, σ₂ > 0; the check asks
/// σ₂ ≥ min_ratio · σ₁. Two non-parallel axes suffice (the third follows from their product).
/// \throws DegenerateInput naming σ₁ and σ₂ as RMS angles in degrees and the ratio
void checkRotationSpan(const TargetPoseData& data, double min_ratio);

/// \brief Closed-form start (Shah 2013's separable linear solution, weighted): the rotations from
/// the null vector of Σ_k w_k ‖R_Ak R_X − R_Y R_Bk‖²_F over (vec R_X, vec R_Y), each block scaled
/// to determinant 1 and projected onto SO(3); then (t_X, t_Y) by weighted least squares of
/// R_Ak t_X − t_Y = R_Y t_Bk − t_Ak.
/// \throws DegenerateInput when the rotation null space is not one-dimensional
void closedFormTargetPoses(const TargetPoseData& data, const Eigen::VectorXd& weights,
                           Eigen::Isometry3d& X, Eigen::Isometry3d& Y);

/// \brief Robust calibration from target poses (the default Params{}: the pipeline of estimate()
/// on whole-pose residuals):
/// 1. closed-form start (closedFormTargetPoses(), w = 1), refined by Gauss-Newton on
///    Σ_k ‖targetResidual()‖² (least squares; `Params::leastSquares()` stops here);
/// 2. consensus start (params.consensus.enabled): minimal samples of 3 poses solved in closed
///    form, scored by the density of the 6-D residuals at the origin, max_{k≥6} (k−3)/r₍ₖ₎⁶; each
///    new best refined by least squares on the samples within 4.739 σ̂ (√ of χ²₆'s 99.9% point,
///    σ̂ = median ‖e‖ / 2.3126), whose count m drives RANSAC's stopping rule
///    N = log(1 − p) / log(1 − (m/n)³);
/// 3. params.max_iterations rounds: e_k, an isotropic Gaussian kernel density over the 6-D e_k with
///    h = σ̂ · n^(−1/10) (Scott's rule for d = 6, σ̂ = median_k ‖e_k − med e‖ / 2.3126, sqrt of the
///    χ²₆ median, over all samples at the current estimate), w_k = f(e_k) / max f
///    (paper eq. 20, leave-one-out per params.density), weighted Gauss-Newton refit;
/// 4. acceptance refit (params.acceptance.enabled): accept k iff e_kᵀ Σ⁻¹ e_k ≤ c²
///    (c = params.acceptance.threshold), Σ the 6×6 covariance of the accepted samples' residuals
///    scaled by m/(m−2) for the 12 fitted parameters and shrunk towards its diagonal with weight
///    min(1, shrinkage_pairs/m); least squares on the accepted samples; repeated until the set
///    repeats. Rejected samples are the flagged outliers.
/// \throws InvalidInput fewer than 3 samples, mismatched counts, non-finite poses, bad options
/// \throws DegenerateInput robot rotations about one axis only (checkRotationSpan())
TargetPoseResult calibrateTargetPoses(const TargetPoseData& data, const Params& params = {},
                                      const TargetSolverOptions& options = {});

/// \brief Held-out errors of a calibration on `test`: per sample the geodesic angle (degrees) and
/// the translation distance (length units) between predicted and measured T_camera_target.
struct TargetPoseErrors {
  Eigen::VectorXd rotation_deg;
  Eigen::VectorXd translation;
};
/// \throws InvalidInput for mismatched counts
TargetPoseErrors targetPoseErrors(const TargetPoseData& test, const Eigen::Isometry3d& X,
                                  const Eigen::Isometry3d& Y);

/// \brief A calibration method for crossValidateTargetPoses(): (X, Y) from a training subset.
using TargetCalibrator =
    std::function<std::pair<Eigen::Isometry3d, Eigen::Isometry3d>(const TargetPoseData& train)>;

/// \brief K-fold cross-validated held-out error over whole samples (folds shuffled from the seed
/// as in crossValidate()); `held_out` (optional) marks the samples whose errors enter
/// the statistics (e.g. only the clean ones of a corrupted set; empty = all).
struct TargetCrossValidation {
  int folds = 0;
  ErrorStats rotation_deg;
  ErrorStats translation;
  int failed_folds = 0;  ///< folds whose calibrator threw a kdereg::Error (skipped)
  TargetPoseErrors errors;  ///< per sample (NaN for samples of failed folds)
};
/// \throws InvalidInput for k < 2, more folds than samples, an empty calibrator
TargetCrossValidation crossValidateTargetPoses(const TargetPoseData& data, int k,
                                               std::uint32_t seed,
                                               const TargetCalibrator& calibrator,
                                               const std::vector<bool>& held_out = {});

/// \brief Bootstrap standard errors of X: samples resampled with replacement, recalibrated with
/// `params`, and the spread of the replicates' X about `estimate` (Uncertainty::marker_offsets
/// stays empty); replicates whose resample is degenerate are counted as failed.
/// \throws InvalidInput for replicates < 2
/// \throws DegenerateInput when every replicate failed
Uncertainty bootstrapTargetPoses(const TargetPoseData& data, const Params& params,
                                 const Eigen::Isometry3d& estimate, int replicates,
                                 std::uint32_t seed, const TargetSolverOptions& options = {});

}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file handeye.h
/// \brief Robot hand-eye calibration by kernel-density weighting of residuals (Zhang, Qu, Xu, Zou
/// 2017): from point pairs (camera ↔ robot base), or from robot poses with camera-measured markers
/// whose offsets are unknown, for both mountings; plus the evaluation used to judge a calibration
/// (held-out reconstruction error, K-fold cross-validation, bootstrap standard errors).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <vector>

#include "kdereg/estimator.h"

namespace kdereg {

/// \brief Where the camera is.
enum class Mounting {
  /// Camera fixed in the world, marker(s) on the tool. Unknowns: T_base_camera and each marker's
  /// position in the tool frame. Model: T_base_camera · c = T_base_tool · o_m.
  EyeToHand,
  /// Camera on the tool, marker(s) fixed in the world. Unknowns: T_tool_camera and each marker's
  /// position in the base frame. Model: T_tool_camera · c = T_base_tool⁻¹ · p_m.
  EyeInHand,
};

/// \brief "eye-to-hand" or "eye-in-hand".
const char* toString(Mounting mounting);

/// \brief Calibration data of either input mode.
///
/// Pair mode (`poses` empty): sample i is the pair camera.col(i) ↔ base.col(i), the result is
/// T_base_camera with base ≈ T · camera.
/// Pose mode: sample j is marker `marker_id[j]` measured at camera.col(j) while the robot was at
/// `poses[pose_index[j]]` (= T_base_tool); a pose may have several samples or none.
struct HandEyeData {
  Mounting mounting = Mounting::EyeToHand;
  Points camera;                          ///< 3×N camera-frame points, one per sample
  Points base;                            ///< pair mode: 3×N robot-base points
  std::vector<Eigen::Isometry3d> poses;   ///< pose mode: T_base_tool of each robot pose
  std::vector<std::size_t> pose_index;    ///< pose mode: pose of each sample
  std::vector<int> marker_id;             ///< pose mode: marker of each sample

  bool poseMode() const { return !poses.empty(); }
  std::size_t size() const { return static_cast<std::size_t>(camera.cols()); }
  /// \brief Unit of resampling and of cross-validation folds of each sample: the pair index in
  /// pair mode, the pose index in pose mode (the samples of one pose share its pose error).
  std::size_t group(std::size_t sample) const;
  /// \brief The data restricted to the given samples, in that order (repeats allowed); poses are
  /// kept whole so pose indices stay valid.
  HandEyeData subset(const std::vector<std::size_t>& samples) const;
};

/// \brief Options of the pose-mode solver beyond the estimator Params.
struct PoseSolverOptions {
  /// Alternations of (offsets | rigid fit) per weighting round before the joint Gauss-Newton
  /// polish; they bring the estimate close cheaply, the polish makes it the exact minimum.
  int alternations = 10;
  /// Joint Gauss-Newton steps per round at most; stops when a step moves less than 1e-12 relative.
  int gauss_newton_steps = 30;
  /// Minimum poses a marker must be seen in.
  int min_poses_per_marker = 3;
  /// Smallest allowed ratio of singular values of the (translation, offsets) system; below it the
  /// poses do not rotate enough to determine an offset (about 1e-3 ≈ 0.1° of rotation spread).
  double min_conditioning = 1e-3;
  /// Rounds at most of the robust pipeline (calibratePoses() with the consensus start or the
  /// acceptance refit on): each round runs estimate() on the pairs c_j ↔ B_j o_m for the current
  /// offsets and refits X and the offsets jointly with its weights; they stop when the accepted set
  /// repeats and X moves by less than Params::tolerance. Must be ≥ 1.
  int pipeline_rounds = 20;
};

/// \brief A hand-eye calibration and what it did to each sample.
struct HandEyeResult {
  /// T_base_camera (pair mode, eye-to-hand) or T_tool_camera (eye-in-hand).
  Eigen::Isometry3d transform = Eigen::Isometry3d::Identity();
  /// Pose mode: marker id → position in the tool frame (eye-to-hand) or base frame (eye-in-hand).
  std::map<int, Eigen::Vector3d> marker_offsets;
  /// Residual vector of each sample, in input order: pair mode T·c − b (base frame); pose mode
  /// X·c − B·o with B = T_base_tool (eye-to-hand, base frame) or T_base_tool⁻¹ (eye-in-hand,
  /// tool frame), the frame in which camera noise has one fixed orientation.
  Points residual_vectors;
  Eigen::VectorXd residuals;  ///< ‖residual vector‖ of each sample (NaN for skipped pairs)
  Eigen::VectorXd weights;    ///< final weight of each sample, largest 1 (1 for least squares)
  std::vector<Eigen::Vector3d> bandwidths;  ///< bandwidth of each weighting round
  int iterations = 0;         ///< weighting rounds done
  bool converged = false;
  Termination termination = Termination::LeastSquares;
  double rms = 0.0;           ///< sqrt(mean r²) over the used samples
  double weighted_rms = 0.0;  ///< sqrt(Σ w r² / Σ w)
  /// As estimate() reports them (pose mode: of the last pipeline round): the acceptance rule's
  /// decision per sample (empty when it did not run), the accepted count, the final loss, the
  /// consensus start's minimal samples; and the pipeline rounds done in pose mode
  /// (PoseSolverOptions::pipeline_rounds; 0 without the pipeline).
  std::vector<bool> accepted;
  std::size_t accepted_count = 0;
  FinalLoss final_loss = FinalLoss::LeastSquares;
  double final_loss_k = 0.0;
  int consensus_samples = 0;
  int pipeline_rounds = 0;
};

/// \brief Calibration from point pairs: estimate() of camera → base, T_base_camera.
/// \throws InvalidInput, DegenerateInput as estimate()
HandEyeResult calibratePairs(const Points& camera, const Points& base, const Params& params = {});

/// \brief Calibration from robot poses and camera-measured markers with unknown offsets.
///
/// With B_j = T_base_tool (eye-to-hand) or T_base_tool⁻¹ (eye-in-hand) of sample j's pose, solves
///   min over X, o  Σ_j w_j ‖X c_j − B_j o_{m(j)}‖²
/// 1. linear initialisation: the equations R c + t − R_B o = t_B are linear in (R as 9 numbers, t,
///    o); their least-squares solution, R projected onto SO(3), then t and o re-solved for that R;
/// 2. least squares (w = 1): the weighted problem below with w = 1;
/// 3. with the consensus start or the acceptance refit on (the default Params{}): the pipeline of
///    estimate(). For fixed offsets the problem is the point-pair problem c_j ↔ b_j = B_j o_{m(j)}
///    with the same residual X c_j − b_j; each round runs estimate(c, b, params) (consensus start,
///    density rounds, acceptance refit, adaptive final loss) and solves the weighted problem with
///    its final weights (0 for rejected samples), which moves the offsets, until the accepted set
///    repeats and X moves by less than params.tolerance (PoseSolverOptions::pipeline_rounds);
///    with both off (Params::paper()): params.max_iterations rounds of residuals e_j,
///    h = selectBandwidth(e), w = densityWeights(e, h) (paper eq. 20) and the weighted problem;
/// the weighted problem is solved by alternating o_m = Σ w_j R_Bjᵀ(X c_j − t_Bj) / Σ w_j with
/// X = fitRigid(c, B o, w) (eqs. 21-23), then a joint Gauss-Newton polish over (X, o).
/// \throws InvalidInput fewer than 3 samples, a marker seen in fewer than min_poses_per_marker
///         poses, a pose index out of range, non-finite values, invalid params
/// \throws DegenerateInput collinear camera points, or poses without enough rotation to determine
///         the offsets (the message names the marker)
HandEyeResult calibratePoses(const HandEyeData& data, const Params& params = {},
                             const PoseSolverOptions& options = {});

/// \brief Weights of the samples from their residual vectors (3×N, as HandEyeResult::
/// residual_vectors) in reweighting round `round` (from 0; round 0 sees the least-squares
/// residuals): N finite weights ≥ 0, not all 0 (they are scaled to a largest weight of 1).
using SampleWeighting = std::function<Eigen::VectorXd(const Points& residual_vectors, int round)>;

/// \brief calibratePoses() with another weight rule in place of the density weights: each of
/// params.max_iterations rounds takes w = weighting(e, round) and solves the weighted problem,
/// stopping early as with the density weights (params.tolerance, params.early_stop). For IRLS
/// M-estimators (Huber, Tukey, ...) in pose mode; the accuracy study's competitors on the real
/// dataset use it (bench/accuracy). params.density is not used.
/// \throws InvalidInput as calibratePoses(), an empty function, or weights of the wrong count,
///         negative or non-finite
/// \throws DegenerateInput as calibratePoses(), or all weights 0
HandEyeResult calibratePoses(const HandEyeData& data, const Params& params,
                             const PoseSolverOptions& options, const SampleWeighting& weighting);

/// \brief calibratePairs() or calibratePoses() by data.poseMode().
HandEyeResult calibrate(const HandEyeData& data, const Params& params = {},
                        const PoseSolverOptions& options = {});

/// \brief Residual norms of `test` under a calibration (the paper's reconstruction error,
/// Table 2): ‖T·c − b‖ per pair, or ‖X·c − B·o_m‖ per marker observation.
/// \throws InvalidInput when a test marker id has no estimated offset, or the modes differ
Eigen::VectorXd reconstructionErrors(const HandEyeData& test, const HandEyeResult& calibration);

/// \brief Mean, mean square (paper eq. 24), median and maximum of a set of errors.
struct ErrorStats {
  std::size_t count = 0;
  double mean = 0.0, mean_squared = 0.0, median = 0.0, max = 0.0;
};
/// \brief ErrorStats of the finite entries of `errors`.
ErrorStats errorStats(const Eigen::VectorXd& errors);

/// \brief The outlier rule of the reports: a sample is an outlier when its residual exceeds
///   median(r) + 3 · 1.4826 · MAD(r)
/// (MAD = median |r_i − median r|; 1.4826 makes it a standard deviation for Gaussian residuals).
double outlierThreshold(const Eigen::VectorXd& residuals);

/// \brief Text of the rule outlierThreshold() applies.
const char* outlierRule();

/// \brief K-fold cross-validated reconstruction error: folds of whole groups (pairs, or poses),
/// shuffled from the seed (xoshiro256** and a Fisher–Yates shuffle written out in the library, so
/// a seed gives the same folds with any standard library); each fold is predicted by the
/// calibration of the others.
struct CrossValidation {
  int folds = 0;
  ErrorStats errors;        ///< over all held-out samples
  int failed_folds = 0;     ///< folds whose training set was degenerate (skipped)
};
/// \throws InvalidInput for k < 2 or more folds than groups
CrossValidation crossValidate(const HandEyeData& data, const Params& params, int k,
                              std::uint32_t seed, const PoseSolverOptions& options = {});

/// \brief A calibration method for crossValidate(): the result from a training subset.
using Calibrator = std::function<HandEyeResult(const HandEyeData& train)>;
/// \brief crossValidate() of any calibration method (the same folds for the same seed); a fold
/// whose calibrator throws a kdereg::Error counts as failed.
/// \throws InvalidInput for k < 2, more folds than groups, or an empty calibrator
CrossValidation crossValidate(const HandEyeData& data, int k, std::uint32_t seed,
                              const Calibrator& calibrator);

/// \brief Bootstrap standard errors of a calibration: groups resampled with replacement,
/// re-estimated, and the spread of the estimates about `estimate` taken.
struct Uncertainty {
  int replicates = 0;                  ///< successful replicates
  int failed = 0;                      ///< degenerate replicates (skipped)
  double rotation_deg = 0.0;           ///< sqrt(mean geodesic angle²) to the estimate, degrees
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();  ///< per-axis standard deviation
  double translation_norm = 0.0;       ///< sqrt(mean ‖Δt‖²)
  std::map<int, Eigen::Vector3d> marker_offsets;  ///< per-axis standard deviation of each offset
};
/// \throws InvalidInput for replicates < 2
Uncertainty bootstrap(const HandEyeData& data, const Params& params,
                      const HandEyeResult& estimate, int replicates, std::uint32_t seed,
                      const PoseSolverOptions& options = {});

}  // namespace kdereg

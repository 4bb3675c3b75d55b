// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file icp_probe.h
/// \brief The least-squares probe: what the estimator does across the calls of one ICP
/// registration so that its robust fixed point is checked against least squares' (docs/ICP.md).
///
/// Inside ICP the robust fit drops the pairs with the largest nearest-neighbour residuals. Where
/// the clouds overlap fully those are true pairs that carry the rotation, and the robust steps
/// shrink to 10-30 % of least squares' steps until ICP settles short of the truth; where the clouds
/// overlap partially or hold outliers, least squares' steps pull the pose off the truth instead.
/// One call cannot tell the two apart (its residuals look alike); a second pose can. So once the
/// robust step has settled while least squares on the same pairs would still move, the probe keeps
/// the pose and its alignment score and follows least squares' steps; if least squares reaches a
/// pose that scores at least as well, it stays there, else the sequence returns to the kept pose
/// and continues robustly.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>

#include "kdereg/estimator.h"
#include "kdereg/pair_view.h"

namespace kdereg {

/// \brief Options of IcpProbe; the defaults were chosen by the ICP convergence study (docs/ICP.md).
struct ProbeParams {
  /// Run the probe at all (false: every call is estimate(), as without state). It never runs for
  /// estimator options with the consensus start (Params{}, Params::highBreakdown()): they are
  /// meant for outlier shares where least squares is no candidate (measured: 85 % uniform
  /// outliers in ICP, 0.05 → 2° with the probe), nor for plain least squares.
  bool enabled = true;
  /// The probe starts when the robust step has settled (below the `settled_*` bounds) and moves
  /// the pairs' source points (RMS) by less than this share of least squares' step on the same
  /// pairs. Must be in (0, 1].
  double trigger_ratio = 0.5;
  /// Require the robust step to have settled before the probe starts (true). Without it the probe
  /// also starts while ICP is still moving, wherever the robust and least-squares steps differ
  /// (measured: at 60 % overlap it then follows least squares to its biased pose).
  bool settled_trigger = true;
  /// A step is settled when its rotation is below this angle (rad; 0.25°, PCL's default rotation
  /// criterion cos θ ≥ 0.99999 is 0.256°) and its translation below `settled_translation` times
  /// the RMS spread of the pairs' source points about their centroid (tan 0.25°). Must be > 0.
  double settled_rotation = 0.25 * 3.14159265358979323846 / 180.0;
  double settled_translation = 0.0044;
  /// While probing, the sequence returns to the kept pose as soon as the alignment score falls
  /// below `score_drop` times the kept pose's score, or, once least squares' step has settled,
  /// below the kept score itself (1 = at the first pose that scores lower). Must be in [0, 1].
  double score_drop = 0.9;
};

/// \brief Which step IcpProbe::step() returned.
enum class ProbeStep {
  Robust,        ///< estimate() with the caller's Params
  LeastSquares,  ///< least squares on the call's pairs (probing)
  ReturnToKept,  ///< back to the pose kept when the probe started (the probe lost)
};

/// \brief Where the probe is in the current registration.
enum class ProbePhase {
  Robust,   ///< robust steps, no probe yet
  Probing,  ///< least-squares steps since the kept pose
  Kept,     ///< least squares lost: robust steps from the kept pose, no further probe
};

/// \brief "robust", "least_squares", "return_to_kept"; "robust", "probing", "kept".
const char* toString(ProbeStep s);
const char* toString(ProbePhase p);

/// \brief The state of one registration: call step() once per ICP iteration with that iteration's
/// pairs (source points already moved by every step returned so far), reset() before a new one.
///
/// Alignment score of a pose: s = (1/m) Σ_i exp(−r_i² / (2 δ²)) over the finite pairs, r_i the
/// pair's distance, m the number of source points of the registration (`source_points`; a point
/// without a pair scores 0), δ the median r_i at the kept pose (at least 1e-9 × the spread).
/// The estimates are point-to-point (estimate()) unless the pairs carry target normals
/// (PairView::target_normals): then every estimate, robust and least squares alike, is
/// estimatePointToPlane() (point_to_plane.h) and r_i in the score is the distance along the
/// target normal, |nᵀ(s − d)| (pairs with a non-finite normal score 0): in a dense cloud the point
/// distances of nearest neighbours stay near the point spacing at any small misalignment, so they
/// do not tell two poses apart (measured on cturtle onto itself: the score moved by 1–6 % while
/// least squares converged, and the probe returned to the worse kept pose).
/// Deterministic; not thread-safe (one object per registration).
class IcpProbe {
 public:
  explicit IcpProbe(const ProbeParams& params = ProbeParams{});
  /// \throws InvalidInput for options outside their ranges
  void setParams(const ProbeParams& params);
  const ProbeParams& params() const { return params_; }
  /// Forget the registration: the next step() is the first of a new one.
  void reset();

  /// \brief One ICP iteration: the increment to apply to this call's source points (maps them
  /// towards the target, T_target_source of the call's pairs).
  /// \param[in]  pairs          this iteration's pairs
  /// \param[in]  source_points  source points of the registration (the score's denominator; ≥ 1)
  /// \param[in]  params         the robust estimator's options
  /// \param[out] result         the estimate behind the step: estimate(pairs, params) for Robust,
  ///                            least squares for LeastSquares and ReturnToKept (for the latter
  ///                            the returned increment is the return, not result's transform)
  /// \throws what estimate() throws
  Eigen::Isometry3d step(const PairView& pairs, std::size_t source_points, const Params& params,
                         Result& result);

  ProbeStep lastStep() const { return last_step_; }
  ProbePhase phase() const { return phase_; }
  /// Score of the kept pose (NaN before a probe started).
  double keptScore() const { return kept_score_; }
  /// Score of the pose of the last probing call (NaN when none).
  double lastScore() const { return last_score_; }

 private:
  ProbeParams params_;
  ProbePhase phase_ = ProbePhase::Robust;
  ProbeStep last_step_ = ProbeStep::Robust;
  Eigen::Isometry3d pose_ = Eigen::Isometry3d::Identity();  // relative to the first call's points
  Eigen::Isometry3d kept_pose_ = Eigen::Isometry3d::Identity();
  double kept_score_;
  double last_score_;
  double delta_ = 0.0;
  Result scratch_;
};

}  // namespace kdereg

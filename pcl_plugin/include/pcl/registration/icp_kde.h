// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file icp_kde.h
/// \brief pcl::IterativeClosestPointKDE: pcl::IterativeClosestPoint with the kernel-density
/// estimator, a least-squares refinement from its result, and the better of the two poses kept.

#include <pcl/memory.h>
#include <pcl/pcl_macros.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include <limits>
#include <string>

namespace pcl {

/// \brief ICP that runs twice and keeps the better pose: first with the robust estimator
/// (pcl::registration::TransformationEstimationKDE with kdereg::Params::icp(), the drop-in's
/// default), then, from that result, with plain least squares; of the two final poses it keeps the
/// one whose **alignment score** is higher, the robust one on a tie.
///
/// Why: the robust estimator drops the pairs with the largest residuals. Where the clouds overlap
/// fully, those pairs are true pairs whose residuals are large only because the pose is still off,
/// and on sparse clouds dropping them can leave ICP short of the true pose; least squares keeps
/// them. Where the clouds overlap partially or the target holds outliers, least squares pulls the
/// pose off the truth instead. Which case holds is a property of the unknown true pose, not of one
/// set of pairs, but the two final poses can be compared: the score
///
///     s(T) = 1/n Σ_i exp(−d_i² / (2 δ²)),   d_i = distance from T·p_i to its nearest target point,
///
/// over all n source points (the input indices), is the smooth count of source points that land
/// on the target; δ is the target's median nearest-neighbour spacing unless set. A pose biased by
/// non-overlapping pairs or outliers lands fewer points on the target than the true pose does, and
/// so does a pose short of the truth. docs/ICP.md has the measured effect.
///
/// Everything else is pcl::IterativeClosestPoint's: correspondence estimation, rejectors,
/// convergence criteria, reciprocal correspondences. The maximum number of iterations bounds
/// both phases together: the robust phase gets at most N − max(1, ⌊N / 5⌋) of N, the refinement
/// the rest, so a robust phase that runs out of its share is still refined and scored. getFinalNumIterations()
/// returns their sum, hasConverged() and getConvergeCriteria()->getConvergenceState() the chosen
/// phase's convergence. If the robust estimator (a TransformationEstimationKDE or
/// TransformationEstimationPointToPlaneKDE: any TransformationEstimationKDEBase) fails in an
/// iteration, align() stops there with hasConverged() false, hasFailed() true, and the iteration
/// and message in getFailedIteration() / getFailureMessage() (PCL's own ICP would report the
/// failed estimate's identity step as convergence); a failed refinement leaves the robust pose
/// (getRefinementError()). The refinement
/// runs under fresh convergence criteria with the user's settings (PCL's own keep the last MSE). setTransformationEstimation() replaces the robust phase's estimator;
/// setRefinementEstimation() the refinement's, and setRefinement(false) runs the robust phase
/// alone (then this is plain ICP with the KDE estimator). Each align() starts from a clean state:
/// nothing is carried from one registration to the next.
template <typename PointSource, typename PointTarget, typename Scalar = float>
class IterativeClosestPointKDE : public IterativeClosestPoint<PointSource, PointTarget, Scalar> {
 public:
  using Base = IterativeClosestPoint<PointSource, PointTarget, Scalar>;
  using Ptr = shared_ptr<IterativeClosestPointKDE<PointSource, PointTarget, Scalar>>;
  using ConstPtr = shared_ptr<const IterativeClosestPointKDE<PointSource, PointTarget, Scalar>>;
  using typename Base::Matrix4;
  using typename Base::PointCloudSource;
  using TransformationEstimationPtr = typename Base::TransformationEstimationPtr;
  using KDE = registration::TransformationEstimationKDE<PointSource, PointTarget, Scalar>;
  // What align() resets and checks for failure: either KDE estimator.
  using KDEBase = registration::TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>;

  /// Which phase's pose align() returned.
  enum class Phase { None, Robust, Refined };

  IterativeClosestPointKDE();
  ~IterativeClosestPointKDE() override = default;

  /// Run the least-squares refinement and keep the better pose (default true).
  void setRefinement(bool on) { refinement_ = on; }
  bool getRefinement() const { return refinement_; }
  /// Estimator of the refinement phase (default TransformationEstimationKDE with
  /// kdereg::Params::leastSquares(), i.e. the SVD fit in double precision). Null is an error.
  void setRefinementEstimation(const TransformationEstimationPtr& e);
  TransformationEstimationPtr getRefinementEstimation() const { return refinement_estimation_; }
  /// δ of the alignment score in the clouds' units; 0 (default) = the target's median
  /// nearest-neighbour spacing, measured on at most 2000 evenly spaced target points per align().
  /// Negative or non-finite values are an error (std::invalid_argument).
  void setScoreScale(double delta);
  double getScoreScale() const { return score_scale_; }

  /// Phase whose pose the last align() returned (None before the first). An align() that fails
  /// before ICP starts (no source or target set) leaves the previous align()'s results.
  Phase getChosenPhase() const { return chosen_; }
  /// Alignment scores of the last align()'s robust and refined poses and the δ used; all three
  /// are NaN when the refinement did not run (turned off, no iterations left, no correspondences
  /// in the robust phase, no spacing), as the scores are only computed to compare the two.
  double getRobustScore() const { return robust_score_; }
  double getRefinedScore() const { return refined_score_; }
  double getLastScoreScale() const { return last_delta_; }
  /// ICP iterations of the last align(), both phases together.
  int getFinalNumIterations() const { return nr_iterations_; }
  /// Iterations of the last align()'s robust and refinement phases.
  int getRobustIterations() const { return robust_iterations_; }
  int getRefinementIterations() const { return refinement_iterations_; }
  /// True when the last align()'s robust estimator failed (hasConverged() is then false); the
  /// ICP iteration it failed in (1-based, 0 if none) and its message.
  bool hasFailed() const { return failed_; }
  int getFailedIteration() const { return failure_iteration_; }
  const std::string& getFailureMessage() const { return failure_message_; }
  /// Message of a failed refinement of the last align() (empty if none; the robust pose is kept).
  const std::string& getRefinementError() const { return refinement_error_; }


 protected:
  void computeTransformation(PointCloudSource& output, const Matrix4& guess) override;

  // Inside computeTransformation() (the clouds and tree_ are set): s(T) of `transformation` with
  // δ = `delta` > 0, distances in x, y, z; and the target's median nearest-neighbour spacing
  // (NaN if every sampled point coincides with its neighbours).
  double alignmentScore(const Matrix4& transformation, double delta) const;
  double targetSpacing() const;

  using Base::convergence_criteria_;
  using Base::converged_;
  using Base::correspondences_;
  using Base::final_transformation_;
  using Base::indices_;
  using Base::input_;
  using Base::max_iterations_;
  using Base::nr_iterations_;
  using Base::reg_name_;
  using Base::target_;
  using Base::transformation_;
  using Base::transformation_estimation_;
  using Base::tree_;

 private:
  bool refinement_ = true;
  TransformationEstimationPtr refinement_estimation_;
  double score_scale_ = 0.0;

  Phase chosen_ = Phase::None;
  double robust_score_ = std::numeric_limits<double>::quiet_NaN();
  double refined_score_ = std::numeric_limits<double>::quiet_NaN();
  double last_delta_ = std::numeric_limits<double>::quiet_NaN();
  int robust_iterations_ = 0, refinement_iterations_ = 0;
  bool failed_ = false;
  int failure_iteration_ = 0;
  std::string failure_message_, refinement_error_;
};

}  // namespace pcl

#ifdef PCL_NO_PRECOMPILE
#include <pcl/registration/impl/icp_kde.hpp>
#else
// Precompiled for KDEREG_PCL_POINT_TYPES with Scalar = float, as PCL precompiles its own ICP; other
// types and scalars need PCL_NO_PRECOMPILE.
#define KDEREG_EXTERN_ICP(T) extern template class pcl::IterativeClosestPointKDE<T, T, float>;
KDEREG_PCL_POINT_TYPES(KDEREG_EXTERN_ICP)
#undef KDEREG_EXTERN_ICP
#endif

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file transformation_estimation_kde_base.h
/// \brief pcl::registration::TransformationEstimationKDEBase: what the plugin's density-weighted
/// estimators share whatever their residual model: the options, the four PCL overloads and their
/// checks, the last-result record, the error handling and the per-thread ICP registration state.

#include <pcl/correspondence.h>
#include <pcl/memory.h>
#include <pcl/pcl_macros.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/kde_icp_registration.h>
#include <pcl/registration/kde_point_types.h>
#include <pcl/registration/transformation_estimation.h>

#include <Eigen/Core>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "kdereg/estimator.h"
#include "kdereg/icp_probe.h"
#include "kdereg/pair_view.h"

namespace pcl {
namespace registration {

/// \brief The part of TransformationEstimationKDE and TransformationEstimationPointToPlaneKDE that
/// does not depend on the residual model. A derived estimator says only what its model reads
/// beyond the clouds' x, y, z (describeModel()) and which core estimator it calls
/// (estimatePairs()).
///
/// All four overloads check their indices, describe the pairs as a kdereg::PairView read in place
/// (x, y, z at the point type's stride, the index vectors or the correspondences' fields) and
/// estimate in double precision. The resulting matrix maps source points onto target points
/// (T_target_source), as in PCL.
///
/// - Non-finite pairs are skipped (count in getLastResult().skipped_nonfinite).
/// - On an input error (size mismatch, out-of-range index, too few usable pairs) the error is
///   reported with PCL_ERROR; on degenerate geometry (coincident or collinear points, one plane,
///   which sample-consensus loops draw routinely) with PCL_WARN. Either way the output matrix is
///   set to **identity**, lastEstimateSucceeded() returns false and getLastError() holds the
///   message. The matrix is never left stale.
/// - pcl::Correspondence keeps `distance` and `weight` in one union and ICP stores squared distances
///   there, so correspondence weights are ignored unless setUseCorrespondenceWeights(true).
/// - **Inside ICP** (the correspondence overload, which PCL's ICP calls once per iteration) the
///   estimator follows the registration with a kdereg::IcpProbe (icp_probe.h): once its robust
///   step has settled while least squares on the same pairs would still move, it keeps the pose
///   and follows least squares' steps, returning to the kept pose if they lead to a pose on which
///   fewer source points land (docs/ICP.md has the measurements). A call continues a registration
///   when its source cloud is the previous call's moved by the returned transform, with the same
///   target cloud; anything else starts a new one, and reset() forgets it. The state is kept per
///   calling thread (a few hundred bytes plus one least-squares result's per-pair vectors, about
///   17 bytes per pair, until reset()). Disabling the probe (setProbe() with
///   ProbeParams::enabled = false) makes every call independent. The other three overloads never
///   keep state.
/// - **Detecting a failure inside ICP:** a failed estimate returns identity, which PCL's ICP takes
///   for convergence (hasConverged() is true). After align(), check lastEstimateSucceeded() and
///   getLastError() on the estimator.
/// - Thread safety: estimateRigidTransformation() is const, as PCL requires. The options must not
///   be changed while an estimate runs; concurrent estimates on one shared object are safe (the
///   last-result record is guarded by a mutex and holds whichever estimate finished last; each
///   thread's registration state is its own).
template <typename PointSource, typename PointTarget, typename Scalar = float>
class TransformationEstimationKDEBase
    : public TransformationEstimation<PointSource, PointTarget, Scalar> {
 public:
  using Ptr = shared_ptr<TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>>;
  using ConstPtr =
      shared_ptr<const TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>>;
  using Matrix4 = typename TransformationEstimation<PointSource, PointTarget, Scalar>::Matrix4;

  ~TransformationEstimationKDEBase() override = default;

  void estimateRigidTransformation(const pcl::PointCloud<PointSource>& cloud_src,
                                   const pcl::PointCloud<PointTarget>& cloud_tgt,
                                   Matrix4& transformation_matrix) const override;

  void estimateRigidTransformation(const pcl::PointCloud<PointSource>& cloud_src,
                                   const pcl::Indices& indices_src,
                                   const pcl::PointCloud<PointTarget>& cloud_tgt,
                                   Matrix4& transformation_matrix) const override;

  void estimateRigidTransformation(const pcl::PointCloud<PointSource>& cloud_src,
                                   const pcl::Indices& indices_src,
                                   const pcl::PointCloud<PointTarget>& cloud_tgt,
                                   const pcl::Indices& indices_tgt,
                                   Matrix4& transformation_matrix) const override;

  void estimateRigidTransformation(const pcl::PointCloud<PointSource>& cloud_src,
                                   const pcl::PointCloud<PointTarget>& cloud_tgt,
                                   const pcl::Correspondences& correspondences,
                                   Matrix4& transformation_matrix) const override;

  /// Density rounds (default 3; 0 = the model's least-squares estimate: point-to-point that of
  /// TransformationEstimationSVD, point-to-plane one step of PCL's PointToPlaneLLS).
  void setMaximumIterations(int n) { params_.max_iterations = n; }
  int getMaximumIterations() const { return params_.max_iterations; }
  /// Fixed kernel bandwidth in the cloud's units; 0 (default) = automatic (robust Scott rule).
  void setBandwidth(double h) { params_.density.bandwidth = h; }
  double getBandwidth() const { return params_.density.bandwidth; }
  /// Exclude each pair's own kernel from its density (default true).
  void setLeaveOneOut(bool on) { params_.density.leave_one_out = on; }
  bool getLeaveOneOut() const { return params_.density.leave_one_out; }
  /// Early-stop tolerance (rad; and relative to the target spread for translation), default 1e-9.
  void setConvergenceTolerance(double tol) { params_.tolerance = tol; }
  double getConvergenceTolerance() const { return params_.tolerance; }
  /// Multiply pcl::Correspondence::weight into the density weights (default false, see above).
  void setUseCorrespondenceWeights(bool on) { use_correspondence_weights_ = on; }
  bool getUseCorrespondenceWeights() const { return use_correspondence_weights_; }
  /// All options at once (the core estimator of the model says which fields it reads).
  void setParams(const kdereg::Params& params) { params_ = params; }
  const kdereg::Params& getParams() const { return params_; }
  /// Options of the least-squares probe inside ICP (default kdereg::ProbeParams{}: on); forgets
  /// every registration. \throws kdereg::InvalidInput for options outside their ranges.
  void setProbe(const kdereg::ProbeParams& probe);
  const kdereg::ProbeParams& getProbe() const { return probe_; }
  /// Forget the registration state of every thread: the next call starts a new registration.
  /// Not to be called while an estimate runs.
  void reset();
  /// Which step the last correspondence call returned (Robust when it kept no state) and the
  /// calling thread's probe phase.
  kdereg::ProbeStep getLastStep() const { return locked(last_step_); }
  kdereg::ProbePhase getProbePhase() const;

  /// One weight per pair of the last estimate, in input order (max 1; 0 for skipped pairs).
  Eigen::VectorXd getWeights() const { return locked(last_.weights); }
  /// The model's residual magnitude per pair of the last estimate, in input order (NaN for skipped
  /// pairs): ‖T p_src − p_tgt‖ point-to-point, |n_tgtᵀ (T p_src − p_tgt)| point-to-plane.
  Eigen::VectorXd getResiduals() const { return locked(last_.residuals); }
  /// The full record of the last estimate (default-constructed before the first, or after an error).
  kdereg::Result getLastResult() const { return locked(last_); }
  /// False if the last estimate hit an error (the output was set to identity).
  bool lastEstimateSucceeded() const { return locked(last_ok_); }
  /// Message of the last error, empty after a successful estimate.
  std::string getLastError() const { return locked(last_error_); }

 protected:
  /// \param[in] name the derived class's name as the error messages give it, e.g.
  ///            "pcl::TransformationEstimationKDE" (a string literal: it is kept by pointer)
  /// \param[in] params the options (kdereg::Params::icp() by default)
  explicit TransformationEstimationKDEBase(const char* name,
                                           const kdereg::Params& params = kdereg::Params::icp())
      : name_(name), params_(params) {}
  /// Copies the options, not the last-result record or the registration state.
  TransformationEstimationKDEBase(const TransformationEstimationKDEBase& other)
      : name_(other.name_), params_(other.params_),
        use_correspondence_weights_(other.use_correspondence_weights_), probe_(other.probe_) {}
  TransformationEstimationKDEBase& operator=(const TransformationEstimationKDEBase& other) {
    name_ = other.name_;
    params_ = other.params_;
    use_correspondence_weights_ = other.use_correspondence_weights_;
    probe_ = other.probe_;
    return *this;
  }
  /// The options, for a derived estimator's setters of options only its model reads.
  kdereg::Params& params() { return params_; }

 private:
  /// Adds to `view` (its clouds already set) what the residual model reads beyond x, y, z, e.g.
  /// the target normals; `copy` is storage for what cannot be read in place and outlives the
  /// estimate. By default nothing (point-to-point reads only x, y, z).
  virtual void describeModel(kdereg::PairView& /*view*/,
                             const pcl::PointCloud<PointTarget>& /*cloud_tgt*/,
                             std::vector<float>& /*copy*/) const {}
  /// The model's core estimator on `view` (every call but ICP's, which goes through the probe;
  /// kdereg::IcpProbe picks the model from the view).
  virtual void estimatePairs(const kdereg::PairView& view, const kdereg::Params& params,
                             kdereg::Result& result) const = 0;

  // Estimates from the pairs read in place through `view` (its clouds still to be set) and keeps
  // the result, unless the overload's check found `input_error`; errors become PCL_ERROR /
  // PCL_WARN and an identity output. `registration`: the call is ICP's (the correspondence
  // overload) and may go through the thread's probe.
  void run(const std::string& input_error, kdereg::PairView view,
           const pcl::PointCloud<PointSource>& cloud_src,
           const pcl::PointCloud<PointTarget>& cloud_tgt, Matrix4& transformation_matrix,
           const char* overload, bool registration = false) const;
  void fail(const std::string& message, Matrix4& transformation_matrix,
            bool degenerate = false) const;

  // A copy of `field` of the last-result record, taken under its lock.
  template <typename T>
  T locked(const T& field) const {
    const std::lock_guard<std::mutex> lock(mutex_);
    return field;
  }

  using Registration = detail_kde::IcpRegistration<PointSource, PointTarget>;

  const char* name_;
  kdereg::Params params_;
  bool use_correspondence_weights_ = false;
  kdereg::ProbeParams probe_;

  mutable std::mutex mutex_;
  mutable kdereg::Result last_;
  mutable bool last_ok_ = false;
  mutable std::string last_error_;
  mutable kdereg::ProbeStep last_step_ = kdereg::ProbeStep::Robust;
  mutable std::map<std::thread::id, Registration> registrations_;
};

}  // namespace registration
}  // namespace pcl

#ifdef PCL_NO_PRECOMPILE
#include <pcl/registration/impl/transformation_estimation_kde_base.hpp>
#else
// Precompiled for every (source, target) pair either estimator is precompiled for.
#define KDEREG_EXTERN_TEMPLATE_PAIR(S, T)                                                     \
  extern template class pcl::registration::TransformationEstimationKDEBase<S, T, float>;      \
  extern template class pcl::registration::TransformationEstimationKDEBase<S, T, double>;
#define KDEREG_EXTERN_TEMPLATE(T) KDEREG_EXTERN_TEMPLATE_PAIR(T, T)
KDEREG_PCL_POINT_TYPES(KDEREG_EXTERN_TEMPLATE)
KDEREG_PCL_MIXED_NORMAL_POINT_PAIRS(KDEREG_EXTERN_TEMPLATE_PAIR)
#undef KDEREG_EXTERN_TEMPLATE
#undef KDEREG_EXTERN_TEMPLATE_PAIR
#endif

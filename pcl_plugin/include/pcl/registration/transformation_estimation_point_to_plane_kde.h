// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file transformation_estimation_point_to_plane_kde.h
/// \brief pcl::registration::TransformationEstimationPointToPlaneKDE: an outlier-resistant drop-in
/// for TransformationEstimationPointToPlaneLLS, weighting each pair by the kernel density of its
/// signed point-to-plane residual.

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

#include "kdereg/estimator.h"
#include "kdereg/icp_probe.h"
#include "kdereg/point_to_plane.h"

/// The (source, target) point-type pairs kdereg::pcl precompiles the point-to-plane estimator for:
/// M(source, target) per pair. The target needs normal_x, normal_y, normal_z.
#define KDEREG_PCL_NORMAL_POINT_PAIRS(M)                                                    \
  M(pcl::PointNormal, pcl::PointNormal) M(pcl::PointXYZRGBNormal, pcl::PointXYZRGBNormal)     \
  M(pcl::PointXYZINormal, pcl::PointXYZINormal) M(pcl::PointXYZ, pcl::PointNormal)

namespace pcl {
namespace registration {

/// \brief Point-to-plane transform estimation by iterated kernel-density weighting of the signed
/// residuals r = n_tᵀ (T p_s − p_t) along the target normals (kdereg::estimatePointToPlane(),
/// point_to_plane.h): one linearised least-squares step as TransformationEstimationPointToPlaneLLS
/// computes it, then `max_iterations` rounds in which each pair's weight is the one-dimensional
/// kernel density of the residuals at its own (automatic bandwidth, leave-one-out), each round
/// one weighted linearised step about the current pose, then the acceptance rule r² ≤ c² σ² with
/// its least-squares refits. Gross errors along the normals get weight 0.
///
/// Default options: kdereg::Params::icp() (3 density rounds, twice the rule's bandwidth, radius
/// 3.5); setMaximumIterations(0) is one linearised least-squares step, PCL's PointToPlaneLLS
/// (to rounding: the sums are taken in double). The resulting matrix maps source points onto
/// target points (T_target_source), as in PCL.
///
/// - Both clouds are read in place (x, y, z and the target's normal_x, normal_y, normal_z at the
///   point type's stride); pairs with a non-finite coordinate or target normal are skipped (count
///   in getLastResult().skipped_nonfinite), as PCL's LLS skips them.
/// - Errors as TransformationEstimationKDE: PCL_ERROR (PCL_WARN for degenerate geometry, e.g. one
///   plane), identity output, lastEstimateSucceeded() false, getLastError() the message.
/// - **Inside ICP** (the correspondence overload) it follows the registration with a
///   kdereg::IcpProbe, as TransformationEstimationKDE does: once the robust step has settled while
///   least squares (PointToPlaneLLS's step) on the same pairs would still move, it follows least
///   squares and returns to the kept pose if fewer source points land on the target. Point-to-plane
///   residuals on clean scans are mostly tiny (pairs on planes that already agree along their
///   normals), so without it the pairs that carry the sliding get low weights and ICP stops early.
///   setProbe() with ProbeParams::enabled = false makes every call independent; reset() forgets
///   every thread's registration. The other overloads never keep state.
/// - Works in pcl::IterativeClosestPointWithNormals (setTransformationEstimation(); with the
///   symmetric objective off) and in pcl::IterativeClosestPointKDE (its robust phase).
/// - Thread safety as TransformationEstimationKDE: const estimates, the last result under a mutex.
template <typename PointSource, typename PointTarget, typename Scalar = float>
class TransformationEstimationPointToPlaneKDE
    : public TransformationEstimation<PointSource, PointTarget, Scalar> {
 public:
  using Ptr = shared_ptr<TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>>;
  using ConstPtr =
      shared_ptr<const TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>>;
  using Matrix4 = typename TransformationEstimation<PointSource, PointTarget, Scalar>::Matrix4;

  TransformationEstimationPointToPlaneKDE() = default;
  explicit TransformationEstimationPointToPlaneKDE(const kdereg::Params& params)
      : params_(params) {}
  /// Copies the options, not the last-result record.
  TransformationEstimationPointToPlaneKDE(const TransformationEstimationPointToPlaneKDE& other)
      : params_(other.params_), use_correspondence_weights_(other.use_correspondence_weights_),
        probe_(other.probe_) {}
  TransformationEstimationPointToPlaneKDE& operator=(
      const TransformationEstimationPointToPlaneKDE& other) {
    params_ = other.params_;
    use_correspondence_weights_ = other.use_correspondence_weights_;
    probe_ = other.probe_;
    return *this;
  }
  ~TransformationEstimationPointToPlaneKDE() override = default;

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

  /// Density rounds (default 3; 0 = one linearised least-squares step, PCL's PointToPlaneLLS).
  void setMaximumIterations(int n) { params_.max_iterations = n; }
  int getMaximumIterations() const { return params_.max_iterations; }
  /// Fixed kernel bandwidth in the cloud's units; 0 (default) = automatic.
  void setBandwidth(double h) { params_.density.bandwidth = h; }
  double getBandwidth() const { return params_.density.bandwidth; }
  /// Multiply pcl::Correspondence::weight into the density weights (default false: ICP keeps
  /// squared distances in that union).
  void setUseCorrespondenceWeights(bool on) { use_correspondence_weights_ = on; }
  bool getUseCorrespondenceWeights() const { return use_correspondence_weights_; }
  /// All options at once (kdereg::estimatePointToPlane() says which fields it reads).
  void setParams(const kdereg::Params& params) { params_ = params; }
  const kdereg::Params& getParams() const { return params_; }
  /// Options of the least-squares probe inside ICP (default on); forgets every registration.
  /// \throws kdereg::InvalidInput for options outside their ranges.
  void setProbe(const kdereg::ProbeParams& probe);
  const kdereg::ProbeParams& getProbe() const { return probe_; }
  /// Forget the registration state of every thread. Not to be called while an estimate runs.
  void reset();
  /// Which step the last correspondence call returned, and the calling thread's probe phase.
  kdereg::ProbeStep getLastStep() const;
  kdereg::ProbePhase getProbePhase() const;

  /// One weight per pair of the last estimate, in input order (max 1; 0 for skipped pairs).
  Eigen::VectorXd getWeights() const;
  /// |r| per pair of the last estimate, in input order (NaN for skipped pairs).
  Eigen::VectorXd getResiduals() const;
  /// The full record of the last estimate (default-constructed before the first, or after an error).
  kdereg::Result getLastResult() const;
  /// False if the last estimate hit an error (the output was set to identity).
  bool lastEstimateSucceeded() const;
  /// Message of the last error, empty after a successful estimate.
  std::string getLastError() const;

 private:
  void run(kdereg::PairView view, const pcl::PointCloud<PointSource>& cloud_src,
           const pcl::PointCloud<PointTarget>& cloud_tgt, Matrix4& transformation_matrix,
           const char* overload, bool registration = false) const;
  void fail(const std::string& message, Matrix4& transformation_matrix,
            bool degenerate = false) const;

  using Registration = detail_kde::IcpRegistration<PointSource, PointTarget>;

  kdereg::Params params_ = kdereg::Params::icp();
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
#include <pcl/registration/impl/transformation_estimation_point_to_plane_kde.hpp>
#else
#define KDEREG_EXTERN_TEMPLATE(S, T)                                                           \
  extern template class pcl::registration::TransformationEstimationPointToPlaneKDE<S, T, float>; \
  extern template class pcl::registration::TransformationEstimationPointToPlaneKDE<S, T, double>;
KDEREG_PCL_NORMAL_POINT_PAIRS(KDEREG_EXTERN_TEMPLATE)
#undef KDEREG_EXTERN_TEMPLATE
#endif

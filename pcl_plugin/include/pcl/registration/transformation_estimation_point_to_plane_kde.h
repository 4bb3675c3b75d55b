// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file transformation_estimation_point_to_plane_kde.h
/// \brief pcl::registration::TransformationEstimationPointToPlaneKDE: an outlier-resistant drop-in
/// for TransformationEstimationPointToPlaneLLS, weighting each pair by the kernel density of its
/// signed point-to-plane residual.

#include <pcl/memory.h>
#include <pcl/registration/transformation_estimation_kde_base.h>

#include <vector>

#include "kdereg/point_to_plane.h"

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
/// target points (T_target_source), as in PCL. Options, results, errors (PCL_WARN for degenerate
/// geometry, e.g. one plane), the ICP registration state and thread safety are
/// TransformationEstimationKDEBase's, as for TransformationEstimationKDE.
///
/// - Both clouds are read in place (x, y, z and the target's normal_x, normal_y, normal_z at the
///   point type's stride); pairs with a non-finite coordinate or target normal are skipped (count
///   in getLastResult().skipped_nonfinite), as PCL's LLS skips them.
/// - **Inside ICP** (the correspondence overload) the kdereg::IcpProbe's least squares is
///   PointToPlaneLLS's step on the same pairs. Point-to-plane residuals on clean scans are mostly
///   tiny (pairs on planes that already agree along their normals), so without the probe the pairs
///   that carry the sliding get low weights and ICP stops early.
/// - Works in pcl::IterativeClosestPointWithNormals (setTransformationEstimation(); with the
///   symmetric objective off) and in pcl::IterativeClosestPointKDE (its robust phase).
template <typename PointSource, typename PointTarget, typename Scalar = float>
class TransformationEstimationPointToPlaneKDE
    : public TransformationEstimationKDEBase<PointSource, PointTarget, Scalar> {
  using Base = TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>;

 public:
  using Ptr = shared_ptr<TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>>;
  using ConstPtr =
      shared_ptr<const TransformationEstimationPointToPlaneKDE<PointSource, PointTarget, Scalar>>;

  TransformationEstimationPointToPlaneKDE() : Base("pcl::TransformationEstimationPointToPlaneKDE") {}
  explicit TransformationEstimationPointToPlaneKDE(const kdereg::Params& params)
      : Base("pcl::TransformationEstimationPointToPlaneKDE", params) {}

 private:
  // The target's normals as PairView::target_normals.
  void describeModel(kdereg::PairView& view, const pcl::PointCloud<PointTarget>& cloud_tgt,
                     std::vector<float>& copy) const override;
  void estimatePairs(const kdereg::PairView& view, const kdereg::Params& params,
                     kdereg::Result& result) const override;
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

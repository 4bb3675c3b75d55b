// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file transformation_estimation_kde.h
/// \brief pcl::registration::TransformationEstimationKDE: an outlier-resistant drop-in for
/// TransformationEstimationSVD, weighting each pair by the kernel density of its residual.

#include <pcl/memory.h>
#include <pcl/registration/transformation_estimation_kde_base.h>

#include "kdereg/estimator.h"

namespace pcl {
namespace registration {

/// \brief Rigid transform estimation by iterated kernel-density weighting of the residuals
/// (Zhang, Qu, Xu, Zou 2017): least squares, then `max_iterations` rounds of weighted least squares
/// where each pair's weight is the density of the residual vectors at its own residual. Gross
/// outliers lie far from the bulk of the residuals and get small weights.
///
/// All four overloads gather their pairs and call kdereg::estimate() (inside ICP through the
/// kdereg::IcpProbe); options, results, errors, the ICP registration state and thread safety are
/// TransformationEstimationKDEBase's. Default options: kdereg::Params::icp() (least-squares start,
/// 3 leave-one-out density rounds with twice the rule's bandwidth, acceptance refit with radius
/// 3.5, no consensus start; chosen by the ICP convergence study, docs/ICP.md);
/// setParams(kdereg::Params{}) selects the point-pair (hand-eye) defaults, which add the
/// sample-consensus start. The resulting matrix maps source points onto target points
/// (T_target_source), as in PCL.
///
/// Failures inside ICP: pcl::IterativeClosestPointKDE checks lastEstimateSucceeded() after each
/// phase itself.
template <typename PointSource, typename PointTarget, typename Scalar = float>
class TransformationEstimationKDE
    : public TransformationEstimationKDEBase<PointSource, PointTarget, Scalar> {
  using Base = TransformationEstimationKDEBase<PointSource, PointTarget, Scalar>;

 public:
  using Ptr = shared_ptr<TransformationEstimationKDE<PointSource, PointTarget, Scalar>>;
  using ConstPtr =
      shared_ptr<const TransformationEstimationKDE<PointSource, PointTarget, Scalar>>;

  TransformationEstimationKDE() : Base("pcl::TransformationEstimationKDE") {}
  explicit TransformationEstimationKDE(const kdereg::Params& params)
      : Base("pcl::TransformationEstimationKDE", params) {}

  /// Rule used when the bandwidth is automatic (default RobustScottIsotropic).
  void setBandwidthRule(kdereg::BandwidthRule rule) { this->params().density.rule = rule; }
  kdereg::BandwidthRule getBandwidthRule() const { return this->getParams().density.rule; }

 private:
  void estimatePairs(const kdereg::PairView& view, const kdereg::Params& params,
                     kdereg::Result& result) const override;
};

}  // namespace registration
}  // namespace pcl

#ifdef PCL_NO_PRECOMPILE
#include <pcl/registration/impl/transformation_estimation_kde.hpp>
#else
#define KDEREG_EXTERN_TEMPLATE(T)                                                          \
  extern template class pcl::registration::TransformationEstimationKDE<T, T, float>;       \
  extern template class pcl::registration::TransformationEstimationKDE<T, T, double>;
KDEREG_PCL_POINT_TYPES(KDEREG_EXTERN_TEMPLATE)
#undef KDEREG_EXTERN_TEMPLATE
#endif

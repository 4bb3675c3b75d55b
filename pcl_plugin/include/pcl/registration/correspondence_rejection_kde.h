// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file correspondence_rejection_kde.h
/// \brief pcl::registration::CorrespondenceRejectorKDE: drops the correspondences whose residuals
/// the kernel-density estimate's acceptance rule calls gross errors.

#include <pcl/PCLPointCloud2.h>
#include <pcl/correspondence.h>
#include <pcl/memory.h>
#include <pcl/point_cloud.h>
#include <pcl/registration/correspondence_rejection.h>
#include <pcl/registration/kde_point_types.h>

#include <cstddef>
#include <string>
#include <vector>

#include "kdereg/estimator.h"

namespace pcl {
namespace registration {

/// \brief Correspondence rejection by the kernel density of the residuals (Zhang, Qu, Xu, Zou
/// 2017): kdereg::estimate() fits a rigid transform to the correspondences (least squares, then
/// density-weighted rounds), and its acceptance rule decides which pairs are gross errors — a pair
/// is kept iff its residual e = T s − d under the robust fit has eᵀ Σ⁻¹ e ≤ c², Σ the residual
/// covariance of the kept pairs (Params::acceptance; c = 3.5 in the default kdereg::Params::icp()).
/// The decision is made under the pose the pairs themselves support, not on raw distances, so a
/// pair far apart only because the current pose is off is kept, and a wrong match that happens to
/// be near is dropped once it disagrees with the others' motion.
///
/// Use it as any PCL rejector: `icp.addCorrespondenceRejector(rejector)`
/// (pcl::IterativeClosestPoint hands it the moved source and the target as blobs every iteration),
/// or standalone with setInputSource<PointT>() / setInputTarget<PointT>() and
/// getRemainingCorrespondences(). Works with any transformation estimator (PCL's SVD,
/// point-to-plane, TransformationEstimationKDE).
///
/// - Without source or target points, getRemainingCorrespondences() throws kdereg::InvalidInput
///   naming what is missing; a correspondence index outside its cloud throws too.
/// - Fewer correspondences than Params::min_pairs_for_density (6 by default; the density is
///   meaningless below it), an estimate that throws (fewer than 3 finite pairs, degenerate
///   geometry: PCL_WARN with the message), or one that made no acceptance decision: the
///   correspondences **pass through unchanged**; lastRejectionApplied() is false and
///   getLastMessage() says why.
/// - Pairs with a NaN or infinite point are dropped when the rule runs (the estimate skips them).
/// - pcl::Correspondence::weight is ignored (it shares a union with `distance`, where ICP writes
///   squared distances).
/// - Not thread-safe (as PCL's rejectors): one rejector per registration.
class CorrespondenceRejectorKDE : public CorrespondenceRejector {
  using CorrespondenceRejector::getClassName;
  using CorrespondenceRejector::input_correspondences_;
  using CorrespondenceRejector::rejection_name_;

 public:
  using Ptr = shared_ptr<CorrespondenceRejectorKDE>;
  using ConstPtr = shared_ptr<const CorrespondenceRejectorKDE>;

  /// Options kdereg::Params::icp(), the estimator plugin's default.
  CorrespondenceRejectorKDE();
  /// \throws kdereg::InvalidInput as setParams()
  explicit CorrespondenceRejectorKDE(const kdereg::Params& params);

  /// The correspondences of `original_correspondences` the acceptance rule keeps, in their order.
  /// `remaining_correspondences` may be the same vector. \throws kdereg::InvalidInput when the
  /// source or target points are not set or an index lies outside its cloud
  void getRemainingCorrespondences(const pcl::Correspondences& original_correspondences,
                                   pcl::Correspondences& remaining_correspondences) override;

  /// The source points the correspondences' index_query refers to (kept by shared pointer, read at
  /// rejection time). Precompiled for the plugin's point types (kde_point_types.h).
  template <typename PointT>
  void setInputSource(const typename pcl::PointCloud<PointT>::ConstPtr& cloud);
  /// The target points of the correspondences' index_match.
  template <typename PointT>
  void setInputTarget(const typename pcl::PointCloud<PointT>::ConstPtr& cloud);

  bool requiresSourcePoints() const override { return true; }
  /// Source points from a blob with x y z fields (pcl::IterativeClosestPoint's path).
  /// \throws kdereg::InvalidInput for a null blob or one without x y z
  void setSourcePoints(pcl::PCLPointCloud2::ConstPtr cloud2) override;
  bool requiresTargetPoints() const override { return true; }
  /// Target points from a blob with x y z fields. \throws kdereg::InvalidInput as setSourcePoints()
  void setTargetPoints(pcl::PCLPointCloud2::ConstPtr cloud2) override;

  /// The estimate's options. The rule needs the acceptance refit and at least one density round.
  /// \throws kdereg::InvalidInput when params.acceptance.enabled is false or max_iterations < 1
  void setParams(const kdereg::Params& params);
  const kdereg::Params& getParams() const { return params_; }

  /// The estimate of the last rejection: transform, weights, residuals, bandwidths,
  /// accepted / accepted_count (default-constructed when the last call passed the pairs through).
  const kdereg::Result& getLastResult() const { return last_; }
  /// Kernel bandwidth (h_x, h_y, h_z) of the last rejection's final density round (zero if none).
  Eigen::Vector3d getLastBandwidth() const;
  /// True if the last call applied the rule; false if it passed the correspondences through.
  bool lastRejectionApplied() const { return applied_; }
  /// Why the last call passed the correspondences through; empty when the rule was applied.
  const std::string& getLastMessage() const { return message_; }

 protected:
  void applyRejection(pcl::Correspondences& correspondences) override {
    getRemainingCorrespondences(*input_correspondences_, correspondences);
  }

 private:
  // A cloud of any point type, kept alive and read where it is: `layout` gives the x, y, z of
  // `cloud` (a pcl::PointCloud<PointT>) as first coordinate and stride, copying into `copy` only
  // for a point type whose x, y, z are not three consecutive floats.
  struct Points {
    shared_ptr<const void> cloud;
    void (*layout)(const void* cloud, std::vector<float>& copy, const float*& base,
                   std::ptrdiff_t& stride, std::size_t& size) = nullptr;
  };
  template <typename PointT>
  static void layoutOf(const void* cloud, std::vector<float>& copy, const float*& base,
                       std::ptrdiff_t& stride, std::size_t& size);
  void passThrough(const pcl::Correspondences& original, pcl::Correspondences& remaining,
                   std::string message);

  kdereg::Params params_ = kdereg::Params::icp();
  Points source_, target_;
  kdereg::Result last_;
  bool applied_ = false;
  std::string message_;
};

}  // namespace registration
}  // namespace pcl

#ifdef PCL_NO_PRECOMPILE
#include <pcl/registration/impl/correspondence_rejection_kde.hpp>
#else
#define KDEREG_EXTERN_TEMPLATE(T)                                                       \
  extern template void pcl::registration::CorrespondenceRejectorKDE::setInputSource<T>( \
      const pcl::PointCloud<T>::ConstPtr&);                                             \
  extern template void pcl::registration::CorrespondenceRejectorKDE::setInputTarget<T>( \
      const pcl::PointCloud<T>::ConstPtr&);
KDEREG_PCL_POINT_TYPES(KDEREG_EXTERN_TEMPLATE)
#undef KDEREG_EXTERN_TEMPLATE
#endif

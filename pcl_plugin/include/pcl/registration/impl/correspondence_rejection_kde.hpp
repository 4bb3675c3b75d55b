// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file impl/correspondence_rejection_kde.hpp
/// \brief Template bodies of CorrespondenceRejectorKDE (the point-type setters); included by the
/// instantiation unit, or by user code under PCL_NO_PRECOMPILE for custom point types.

#include <pcl/registration/correspondence_rejection_kde.h>

namespace pcl {
namespace registration {

template <typename PointT>
void CorrespondenceRejectorKDE::layoutOf(const void* cloud, std::vector<float>& copy,
                                         const float*& base, std::ptrdiff_t& stride,
                                         std::size_t& size) {
  const auto& c = *static_cast<const pcl::PointCloud<PointT>*>(cloud);
  detail_kde::xyzLayout(c, copy, base, stride);
  size = c.size();
}

template <typename PointT>
void CorrespondenceRejectorKDE::setInputSource(
    const typename pcl::PointCloud<PointT>::ConstPtr& cloud) {
  source_.cloud = cloud;
  source_.layout = cloud ? &layoutOf<PointT> : nullptr;
}

template <typename PointT>
void CorrespondenceRejectorKDE::setInputTarget(
    const typename pcl::PointCloud<PointT>::ConstPtr& cloud) {
  target_.cloud = cloud;
  target_.layout = cloud ? &layoutOf<PointT> : nullptr;
}

}  // namespace registration
}  // namespace pcl

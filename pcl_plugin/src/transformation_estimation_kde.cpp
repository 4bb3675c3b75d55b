// SPDX-License-Identifier: BSD-3-Clause
// Explicit instantiations of TransformationEstimationKDE for PCL's common point types.
#include <pcl/registration/impl/transformation_estimation_kde.hpp>

#define KDEREG_INSTANTIATE(T)                                                         \
  template class pcl::registration::TransformationEstimationKDE<T, T, float>;         \
  template class pcl::registration::TransformationEstimationKDE<T, T, double>;
KDEREG_INSTANTIATE(pcl::PointXYZ)
KDEREG_INSTANTIATE(pcl::PointXYZI)
KDEREG_INSTANTIATE(pcl::PointXYZRGB)
KDEREG_INSTANTIATE(pcl::PointXYZRGBA)
KDEREG_INSTANTIATE(pcl::PointNormal)
KDEREG_INSTANTIATE(pcl::PointXYZINormal)
KDEREG_INSTANTIATE(pcl::PointXYZRGBNormal)
#undef KDEREG_INSTANTIATE

// SPDX-License-Identifier: BSD-3-Clause
// Explicit instantiations of TransformationEstimationKDE for PCL's common point types.
#include <pcl/registration/impl/transformation_estimation_kde.hpp>

#define KDEREG_INSTANTIATE(T)                                                         \
  template class pcl::registration::TransformationEstimationKDE<T, T, float>;         \
  template class pcl::registration::TransformationEstimationKDE<T, T, double>;
KDEREG_PCL_POINT_TYPES(KDEREG_INSTANTIATE)
#undef KDEREG_INSTANTIATE

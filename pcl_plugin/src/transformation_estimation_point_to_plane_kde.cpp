// SPDX-License-Identifier: BSD-3-Clause
// Explicit instantiations of TransformationEstimationPointToPlaneKDE for the point types with
// normals.
#include <pcl/registration/impl/transformation_estimation_point_to_plane_kde.hpp>

#define KDEREG_INSTANTIATE(S, T)                                                             \
  template class pcl::registration::TransformationEstimationPointToPlaneKDE<S, T, float>;    \
  template class pcl::registration::TransformationEstimationPointToPlaneKDE<S, T, double>;
KDEREG_PCL_NORMAL_POINT_PAIRS(KDEREG_INSTANTIATE)
#undef KDEREG_INSTANTIATE

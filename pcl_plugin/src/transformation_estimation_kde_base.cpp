// SPDX-License-Identifier: BSD-3-Clause
// Explicit instantiations of TransformationEstimationKDEBase for every (source, target) pair either
// estimator is precompiled for, each once.
#include <pcl/registration/impl/transformation_estimation_kde_base.hpp>

#define KDEREG_INSTANTIATE_PAIR(S, T)                                                      \
  template class pcl::registration::TransformationEstimationKDEBase<S, T, float>;          \
  template class pcl::registration::TransformationEstimationKDEBase<S, T, double>;
#define KDEREG_INSTANTIATE(T) KDEREG_INSTANTIATE_PAIR(T, T)
KDEREG_PCL_POINT_TYPES(KDEREG_INSTANTIATE)
KDEREG_PCL_MIXED_NORMAL_POINT_PAIRS(KDEREG_INSTANTIATE_PAIR)
#undef KDEREG_INSTANTIATE
#undef KDEREG_INSTANTIATE_PAIR

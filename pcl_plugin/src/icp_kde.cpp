// SPDX-License-Identifier: BSD-3-Clause
// Explicit instantiations of IterativeClosestPointKDE for PCL's common point types.
#include <pcl/registration/impl/icp_kde.hpp>

// Scalar = float only, as PCL precompiles its own ICP; other scalars need PCL_NO_PRECOMPILE.
#define KDEREG_INSTANTIATE(T) template class pcl::IterativeClosestPointKDE<T, T, float>;
KDEREG_PCL_POINT_TYPES(KDEREG_INSTANTIATE)
#undef KDEREG_INSTANTIATE

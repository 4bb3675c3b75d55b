// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file impl/transformation_estimation_kde.hpp
/// \brief Template bodies of TransformationEstimationKDE; included by the instantiation unit, or by
/// user code under PCL_NO_PRECOMPILE for custom point types.

#include <pcl/registration/transformation_estimation_kde.h>

namespace pcl {
namespace registration {

template <typename PointSource, typename PointTarget, typename Scalar>
void TransformationEstimationKDE<PointSource, PointTarget, Scalar>::estimatePairs(
    const kdereg::PairView& view, const kdereg::Params& params, kdereg::Result& result) const {
  kdereg::estimate(view, params, result);
}

}  // namespace registration
}  // namespace pcl

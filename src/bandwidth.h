// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The bandwidth rule on a subsample that the caller drew (the large-n passes of
// estimate(const PairView&) compute only the sampled residuals). Private to src/.
#include <Eigen/Core>

#include "kdereg/density.h"

namespace kdereg::detail {

// selectBandwidth() for n residuals of which `sample` holds the subsample the robust scale is
// taken from: the same rule, Scott's factor n^(−1/7) on the full n; the isotropic rule's centre
// (the spatial median) from 1024 to 2047 of the sampled residuals.
Eigen::Vector3d bandwidthOfSample(const Points& sample, Eigen::Index n,
                                  const DensityParams& params, double scale_floor);

}  // namespace kdereg::detail

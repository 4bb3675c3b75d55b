// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The bandwidth rule on a subsample that the caller drew (the large-n passes of
// estimate(const PairView&) compute only the sampled residuals). Private to src/.
#include <Eigen/Core>
#include <vector>

#include "kdereg/density.h"

namespace kdereg::detail {

// selectBandwidth() for n residuals of which `sample` holds the subsample the robust scale is
// taken from: the same rule, Scott's factor n^(−1/7) on the full n; the isotropic rule's centre
// (the spatial median) from 1024 to 2047 of the sampled residuals.
Eigen::Vector3d bandwidthOfSample(const Points& sample, Eigen::Index n,
                                  const DensityParams& params, double scale_floor);

// The same rule for scalar residuals (the point-to-plane estimator): the robust scale σ = 1.4826
// MAD of `sample` (else 1.2533 · mean |r − median|, not below scale_floor; in one dimension the
// isotropic and the per-axis rule coincide) and h = bandwidth_scale · σ · n^(−1/5), Scott's factor
// for d = 1 on the full n (params.bandwidth when it is > 0). `sample` is reordered.
struct ScalarBandwidth {
  double h = 0.0;
  double sigma = 0.0;   // the robust scale (also with a fixed bandwidth)
  double median = 0.0;  // the sample's median
};
ScalarBandwidth bandwidthOfScalars(std::vector<double>& sample, Eigen::Index n,
                                   const DensityParams& params, double scale_floor);

}  // namespace kdereg::detail

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The density rounds of the estimator's driver on copied pairs (3×N doubles): the evaluator for
// the settings that need every density at once (the exact O(n²) sum, weight capping) and for sets
// too small for the grid (below kBinnedDensityMinResiduals usable pairs). Private to src/.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "kdereg/estimator.h"

namespace kdereg::detail {

// What the rounds leave: the last fit (`t` on return) and its weights.
struct CopyRounds {
  // The weights of the last successful round, f · prior normalised to their largest (capped by
  // Params::weight_cap); the prior (or ones) when no round succeeded.
  Eigen::VectorXd weights;
  bool any = false;  // a round succeeded
};

// Params::max_iterations rounds (fewer with early_stop) from `t` on the pairs (s, d) with prior
// (empty: none): e_i = T s_i − d_i, h = selectBandwidth() on the residuals of the pairs with a
// positive prior (`density`: the caller's bandwidth, e.g. the consensus start's), f =
// evaluateDensity() with params.density, w = f · prior / max, fitRigid(s, d, w) (paper eqs.
// 20-23). The rounds' bandwidths, count, convergence and termination go into `result`; `t` ends at
// the last successful fit.
// \throws DegenerateInput when every weight of a round is zero
CopyRounds densityRoundsOnCopy(const Points& s, const Points& d, const Eigen::VectorXd& prior,
                               const Params& params, const DensityParams& density,
                               double scale_floor, double target_spread, Eigen::Isometry3d& t,
                               Result& result);

}  // namespace kdereg::detail

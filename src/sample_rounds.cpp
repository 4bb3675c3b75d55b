// SPDX-License-Identifier: BSD-3-Clause
// The density rounds on copied pairs (sample_rounds.h).
#include "sample_rounds.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "estimator_detail.h"
#include "kdereg/errors.h"
#include "kdereg/fast_density.h"
#include "parallel.h"
#include "robust_stats.h"

namespace kdereg::detail {
namespace {

// w_i = min(1, f_i / (c · median f)), the upper median of the n values.
void capWeights(Eigen::VectorXd& f, double c) {
  std::vector<double> v(f.data(), f.data() + f.size());
  const double level = c * upperMedian(v, "kdereg::estimate");
  if (!(level > 0.0)) return;  // more than half the densities are zero: keep f / max f
  f = (f / level).cwiseMin(1.0);
}

// e_i = T s_i − d_i into a buffer the rounds reuse (one pass, no product temporary; on all threads
// from one block of kPassBlock pairs up: every output on its own, so the thread count changes no
// value).
void residualVectors(const Eigen::Isometry3d& t, const Points& s, const Points& d, Points& e) {
  const Eigen::Index n = s.cols();
  e.resize(3, n);
  const Eigen::Matrix3d r = t.linear();
  const Eigen::Vector3d v = t.translation();
  if (n < kPassBlock) {
    for (Eigen::Index i = 0; i < n; ++i) e.col(i) = r * s.col(i) + v - d.col(i);
    return;
  }
KDEREG_OMP(omp parallel for schedule(static))
  for (Eigen::Index i = 0; i < n; ++i) e.col(i) = r * s.col(i) + v - d.col(i);
}

}  // namespace

CopyRounds densityRoundsOnCopy(const Points& s, const Points& d, const Eigen::VectorXd& prior,
                               const Params& params, const DensityParams& density,
                               double scale_floor, double target_spread, Eigen::Isometry3d& t,
                               Result& result) {
  const Eigen::Index m = s.cols();
  CopyRounds out;
  out.weights = prior.size() != 0 ? prior : Eigen::VectorXd::Ones(m);
  // The bandwidth rule takes the residuals of the pairs with a positive prior (as the passes'
  // subsample): pairs that count for nothing do not set the kernel's width.
  std::vector<Eigen::Index> counted;
  if (prior.size() != 0 && !(prior.array() > 0.0).all()) {
    for (Eigen::Index k = 0; k < m; ++k) {
      if (prior(k) > 0.0) counted.push_back(k);
    }
  }
  Points e, e_counted;
  for (int it = 0; it < params.max_iterations; ++it) {
    residualVectors(t, s, d, e);
    if (!counted.empty()) {
      e_counted.resize(3, static_cast<Eigen::Index>(counted.size()));
      for (std::size_t j = 0; j < counted.size(); ++j) {
        e_counted.col(static_cast<Eigen::Index>(j)) = e.col(counted[j]);
      }
    }
    const Eigen::Vector3d h =
        selectBandwidth(counted.empty() ? e : e_counted, density, scale_floor);
    Eigen::VectorXd f = evaluateDensity(e, h, params.density);
    if (prior.size() != 0) f.array() *= prior.array();
    const double fmax = f.maxCoeff();
    if (!(fmax > 0.0) || !std::isfinite(fmax)) throwAllWeightsZero(it + 1, h);
    f /= fmax;
    if (params.weight_cap > 0.0) capWeights(f, params.weight_cap);
    Eigen::Isometry3d next;
    try {
      next = fitRigid(s, d, f, params.degeneracy_ratio);
    } catch (const DegenerateInput&) {
      result.termination = Termination::DegenerateWeights;
      break;
    }
    result.bandwidths.push_back(h);
    result.iterations = it + 1;
    out.weights = std::move(f);
    out.any = true;
    const bool small = roundIsSmall(next, t, params, target_spread);
    t = next;
    result.converged = small;
    if (small && params.early_stop) {
      result.termination = Termination::Converged;
      break;
    }
  }
  return out;
}

}  // namespace kdereg::detail

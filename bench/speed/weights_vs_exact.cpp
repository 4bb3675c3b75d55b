// SPDX-License-Identifier: BSD-3-Clause
// weights_vs_exact: the large-n passes' density against the exact sum, at n = 10⁴ pairs with 0 %
// and 30 % uniform outliers (docs/BENCHMARKS.md). For Params::paper() (the density weights are the
// final weights) it prints the largest difference of the final weights (both scaled to a largest
// weight of 1) and of the transforms; for Params::icp() the transforms' difference and the
// accepted counts. Exact = DensityEvaluator::Exact: the density rounds on copied pairs.
#include <cstdio>
#include <random>

#include "kdereg/estimator.h"

int main() {
  using kdereg::Params;
  const long n = 10000;
  const double sigma = 0.5;
  std::printf("| outliers | leave-one-out | paper: max weight difference (of the max) | paper: "
              "rotation, translation / σ | icp: rotation, translation / σ | icp: accepted |\n"
              "|---|---|---|---|---|---|\n");
  for (double frac : {0.0, 0.3}) {
    std::mt19937 rng(6);
    std::normal_distribution<double> g(0, 1);
    std::uniform_real_distribution<double> u(-1, 1);
    kdereg::Points s(3, n), d(3, n);
    Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
    t.linear() = Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, -2, 1).normalized()).toRotationMatrix();
    t.translation() << 10, -5, 3;
    for (long i = 0; i < n; ++i) {
      s.col(i) << 100 * u(rng), 100 * u(rng), 100 * u(rng);
      d.col(i) = t * s.col(i) + sigma * Eigen::Vector3d(g(rng), g(rng), g(rng));
      if (0.5 * u(rng) + 0.5 < frac) {
        d.col(i) = t * Eigen::Vector3d(100 * u(rng), 100 * u(rng), 100 * u(rng));
      }
    }
    for (bool loo : {true, false}) {
      Params p = Params::paper();
      p.density.leave_one_out = loo;
      Params e = p;
      e.density.evaluator = kdereg::DensityEvaluator::Exact;
      const kdereg::Result a = kdereg::estimate(s, d, p), b = kdereg::estimate(s, d, e);
      Params pi = Params::icp();
      pi.density.leave_one_out = loo;
      Params ei = pi;
      ei.density.evaluator = kdereg::DensityEvaluator::Exact;
      const kdereg::Result ai = kdereg::estimate(s, d, pi), bi = kdereg::estimate(s, d, ei);
      std::printf("| %.0f %% | %s | %.4f | %.1e rad, %.1e | %.1e rad, %.1e | %zu vs %zu |\n",
                  100 * frac, loo ? "yes" : "no", (a.weights - b.weights).cwiseAbs().maxCoeff(),
                  kdereg::rotationAngle(a.T_target_source, b.T_target_source),
                  (a.T_target_source.translation() - b.T_target_source.translation()).norm() /
                      sigma,
                  kdereg::rotationAngle(ai.T_target_source, bi.T_target_source),
                  (ai.T_target_source.translation() - bi.T_target_source.translation()).norm() /
                      sigma,
                  ai.accepted_count, bi.accepted_count);
    }
  }
  return 0;
}

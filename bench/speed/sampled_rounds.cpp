// SPDX-License-Identifier: BSD-3-Clause
// sampled_rounds: the density rounds on the driver's stratified sample (Params::sampled_rounds,
// the default) against rounds over all pairs, at 10⁴ and 10⁶ pairs with 0 % and 30 % uniform
// outliers, for the plugin's preset and the defaults (docs/BENCHMARKS.md, "Sampled density
// rounds"). Prints a Markdown table: the transforms' difference (rotation in rad, translation in
// units of the noise σ), the accepted counts, each one's rotation error against the truth, and the
// median time of 5 calls each (called in turn).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <vector>

#include "kdereg/estimator.h"

namespace {

double medianMs(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main() {
  using kdereg::Params;
  const double sigma = 0.5;
  std::printf("| n | outliers | preset | rotation, translation / σ apart | accepted (sampled vs "
              "all) | rotation error (sampled, all) | time (sampled, all) |\n"
              "|---|---|---|---|---|---|---|\n");
  for (const long n : {10000L, 1000000L}) {
    for (const double frac : {0.0, 0.3}) {
      std::mt19937 rng(6);
      std::normal_distribution<double> g(0, 1);
      std::uniform_real_distribution<double> u(-1, 1);
      kdereg::Points s(3, n), d(3, n);
      Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
      t.linear() =
          Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, -2, 1).normalized()).toRotationMatrix();
      t.translation() << 10, -5, 3;
      for (long i = 0; i < n; ++i) {
        s.col(i) << 100 * u(rng), 100 * u(rng), 100 * u(rng);
        d.col(i) = t * s.col(i) + sigma * Eigen::Vector3d(g(rng), g(rng), g(rng));
        if (0.5 * u(rng) + 0.5 < frac) {
          d.col(i) = t * Eigen::Vector3d(100 * u(rng), 100 * u(rng), 100 * u(rng));
        }
      }
      for (const bool defaults : {false, true}) {
        Params sampled = defaults ? Params{} : Params::icp();
        Params all = sampled;
        all.sampled_rounds = false;
        kdereg::Result a, b;
        std::vector<double> ta, tb;
        for (int k = 0; k < 5; ++k) {
          const auto t0 = std::chrono::steady_clock::now();
          a = kdereg::estimate(s, d, sampled);
          const auto t1 = std::chrono::steady_clock::now();
          b = kdereg::estimate(s, d, all);
          const auto t2 = std::chrono::steady_clock::now();
          ta.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
          tb.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
        }
        std::printf(
            "| %ld | %.0f %% | %s | %.1e rad, %.1e | %zu vs %zu | %.2e, %.2e rad | %.3g, %.3g ms "
            "|\n",
            n, 100 * frac, defaults ? "`Params{}`" : "`Params::icp()`",
            kdereg::rotationAngle(a.T_target_source, b.T_target_source),
            (a.T_target_source.translation() - b.T_target_source.translation()).norm() / sigma,
            a.accepted_count, b.accepted_count, kdereg::rotationAngle(a.T_target_source, t),
            kdereg::rotationAngle(b.T_target_source, t), medianMs(ta), medianMs(tb));
      }
    }
  }
  return 0;
}

// SPDX-License-Identifier: BSD-3-Clause
// The stratified sample's size against the final estimate (docs/BENCHMARKS.md, "The sample's
// size"): how often estimate() with Params::icp() and Params{} ends more than 0.01 rad from the
// truth, and its median rotation error, on 3000, 10⁴ and 10⁵ pairs with 0–70 % outliers, uniform
// in a box or a second rigid motion (structured), 40 seeds per cell. The sample's size is a build
// constant (KDEREG_SAMPLE_HALF); bench/speed/sample_size.sh builds the library with each size and
// runs this program against each build.
//   sample_size_study            one line per cell: n, kind, outliers, preset, median, p90, failures
#include <Eigen/Geometry>
#include <algorithm>
#include <cstdio>
#include <exception>
#include <random>
#include <vector>

#include "kdereg/estimator.h"

int main() {
  const int seeds = 40;
  for (const int n : {3000, 10000, 100000}) {
    for (const int structured : {0, 1}) {
      for (const double outliers : {0.0, 0.3, 0.5, 0.7}) {
        for (const int preset : {0, 1}) {
          std::vector<double> rot;
          int fail = 0;
          for (int seed = 0; seed < seeds; ++seed) {
            std::mt19937 g(static_cast<unsigned>(1000 * seed + n + static_cast<int>(outliers * 10) +
                                                 7 * structured));
            std::normal_distribution<double> normal(0, 1);
            std::uniform_real_distribution<double> u(-1, 1);
            kdereg::Points s(3, n), d(3, n);
            Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
            t.linear() = Eigen::AngleAxisd(0.3 * u(g), Eigen::Vector3d(u(g), u(g), u(g)).normalized())
                             .toRotationMatrix();
            t.translation() << u(g), u(g), u(g);
            Eigen::Isometry3d second = Eigen::Isometry3d::Identity();  // the structured outliers' motion
            second.linear() = Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
            second.translation() << 0.3, 0.0, 0.0;
            const double sigma = 0.005;
            for (int i = 0; i < n; ++i) {
              s.col(i) << u(g), u(g), u(g);
              const Eigen::Vector3d noise(normal(g), normal(g), normal(g));
              d.col(i) = t * s.col(i) + sigma * noise;
              if ((u(g) + 1) / 2 < outliers) {
                d.col(i) = structured ? Eigen::Vector3d(second * t * s.col(i) + sigma * noise)
                                      : Eigen::Vector3d(2.0 * Eigen::Vector3d(u(g), u(g), u(g)));
              }
            }
            const kdereg::Params p = preset == 0 ? kdereg::Params::icp() : kdereg::Params{};
            try {
              const kdereg::Result r = kdereg::estimate(kdereg::PairView::of(s, d), p);
              const double a = Eigen::AngleAxisd((t.inverse() * r.T_target_source).linear()).angle();
              rot.push_back(a);
              fail += a > 0.01 ? 1 : 0;
            } catch (const std::exception&) {
              rot.push_back(HUGE_VAL);
              ++fail;
            }
          }
          std::sort(rot.begin(), rot.end());
          std::printf("%d %s %.1f %s %.3e %.3e %d/%d\n", n, structured ? "structured" : "uniform",
                      outliers, preset ? "Params{}" : "icp()", rot[rot.size() / 2],
                      rot[rot.size() * 9 / 10], fail, seeds);
          std::fflush(stdout);
        }
      }
    }
  }
}

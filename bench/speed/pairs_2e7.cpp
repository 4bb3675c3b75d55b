// SPDX-License-Identifier: BSD-3-Clause
// pairs_2e7: one estimate of the plugin's default on 2·10⁷ pcl::PointXYZ pairs (10 % gross
// outliers, as speed_bench's pairs), for the memory row of docs/BENCHMARKS.md: run under
// /usr/bin/time -v, whose maximum resident set includes the two input clouds (640 MB).
// Usage: pairs_2e7 [n]
#include <pcl/point_types.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>

int main(int argc, char** argv) {
  const long n = argc > 1 ? std::atol(argv[1]) : 20000000;
  pcl::PointCloud<pcl::PointXYZ> src, tgt;
  src.resize(static_cast<std::size_t>(n));
  tgt.resize(static_cast<std::size_t>(n));
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::normal_distribution<float> g(0.0f, 0.005f);
  const Eigen::Affine3f t = Eigen::Translation3f(0.3f, -0.2f, 0.5f) *
                            Eigen::AngleAxisf(0.4f, Eigen::Vector3f(1, 2, 3).normalized());
  for (long i = 0; i < n; ++i) {
    const Eigen::Vector3f s(u(rng), u(rng), u(rng));
    Eigen::Vector3f q = t * s + Eigen::Vector3f(g(rng), g(rng), g(rng));
    if (i % 10 == 3) q = t * Eigen::Vector3f(u(rng), u(rng), u(rng));
    src[static_cast<std::size_t>(i)].getVector3fMap() = s;
    tgt[static_cast<std::size_t>(i)].getVector3fMap() = q;
  }
  pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ, float> kde;
  Eigen::Matrix4f m;
  const auto t0 = std::chrono::steady_clock::now();
  kde.estimateRigidTransformation(src, tgt, m);
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  const Eigen::Matrix3f r = m.topLeftCorner<3, 3>() * t.linear().transpose();
  std::printf("pairs %ld estimate_ms %.0f rotation_error_deg %.2e ok %d\n", n, ms,
              Eigen::AngleAxisf(r).angle() * 57.29578f, kde.lastEstimateSucceeded() ? 1 : 0);
  return kde.lastEstimateSucceeded() ? 0 : 1;
}

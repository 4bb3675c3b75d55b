// SPDX-License-Identifier: BSD-3-Clause
// Concurrency: the estimator from several threads, with separate estimator objects and with one
// shared TransformationEstimationKDE (documented as safe for concurrent estimates). Run under
// ThreadSanitizer by scripts/sanitize.sh; in the normal suite it checks the results.
#include <gtest/gtest.h>
#include <pcl/point_types.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include <thread>
#include <vector>

#include "kdereg/estimator.h"
#include "kdereg/pair_view.h"
#include "test_utils.h"

namespace {
constexpr int kThreads = 4;

struct Case {
  Eigen::Isometry3d truth;
  kdereg::Points s, d;
  pcl::PointCloud<pcl::PointXYZ> src, tgt;
};

Case makeCase(unsigned seed) {
  std::mt19937 rng(seed);
  Case c;
  c.truth = kdereg::test::randomTransform(rng, 1.0);
  c.s = kdereg::test::randomPoints(rng, 300, 1.0);
  c.d = kdereg::test::addNoise(rng, kdereg::test::transformPoints(c.truth, c.s), 0.005);
  kdereg::test::addGrossErrors(rng, c.d, 0.2, 0.3);
  for (Eigen::Index i = 0; i < c.s.cols(); ++i) {
    c.src.push_back(pcl::PointXYZ(float(c.s(0, i)), float(c.s(1, i)), float(c.s(2, i))));
    c.tgt.push_back(pcl::PointXYZ(float(c.d(0, i)), float(c.d(1, i)), float(c.d(2, i))));
  }
  return c;
}

TEST(Threads, CoreEstimatesInParallelMatchTheSerialOnes) {
  std::vector<Case> cases;
  std::vector<Eigen::Isometry3d> serial;
  for (unsigned k = 0; k < kThreads; ++k) {
    cases.push_back(makeCase(k));
    serial.push_back(kdereg::estimate(cases.back().s, cases.back().d).T_target_source);
  }
  std::vector<Eigen::Isometry3d> parallel(kThreads);
  std::vector<std::thread> pool;
  for (int k = 0; k < kThreads; ++k) {
    pool.emplace_back([&, k] {
      for (int rep = 0; rep < 5; ++rep) {
        parallel[static_cast<std::size_t>(k)] =
            kdereg::estimate(cases[static_cast<std::size_t>(k)].s, cases[static_cast<std::size_t>(k)].d)
                .T_target_source;
      }
    });
  }
  for (auto& t : pool) t.join();
  for (std::size_t k = 0; k < kThreads; ++k) {
    // Deterministic: bit for bit the serial result.
    EXPECT_EQ(parallel[k].matrix(), serial[k].matrix()) << "thread " << k;
  }
}

// Above kBinnedDensityMinResiduals pairs Params::icp() and Params::paper() take the large-n
// passes, whose buffers each calling thread keeps (src/pass_workspace.h): 2.0e5 to 2.3e5 pairs
// per thread, each estimated twice concurrently with the others (the second call reuses the
// thread's buffers, of another size than the other threads'), bit for bit the serial estimate.
TEST(Threads, LargeNPassesInParallelMatchTheSerialOnes) {
  struct Large {
    kdereg::Points s, d;
    kdereg::Params params;
    kdereg::Result serial;
  };
  std::vector<Large> cases(kThreads);
  for (std::size_t k = 0; k < cases.size(); ++k) {
    std::mt19937 rng(static_cast<unsigned>(20 + k));
    Large& c = cases[k];
    const Eigen::Isometry3d truth = kdereg::test::randomTransform(rng, 1.0);
    c.s = kdereg::test::randomPoints(rng, 200000 + 10000 * static_cast<Eigen::Index>(k), 1.0);
    c.d = kdereg::test::addNoise(rng, kdereg::test::transformPoints(truth, c.s), 0.005);
    kdereg::test::addGrossErrors(rng, c.d, 0.2, 0.3);
    c.params = k % 2 == 0 ? kdereg::Params::icp() : kdereg::Params::paper();
    c.serial = kdereg::estimate(c.s, c.d, c.params);
  }
  std::vector<std::vector<kdereg::Result>> parallel(kThreads);
  std::vector<std::thread> pool;
  for (std::size_t k = 0; k < cases.size(); ++k) {
    pool.emplace_back([&, k] {
      const Large& c = cases[k];
      kdereg::Result reused;
      for (int rep = 0; rep < 2; ++rep) {
        kdereg::estimate(kdereg::PairView::of(c.s, c.d), c.params, reused);
        parallel[k].push_back(reused);
      }
    });
  }
  for (auto& t : pool) t.join();
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const kdereg::Result& serial = cases[k].serial;
    ASSERT_EQ(parallel[k].size(), 2u);
    for (const kdereg::Result& r : parallel[k]) {
      EXPECT_EQ(r.T_target_source.matrix(), serial.T_target_source.matrix()) << "thread " << k;
      EXPECT_EQ(r.weights, serial.weights) << "thread " << k;
      EXPECT_EQ(r.residuals, serial.residuals) << "thread " << k;
      EXPECT_EQ(r.accepted, serial.accepted) << "thread " << k;
      EXPECT_EQ(r.bandwidths, serial.bandwidths) << "thread " << k;
    }
  }
}

TEST(Threads, OneSharedPluginObjectServesConcurrentEstimates) {
  std::vector<Case> cases;
  for (unsigned k = 0; k < kThreads; ++k) cases.push_back(makeCase(10 + k));
  pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ> shared;
  std::vector<Eigen::Matrix4f> results(kThreads);
  std::vector<std::thread> pool;
  for (int k = 0; k < kThreads; ++k) {
    pool.emplace_back([&, k] {
      for (int rep = 0; rep < 5; ++rep) {
        const auto& c = cases[static_cast<std::size_t>(k)];
        shared.estimateRigidTransformation(c.src, c.tgt, results[static_cast<std::size_t>(k)]);
        (void)shared.getWeights();  // reading the last result while others write it
      }
    });
  }
  for (auto& t : pool) t.join();
  for (std::size_t k = 0; k < kThreads; ++k) {
    Eigen::Isometry3d t;
    t.matrix() = results[k].cast<double>();
    EXPECT_TRUE(kdereg::test::posesNear(t, cases[k].truth, 0.01, 0.01)) << "thread " << k;
  }
  EXPECT_TRUE(shared.lastEstimateSucceeded());
  EXPECT_EQ(shared.getWeights().size(), 300);
}

}  // namespace

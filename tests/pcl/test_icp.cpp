// SPDX-License-Identifier: BSD-3-Clause
// TransformationEstimationKDE inside pcl::IterativeClosestPoint on PCL's bunny scans.
#include <gtest/gtest.h>
#include <pcl/common/common.h>
#include <pcl/common/transforms.h>
#include <pcl/io/pcd_io.h>
#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include <numeric>

#include "pcl/pcl_test_utils.h"
#include "test_utils.h"

namespace {
using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using kdereg::test::posesNear;

using kdereg::test::toIsometry;

Cloud::Ptr load(const std::string& name) { return kdereg::test::loadTestCloud<pcl::PointXYZ>(name); }

Eigen::Isometry3d runIcp(const Cloud::Ptr& src, const Cloud::Ptr& tgt, bool use_kde,
                         double max_distance, bool* converged = nullptr) {
  pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
  if (use_kde) {
    icp.setTransformationEstimation(
        pcl::make_shared<pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ>>());
  }
  icp.setInputSource(src);
  icp.setInputTarget(tgt);
  icp.setMaximumIterations(50);
  icp.setTransformationEpsilon(1e-8);
  icp.setMaxCorrespondenceDistance(max_distance);
  Cloud aligned;
  icp.align(aligned);
  if (converged != nullptr) *converged = icp.hasConverged();
  return toIsometry(icp.getFinalTransformation());
}

// PCL's own reference (test/registration/test_registration.cpp, TEST (PCL, IterativeClosestPoint)).
Eigen::Isometry3d pclReference() {
  Eigen::Matrix4d m;
  m << 0.8806, 0.0365, -0.4724, 0.03453, -0.02354, 0.9992, 0.03326, -0.001519, 0.4732, -0.01817,
      0.8808, 0.04116, 0, 0, 0, 1;
  Eigen::Isometry3d t;
  t.matrix() = m;
  return t;
}

TEST(Icp, SvdReproducesPclsBunnyReference) {
  bool converged = false;
  const Eigen::Isometry3d t = runIcp(load("bun0.pcd"), load("bun4.pcd"), false, 0.05, &converged);
  EXPECT_TRUE(converged);
  EXPECT_LT((t.matrix() - pclReference().matrix()).topRows(3).cwiseAbs().maxCoeff(), 1e-2);
}

// Median nearest-neighbour distance from the moved source to the target: a fit measure that
// partial overlap does not dominate.
double medianNeighbourDistance(const Cloud& src, const Cloud& tgt, const Eigen::Isometry3d& t) {
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(tgt.makeShared());
  std::vector<double> d;
  pcl::Indices k(1);
  std::vector<float> d2(1);
  for (const auto& p : src) {
    pcl::PointXYZ q;
    q.getVector3fMap() = (t.cast<float>() * p.getVector3fMap());
    tree.nearestKSearch(q, 1, k, d2);
    d.push_back(std::sqrt(d2[0]));
  }
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

TEST(Icp, KdeConvergesOnBun0ToBun4) {
  const Cloud::Ptr bun0 = load("bun0.pcd");
  const Cloud::Ptr bun4 = load("bun4.pcd");
  bool converged = false;
  const Eigen::Isometry3d t_kde = runIcp(bun0, bun4, true, 0.05, &converged);
  EXPECT_TRUE(converged);
  const Eigen::Isometry3d t_svd = runIcp(bun0, bun4, false, 0.05);
  const double m_kde = medianNeighbourDistance(*bun0, *bun4, t_kde);
  const double m_svd = medianNeighbourDistance(*bun0, *bun4, t_svd);
  const double angle_kde = Eigen::AngleAxisd(t_kde.linear()).angle() * 180.0 / M_PI;
  const double angle_svd = Eigen::AngleAxisd(t_svd.linear()).angle() * 180.0 / M_PI;
  std::printf("[ measured ] bun0->bun4: KDE rotation %.2f deg, median NN distance %.3g; SVD %.2f deg,"
              " %.3g\n", angle_kde, m_kde, angle_svd, m_svd);
  // The overlapping parts fit at least as well as with least squares, which the non-overlapping
  // parts pull away.
  EXPECT_LE(m_kde, m_svd);
}

TEST(Icp, KdeRecoversAPerturbationBetterThanSvdWith20PercentOutliers) {
  const Cloud::Ptr bun0 = load("bun0.pcd");
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(*bun0, lo, hi);
  const double diagonal = (hi - lo).head<3>().norm();
  double err_kde_sum = 0.0, err_svd_sum = 0.0;
  for (unsigned seed = 0; seed < 5; ++seed) {
    std::mt19937 rng(seed);
    // Perturbation: ~3° about a random axis, 1% of the diagonal.
    std::normal_distribution<double> g(0.0, 1.0);
    const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    const Eigen::Vector3d shift = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized() * 0.01 * diagonal;
    Eigen::Isometry3d perturbation = Eigen::Isometry3d::Identity();
    perturbation.linear() = Eigen::AngleAxisd(3.0 * M_PI / 180.0, axis).toRotationMatrix();
    perturbation.translation() = shift;
    // Target: bun0 moved by the perturbation, 20% of its points replaced by uniform outliers in
    // the bounding box grown by 20%.
    Cloud::Ptr target(new Cloud);
    pcl::transformPointCloud(*bun0, *target, perturbation.matrix().cast<float>());
    std::uniform_real_distribution<float> u(0.f, 1.f);
    std::vector<std::size_t> idx(target->size());
    std::iota(idx.begin(), idx.end(), 0);
    std::shuffle(idx.begin(), idx.end(), rng);
    const Eigen::Vector3f span = 1.4f * (hi - lo).head<3>();
    const Eigen::Vector3f base = lo.head<3>() - 0.2f * (hi - lo).head<3>();
    for (std::size_t k = 0; k < target->size() / 5; ++k) {
      (*target)[idx[k]].getVector3fMap() =
          perturbation.cast<float>() * (base + Eigen::Vector3f(u(rng), u(rng), u(rng)).cwiseProduct(span));
    }
    const Eigen::Isometry3d t_kde = runIcp(bun0, target, true, 0.1 * diagonal);
    const Eigen::Isometry3d t_svd = runIcp(bun0, target, false, 0.1 * diagonal);
    const auto err = [&](const Eigen::Isometry3d& t) {
      return kdereg::rotationAngle(t, perturbation) * 180.0 / M_PI +
             kdereg::test::translationError(t, perturbation) / diagonal * 100.0;
    };
    std::printf("[ measured ] seed %u: KDE error %.4g deg + %% diag, SVD %.4g\n", seed, err(t_kde),
                err(t_svd));
    EXPECT_LT(err(t_kde), err(t_svd)) << "seed " << seed;
    err_kde_sum += err(t_kde);
    err_svd_sum += err(t_svd);
  }
  EXPECT_LT(err_kde_sum, 0.5 * err_svd_sum);
}

}  // namespace

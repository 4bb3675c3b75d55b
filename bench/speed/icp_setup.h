// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The ICP set-up of the speed suite, shared by speed_bench (end-to-end timings, speed_bench.cpp and
// icp_iteration_bench.cpp) and icp_replay (per-call replay): target = PCL's cturtle.pcd (or a cloud
// made from it), source = the same cloud moved by icpMove(), exactly kIcpIterations iterations (no
// epsilon stop), max correspondence distance 0.1 m.
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>

#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <random>

namespace kdereg_bench {

constexpr int kIcpIterations = 10;

// 3° about a fixed axis and 3 cm. The axis passes through the origin, and cturtle lies on a sphere
// of radius 2 m about the origin (to 9 µm RMS), so the turn leaves the surface where it was: only the
// cloud's rim shows it (point-to-plane ICP from this start: docs/ICP.md, "The speed benchmark's
// start (point-to-plane)").
inline Eigen::Affine3f icpMove() {
  return Eigen::Translation3f(0.03f, -0.02f, 0.01f) *
         Eigen::AngleAxisf(3.0f * float(M_PI) / 180.0f,
                           Eigen::Vector3f(0.2f, 1.0f, 0.1f).normalized());
}

// Target and settings. None of PCL's criteria can stop ICP before kIcpIterations: the translation
// criterion needs a squared step ≤ 0, the MSE criteria a change below -1.
template <typename PointT>
void configureIcp(pcl::IterativeClosestPoint<PointT, PointT>& icp,
                  const typename pcl::PointCloud<PointT>::Ptr& target) {
  icp.setInputTarget(target);
  icp.setMaximumIterations(kIcpIterations);
  icp.setTransformationEpsilon(0.0);
  icp.setEuclideanFitnessEpsilon(-1.0);
  icp.setMaxCorrespondenceDistance(0.1);
  icp.getConvergeCriteria()->setAbsoluteMSE(-1.0);
}

// PCL's cturtle.pcd: x y z of 167,198 points.
inline const pcl::PointCloud<pcl::PointXYZ>& turtle() {
  static pcl::PointCloud<pcl::PointXYZ> cloud;
  if (cloud.empty()) {
    if (pcl::io::loadPCDFile<pcl::PointXYZ>(KDEREG_SPEED_DATA_DIR "/cturtle.pcd", cloud) < 0) {
      std::abort();
    }
  }
  return cloud;
}

// 1,003,188 points made from cturtle: every point and five copies of it moved by N(0, 3 mm) per
// axis (std::mt19937 seed 1), so the nearest neighbours stay on the scanned surface.
inline const pcl::PointCloud<pcl::PointXYZ>& turtleMillion() {
  static pcl::PointCloud<pcl::PointXYZ> cloud;
  if (cloud.empty()) {
    const pcl::PointCloud<pcl::PointXYZ>& base = turtle();
    std::mt19937 rng(1);
    std::normal_distribution<float> jitter(0.0f, 0.003f);
    cloud.reserve(6 * base.size());
    for (const pcl::PointXYZ& p : base) {
      cloud.push_back(p);
      for (int k = 0; k < 5; ++k) {
        pcl::PointXYZ q = p;
        q.x += jitter(rng), q.y += jitter(rng), q.z += jitter(rng);
        cloud.push_back(q);
      }
    }
  }
  return cloud;
}

inline double rotationErrorDeg(const Eigen::Matrix4f& a, const Eigen::Matrix4f& b) {
  const Eigen::Matrix3d r =
      (a.topLeftCorner<3, 3>() * b.topLeftCorner<3, 3>().transpose()).cast<double>();
  return Eigen::AngleAxisd(r).angle() * 180.0 / M_PI;
}

// An estimator that forwards ICP's calls to Base and counts them, with their time and the number
// of correspondences of the first call since reset() (the same for every estimator from one start).
template <typename Base, typename PointT = pcl::PointXYZ>
class Counting : public Base {
 public:
  using Base::Base;
  mutable int calls = 0;
  mutable double seconds = 0.0;
  mutable std::size_t pairs = 0;
  void reset() const { calls = 0, seconds = 0.0, pairs = 0; }
  void estimateRigidTransformation(const pcl::PointCloud<PointT>& s,
                                   const pcl::PointCloud<PointT>& t,
                                   const pcl::Correspondences& c,
                                   typename Base::Matrix4& m) const override {
    const auto t0 = std::chrono::steady_clock::now();
    Base::estimateRigidTransformation(s, t, c, m);
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (calls++ == 0) pairs = c.size();
  }
  using Base::estimateRigidTransformation;
};

}  // namespace kdereg_bench

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file oracle_estimator.h
/// \brief Reference estimator of the ICP basin study that knows which points are outliers.
///
/// Least squares on the correspondences whose two points both have a true counterpart in the
/// other cloud (`source_inlier[index_query] && target_inlier[index_match]`, masks computed by the
/// study from the ground truth), all other correspondences weight 0. It has perfect outlier
/// knowledge but no correspondence knowledge: the correspondences are still ICP's nearest
/// neighbours. Where it does no better than SVD, what remains is the basin of point-to-point ICP on
/// those correspondences, which no reweighting estimator without ground truth can be expected to
/// beat by rejecting outliers. Only the correspondence overload (the one ICP calls) is meaningful;
/// the others fit all pairs.

#include <pcl/correspondence.h>
#include <pcl/point_cloud.h>
#include <pcl/registration/transformation_estimation.h>

#include <memory>
#include <vector>

#include "kdereg/rigid_fit.h"

namespace kdereg_bench {

template <typename PointT>
class TransformationEstimationOracle
    : public pcl::registration::TransformationEstimation<PointT, PointT, float> {
 public:
  using Matrix4 = typename pcl::registration::TransformationEstimation<PointT, PointT, float>::Matrix4;
  using Mask = std::shared_ptr<const std::vector<char>>;

  TransformationEstimationOracle(Mask source_inlier, Mask target_inlier)
      : source_inlier_(std::move(source_inlier)), target_inlier_(std::move(target_inlier)) {}

  void estimateRigidTransformation(const pcl::PointCloud<PointT>& src,
                                   const pcl::PointCloud<PointT>& tgt, Matrix4& m) const override {
    pcl::Correspondences c;
    for (std::size_t i = 0; i < src.size(); ++i) c.emplace_back(static_cast<int>(i), static_cast<int>(i), 0.f);
    fit(src, tgt, c, false, m);
  }
  void estimateRigidTransformation(const pcl::PointCloud<PointT>& src, const pcl::Indices& is,
                                   const pcl::PointCloud<PointT>& tgt, Matrix4& m) const override {
    pcl::Correspondences c;
    for (std::size_t i = 0; i < is.size(); ++i) c.emplace_back(is[i], static_cast<int>(i), 0.f);
    fit(src, tgt, c, false, m);
  }
  void estimateRigidTransformation(const pcl::PointCloud<PointT>& src, const pcl::Indices& is,
                                   const pcl::PointCloud<PointT>& tgt, const pcl::Indices& it,
                                   Matrix4& m) const override {
    pcl::Correspondences c;
    for (std::size_t i = 0; i < is.size(); ++i) c.emplace_back(is[i], it[i], 0.f);
    fit(src, tgt, c, false, m);
  }
  void estimateRigidTransformation(const pcl::PointCloud<PointT>& src,
                                   const pcl::PointCloud<PointT>& tgt,
                                   const pcl::Correspondences& c, Matrix4& m) const override {
    fit(src, tgt, c, true, m);
  }

 private:
  void fit(const pcl::PointCloud<PointT>& src, const pcl::PointCloud<PointT>& tgt,
           const pcl::Correspondences& c, bool masked, Matrix4& m) const {
    m.setIdentity();
    const auto n = static_cast<Eigen::Index>(c.size());
    if (n < 3) return;
    kdereg::Points s(3, n), d(3, n);
    Eigen::VectorXd w = Eigen::VectorXd::Ones(n);
    for (Eigen::Index k = 0; k < n; ++k) {
      const auto q = static_cast<std::size_t>(c[static_cast<std::size_t>(k)].index_query);
      const auto t = static_cast<std::size_t>(c[static_cast<std::size_t>(k)].index_match);
      s.col(k) = src[q].getVector3fMap().template cast<double>();
      d.col(k) = tgt[t].getVector3fMap().template cast<double>();
      if (masked && !((*source_inlier_)[q] && (*target_inlier_)[t])) w(k) = 0.0;
    }
    if ((w.array() > 0.0).count() < 3) w.setOnes();  // no 3 inliers matched: least squares
    try {
      m = kdereg::fitRigid(s, d, w).matrix().cast<float>();
    } catch (const std::exception&) {
      try {
        m = kdereg::fitRigid(s, d, Eigen::VectorXd::Ones(n)).matrix().cast<float>();
      } catch (const std::exception&) {
        m.setIdentity();
      }
    }
  }

  Mask source_inlier_, target_inlier_;
};

}  // namespace kdereg_bench

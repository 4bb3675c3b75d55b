// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file welsch_estimator.h
/// \brief Re-implementation, from its formula, of the Welsch-weighted point-to-point estimator of
/// PCL's newest release (pcl::registration::TransformationEstimationPointToPointRobust, not in PCL
/// 1.13), used as a comparison in the ICP basin study.
///
/// One call, no inner iteration: d_i² = ‖s_i − t_i‖² of the pairs as given (inside ICP the source is
/// already moved by the current estimate, so these are the current residuals), σ² = max_i d_i² / 9
/// (PCL's default when no σ is set), w_i = exp(−d_i² / (2σ²)), then the weighted Kabsch fit with the
/// determinant fix. PCL normalises the weights to sum 1, which does not change the fit.

#include <pcl/correspondence.h>
#include <pcl/point_cloud.h>
#include <pcl/registration/transformation_estimation.h>

#include <algorithm>
#include <cmath>

#include "kdereg/rigid_fit.h"

namespace kdereg_bench {

template <typename PointT>
class TransformationEstimationWelsch
    : public pcl::registration::TransformationEstimation<PointT, PointT, float> {
 public:
  using Matrix4 = typename pcl::registration::TransformationEstimation<PointT, PointT, float>::Matrix4;

  void estimateRigidTransformation(const pcl::PointCloud<PointT>& src,
                                   const pcl::PointCloud<PointT>& tgt,
                                   Matrix4& m) const override {
    run(src.size(), [&](std::size_t i) { return src[i]; }, [&](std::size_t i) { return tgt[i]; }, m);
  }
  void estimateRigidTransformation(const pcl::PointCloud<PointT>& src, const pcl::Indices& is,
                                   const pcl::PointCloud<PointT>& tgt, Matrix4& m) const override {
    run(is.size(), [&](std::size_t i) { return src[is[i]]; }, [&](std::size_t i) { return tgt[i]; }, m);
  }
  void estimateRigidTransformation(const pcl::PointCloud<PointT>& src, const pcl::Indices& is,
                                   const pcl::PointCloud<PointT>& tgt, const pcl::Indices& it,
                                   Matrix4& m) const override {
    run(is.size(), [&](std::size_t i) { return src[is[i]]; },
        [&](std::size_t i) { return tgt[it[i]]; }, m);
  }
  void estimateRigidTransformation(const pcl::PointCloud<PointT>& src,
                                   const pcl::PointCloud<PointT>& tgt,
                                   const pcl::Correspondences& c, Matrix4& m) const override {
    run(c.size(), [&](std::size_t i) { return src[static_cast<std::size_t>(c[i].index_query)]; },
        [&](std::size_t i) { return tgt[static_cast<std::size_t>(c[i].index_match)]; }, m);
  }

 private:
  template <typename SrcAt, typename TgtAt>
  void run(std::size_t n, SrcAt src, TgtAt tgt, Matrix4& m) const {
    m.setIdentity();
    if (n < 3) return;
    kdereg::Points s(3, static_cast<Eigen::Index>(n)), d(3, static_cast<Eigen::Index>(n));
    Eigen::VectorXd d2(static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i) {
      const auto k = static_cast<Eigen::Index>(i);
      s.col(k) = src(i).getVector3fMap().template cast<double>();
      d.col(k) = tgt(i).getVector3fMap().template cast<double>();
      d2(k) = (s.col(k) - d.col(k)).squaredNorm();
    }
    const double sigma2 = d2.maxCoeff() / 9.0;
    Eigen::VectorXd w = Eigen::VectorXd::Ones(d2.size());
    if (sigma2 > 0.0) w = (-d2 / (2.0 * sigma2)).array().exp().matrix();
    try {
      m = kdereg::fitRigid(s, d, w).matrix().cast<float>();
    } catch (const std::exception&) {
      m.setIdentity();
    }
  }
};

}  // namespace kdereg_bench

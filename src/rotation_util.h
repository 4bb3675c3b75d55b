// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Small rotation helpers shared by the hand-eye solvers. Private to src/.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace kdereg::detail {

/// [v]×, the cross-product matrix: skew(v) · u = v × u.
inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

/// The rotation closest to m in the Frobenius norm (SVD with the determinant fix).
inline Eigen::Matrix3d nearestRotation(const Eigen::Matrix3d& m) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

/// log of SO(3): the rotation vector (axis · angle, angle in [0, π]), through the quaternion's
/// half angle so that it stays exact near the identity.
inline Eigen::Vector3d rotationVector(const Eigen::Matrix3d& r) {
  Eigen::Quaterniond q(r);
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d v = q.vec();
  const double n = v.norm();
  if (n < 1e-300) return 2.0 * v;
  return (2.0 * std::atan2(n, q.w()) / n) * v;
}

}  // namespace kdereg::detail

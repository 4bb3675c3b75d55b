// SPDX-License-Identifier: BSD-3-Clause
// The closed-form start of the target-pose solver (linear in the rotations, then the
// translations) and the rotation-span check that the start, the solver and its subsets need.
#include "kdereg/handeye_target.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "kdereg/errors.h"
#include "handeye_target_detail.h"
#include "rotation_util.h"

namespace kdereg {

using detail::kRadToDeg;
using detail::nearestRotation;
using detail::robotTerm;
using detail::rotationVector;

void checkRotationSpan(const TargetPoseData& data, double min_ratio) {
  const std::size_t n = data.robot.size();
  if (n < 3) {
    throw DegenerateInput("kdereg: " + std::to_string(n) + " poses; at least 3 are needed");
  }
  Eigen::Matrix3Xd w(3, static_cast<Eigen::Index>(n - 1));
  const Eigen::Matrix3d r0t = robotTerm(data.robot[0], data.mounting).linear().transpose();
  for (std::size_t k = 1; k < n; ++k) {
    w.col(static_cast<Eigen::Index>(k - 1)) =
        rotationVector(r0t * robotTerm(data.robot[k], data.mounting).linear());
  }
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::Matrix3Xd>(w).singularValues();
  const double s1 = sv(0), s2 = sv.size() > 1 ? sv(1) : 0.0;
  if (!(s2 >= min_ratio * s1) || !(s1 > 0.0)) {
    const double rms = 1.0 / std::sqrt(static_cast<double>(n - 1));
    std::ostringstream msg;
    msg << "the robot's relative rotations turn about one axis only: their rotation vectors' "
           "singular values are sigma1 = "
        << s1 * rms * kRadToDeg << " deg and sigma2 = " << s2 * rms * kRadToDeg
        << " deg (RMS over " << n - 1 << " relative rotations), sigma2/sigma1 = "
        << (s1 > 0.0 ? s2 / s1 : 0.0) << " < " << min_ratio
        << "; X and Y need rotations about at least two non-parallel axes (a third is not "
           "needed)";
    throw DegenerateInput(msg.str());
  }
}

void closedFormTargetPoses(const TargetPoseData& data, const Eigen::VectorXd& weights,
                           Eigen::Isometry3d& X, Eigen::Isometry3d& Y) {
  const std::size_t n = data.robot.size();
  Eigen::Matrix<double, 18, 18> N = Eigen::Matrix<double, 18, 18>::Zero();
  std::vector<Eigen::Isometry3d> A(n), B(n);
  for (std::size_t k = 0; k < n; ++k) {
    A[k] = robotTerm(data.robot[k], data.mounting);
    B[k] = data.target[k].inverse();
    const double w = weights(static_cast<Eigen::Index>(k));
    if (!(w > 0.0)) continue;
    // vec(R_A R_X) = (I ⊗ R_A) vec R_X, vec(R_Y R_B) = (R_Bᵀ ⊗ I) vec R_Y (column-major vec).
    Eigen::Matrix<double, 9, 18> M = Eigen::Matrix<double, 9, 18>::Zero();
    const Eigen::Matrix3d& ra = A[k].linear();
    const Eigen::Matrix3d& rb = B[k].linear();
    for (int c = 0; c < 3; ++c) {
      M.block<3, 3>(3 * c, 3 * c) = ra;
      for (int r = 0; r < 3; ++r) {
        M.block<3, 3>(3 * c, 9 + 3 * r) = -rb(r, c) * Eigen::Matrix3d::Identity();
      }
    }
    N.noalias() += w * M.transpose() * M;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 18, 18>> eig(N);
  const auto& ev = eig.eigenvalues();
  if (!(ev(1) > 1e-10 * ev(17))) {
    std::ostringstream msg;
    msg << "kdereg: the rotations do not determine X and Y (second smallest eigenvalue " << ev(1)
        << " of the linear rotation system, largest " << ev(17) << ")";
    throw DegenerateInput(msg.str());
  }
  Eigen::Matrix<double, 18, 1> v = eig.eigenvectors().col(0);
  Eigen::Matrix3d rx = Eigen::Map<const Eigen::Matrix3d>(v.data());
  Eigen::Matrix3d ry = Eigen::Map<const Eigen::Matrix3d>(v.data() + 9);
  if (rx.determinant() < 0.0) rx = -rx, ry = -ry;
  X.setIdentity();
  Y.setIdentity();
  X.linear() = nearestRotation(rx);
  Y.linear() = nearestRotation(ry);
  // R_A t_X − t_Y = R_Y t_B − t_A.
  Eigen::Matrix<double, 6, 6> T = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
  for (std::size_t k = 0; k < n; ++k) {
    const double w = weights(static_cast<Eigen::Index>(k));
    if (!(w > 0.0)) continue;
    Eigen::Matrix<double, 3, 6> G;
    G << A[k].linear(), -Eigen::Matrix3d::Identity();
    const Eigen::Vector3d y = Y.linear() * B[k].translation() - A[k].translation();
    T.noalias() += w * G.transpose() * G;
    rhs.noalias() += w * G.transpose() * y;
  }
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(T);
  const Eigen::Matrix<double, 6, 1> t = ldlt.solve(rhs);
  if (ldlt.info() != Eigen::Success || !t.allFinite() ||
      !(ldlt.vectorD().minCoeff() > 1e-12 * T.diagonal().maxCoeff())) {
    throw DegenerateInput("kdereg: the robot rotations do not determine the translations of X and Y");
  }
  X.translation() = t.head<3>();
  Y.translation() = t.tail<3>();
}

}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The closed form of the weighted rigid fit from its moments, shared by fitRigid() and the
// large-n passes of estimate(const PairView&). Private to src/.
#include <Eigen/Core>
#include <Eigen/Geometry>

namespace kdereg::detail {

// Weighted moments of pairs (p_i, q_i) taken about a reference pair (p0, q0): Σw, Σw p, Σw q,
// Σw p pᵀ, Σw q qᵀ, Σw p qᵀ with p = p_i − p0, q = q_i − q0.
struct PairMoments {
  double sw = 0.0;
  Eigen::Vector3d sp = Eigen::Vector3d::Zero();
  Eigen::Vector3d sq = Eigen::Vector3d::Zero();
  Eigen::Matrix3d spp = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d sqq = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d spq = Eigen::Matrix3d::Zero();
};

// T_target_source minimising Σ w ‖R p_i + t − q_i‖² from the moments (sw > 0): weighted
// centroids, the degeneracy tests of fitRigid() (throws DegenerateInput), Kabsch with the
// determinant fix.
Eigen::Isometry3d rigidFromMoments(const PairMoments& m, const Eigen::Vector3d& p0,
                                   const Eigen::Vector3d& q0, double degeneracy_ratio);

}  // namespace kdereg::detail

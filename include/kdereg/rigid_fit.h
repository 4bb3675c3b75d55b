// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file rigid_fit.h
/// \brief Closed-form weighted least-squares rigid fit (weighted Kabsch/Umeyama without scale).

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace kdereg {

/// \brief 3×N point sets, one point per column, always in double.
using Points = Eigen::Matrix3Xd;

/// \brief Default threshold of the collinearity test: a set whose second principal standard
/// deviation is below this fraction of its first does not fix the rotation about its line.
inline constexpr double kDefaultDegeneracyRatio = 1e-6;

/// \brief Weighted least-squares rigid transform that maps source onto target.
///
/// Minimises Σ_i w_i ‖R s_i + t − d_i‖² (paper eqs. 3–18; with weights eqs. 21–23):
/// weighted centroids s̄, d̄; S = Σ w_i (s_i − s̄)(d_i − d̄)ᵀ = U Σ Vᵀ;
/// R = V diag(1, 1, det(V Uᵀ)) Uᵀ (never a reflection); t = d̄ − R s̄.
/// The moments are accumulated in one pass in double around a reference pair (the first pair with
/// positive weight), so coordinates with a large common offset keep their precision.
///
/// \param[in] source  3×N points s_i (source frame)
/// \param[in] target  3×N points d_i (target frame), same N
/// \param[in] weights N finite, non-negative weights; at least 3 must be positive
/// \param[in] degeneracy_ratio collinearity threshold (see kDefaultDegeneracyRatio)
/// \return T_target_source with d ≈ T_target_source · s
/// \throws InvalidInput    sizes differ, fewer than 3 pairs, non-finite values, negative weights
/// \throws DegenerateInput zero total weight, coincident or (near-)collinear weighted point set
Eigen::Isometry3d fitRigid(const Points& source, const Points& target,
                           const Eigen::VectorXd& weights,
                           double degeneracy_ratio = kDefaultDegeneracyRatio);

/// \brief Unweighted least-squares fit: fitRigid() with all weights 1.
Eigen::Isometry3d fitRigid(const Points& source, const Points& target,
                           double degeneracy_ratio = kDefaultDegeneracyRatio);

/// \brief The least-squares rigid fit of exactly three pairs (columns), in closed form.
///
/// The same transform as fitRigid() on these pairs, up to rounding, and the same degeneracy test
/// (computed exactly for three points), at a fraction of the cost: three points are coplanar,
/// so the optimal rotation maps the source triangle's normal to ± the target's and then turns
/// about it by the angle that is optimal in the plane (Horn 1987, coplanar points). This is the
/// minimal solver of consensusStart().
/// \throws InvalidInput    non-finite coordinates
/// \throws DegenerateInput coincident or (near-)collinear source or target points
Eigen::Isometry3d fitThreePairs(const Eigen::Matrix3d& source, const Eigen::Matrix3d& target,
                                double degeneracy_ratio = kDefaultDegeneracyRatio);

/// \brief Geodesic angle (rad) of the rotation between two transforms, ∠(R_a R_bᵀ).
double rotationAngle(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b);

}  // namespace kdereg

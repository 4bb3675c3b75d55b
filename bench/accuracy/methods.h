// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The competitors of the accuracy study (docs/ACCURACY.md), each with its published default.
// Every method maps source onto target: d ≈ T_target_source · s.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "kdereg/rigid_fit.h"

namespace kdereg::bench {

/// Horn (1987) closed-form absolute orientation with unit quaternions: q is the eigenvector of
/// the largest eigenvalue of the 4×4 matrix N built from the cross-covariance M = Σ (s − s̄)(d − d̄)ᵀ.
/// The global least-squares optimum, as the convex relaxation of the seed paper reaches for pairs.
Eigen::Isometry3d hornQuaternion(const Points& source, const Points& target);

/// IRLS M-estimator on the residual norm r_i = ‖T s_i − d_i‖ / σ̂, started from least squares,
/// σ̂ = 1.4826 · MAD of the 3n residual coordinates (each axis about its median), re-estimated
/// every round; at most 50 rounds, stop when the transform changes < 1e-10 (rad, × spread).
enum class MKernel { Huber, Tukey };
/// Huber k = 1.345, Tukey c = 4.685 (the 95%-efficiency constants of the 1-D location problem).
Eigen::Isometry3d irls(const Points& source, const Points& target, MKernel kernel);
/// σ̂ of irls(): 1.4826 · MAD of the 3n residual coordinates, each axis about its median.
double residualScale(const Points& residuals);
/// The weights of one irls() round from the residual vectors (σ̂ floored at scale_floor).
Eigen::VectorXd mEstimatorWeights(const Points& residuals, MKernel kernel, double scale_floor);

/// GNC with the truncated-least-squares cost Σ min(r²/c̄², 1) (Yang, Antonante, Tzoumas, Carlone
/// 2020, "Graduated non-convexity for robust spatial perception", Prop. 1 / Alg. 1):
/// μ₀ = c̄² / (2 r²_max − c̄²), weights w(r) = 1 for r² ≤ μ/(μ+1) c̄², 0 for r² ≥ (μ+1)/μ c̄²,
/// else c̄ sqrt(μ(μ+1)) / r − μ; μ ← 1.4 μ each round until the weights are binary (≤ 1000 rounds).
/// `noise_bound` c̄ is the maximum inlier residual, which only this method is given.
Eigen::Isometry3d gncTls(const Points& source, const Points& target, double noise_bound);
/// The TLS weights of one gncTls() round from squared residuals r², for μ and c̄².
Eigen::VectorXd tlsWeights(const Eigen::VectorXd& r2, double mu, double c2);

/// PCL ≥ 1.14 TransformationEstimationPointToPointRobust with its default σ < 0:
/// d_i² = ‖s_i − d_i‖² of the (pre-aligned) pairs, σ² = max d² / 9, w_i = exp(−d_i²/(2σ²)),
/// one weighted SVD. PCL 1.13 does not ship it, so this re-implements its formula; as inside ICP
/// with fixed correspondences it is applied to the pairs pre-aligned by the current estimate,
/// starting from least squares, until the transform changes < 1e-10 (≤ 50 calls).
Eigen::Isometry3d welschPcl(const Points& source, const Points& target);
/// The weights of one welschPcl() call from the residual vectors: exp(−d²/(2σ²)), σ² = max d²/9.
Eigen::VectorXd welschWeights(const Points& residuals);

/// PCL RandomSampleConsensus on SampleConsensusModelRegistration<PointXYZ> with PCL's defaults
/// (1000 iterations, probability 0.99), inlier distance `threshold`, then
/// optimizeModelCoefficients() (SVD on the inliers) as the refinement. Falls back to least squares
/// when RANSAC finds no model.
Eigen::Isometry3d pclRansac(const Points& source, const Points& target, double threshold);

/// LSE through PCL's TransformationEstimationSVD<PointXYZ, PointXYZ, double>; used once to check
/// that kdereg's max_iterations = 0 is the same estimator.
Eigen::Isometry3d pclSvd(const Points& source, const Points& target);

}  // namespace kdereg::bench

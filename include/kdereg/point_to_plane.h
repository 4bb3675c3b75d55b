// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file point_to_plane.h
/// \brief The density-weighted point-to-plane estimator: the residual of a pair is its signed
/// distance along the target normal, r_i = n_iᵀ (R s_i + t − d_i), and each round is one weighted
/// linearised least-squares step as PCL's TransformationEstimationPointToPlaneLLS computes it.

#include <Eigen/Core>

#include "kdereg/estimator.h"
#include "kdereg/pair_view.h"

namespace kdereg {

/// \brief Robust point-to-plane transform from pairs (s_i ↔ d_i) with target normals n_i, by
/// iterated one-dimensional kernel-density weighting of the signed residuals r_i:
///   T⁰ = one linearised least-squares step from the identity (PCL's PointToPlaneLLS: the 6×6
///   normal equations Σ w J Jᵀ x = −Σ w J r with J = [T s × n; n], then T ← ΔT(x) · T, ΔT with
///   R = R_z(γ) R_y(β) R_x(α) as PCL constructs it); for k = 1..max_iterations: r_i under Tᵏ⁻¹,
///   h = bandwidth_scale · 1.4826 MAD(r) · m^(−1/5) (the rule's robust Scott form for one
///   dimension), w_i = f_h(r_i) · prior_i (leave-one-out as DensityParams says), one weighted
///   step about Tᵏ⁻¹; then, with Params::acceptance, the rule r_i² / σ² ≤ c² with its least-squares
///   refits on the accepted pairs until the decisions settle (as estimate()), from σ² = the mean
///   square over κ₁ = P(χ²₃ ≤ c²) / P(χ²₁ ≤ c²) of the last round's pairs whose weight reached
///   e^(−c²/2) of the largest and whose |r| ≤ c · 1.4826 · their median |r|.
///
/// The same Params as estimate() (Params::icp() is the preset for ICP) and the same stages:
/// parameter check, least-squares start, density rounds on the deterministic stratified sample
/// when the acceptance refit follows (Params::sampled_rounds, from 2048 usable pairs), early
/// stop, acceptance rule, Termination. Point-to-point only, and not used here: the consensus
/// start (this estimator starts from least squares, as ICP supplies the initial pose), the
/// adaptive final loss (the refit on the accepted pairs is least squares), the bandwidth rule's
/// choice (in one dimension both rules are 1.4826 MAD). Params::weight_cap must be 0.
///
/// Result as estimate() fills it, with: residuals |r_i|; bandwidths (h, 0, 0) per round;
/// residual_covariance σ² in (0, 0), zero elsewhere; rms and weighted_rms of r.
/// Pairs with a non-finite coordinate or normal are skipped and counted in skipped_nonfinite.
///
/// \param[in] pairs the pairs with PairView::target_normals set (normals as given, not
///            renormalised; PCL's estimators use them as they are too)
/// \throws InvalidInput    as estimate(), and for a view without normals, a normal stride below
///         3, fewer than 6 usable pairs, weight_cap > 0
/// \throws DegenerateInput when the normal equations are singular (e.g. every normal parallel:
///         the translation along the plane is free), all prior weights are zero, or every
///         density weight of a round is zero
void estimatePointToPlane(const PairView& pairs, const Params& params, Result& result);

/// \brief estimatePointToPlane() returning the result.
Result estimatePointToPlane(const PairView& pairs, const Params& params = Params::icp());

/// \brief estimatePointToPlane() on 3×N doubles: pairs source.col(i) ↔ target.col(i) with
/// normals.col(i). \throws InvalidInput when the three counts differ
Result estimatePointToPlane(const Points& source, const Points& target, const Points& normals,
                            const Params& params = Params::icp());

}  // namespace kdereg

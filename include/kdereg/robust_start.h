// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file robust_start.h
/// \brief The two steps the accuracy study (docs/ACCURACY.md) added around the paper's iteration:
/// a high-breakdown start by density consensus, and a final least-squares refit on the pairs an
/// explicit, stated rule accepts.
///
/// Both exist because the density iteration started from least squares inherits least squares'
/// breakdown point: with many outliers (≥ ~50% uniform, or a clustered group) the first residuals
/// are dominated by the outliers and the density follows them. And density weights are not the
/// Gaussian likelihood, so on clean data they lose efficiency against least squares.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "kdereg/rigid_fit.h"

namespace kdereg {

/// \brief sqrt of the 99.9% quantile of χ²₃ (16.2662), in units of the residual standard deviation.
inline constexpr double kChi3Quantile999Root = 4.033139;
/// \brief The default acceptance radius (AcceptanceParams::threshold): 6, where χ²₃ leaves 7.5e-8.
inline constexpr double kDefaultAcceptanceRadius = 6.0;

/// \brief Options of consensusStart().
struct ConsensusParams {
  /// Run the density-consensus start before the density rounds. The accuracy study chose `true`
  /// for the default (it is what lets the estimator survive 50–90% outliers); Params::paper()
  /// turns it off.
  bool enabled = true;
  /// Upper bound on the minimal samples drawn; 90% outliers need ~6900 at 99.9% confidence.
  int max_samples = 10000;
  /// Lower bound on the samples drawn, however good the first ones look. The stopping rule counts
  /// the pairs a refined hypothesis accepts, and from a wrong hypothesis in uniformly spread
  /// outliers that set can grow to all pairs and stop the sampling early; at ≥ 80% outliers set
  /// min_samples = max_samples (Params::highBreakdown()).
  int min_samples = 50;
  /// Stop once a sample of three accepted pairs has been drawn with this probability
  /// (RANSAC's rule N = log(1 − p) / log(1 − (m/n)³), m = accepted pairs of the best hypothesis).
  double confidence = 0.999;
  /// Seed of the sample generator; the result is a deterministic function of the input and seed,
  /// the same with any standard library (the generator, xoshiro256**, and its mapping to pair
  /// indices are written out in the library rather than taken from <random>).
  std::uint32_t seed = 0x6b646572u;
};

/// \brief Options of refitAccepted().
struct AcceptanceParams {
  /// Replace the last density-weighted fit by least squares on the accepted pairs. The study chose
  /// `true` for the default (it restores least squares' efficiency); off in Params::paper().
  bool enabled = true;
  /// A pair is accepted iff its residual's squared Mahalanobis distance under the accepted
  /// pairs' residual covariance is at most threshold² (default kDefaultAcceptanceRadius = 6: an
  /// inlier with Gaussian noise is rejected with probability 7.5e-8; gross errors of ≥ 10σ are
  /// still rejected). With the adaptive final loss the rule only has to remove gross errors; the
  /// loss handles heavy tails, which a radius of 4.594 (√ of χ²₃'s 99.99% point) cuts away as
  /// outliers. Chosen by the accuracy study (docs/ACCURACY.md): 135 of 144 checks against 132
  /// with 4.594 (Student-t3, n = 150: rotation 1.08× the best competitor against 1.15×); 5.5 also
  /// gives 135, with a larger mean ratio to the best competitor (1.0077 against 1.0066,
  /// geometric). Without the adaptive loss 4.59 beats 4.03 (111 against 102 of 120 checks).
  double threshold = kDefaultAcceptanceRadius;
  /// Accept/refit rounds at most; the rounds stop as soon as the accepted set repeats, up to
  /// `settled_fraction`.
  int max_rounds = 10;
  /// A round whose decisions differ from the previous round's in at most ⌊settled_fraction ·
  /// accepted⌋ pairs ends the rounds (below 10⁴ accepted pairs: only an exact repeat). At 10⁶ pairs
  /// the set keeps changing by a few pairs on the rule's boundary for several rounds, each moving
  /// the fit by about 10⁻³ of the noise scale: measured 274, 40, 2, 0 changes after the first
  /// round (10% gross errors, Params::icp()), i.e. two passes over the pairs saved. Must be in
  /// [0, 1).
  double settled_fraction = 1e-4;
  /// Small-sample correction k of Σ (0 = off): Σ is scaled by m/(m − 2) for the 6 fitted
  /// parameters and shrunk towards (tr Σ / 3) I with weight min(1, k/m), m the accepted pairs. A
  /// 3×3 covariance from few pairs underestimates its smallest axis (about 0.38× at m = 20), so
  /// the rule would reject inliers along it. Default 12, chosen by the accuracy study (n = 20, 30%
  /// gross errors: 0.99× the best competitor's rotation error, 1.22× without it). Must be ≥ 0.
  double shrinkage_pairs = 12.0;
  /// Adaptive final loss: once the accepted set is fixed, fit it by the loss whose estimated
  /// asymptotic variance is smallest among least squares, Huber's with k = 1.345, 2 and 3, and
  /// Tukey's biweight with c = 4.685, all on the whitened residual norm u_i = ‖L⁻¹ e_i‖ / ŝ
  /// (Σ = L Lᵀ the rule's covariance, ŝ = median u / 1.538, the median of χ₃):
  ///   V(ψ) = (E ψ(u)² / 3) / (E (2 ψ(u)/u + ψ′(u)) / 3)²,
  /// estimated from the accepted pairs' residuals (asymptotically, Gaussian noise: 1 for least
  /// squares, 1.03 for Huber k = 2, 1.1 for Tukey; Student-t₃ noise: 3.0 against 1.7–1.8). The
  /// chosen loss is fitted by reweighting, the accepted set and Σ unchanged: the outlier decision
  /// is not affected. Chosen by the accuracy study (docs/ACCURACY.md); off in Params::icp() and in
  /// the consensus start's refinement.
  bool adaptive_loss = true;
};

/// \brief What consensusStart() found.
struct ConsensusResult {
  /// Best hypothesis after its local refinement (least squares on the pairs it accepts).
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  /// Density score of the best raw hypothesis, max_{k≥6} (k − 3) / r₍ₖ₎³ (units 1/length³).
  double score = 0.0;
  /// Pairs the refined hypothesis accepts.
  std::size_t accepted = 0;
  /// Which pairs it accepts, and their residual covariance (the rule of refitAccepted()); the
  /// estimator takes the density bandwidth of its rounds from this scale, which, unlike the median
  /// of all residuals, survives more than 50% outliers.
  std::vector<bool> accepted_pairs;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  /// Minimal samples drawn (degenerate ones included).
  int samples = 0;
};

/// \brief High-breakdown start by density consensus (an LO-RANSAC whose score needs no
/// threshold): draws minimal samples of 3 pairs, fits each exactly with fitRigid(), and scores
/// the hypothesis by a k-nearest-neighbour estimate of the density of its residual vectors at
/// the origin,
///   score = max_{k ≥ 6} (k − 3) / max(r₍ₖ₎, floor)³,
/// r₍ₖ₎ the k-th smallest residual norm (the 3 fitted pairs are not counted; k ≥ 6 asks for 3
/// supporting pairs, so one outlier near the origin by chance cannot win; a pair given more than
/// once, with the same coordinates and prior, is one pair to the sampling and the score, and its
/// copies take its decision in `accepted_pairs`). Under the right
/// transform the inliers crowd the origin with density ∝ m/σ³; under a wrong one the residuals
/// spread over the workspace with density ∝ n/L³, so the margin grows as (L/σ)³ and no noise
/// scale has to be given. Each new best hypothesis is refined by refitAccepted()'s rule (radius
/// kChi3Quantile999Root, no small-sample correction: a wider rule lets a wrong hypothesis' set
/// grow over uniform outliers) from the
/// radius 2 r₍ₖ*₎, which also gives the accepted count m for the stopping rule.
///
/// \param[in] source, target 3×n pairs, n ≥ 6, finite
/// \param[in] prior          n non-negative weights used in the refinement fits (empty: none)
/// \param[in] params         sampling options
/// \param[in] scale_floor    lower bound on residual norms (> 0; the estimator passes 1e-9 × the
///                           target spread), so noise-free data scores finitely
/// \param[in] degeneracy_ratio collinearity threshold of the fits
/// \throws InvalidInput    bad sizes or options
/// \throws DegenerateInput no minimal sample spans a plane
ConsensusResult consensusStart(const Points& source, const Points& target,
                               const Eigen::VectorXd& prior, const ConsensusParams& params,
                               double scale_floor,
                               double degeneracy_ratio = kDefaultDegeneracyRatio);

/// \brief Loss of the final fit on the accepted pairs (AcceptanceParams::adaptive_loss).
enum class FinalLoss { LeastSquares, Huber, Tukey };
/// \brief "least_squares", "huber" or "tukey".
const char* toString(FinalLoss loss);

/// \brief What refitAccepted() found.
struct AcceptanceResult {
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  /// 1 for accepted pairs, 0 for rejected ones.
  std::vector<bool> accepted;
  std::size_t accepted_count = 0;
  /// Residual covariance Σ of the accepted pairs (corrected for the truncation at the threshold)
  /// that defines the rule e_iᵀ Σ⁻¹ e_i ≤ threshold².
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  int rounds = 0;
  /// True when the accepted set repeated (a fixed point of the rule, up to
  /// AcceptanceParams::settled_fraction) within max_rounds.
  bool converged = false;
  /// Loss of the final fit (AcceptanceParams::adaptive_loss) and its tuning constant (Huber's k or
  /// Tukey's c; 0 for least squares).
  FinalLoss loss = FinalLoss::LeastSquares;
  double loss_k = 0.0;
  /// Weights of the final fit per pair, prior included: 0 for rejected pairs, the loss' weight
  /// ψ(u_i)/u_i times the prior for accepted ones (the prior alone under least squares).
  Eigen::VectorXd weights;
};

/// \brief Final step: least squares on the accepted pairs, with the stated rule
///   accept i  ⇔  e_iᵀ Σ⁻¹ e_i ≤ threshold²,  e_i = T s_i − d_i,
///   Σ = Σ_{accepted} e eᵀ / (Σ_{accepted} 1 · κ) + floor² I,
/// κ = P(χ²₅ ≤ c²) / P(χ²₃ ≤ c²) the variance lost by truncating a Gaussian at c = threshold.
/// Round 0 takes Σ from `start_covariance` if given, else from the pairs whose `weights` (the
/// density weights of the last round) are at least exp(−c²/2) of the largest (a Gaussian-weight
/// version of the same test), unweighted; either way with the small-sample correction of
/// AcceptanceParams::shrinkage_pairs for the number of pairs it came from, as every later round's
/// Σ (accuracy study: n = 20, 50% gross errors, test error 1.08× the best competitor, 1.13×
/// when round 0's Σ is not corrected); each round then accepts by the rule, refits by least
/// squares on the accepted pairs (times `prior`) and re-estimates Σ, until the accepted set
/// repeats. Mahalanobis
/// distances make the rule follow anisotropic noise (camera depth) and keep it equivariant under
/// rotations of either frame. This is the estimator's own acceptance stage (estimate() runs the
/// same code after its density rounds); pairs with a non-finite coordinate are skipped (never
/// accepted, weight 0).
///
/// \param[in] source, target 3×n pairs
/// \param[in] start          transform whose residuals start the rule
/// \param[in] weights        n non-negative weights selecting the pairs of Σ in round 0
/// \param[in] prior          n non-negative weights multiplied into the fits (empty: none)
/// \param[in] params         threshold and rounds
/// \param[in] scale_floor    regularisation of Σ (length; > 0)
/// \param[in] degeneracy_ratio collinearity threshold of the fits
/// \param[in] start_covariance Σ of round 0 instead of the one from `weights` when it is finite
///                             with a positive trace (the estimator passes the consensus start's
///                             inlier covariance: density weights also favour a clustered group
///                             of outliers, which would then widen Σ until it is accepted)
/// \param[in] start_covariance_pairs pairs `start_covariance` was estimated from (its small-sample
///                             correction; ≤ 2: used as given)
/// \return the refit; if fewer than 3 pairs are ever accepted or the accepted set is degenerate,
///         `start` with every pair accepted by the rule at that point (converged = false)
/// \throws InvalidInput bad sizes or options
AcceptanceResult refitAccepted(const Points& source, const Points& target,
                               const Eigen::Isometry3d& start, const Eigen::VectorXd& weights,
                               const Eigen::VectorXd& prior, const AcceptanceParams& params,
                               double scale_floor,
                               double degeneracy_ratio = kDefaultDegeneracyRatio,
                               const Eigen::Matrix3d& start_covariance = Eigen::Matrix3d::Zero(),
                               std::size_t start_covariance_pairs = 0);

}  // namespace kdereg

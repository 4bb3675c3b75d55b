// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file estimator.h
/// \brief The iterated density-weighted rigid estimator (paper Fig. 2).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <string>
#include <vector>

#include "kdereg/density.h"
#include "kdereg/pair_view.h"
#include "kdereg/rigid_fit.h"
#include "kdereg/robust_start.h"

namespace kdereg {

/// \brief Options of estimate(); every field has a default that works for hand-eye pairs.
struct Params {
  /// Reweighting rounds after the initial least-squares fit; 3 as in the paper, 0 = plain
  /// least squares.
  int max_iterations = 3;
  /// Stop before max_iterations once a round changes the transform by less than `tolerance`.
  bool early_stop = true;
  /// Convergence test of one round: rotation change < tolerance (rad) and translation change
  /// < tolerance × the RMS spread of the target points about their centroid.
  double tolerance = 1e-9;
  /// Kernel density options (bandwidth rule, leave-one-out).
  DensityParams density;
  /// With fewer usable pairs than this the density is meaningless and the estimate is plain least
  /// squares (sample-consensus pipelines call estimators on 3 samples). Must be ≥ 3.
  int min_pairs_for_density = 6;
  /// Collinearity threshold passed to fitRigid().
  double degeneracy_ratio = kDefaultDegeneracyRatio;
  /// High-breakdown start replacing the initial least-squares fit (robust_start.h); on by default,
  /// chosen by the accuracy study (docs/ACCURACY.md).
  ConsensusParams consensus;
  /// Final least-squares refit on the pairs accepted by a stated rule (robust_start.h); on by
  /// default, chosen by the accuracy study.
  AcceptanceParams acceptance;
  /// Weight capping c (0 = off, the default): w_i = min(1, f_i / (c · median_j f_j)) instead of
  /// f_i / max_j f_j. Every residual whose density is at least c times the median keeps full weight,
  /// so the weights only reject residuals far from the bulk instead of favouring the densest
  /// subset. Off by default: in the ICP convergence study (docs/ICP.md) c = 0.2 was no better
  /// overall than uncapped weights (better on the cturtle scene, worse on bun0 → bun4). Must be ≥ 0.
  double weight_cap = 0.0;
  /// With the acceptance refit and at least 2048 usable pairs, the density rounds run on a
  /// deterministic stratified sample of 1024–2047 of them (the consensus start's sample); the
  /// acceptance rule, its refits and the final loss then run over all pairs, so the estimate keeps
  /// least squares' efficiency on the accepted set at a fixed cost for the rounds. false: every
  /// round is a pass over all pairs. Without the acceptance refit (Params::paper()) the rounds'
  /// weights are the result, and the rounds always see all pairs. Measured in docs/BENCHMARKS.md
  /// ("Sampled density rounds").
  bool sampled_rounds = true;

  /// \brief The seed paper's exact variant: least-squares start, self-inclusive density (eq. 20),
  /// one isotropic bandwidth, exactly 3 rounds with no early stop, no consensus, no refit.
  static Params paper();
  /// \brief Plain least squares (max_iterations = 0).
  static Params leastSquares();
  /// \brief Preset for the estimator inside ICP (the PCL plugin's default, used by kdereg_icp):
  /// least-squares start (no consensus start: ICP supplies its own initial guess and calls the
  /// estimator once per iteration on thousands of correspondences), 3 leave-one-out density rounds
  /// with twice the rule's bandwidth (DensityParams::bandwidth_scale = 2), then the acceptance refit
  /// with radius 3.5 (χ²₃'s 99.9% point is 4.03). Chosen by the ICP convergence study
  /// (docs/ICP.md; its cells and targets per preset in docs/icp_basin_tables.md).
  /// Nearest-neighbour residuals early in ICP are structured by the misalignment: the wider kernel
  /// keeps the weights from locking onto the densest subset, the tighter radius keeps the refit
  /// from pulling partial-overlap fits back to least squares. PCL's ICP-with-rejectors cases
  /// (tests/pcl/test_pcl_icp.cpp) need the refit: density rounds alone fail 5 of 10.
  static Params icp();
  /// \brief The defaults with the consensus start always drawing its maximum of 10000 samples
  /// (no early stop): for 80–90% outliers (docs/ACCURACY.md); ~10000 × n residuals per estimate.
  static Params highBreakdown();
  /// \brief The preset called `name`: "default" (Params{}), "paper", "least-squares", "icp" or
  /// "high-breakdown" (the names the tools' --preset and the Python module take).
  /// \throws InvalidInput naming the accepted names
  static Params preset(const std::string& name);
};

/// \brief Why the iteration ended.
enum class Termination {
  LeastSquares,          ///< max_iterations == 0: the least-squares fit was returned
  TooFewPairs,           ///< fewer usable pairs than min_pairs_for_density: least squares
  Converged,             ///< a round changed the transform by less than the tolerance
  MaxIterations,         ///< max_iterations rounds were done
  DegenerateWeights,     ///< the weights of a round left a degenerate set; the previous
                         ///< round's transform was kept
};

/// \brief Human-readable name of a Termination value.
const char* toString(Termination t);

/// \brief Everything estimate() found. Per-pair vectors are in input order, skipped pairs included.
struct Result {
  /// Maps source points into the target frame: d ≈ T_target_source · s.
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  /// Weight of each pair in the final fit, normalised so the largest is 1: the density up to a
  /// constant; after the acceptance refit 0 for rejected pairs and 1 (least squares) or the final
  /// loss' weight (AcceptanceParams::adaptive_loss) for accepted ones, times the prior — Tukey's
  /// biweight gives 0 to an accepted pair beyond its constant (whitened norm > 4.685 ŝ): accepted
  /// means "not a gross error by the stated rule", the weight is its influence on the fit; 1 for
  /// all pairs after plain least squares; 0 for skipped non-finite pairs.
  Eigen::VectorXd weights;
  /// ‖T_target_source · s_i − d_i‖ with the final transform; NaN for skipped pairs.
  Eigen::VectorXd residuals;
  /// Bandwidth (h_x, h_y, h_z) used in each round, in order.
  std::vector<Eigen::Vector3d> bandwidths;
  /// Reweighting rounds done (0 for least squares).
  int iterations = 0;
  /// True when the result is a fixed point: least squares, or a round below the tolerance.
  bool converged = false;
  Termination termination = Termination::LeastSquares;
  /// sqrt(mean r_i²) over the used pairs.
  double rms = 0.0;
  /// sqrt(Σ w_i r_i² / Σ w_i) over the used pairs.
  double weighted_rms = 0.0;
  /// Pairs dropped because a coordinate was NaN or infinite.
  std::size_t skipped_nonfinite = 0;
  /// Pairs that took part (input pairs minus skipped).
  std::size_t used_pairs = 0;
  /// Outlier decision of Params::acceptance, per input pair (false for skipped pairs); empty when
  /// the refit did not run. The rule: accepted iff e_iᵀ Σ⁻¹ e_i ≤ threshold², Σ below. The
  /// estimator keeps its decisions as one byte per pair (the parallel passes write whole bytes)
  /// and fills this bit vector from them serially at the end (about 1 ms at 10⁶ pairs).
  std::vector<bool> accepted;
  /// Pairs accepted (0 when the refit did not run).
  std::size_t accepted_count = 0;
  /// Residual covariance Σ of the accepted pairs used by the rule (zero when it did not run).
  Eigen::Matrix3d residual_covariance = Eigen::Matrix3d::Zero();
  /// Loss of the final fit on the accepted pairs (AcceptanceParams::adaptive_loss) and its
  /// constant (Huber's k or Tukey's c on the whitened residual norm; 0 for least squares).
  FinalLoss final_loss = FinalLoss::LeastSquares;
  double final_loss_k = 0.0;
  /// Minimal samples drawn by the consensus start (0 when it did not run).
  int consensus_samples = 0;
};

/// \brief Robust rigid transform from point pairs (source_i ↔ target_i) by iterated kernel-density
/// weighting (Zhang, Qu, Xu, Zou 2017, Fig. 2):
///   T⁰ = least squares; for k = 1..max_iterations: e_i = Tᵏ⁻¹ s_i − d_i, h = bandwidth(e),
///   w_i = f_h(e_i) · prior_i, Tᵏ = weighted least squares with w.
/// Pairs with a non-finite coordinate are skipped and counted in Result::skipped_nonfinite.
///
/// \param[in] source 3×N source points
/// \param[in] target 3×N target points
/// \param[in] params options
/// \param[in] prior  optional N non-negative weights multiplied into every round (empty: none)
/// \throws InvalidInput    mismatched sizes, fewer than 3 finite pairs, invalid params or priors
/// \throws DegenerateInput coincident/collinear points, all weights zero
Result estimate(const Points& source, const Points& target, const Params& params = Params{},
                const Eigen::VectorXd& prior = Eigen::VectorXd());

/// \brief estimate() on pairs read in place (pair_view.h): float or double coordinates at any
/// stride, optionally through index lists, with optional priors. The same estimator; the
/// 3×N overload above is this function on PairView::of(source, target, prior).
///
/// Every setting runs one driver (src/pipeline.cpp; docs/ARCHITECTURE.md, "Data flow of one
/// estimate"): the least squares, the density rounds from 2000 usable pairs on
/// (kBinnedDensityMinResiduals) and the acceptance refit with its final loss are passes over the
/// pairs that recompute the residuals instead of storing them, about 17 bytes of memory per pair
/// (the per-pair outputs of Result and one state byte) plus the density grid. The density there is
/// evaluated on the one density grid (src/density_grid.h) with trilinear interpolation, and
/// residuals outside the grid keep only their own kernel (0 with leave-one-out; "Large-n passes"). The consensus start and the adaptive loss' choice work on a copy of the
/// usable pairs: all of them below 2048, else a deterministic stratified sample of 1024–2047; with
/// the acceptance refit the density rounds run on that sample too (Params::sampled_rounds), the
/// acceptance over all pairs; the density rounds take a copy of all usable pairs below 2000 of
/// them, with DensityEvaluator::Exact and with weight capping.
/// \throws InvalidInput as above, and for a view without coordinates, strides below 3, or an
///         index outside its cloud (PairView::source_points / target_points)
/// \throws DegenerateInput as above
Result estimate(const PairView& pairs, const Params& params = Params{});

/// \brief estimate(pairs, params) into `result`, reusing its per-pair vectors' storage when their
/// sizes match and the density rounds run as passes over the grid (2000 usable pairs or more,
/// the binned evaluator, no weight capping): a registration that calls the estimator once per
/// iteration then writes into the same memory instead of fresh pages; the rounds on copied pairs
/// may return new vectors. Every field of `result` is overwritten; on an exception
/// its contents are unspecified.
void estimate(const PairView& pairs, const Params& params, Result& result);

}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The parameter check of Params (every caller's: the estimator, the hand-eye solvers) and the
// pieces of the estimator's stages its driver (pipeline.h) and the refits outside it share.
// Private to src/.
#include <Eigen/Core>

#include "kdereg/estimator.h"

namespace kdereg::detail {

// The stratified sample of the driver's stages (the consensus start, the sampled density rounds,
// the adaptive loss' statistics; both residual models): all usable pairs below 2 · kSampleHalf,
// else kSampleHalf to 2 · kSampleHalf − 1 of them (one per window). The consensus start's and the
// rounds' fixed costs grow with this size; the loss' scale from 1024 pairs is within about 3%.
// Chosen by measurement (docs/sample_size_tables.md): with 1024 the final estimates
// fail as often as with 4096 (539 against 544 of 1920 hard cases), with 512 more often (563: the
// density rounds from least squares lose the mode at 50 % outliers).
// KDEREG_SAMPLE_HALF overrides it at build time for that study only (bench/speed/sample_size.sh).
#ifndef KDEREG_SAMPLE_HALF
#define KDEREG_SAMPLE_HALF 1024
#endif
inline constexpr Eigen::Index kSampleHalf = KDEREG_SAMPLE_HALF;

// InvalidInput for out-of-range Params fields, the message starting with `where` (the estimator's
// "kdereg", the hand-eye solvers' names); the one check of Params for every caller.
void validateParams(const Params& p, const char* where = "kdereg");
// InvalidInput for out-of-range AcceptanceParams fields (part of validateParams(); refitAccepted()
// checks its own options with it).
void checkAcceptance(const AcceptanceParams& a, const char* where);

// InvalidInput for a view whose fields would read outside the memory they describe
// (pair_view.h); the indices themselves are checked by the pass that reads them.
void validateView(const PairView& v);

// The estimator's acceptance stage alone on a view (refitAccepted() and the consensus start's
// refinement run it; pipeline.cpp): the rule and its refits from `start` with Σ⁰ = cov0 + floor² I,
// then the adaptive loss if ap.adaptive_loss; the weights are the prior (or the loss' weights) on
// the accepted pairs, not normalised. InvalidInput messages start with `where`.
AcceptanceResult acceptOnView(const PairView& pairs, const Eigen::Isometry3d& start,
                              const Eigen::Matrix3d& cov0, const AcceptanceParams& ap,
                              double scale_floor, double degeneracy_ratio, const char* where);

// Whether density rounds run on m usable pairs (max_iterations > 0 and m ≥ min_pairs_for_density),
// and the termination an estimate reports before any round (LeastSquares, TooFewPairs or
// MaxIterations) into `termination`; the driver starts from it.
inline bool roundsRun(const Params& p, Eigen::Index m, Termination& termination) {
  const bool rounds = p.max_iterations > 0 && m >= p.min_pairs_for_density;
  termination = p.max_iterations == 0
                    ? Termination::LeastSquares
                    : (rounds ? Termination::MaxIterations : Termination::TooFewPairs);
  return rounds;
}

// Whether a reweighting round that moved the transform from `t` to `next` is below the tolerance
// (rotation < tolerance rad, translation ≤ tolerance × the target spread).
bool roundIsSmall(const Eigen::Isometry3d& next, const Eigen::Isometry3d& t, const Params& p,
                  double target_spread);
// Every field of `result` reset for an estimate of n pairs (the driver sets
// each one); the per-pair vectors keep their storage when their size matches.
void resetResult(Result& result, Eigen::Index n);
// DegenerateInput: every density weight of a round is zero.
[[noreturn]] void throwAllWeightsZero(int round, const Eigen::Vector3d& h);

}  // namespace kdereg::detail

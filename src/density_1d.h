// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The kernel density of scalar residuals at each of them (the point-to-plane estimator's rounds):
// exact over the sorted residuals with the kernel cut at kDensity1dCut bandwidths, or binned on a
// fine grid. Private to src/.
#include <Eigen/Core>
#include <vector>

namespace kdereg::detail {

// Bandwidths beyond which the 1-D kernel is cut: exp(−6²/2) = 1.5·10⁻⁸ of its peak.
inline constexpr double kDensity1dCut = 6.0;
// Grid nodes per bandwidth of the binned evaluator: linear binning and interpolation at spacing
// Δ = h / 16 change a density by about (Δ / h)² / 4 = 10⁻³ of itself, well inside the bandwidth
// rule's own uncertainty (tests/core/test_point_to_plane.cpp measures the weights against the
// exact ones).
inline constexpr double kDensity1dNodesPerBandwidth = 16.0;

// Residuals from which DensityEvaluator::Auto bins: the exact sum costs O(n · the residuals within
// kDensity1dCut · h), which is most of them at Scott's bandwidth (1500 residuals: 1.7 · 10⁶ kernel
// terms per round, 10 ms an estimate), the binned one O(n + nodes). Below it (the ICP study's
// 500-point clouds, hand-sized sets) the exact sum is cheap.
inline constexpr Eigen::Index kDensity1dBinnedMin = 512;

// f_i = Σ_j K((r_i − r_j) / h) over j (j ≠ i with leave_one_out), K(u) = exp(−u²/2), unnormalised
// (the estimator normalises the weights by their largest), for the n residuals r (out: n values).
// Exact: the sum over the residuals within kDensity1dCut · h of r_i, found by sorting. Binned:
// linear binning on a grid of spacing h / kDensity1dNodesPerBandwidth over [lo, hi] (the caller's
// box: residuals outside it are not binned and get 0, the self term without leave-one-out),
// convolution with the kernel cut at kDensity1dCut · h, linear interpolation minus the residual's
// own binned kernel. Serial, in input order: the values do not depend on the thread count.
void density1dExact(const double* r, Eigen::Index n, double h, bool leave_one_out, double* out);
void density1dBinned(const double* r, Eigen::Index n, double h, bool leave_one_out, double lo,
                     double hi, double* out);

}  // namespace kdereg::detail

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The kernels of the passes over a PairView (passes.h), on chunks of kChunk pairs loaded into
// arrays: residuals, the fit's and the scatter's moments, the acceptance rule, the density grid's
// cells, masses and interpolation, residual norms. Each is a loop over the arrays that vectorises
// (moment sums in vector lanes; their order is fixed by the chunk, so the thread count changes no
// value, while machines with other vector widths differ in the last bits); pass_kernels.cpp
// compiles each for SSE2, AVX2 and AVX-512. Private to src/.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>

#include "rigid_moments.h"

namespace kdereg::detail {

using Index = std::ptrdiff_t;

// Pairs per chunk.
inline constexpr int kChunk = 256;
// State bits of a pair: usable (finite, index in range, valid prior: in every fit), accepted by
// the rule, sampled (usable with a positive prior: the pairs the bandwidth and the grid's box are
// taken from).
inline constexpr std::uint8_t kUsable = 1;
inline constexpr std::uint8_t kAccepted = 2;
inline constexpr std::uint8_t kSampled = 4;

// Pairs [k0, k0 + len) of a block relative to the reference pair (p, q), their residuals (e), the
// weight of each in the sums (w; 0: not summed) and the selected set of the scatter (sel).
struct Chunk {
  alignas(64) double p[3][kChunk];
  alignas(64) double q[3][kChunk];
  alignas(64) double e[3][kChunk];
  alignas(64) double w[kChunk];    // weight of each pair in the sums (0: not summed)
  alignas(64) double sel[kChunk];  // 1 for the pairs of the selected set's scatter
  int len = 0;
};

// Grid cells of a chunk's residuals: the node index of the cell's lower corner and the fractional
// position per axis; cell = −1 for residuals outside the grid and for pairs with w = 0. Indices
// fit in 32 bits (the grid's node budget).
struct Cells {
  alignas(64) std::int32_t cell[kChunk];
  alignas(64) double f[3][kChunk];
};

// The fixed-point linear-binning masses (in units of 1 / unit) of a chunk's residuals at the 8
// corners of their cells (corner j = dx + 2 dy + 4 dz).
struct Masses {
  alignas(64) std::int64_t q[8][kChunk];
};

// Weighted moments of the fit about the reference pair (summed by chunkFit()).
struct Fit {
  double v[28] = {};  // Σw, Σwp (3), Σwq (3), Σwppᵀ (6, upper), Σwqqᵀ (6), Σwpqᵀ (9)
  void add(const Fit& o) {
    for (int k = 0; k < 28; ++k) v[k] += o.v[k];
  }
  detail::PairMoments moments() const {
    detail::PairMoments m;
    m.sw = v[0];
    m.sp << v[1], v[2], v[3];
    m.sq << v[4], v[5], v[6];
    m.spp << v[7], v[8], v[9], v[8], v[10], v[11], v[9], v[11], v[12];
    m.sqq << v[13], v[14], v[15], v[14], v[16], v[17], v[15], v[17], v[18];
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) m.spq(a, b) = v[19 + 3 * a + b];
    }
    return m;
  }
};

// Unweighted moments of a selected set that give its residual scatter under any other transform:
// with e_i the residual under the pass' transform (R, t) and p_i = s_i − p0, the residual under
// (R', t') is e_i + D p_i + c, D = R' − R, c = D p0 + t' − t, so
//   Σ e' e'ᵀ = See + (Sep Dᵀ + se cᵀ) + (…)ᵀ + D Spp Dᵀ + D sp cᵀ + c spᵀ Dᵀ + N c cᵀ.
// Every term is formed from residuals and from the (small) change D, so no large sums cancel.
// Summed by chunkScatter().
struct Scatter {
  double v[28] = {};  // N, Σe (3), Σeeᵀ (6, upper), Σepᵀ (9), Σp (3), Σppᵀ (6, upper)
  void add(const Scatter& o) {
    for (int k = 0; k < 28; ++k) v[k] += o.v[k];
  }
  std::size_t count() const { return static_cast<std::size_t>(v[0]); }
  // Σ e' e'ᵀ of the set under `next`, its residuals e having been taken under `now`.
  Eigen::Matrix3d under(const Eigen::Isometry3d& now, const Eigen::Isometry3d& next,
                        const Eigen::Vector3d& p0) const {
    const Eigen::Matrix3d d = next.linear() - now.linear();
    const Eigen::Vector3d c = d * p0 + next.translation() - now.translation();
    Eigen::Matrix3d see, sep, spp;
    see << v[4], v[5], v[6], v[5], v[7], v[8], v[6], v[8], v[9];
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) sep(a, b) = v[10 + 3 * a + b];
    }
    spp << v[22], v[23], v[24], v[23], v[25], v[26], v[24], v[26], v[27];
    const Eigen::Vector3d se(v[1], v[2], v[3]);
    const Eigen::Vector3d sp(v[19], v[20], v[21]);
    const Eigen::Matrix3d cross = sep * d.transpose() + se * c.transpose();
    const Eigen::Matrix3d mixed = d * sp * c.transpose();
    return see + cross + cross.transpose() + d * spp * d.transpose() + mixed +
           mixed.transpose() + v[0] * c * c.transpose();
  }
};

// e = R p + c0 − q, c0 = R p0 + t − q0: the residual from coordinates relative to (p0, q0).
void chunkResiduals(Chunk& c, const double* rot, const double* off);
// Fit moments Σ w (1, p, q, ppᵀ, qqᵀ, pqᵀ) of a chunk added to v (Fit::v's layout).
void chunkFit(const Chunk& c, double* v);
// Scatter moments Σ sel (1, e, eeᵀ, epᵀ, p, ppᵀ) of a chunk added to v (Scatter::v's layout).
void chunkScatter(const Chunk& c, double* v);
// The acceptance rule on a chunk: now = (eᵀ Σ⁻¹ e ≤ c2) for usable pairs (inv: the upper triangle
// of Σ⁻¹ by rows), w = now · prior, sel = now, the residual norms (NaN for pairs that are not
// usable), and into sums[0..4] the changed decisions against `was`, the accepted count, Σ r²
// (usable), Σ w and Σ w r².
void chunkRule(Chunk& c, const double* inv, double c2, const double* usable, const double* prior,
               const double* was, double* now, double* norms, double* sums);
// The grid cells of a chunk's residuals on the grid with origin lo, nodes per unit inv and top
// node coordinates top, n0 nodes per row and n01 per plane.
void chunkCells(const Chunk& c, const double* lo, const double* inv, const double* top,
                std::int32_t n0, std::int32_t n01, Cells& out);
// Trilinear interpolation of the grid at a chunk's residuals minus their own binned kernel (the
// self term that linear binning then interpolation put in: per axis g0 ((1 − f)² + f²) +
// 2 f (1 − f) g1), plus `self_add`; `self_add` alone for residuals outside the grid. Times the
// prior: w = f · prior.
void chunkDensity(Chunk& c, const Cells& cells, const double* __restrict grid, std::int32_t n0,
                  std::int32_t n01, const double* g0, const double* g1, double self_add,
                  const double* prior);
// Pairs at fixed strides (no index lists) relative to the reference pair ref = (p0, q0): all
// coordinates are loaded, then those of pairs that are not usable (state st) are replaced by 0,
// and w = 1 marks the usable ones. One function per common stride (PCL's 4- and 8-float points,
// Eigen's 3×N doubles), so the compiler sees a constant stride.
void loadFloat4(const float* __restrict a0, const float* __restrict b0,
                const std::uint8_t* __restrict st, int len, const double* ref, Chunk& c);
void loadFloat8(const float* __restrict a0, const float* __restrict b0,
                const std::uint8_t* __restrict st, int len, const double* ref, Chunk& c);
void loadDouble3(const double* __restrict a0, const double* __restrict b0,
                 const std::uint8_t* __restrict st, int len, const double* ref, Chunk& c);
// How many coordinates of a chunk are not finite.
double nonFinite(const Chunk& c);
// The linear-binning masses of a chunk's cells in units of 1 / unit.
void chunkMasses(const Cells& cells, int len, double unit, Masses& m);
// Residual norms of a chunk (NaN for pairs that are not usable, w = 0), and into sums Σ r², Σ w r²,
// Σ w over the usable pairs with w = weights.
void chunkNorms(const Chunk& c, const double* __restrict weights, double* __restrict norms,
                double* sums);
// The adaptive final loss' weights of a chunk: w = base · ψ(u)/u with u = ‖L⁻¹ e‖ / scale (l_inv:
// L⁻¹ by rows, Σ = L Lᵀ), ψ Huber's with constant k or (tukey) Tukey's biweight with constant k.
void chunkLossWeights(Chunk& c, const double* l_inv, double scale, bool tukey, double k,
                      const double* base);
// State bytes of a chunk as doubles (usable, accepted), and accepted flags back into them.
void stateFlags(const std::uint8_t* __restrict st, int len, double* __restrict usable,
                double* __restrict was);
void storeAccepted(const double* __restrict now, int len, std::uint8_t* __restrict st);

}  // namespace kdereg::detail

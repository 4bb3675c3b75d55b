// SPDX-License-Identifier: BSD-3-Clause
// The chunk kernels of the passes over a PairView (pass_kernels.h): loops over arrays of kChunk
// pairs that vectorise, each compiled for SSE2, AVX2 and AVX-512 (target_clones.h).
#include "pass_kernels.h"

#include <cmath>
#include <cstdint>
#include <limits>

#include "target_clones.h"

namespace kdereg::detail {

// e = R p + c0 − q, c0 = R p0 + t − q0: the residual from coordinates relative to (p0, q0).
KDEREG_TARGET_CLONES
void chunkResiduals(Chunk& c, const double* rot, const double* off) {
  // Locals, so that the stores into c cannot alias the transform's entries.
  const double r0 = rot[0], r1 = rot[1], r2 = rot[2], r3 = rot[3], r4 = rot[4], r5 = rot[5],
               r6 = rot[6], r7 = rot[7], r8 = rot[8], o0 = off[0], o1 = off[1], o2 = off[2];
  const int len = c.len;
#pragma omp simd
  for (int i = 0; i < len; ++i) {
    const double a = c.p[0][i], b = c.p[1][i], d = c.p[2][i];
    c.e[0][i] = r0 * a + r1 * b + r2 * d + o0 - c.q[0][i];
    c.e[1][i] = r3 * a + r4 * b + r5 * d + o1 - c.q[1][i];
    c.e[2][i] = r6 * a + r7 * b + r8 * d + o2 - c.q[2][i];
  }
}

// Fit moments Σ w (1, p, q, ppᵀ, qqᵀ, pqᵀ) of a chunk added to v (Fit::v's layout).
KDEREG_TARGET_CLONES
void chunkFit(const Chunk& c, double* v) {
  const int len = c.len;
  double a0 = 0, a1 = 0, a2 = 0, a3 = 0, a4 = 0, a5 = 0, a6 = 0, a7 = 0, a8 = 0, a9 = 0, a10 = 0,
         a11 = 0, a12 = 0, a13 = 0, a14 = 0, a15 = 0, a16 = 0, a17 = 0, a18 = 0, a19 = 0, a20 = 0,
         a21 = 0, a22 = 0, a23 = 0, a24 = 0, a25 = 0, a26 = 0, a27 = 0;
#pragma omp simd reduction(+ : a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, \
                               a15, a16, a17, a18, a19, a20, a21, a22, a23, a24, a25, a26, a27)
  for (int i = 0; i < len; ++i) {
    const double w = c.w[i];
    const double px = c.p[0][i], py = c.p[1][i], pz = c.p[2][i];
    const double qx = c.q[0][i], qy = c.q[1][i], qz = c.q[2][i];
    const double wpx = w * px, wpy = w * py, wpz = w * pz;
    const double wqx = w * qx, wqy = w * qy, wqz = w * qz;
    a0 += w;
    a1 += wpx, a2 += wpy, a3 += wpz;
    a4 += wqx, a5 += wqy, a6 += wqz;
    a7 += wpx * px, a8 += wpx * py, a9 += wpx * pz, a10 += wpy * py, a11 += wpy * pz;
    a12 += wpz * pz;
    a13 += wqx * qx, a14 += wqx * qy, a15 += wqx * qz, a16 += wqy * qy, a17 += wqy * qz;
    a18 += wqz * qz;
    a19 += wpx * qx, a20 += wpx * qy, a21 += wpx * qz;
    a22 += wpy * qx, a23 += wpy * qy, a24 += wpy * qz;
    a25 += wpz * qx, a26 += wpz * qy, a27 += wpz * qz;
  }
  const double a[28] = {a0,  a1,  a2,  a3,  a4,  a5,  a6,  a7,  a8,  a9,  a10, a11, a12, a13,
                        a14, a15, a16, a17, a18, a19, a20, a21, a22, a23, a24, a25, a26, a27};
  for (int k = 0; k < 28; ++k) v[k] += a[k];
}

// Scatter moments Σ sel (1, e, eeᵀ, epᵀ, p, ppᵀ) of a chunk added to v (Scatter::v's layout).
KDEREG_TARGET_CLONES
void chunkScatter(const Chunk& c, double* v) {
  const int len = c.len;
  double a0 = 0, a1 = 0, a2 = 0, a3 = 0, a4 = 0, a5 = 0, a6 = 0, a7 = 0, a8 = 0, a9 = 0, a10 = 0,
         a11 = 0, a12 = 0, a13 = 0, a14 = 0, a15 = 0, a16 = 0, a17 = 0, a18 = 0, a19 = 0, a20 = 0,
         a21 = 0, a22 = 0, a23 = 0, a24 = 0, a25 = 0, a26 = 0, a27 = 0;
#pragma omp simd reduction(+ : a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, \
                               a15, a16, a17, a18, a19, a20, a21, a22, a23, a24, a25, a26, a27)
  for (int i = 0; i < len; ++i) {
    const double s = c.sel[i];
    const double px = c.p[0][i], py = c.p[1][i], pz = c.p[2][i];
    const double ex = c.e[0][i], ey = c.e[1][i], ez = c.e[2][i];
    const double sx = s * ex, sy = s * ey, sz = s * ez;
    const double spx = s * px, spy = s * py, spz = s * pz;
    a0 += s;
    a1 += sx, a2 += sy, a3 += sz;
    a4 += sx * ex, a5 += sx * ey, a6 += sx * ez, a7 += sy * ey, a8 += sy * ez, a9 += sz * ez;
    a10 += sx * px, a11 += sx * py, a12 += sx * pz;
    a13 += sy * px, a14 += sy * py, a15 += sy * pz;
    a16 += sz * px, a17 += sz * py, a18 += sz * pz;
    a19 += spx, a20 += spy, a21 += spz;
    a22 += spx * px, a23 += spx * py, a24 += spx * pz, a25 += spy * py, a26 += spy * pz;
    a27 += spz * pz;
  }
  const double a[28] = {a0,  a1,  a2,  a3,  a4,  a5,  a6,  a7,  a8,  a9,  a10, a11, a12, a13,
                        a14, a15, a16, a17, a18, a19, a20, a21, a22, a23, a24, a25, a26, a27};
  for (int k = 0; k < 28; ++k) v[k] += a[k];
}

// The acceptance rule on a chunk: now = (eᵀ Σ⁻¹ e ≤ c2) for usable pairs, w = now · prior,
// sel = now, the residual norms (NaN for pairs that are not usable), and into sums[0..4] the
// changed decisions against `was`, the accepted count, Σ r² (usable), Σ w and Σ w r².
KDEREG_TARGET_CLONES
void chunkRule(Chunk& c, const double* inv, double c2, const double* usable, const double* prior,
               const double* was, double* now, double* norms, double* sums) {
  double changed = 0, accepted = 0, sr2 = 0, sw = 0, swr2 = 0;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double i0 = inv[0], i1 = inv[1], i2 = inv[2], i3 = inv[3], i4 = inv[4], i5 = inv[5];
  const int len = c.len;
#pragma omp simd reduction(+ : changed, accepted, sr2, sw, swr2)
  for (int i = 0; i < len; ++i) {
    const double ex = c.e[0][i], ey = c.e[1][i], ez = c.e[2][i];
    const double q2 = i0 * ex * ex + i3 * ey * ey + i5 * ez * ez +
                      2.0 * (i1 * ex * ey + i2 * ex * ez + i4 * ey * ez);
    const double u = usable[i];
    const double acc = (q2 <= c2 ? 1.0 : 0.0) * u;
    const double r2 = (ex * ex + ey * ey + ez * ez) * u;
    now[i] = acc;
    c.sel[i] = acc;
    const double w = acc * prior[i];
    c.w[i] = w;
    norms[i] = u != 0.0 ? std::sqrt(r2) : nan;
    changed += acc != was[i] ? 1.0 : 0.0;
    accepted += acc;
    sr2 += r2;
    sw += w;
    swr2 += w * r2;
  }
  sums[0] += changed, sums[1] += accepted, sums[2] += sr2, sums[3] += sw, sums[4] += swr2;
}

// Grid cells of a chunk's residuals (Cells); coordinates are clamped to [−1, top] before the
// conversion, so it stays in range.
KDEREG_TARGET_CLONES
void chunkCells(const Chunk& c, const double* lo, const double* inv, const double* top,
                std::int32_t n0, std::int32_t n01, Cells& out) {
  const double l0 = lo[0], l1 = lo[1], l2 = lo[2], v0 = inv[0], v1 = inv[1], v2 = inv[2];
  const double t0 = top[0], t1 = top[1], t2 = top[2];
  const double m0 = n0, m01 = n01;
  const int len = c.len;
  // All in double (the node index is exact below 2^53), as GCC vectorises it.
#pragma omp simd
  for (int i = 0; i < len; ++i) {
    double gx = (c.e[0][i] - l0) * v0, gy = (c.e[1][i] - l1) * v1, gz = (c.e[2][i] - l2) * v2;
    gx = gx < -1.0 ? -1.0 : (gx > t0 ? t0 : gx);
    gy = gy < -1.0 ? -1.0 : (gy > t1 ? t1 : gy);
    gz = gz < -1.0 ? -1.0 : (gz > t2 ? t2 : gz);
    const double inside = (c.w[i] != 0.0 ? 1.0 : 0.0) * (gx >= 0.0 ? 1.0 : 0.0) *
                          (gx < t0 ? 1.0 : 0.0) * (gy >= 0.0 ? 1.0 : 0.0) *
                          (gy < t1 ? 1.0 : 0.0) * (gz >= 0.0 ? 1.0 : 0.0) * (gz < t2 ? 1.0 : 0.0);
    const double ix = std::trunc(gx), iy = std::trunc(gy), iz = std::trunc(gz);
    out.f[0][i] = gx - ix;
    out.f[1][i] = gy - iy;
    out.f[2][i] = gz - iz;
    out.cell[i] = static_cast<std::int32_t>(inside != 0.0 ? ix + iy * m0 + iz * m01 : -1.0);
  }
}

// Trilinear interpolation of the grid at a chunk's residuals minus their own binned kernel (the
// self term that linear binning then interpolation put in: per axis g0 ((1 − f)² + f²) +
// 2 f (1 − f) g1), plus `self_add`; `self_add` alone for residuals outside the grid. Times the
// prior: w = f · prior.
KDEREG_TARGET_CLONES
void chunkDensity(Chunk& c, const Cells& cells, const double* __restrict grid, std::int32_t n0,
                  std::int32_t n01, const double* g0, const double* g1, double self_add,
                  const double* prior) {
  const double a0 = g0[0], a1 = g0[1], a2 = g0[2], b0 = g1[0], b1 = g1[1], b2 = g1[2];
  const int len = c.len;
#pragma omp simd
  for (int i = 0; i < len; ++i) {
    const std::int32_t at = cells.cell[i];
    const double inside = at >= 0 ? 1.0 : 0.0;
    const std::int32_t a = at & ~(at >> 31);  // max(at, 0): node 0 for residuals outside
    const double fx = cells.f[0][i], fy = cells.f[1][i], fz = cells.f[2][i];
    const double v000 = grid[a], v100 = grid[a + 1], v010 = grid[a + n0];
    const double v110 = grid[a + n0 + 1], v001 = grid[a + n01], v101 = grid[a + n01 + 1];
    const double v011 = grid[a + n01 + n0], v111 = grid[a + n01 + n0 + 1];
    const double x00 = v000 + fx * (v100 - v000);
    const double x10 = v010 + fx * (v110 - v010);
    const double x01 = v001 + fx * (v101 - v001);
    const double x11 = v011 + fx * (v111 - v011);
    const double y0 = x00 + fy * (x10 - x00);
    const double y1 = x01 + fy * (x11 - x01);
    const double interp = y0 + fz * (y1 - y0);
    const double own = (a0 * ((1 - fx) * (1 - fx) + fx * fx) + 2 * fx * (1 - fx) * b0) *
                       (a1 * ((1 - fy) * (1 - fy) + fy * fy) + 2 * fy * (1 - fy) * b1) *
                       (a2 * ((1 - fz) * (1 - fz) + fz * fz) + 2 * fz * (1 - fz) * b2);
    const double d = interp - own;
    const double f = inside * (d > 0.0 ? d : 0.0) + self_add;
    c.w[i] = c.w[i] != 0.0 ? f * prior[i] : 0.0;
  }
}

// Pairs at fixed strides (no index lists), relative to the reference pair, in loops that
// vectorise: all coordinates are loaded, then those of pairs that are not usable are replaced by 0
// (a select: they may be NaN), and w = 1 marks the usable ones. One function per common stride
// (PCL's 4- and 8-float points, Eigen's 3×N doubles), so the compiler sees a constant stride.
#define KDEREG_LOAD_STRIDED(NAME, S, SS, TS)                                                    \
  KDEREG_TARGET_CLONES                                                                          \
  void NAME(const S* __restrict a0, const S* __restrict b0, const std::uint8_t* __restrict st, \
            int len, const double* ref, Chunk& c) {                                             \
    const double p0 = ref[0], p1 = ref[1], p2 = ref[2], q0 = ref[3], q1 = ref[4], q2 = ref[5]; \
    _Pragma("omp simd") for (int i = 0; i < len; ++i) {                                         \
      c.p[0][i] = static_cast<double>(a0[SS * i]) - p0;                                         \
      c.p[1][i] = static_cast<double>(a0[SS * i + 1]) - p1;                                     \
      c.p[2][i] = static_cast<double>(a0[SS * i + 2]) - p2;                                     \
      c.q[0][i] = static_cast<double>(b0[TS * i]) - q0;                                         \
      c.q[1][i] = static_cast<double>(b0[TS * i + 1]) - q1;                                     \
      c.q[2][i] = static_cast<double>(b0[TS * i + 2]) - q2;                                     \
    }                                                                                           \
    keepUsable(st, len, c);                                                                     \
  }

KDEREG_TARGET_CLONES
void keepUsable(const std::uint8_t* __restrict st, int len, Chunk& c) {
#pragma omp simd
  for (int i = 0; i < len; ++i) {
    const bool ok = (st[i] & kUsable) != 0;
    c.p[0][i] = ok ? c.p[0][i] : 0.0;
    c.p[1][i] = ok ? c.p[1][i] : 0.0;
    c.p[2][i] = ok ? c.p[2][i] : 0.0;
    c.q[0][i] = ok ? c.q[0][i] : 0.0;
    c.q[1][i] = ok ? c.q[1][i] : 0.0;
    c.q[2][i] = ok ? c.q[2][i] : 0.0;
    c.w[i] = ok ? 1.0 : 0.0;
  }
  c.len = len;
}
KDEREG_LOAD_STRIDED(loadFloat4, float, 4, 4)
KDEREG_LOAD_STRIDED(loadFloat8, float, 8, 8)
KDEREG_LOAD_STRIDED(loadDouble3, double, 3, 3)
#undef KDEREG_LOAD_STRIDED

// How many coordinates of a chunk are not finite (x − x is NaN for NaN and ±∞), in a loop that
// vectorises.
KDEREG_TARGET_CLONES
double nonFinite(const Chunk& c) {
  double bad = 0.0;
  const int len = c.len;
#pragma omp simd reduction(+ : bad)
  for (int i = 0; i < len; ++i) {
    const double z = (c.p[0][i] - c.p[0][i]) + (c.p[1][i] - c.p[1][i]) + (c.p[2][i] - c.p[2][i]) +
                     (c.q[0][i] - c.q[0][i]) + (c.q[1][i] - c.q[1][i]) + (c.q[2][i] - c.q[2][i]);
    bad += z == 0.0 ? 0.0 : 1.0;
  }
  return bad;
}

// Linear-binning masses of a chunk's residuals (Masses), in a loop that vectorises.
KDEREG_TARGET_CLONES
void chunkMasses(const Cells& cells, int len, double unit, Masses& m) {
#pragma omp simd
  for (int i = 0; i < len; ++i) {
    const double fx = cells.f[0][i], fy = cells.f[1][i], fz = cells.f[2][i];
    const double gx = 1.0 - fx, gy = 1.0 - fy, gz = 1.0 - fz;
    const double yz0 = gy * gz, yz1 = fy * gz, yz2 = gy * fz, yz3 = fy * fz;
    m.q[0][i] = static_cast<std::int64_t>(gx * yz0 * unit + 0.5);
    m.q[1][i] = static_cast<std::int64_t>(fx * yz0 * unit + 0.5);
    m.q[2][i] = static_cast<std::int64_t>(gx * yz1 * unit + 0.5);
    m.q[3][i] = static_cast<std::int64_t>(fx * yz1 * unit + 0.5);
    m.q[4][i] = static_cast<std::int64_t>(gx * yz2 * unit + 0.5);
    m.q[5][i] = static_cast<std::int64_t>(fx * yz2 * unit + 0.5);
    m.q[6][i] = static_cast<std::int64_t>(gx * yz3 * unit + 0.5);
    m.q[7][i] = static_cast<std::int64_t>(fx * yz3 * unit + 0.5);
  }
}

// Residual norms of a chunk (NaN for pairs that are not usable, w = 0), and into sums Σ r², Σ w r²,
// Σ w over the usable pairs with w = weights, in a loop that vectorises.
KDEREG_TARGET_CLONES
void chunkNorms(const Chunk& c, const double* __restrict weights, double* __restrict norms,
                double* sums) {
  double sr2 = 0, swr2 = 0, sw = 0;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const int len = c.len;
#pragma omp simd reduction(+ : sr2, swr2, sw)
  for (int i = 0; i < len; ++i) {
    const double u = c.w[i] != 0.0 ? 1.0 : 0.0;
    const double r2 = (c.e[0][i] * c.e[0][i] + c.e[1][i] * c.e[1][i] + c.e[2][i] * c.e[2][i]) * u;
    norms[i] = u != 0.0 ? std::sqrt(r2) : nan;
    const double w = u * weights[i];
    sr2 += r2;
    swr2 += w * r2;
    sw += w;
  }
  sums[0] += sr2, sums[1] += swr2, sums[2] += sw;
}

KDEREG_TARGET_CLONES
void chunkLossWeights(Chunk& c, const double* l_inv, double scale, bool tukey, double k,
                      const double* base) {
  const double l0 = l_inv[0], l1 = l_inv[1], l2 = l_inv[2], l3 = l_inv[3], l4 = l_inv[4],
               l5 = l_inv[5], l6 = l_inv[6], l7 = l_inv[7], l8 = l_inv[8];
  const int len = c.len;
#pragma omp simd
  for (int i = 0; i < len; ++i) {
    const double ex = c.e[0][i], ey = c.e[1][i], ez = c.e[2][i];
    // The order of Eigen's (L⁻¹ e) on SSE2, as refitAccepted() computes it.
    const double z0 = (l0 * ex + l1 * ey) + l2 * ez;
    const double z1 = (l3 * ex + l4 * ey) + l5 * ez;
    const double z2 = l6 * ex + (l7 * ey + l8 * ez);
    const double u = std::sqrt(z0 * z0 + z1 * z1 + z2 * z2) / scale;
    const double a = 1.0 - (u / k) * (u / k);
    const double huber = u <= k ? 1.0 : k / u;
    const double biweight = u >= k ? 0.0 : a * a;
    c.w[i] = base[i] * (tukey ? biweight : huber);
  }
}

// State bytes of a chunk as doubles (usable, accepted), and accepted flags back into them.
KDEREG_TARGET_CLONES
void stateFlags(const std::uint8_t* __restrict st, int len, double* __restrict usable,
                double* __restrict was) {
#pragma omp simd
  for (int i = 0; i < len; ++i) {
    usable[i] = (st[i] & kUsable) != 0 ? 1.0 : 0.0;
    was[i] = (st[i] & kAccepted) != 0 ? 1.0 : 0.0;
  }
}
KDEREG_TARGET_CLONES
void storeAccepted(const double* __restrict now, int len, std::uint8_t* __restrict st) {
#pragma omp simd
  for (int i = 0; i < len; ++i) {
    st[i] = static_cast<std::uint8_t>((st[i] & ~kAccepted) | (now[i] != 0.0 ? kAccepted : 0));
  }
}

}  // namespace kdereg::detail

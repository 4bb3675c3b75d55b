// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// floor_estimator.h: the least work an estimator of the large-n target's class ("3 reweighting
// rounds with fast density weights") does at large n: a reference row for docs/BENCHMARKS.md, NOT an
// estimator (no bandwidth rule, no outlier path, no validation, no determinism across threads,
// nearest-node density). Like the ICP study's oracle, it answers one question: how fast could the
// target's computation be at all on this machine, compared with PCL's SVD in the same run?
//
// What it does, on PCL clouds read in place (no copy, float input, double accumulators, OpenMP):
//   1. least squares: one pass of weighted moments (Σw, Σw p, Σw q, Σw p qᵀ, Σw ‖p‖², Σw ‖q‖²),
//      Kabsch on the 3×3 cross-covariance (the two norms give the fit's RMS, hence the grid's box);
//   2. per round: pass A computes every residual e_i = R p_i + t − q_i and counts it in the node
//      nearest to it of a 64³ grid over ±4 RMS (per-thread counts, summed); the counts are
//      convolved with a 13-tap sampled Gaussian per axis; pass B computes every residual again,
//      reads its node's density as its weight and accumulates the weighted moments; Kabsch.
// Seven passes over the pairs in all (32 bytes per PointXYZ pair each), the minimum for a
// reweighting round: a pair's weight needs the density of all residuals, so the pairs are read
// once to build it and once to use it.
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Core>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace floor_ref {

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    !defined(__SANITIZE_THREAD__)
// As the library's hot loops (src/target_clones.h): SSE2, AVX2 and AVX-512 versions, chosen at load.
#define FLOOR_CLONES __attribute__((target_clones("default", "arch=x86-64-v3", "arch=x86-64-v4")))
#else
#define FLOOR_CLONES
#endif

constexpr int kNodes = 64;       // grid nodes per axis
constexpr int kHalfTaps = 6;     // kernel taps each side (4 bandwidths at 1.5 nodes per bandwidth)
constexpr int kStride = 4;       // floats per pcl::PointXYZ (x, y, z, padding)

// 18 moments: Σw, Σw p (3), Σw q (3), Σw p qᵀ (9, row-major), Σw ‖p‖², Σw ‖q‖².
struct Moments {
  double v[18] = {};
  void add(const Moments& o) {
    for (int k = 0; k < 18; ++k) v[k] += o.v[k];
  }
};

// The current transform (float, as applied to the float input) and the grid's box.
struct Pose {
  float r[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  float t[3] = {0, 0, 0};
  float half = 1.0f;   // box [−half, half) on every axis
  float scale = 1.0f;  // nodes per unit
};

// The node nearest to the residual e = R s + t − d of the pair (s, d) (clamped to the grid).
static inline int residualNode(const float* s, const float* d, const Pose& x) {
  const float ex = x.r[0] * s[0] + x.r[1] * s[1] + x.r[2] * s[2] + x.t[0] - d[0];
  const float ey = x.r[3] * s[0] + x.r[4] * s[1] + x.r[5] * s[2] + x.t[1] - d[1];
  const float ez = x.r[6] * s[0] + x.r[7] * s[1] + x.r[8] * s[2] + x.t[2] - d[2];
  const int cx = std::clamp(static_cast<int>((ex + x.half) * x.scale), 0, kNodes - 1);
  const int cy = std::clamp(static_cast<int>((ey + x.half) * x.scale), 0, kNodes - 1);
  const int cz = std::clamp(static_cast<int>((ez + x.half) * x.scale), 0, kNodes - 1);
  return (cz * kNodes + cy) * kNodes + cx;
}

// Pass A: every residual counted at its nearest node.
static FLOOR_CLONES void countNodes(const float* ps, const float* pt, std::size_t b, std::size_t e,
                                    const Pose& x, std::int32_t* counts) {
  for (std::size_t i = b; i < e; ++i) {
    ++counts[residualNode(ps + kStride * i, pt + kStride * i, x)];
  }
}

// Pass B (and the least-squares pass, on a one-node grid of 1 with a zero scale): weighted
// moments, the weight of a pair being the density at its residual's node. Vectorised reductions
// (any order: a floor).
static FLOOR_CLONES void weightedMoments(const float* ps, const float* pt, std::size_t b,
                                         std::size_t e, const Pose& x, const double* grid,
                                         Moments& out) {
  double sw = 0, p0 = 0, p1 = 0, p2 = 0, q0 = 0, q1 = 0, q2 = 0, m00 = 0, m01 = 0, m02 = 0,
         m10 = 0, m11 = 0, m12 = 0, m20 = 0, m21 = 0, m22 = 0, pp = 0, qq = 0;
#pragma omp simd reduction(+ : sw, p0, p1, p2, q0, q1, q2, m00, m01, m02, m10, m11, m12, m20, \
                               m21, m22, pp, qq)
  for (std::size_t i = b; i < e; ++i) {
    const float* s = ps + kStride * i;
    const float* d = pt + kStride * i;
    const double w = grid[residualNode(s, d, x)];
    const double a0 = s[0], a1 = s[1], a2 = s[2], c0 = d[0], c1 = d[1], c2 = d[2];
    const double w0 = w * a0, w1 = w * a1, w2 = w * a2;
    sw += w;
    p0 += w0, p1 += w1, p2 += w2;
    q0 += w * c0, q1 += w * c1, q2 += w * c2;
    m00 += w0 * c0, m01 += w0 * c1, m02 += w0 * c2;
    m10 += w1 * c0, m11 += w1 * c1, m12 += w1 * c2;
    m20 += w2 * c0, m21 += w2 * c1, m22 += w2 * c2;
    pp += w0 * a0 + w1 * a1 + w2 * a2;
    qq += w * (c0 * c0 + c1 * c1 + c2 * c2);
  }
  const double v[18] = {sw, p0, p1, p2, q0, q1, q2, m00, m01, m02, m10, m11, m12, m20, m21, m22,
                        pp, qq};
  for (int k = 0; k < 18; ++k) out.v[k] = v[k];
}

// Kabsch from the moments; sets the pose and the box ±4 RMS residual for the next round.
inline void kabsch(const Moments& m, Pose& x) {
  const double sw = m.v[0];
  const Eigen::Vector3d mp(m.v[1] / sw, m.v[2] / sw, m.v[3] / sw);
  const Eigen::Vector3d mq(m.v[4] / sw, m.v[5] / sw, m.v[6] / sw);
  Eigen::Matrix3d h;
  for (int a = 0; a < 3; ++a)
    for (int c = 0; c < 3; ++c) h(a, c) = m.v[7 + 3 * a + c] / sw - mp(a) * mq(c);
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d r = svd.matrixV() * d * svd.matrixU().transpose();
  const Eigen::Vector3d t = mq - r * mp;
  const double spread = m.v[16] / sw - mp.squaredNorm() + m.v[17] / sw - mq.squaredNorm();
  const double rms = std::sqrt(std::max(spread - 2.0 * (r * h).trace(), 1e-24));
  for (int a = 0; a < 3; ++a) {
    for (int c = 0; c < 3; ++c) x.r[3 * a + c] = static_cast<float>(r(a, c));
    x.t[a] = static_cast<float>(t(a));
  }
  x.half = static_cast<float>(4.0 * rms);
  x.scale = static_cast<float>(kNodes / (8.0 * rms));
}

// Separable convolution of the 64³ grid with the sampled Gaussian (σ = 1.5 nodes), zero outside.
inline void convolve(std::vector<double>& grid, std::vector<double>& tmp) {
  double taps[2 * kHalfTaps + 1];
  for (int k = -kHalfTaps; k <= kHalfTaps; ++k) taps[k + kHalfTaps] = std::exp(-0.5 * k * k / 2.25);
  constexpr int n = kNodes;
  for (int axis = 0; axis < 3; ++axis) {
    const int stride = axis == 0 ? 1 : axis == 1 ? n : n * n;
#pragma omp parallel for
    for (int line = 0; line < n * n; ++line) {  // lines of n nodes along `axis`
      const int a = line % n, b = line / n;
      const int base = axis == 0 ? line * n : axis == 1 ? b * n * n + a : b * n + a;
      double in[n + 2 * kHalfTaps] = {};
      for (int i = 0; i < n; ++i) in[i + kHalfTaps] = grid[static_cast<std::size_t>(base + i * stride)];
      for (int i = 0; i < n; ++i) {
        double acc = 0.0;
        for (int k = 0; k <= 2 * kHalfTaps; ++k) acc += taps[k] * in[i + k];
        tmp[static_cast<std::size_t>(base + i * stride)] = acc;
      }
    }
    grid.swap(tmp);
  }
}

inline int threadCount() {
#ifdef _OPENMP
  return omp_get_max_threads();
#else
  return 1;
#endif
}

// body(begin, end, thread) on each thread's contiguous share of [0, n).
template <typename Body>
void split(std::size_t n, const Body& body) {
  const int threads = threadCount();
#pragma omp parallel num_threads(threads)
  {
    int k = 0;
#ifdef _OPENMP
    k = omp_get_thread_num();
#endif
    const auto t = static_cast<std::size_t>(threads);
    body(n * static_cast<std::size_t>(k) / t, n * static_cast<std::size_t>(k + 1) / t, k);
  }
}

inline Eigen::Matrix4f estimate(const pcl::PointCloud<pcl::PointXYZ>& src,
                                const pcl::PointCloud<pcl::PointXYZ>& tgt, int rounds) {
  const std::size_t n = src.size();
  const float* ps = &src[0].x;
  const float* pt = &tgt[0].x;
  const int threads = threadCount();
  std::vector<Moments> part(static_cast<std::size_t>(threads));
  const auto fit = [&](const double* grid, Pose& x) {
    split(n, [&](std::size_t b, std::size_t e, int k) {
      weightedMoments(ps, pt, b, e, x, grid, part[static_cast<std::size_t>(k)]);
    });
    Moments m;
    for (const Moments& p : part) m.add(p);
    kabsch(m, x);
  };
  Pose x;
  x.scale = 0.0f;  // every residual at node 0: the least-squares pass
  const double one = 1.0;
  fit(&one, x);
  constexpr std::size_t g = std::size_t(kNodes) * kNodes * kNodes;
  std::vector<std::vector<std::int32_t>> counts(static_cast<std::size_t>(threads));
  std::vector<double> grid(g), tmp(g);
  for (int round = 0; round < rounds; ++round) {
    split(n, [&](std::size_t b, std::size_t e, int k) {
      std::vector<std::int32_t>& c = counts[static_cast<std::size_t>(k)];
      c.assign(g, 0);
      countNodes(ps, pt, b, e, x, c.data());
    });
    for (std::size_t i = 0; i < g; ++i) {
      std::int64_t s = 0;
      for (const auto& c : counts) s += c[i];
      grid[i] = static_cast<double>(s);
    }
    convolve(grid, tmp);
    fit(grid.data(), x);
  }
  Eigen::Matrix4f out = Eigen::Matrix4f::Identity();
  for (int a = 0; a < 3; ++a) {
    for (int c = 0; c < 3; ++c) out(a, c) = x.r[3 * a + c];
    out(a, 3) = x.t[a];
  }
  return out;
}

}  // namespace floor_ref

// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/fast_density.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <sstream>
#include <utility>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "gaussian_kernel.h"
#include "kdereg/errors.h"
#include "parallel.h"
#include "robust_stats.h"
#include "fixed_point.h"
#include "sampling.h"
#include "target_clones.h"

namespace kdereg {
namespace {

constexpr double kTwoPiPow1_5 = 15.749609945722419;  // (2π)^{3/2}
constexpr Eigen::Index kSubsample = 4096;            // residuals used for the bulk box
constexpr Eigen::Index kParallelExactRows = 2048;    // exact sum: threads from this n on

void checkArgs(const Points& e, const Eigen::Vector3d& h, bool leave_one_out, const char* fn) {
  if (!(h.array() > 0.0).all() || !h.allFinite()) {
    std::ostringstream msg;
    msg << "kdereg::" << fn << ": bandwidth (" << h.transpose() << ") must be positive";
    throw InvalidInput(msg.str());
  }
  if (e.cols() < (leave_one_out ? 2 : 1)) {
    throw InvalidInput("kdereg::" + std::string(fn) + ": " + std::to_string(e.cols()) +
                       " residuals are too few");
  }
}

double normaliser(Eigen::Index n, const Eigen::Vector3d& h, bool leave_one_out) {
  return 1.0 / (static_cast<double>(leave_one_out ? n - 1 : n) * kTwoPiPow1_5 * h.prod());
}

using detail::kMadToSigma;
constexpr const char* kWhere = "kdereg::densityWeightsBinned";

// Scaled residual u_i = e_i / h, read on the fly so that no 3×n copy is made.
struct Scaled {
  const double* e;
  double inv[3];
  double operator()(Eigen::Index i, int k) const { return e[3 * i + k] * inv[k]; }
};

// Grid geometry in scaled units: node (a, b, c) sits at origin + Δ·(a, b, c); x fastest.
struct Grid {
  Eigen::Index n[3] = {0, 0, 0};
  double origin[3] = {0, 0, 0};
  double delta = 1.0, inv_delta = 1.0;
  double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};  // the bulk box C
  Eigen::Index half = 0;    // kernel half-width in nodes, ⌈truncation / Δ⌉
  Eigen::Index margin = 0;  // nodes below lo (and above hi): half + 1 for the cubic stencil
  Eigen::Index size() const { return n[0] * n[1] * n[2]; }
};

bool inBox(const double* v, const double* lo, const double* hi) {
  for (int k = 0; k < 3; ++k) {
    if (!(v[k] >= lo[k] && v[k] <= hi[k])) return false;
  }
  return true;
}

bool inBox(const Scaled& u, Eigen::Index i, const double* lo, const double* hi) {
  const double v[3] = {u(i, 0), u(i, 1), u(i, 2)};
  return inBox(v, lo, hi);
}

// Grid coordinate of residual i on axis k: its position in nodes from the grid's origin.
double gridCoordinate(const Grid& g, const Scaled& u, Eigen::Index i, int k) {
  return (u(i, k) - g.origin[k]) * g.inv_delta;
}

// The node a ≤ n[k] − 2 of grid coordinate t ≥ 0 on axis k, and the fraction t − a.
Eigen::Index splitCoordinate(const Grid& g, int k, double t, double& fraction) {
  Eigen::Index a = static_cast<Eigen::Index>(t);
  a = a > g.n[k] - 2 ? g.n[k] - 2 : a;
  fraction = t - static_cast<double>(a);
  return a;
}

// Cell of a scaled coordinate and fractional position; false when the 8 corners leave the grid.
bool cell(const Grid& g, const Scaled& u, Eigen::Index i, Eigen::Index* c, double* f) {
  for (int k = 0; k < 3; ++k) {
    const double t = gridCoordinate(g, u, i, k);
    if (!(t >= 0.0 && t < static_cast<double>(g.n[k] - 1))) return false;
    c[k] = splitCoordinate(g, k, t, f[k]);
  }
  return true;
}

// Bulk box from a subsample of one residual per window of `stride` (sampling.h): median ± extent ·
// 1.4826 MAD per axis, at least one bandwidth wide, then shrunk about its centre until the grid
// has at most max_nodes nodes; then grown towards the subsample's [tail, 1 − tail] quantiles per
// axis (the same fraction t of the way on every axis and side, the largest t found by bisection)
// while the grid keeps within the node budget.
void bulkBox(const Scaled& u, Eigen::Index n, const BinnedDensityOptions& o, Grid& g) {
  const Eigen::Index stride = std::max<Eigen::Index>(1, (n + kSubsample - 1) / kSubsample);
  std::vector<double> v;
  v.reserve(static_cast<std::size_t>(n / stride + 1));
  double centre[3], half[3], q_lo[3], q_hi[3];
  for (int k = 0; k < 3; ++k) {
    v.clear();
    for (Eigen::Index j = 0; j * stride < n; ++j) {
      v.push_back(u(detail::jitteredIndex(j, stride, n), k));
    }
    centre[k] = detail::upperMedian(v, kWhere);
    q_lo[k] = detail::lowerQuantile(v, o.grow_tail, kWhere);
    q_hi[k] = detail::upperQuantile(v, 1.0 - o.grow_tail, kWhere);
    for (double& x : v) x = std::abs(x - centre[k]);
    const double sigma = kMadToSigma * detail::upperMedian(v, kWhere);
    half[k] = std::max(o.bulk_extent * sigma, 0.5);
  }
  const auto nodes = [&](const double* lo, const double* hi) {
    double total = 1.0;
    for (int k = 0; k < 3; ++k) {
      total *= std::ceil((hi[k] - lo[k]) / g.delta) + 1.0 + 2.0 * static_cast<double>(g.margin);
    }
    return total;
  };
  const auto box = [&](double* lo, double* hi) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = centre[k] - half[k];
      hi[k] = centre[k] + half[k];
    }
  };
  box(g.lo, g.hi);
  for (int guard = 0; guard < 200 && nodes(g.lo, g.hi) > static_cast<double>(o.max_grid_nodes);
       ++guard) {
    for (double& hw : half) hw = std::max(0.9 * hw, 0.5 * g.delta);
    box(g.lo, g.hi);
  }
  const double budget = std::min(static_cast<double>(o.max_grid_nodes),
                                 o.grow_nodes_per_residual * static_cast<double>(n));
  double to_lo[3], to_hi[3];
  for (int k = 0; k < 3; ++k) {
    to_lo[k] = std::min(g.lo[k], q_lo[k]);
    to_hi[k] = std::max(g.hi[k], q_hi[k]);
  }
  const auto grown = [&](double t, double* lo, double* hi) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = g.lo[k] + t * (to_lo[k] - g.lo[k]);
      hi[k] = g.hi[k] + t * (to_hi[k] - g.hi[k]);
    }
  };
  double lo[3], hi[3];
  grown(1.0, lo, hi);
  double t = 1.0;
  if (nodes(lo, hi) > budget) {
    double a = 0.0, b = 1.0;  // nodes(a) ≤ budget or a = 0 (no growth), nodes(b) > budget
    for (int it = 0; it < 30; ++it) {
      const double m = 0.5 * (a + b);
      grown(m, lo, hi);
      (nodes(lo, hi) <= budget ? a : b) = m;
    }
    t = a;
  }
  grown(t, lo, hi);
  for (int k = 0; k < 3; ++k) {
    g.lo[k] = lo[k];
    g.hi[k] = hi[k];
  }
}

// ⌊x⌋ as an integer without libm's floor (a call without SSE4.1), clamped to ±2³⁰ so that cell
// coordinates fit an int32 with room for ±1: residuals that far out (in cut-off cells) can only
// meet each other, and every candidate is checked by its distance, so the clamp loses nothing.
std::int32_t floorToInt(double x) {
  constexpr double kLimit = 1073741824.0;  // 2³⁰
  if (!(x > -kLimit)) return -static_cast<std::int32_t>(kLimit);
  if (!(x < kLimit)) return static_cast<std::int32_t>(kLimit);
  const auto t = static_cast<std::int32_t>(x);
  return static_cast<double>(t) > x ? t - 1 : t;
}

// A residual of the exact path's cell list: its cell of side 2 · cut-off and its index.
struct Candidate {
  std::int32_t c[3];
  std::uint32_t i;  // densityWeightsBinned() takes at most 2³² − 1 residuals
};

// Per-residual classification, computed once in parallel (1 byte per residual): inside the bulk
// box C (interpolated), a candidate of the exact path (outside C shrunk by the cut-off), inside the
// grid (binned). The candidates are also collected with their cells, in index order (each thread
// takes one contiguous range and the ranges are joined in order).
enum : std::uint8_t { kInC = 1, kCandidate = 2, kInGrid = 4 };

struct Classified {
  std::vector<std::uint8_t> flags;
  std::vector<std::vector<Candidate>> candidates;  // per thread range, in range order
  std::size_t outer = 0;                           // residuals outside C
};

Classified classify(const Grid& g, const Scaled& u, Eigen::Index n, double cut, bool has_grid) {
  double in_lo[3], in_hi[3];
  for (int k = 0; k < 3; ++k) {
    in_lo[k] = g.lo[k] + cut;
    in_hi[k] = g.hi[k] - cut;
  }
  const bool has_inner = in_lo[0] < in_hi[0] && in_lo[1] < in_hi[1] && in_lo[2] < in_hi[2];
  const double inv_side = 1.0 / (2.0 * cut);
  Classified out;
  out.flags.resize(static_cast<std::size_t>(n));
  std::vector<std::vector<Candidate>>& parts = out.candidates;
  std::size_t outer = 0;
KDEREG_OMP(omp parallel reduction(+ : outer))
  {
#ifdef _OPENMP
    const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
#else
    const int tid = 0, nt = 1;
#endif
KDEREG_OMP(omp single)
    parts.resize(static_cast<std::size_t>(nt));
    const Eigen::Index b = n * tid / nt, e = n * (tid + 1) / nt;
    // Filled as a local and moved into parts at the end: the threads' vector headers in parts
    // share a cache line, which every push_back would write (measured: no speed-up from the
    // second thread).
    std::vector<Candidate> mine;
    mine.reserve(static_cast<std::size_t>((e - b) / 16));  // grows beyond if needed
    for (Eigen::Index i = b; i < e; ++i) {
      std::uint8_t f = 0;
      if (has_grid && inBox(u, i, g.lo, g.hi)) f |= kInC;
      if (!has_inner || !inBox(u, i, in_lo, in_hi)) {
        f |= kCandidate;
        Candidate c;
        for (int k = 0; k < 3; ++k) c.c[k] = floorToInt(u(i, k) * inv_side);
        c.i = static_cast<std::uint32_t>(i);
        mine.push_back(c);
      }
      if (has_grid) {
        Eigen::Index c[3];
        double frac[3];
        if (cell(g, u, i, c, frac)) f |= kInGrid;
      }
      if (!(f & kInC)) ++outer;
      out.flags[static_cast<std::size_t>(i)] = f;
    }
    parts[static_cast<std::size_t>(tid)] = std::move(mine);
  }
  out.outer = outer;
  return out;
}

// Residuals per chunk of bin()'s deposits.
constexpr Eigen::Index kDepositChunk = 512;

// The fixed-point trilinear deposits of residuals [lo, hi): base[j] = the node of residual lo + j's
// cell, q[k · kDepositChunk + j] its deposit on the k-th corner (x fastest, then y, then z), each
// weight w as round(w · unit); zeros at node 0 for a residual outside the grid. No early exit, so
// that the loop vectorises; every lane does the scalar operations in the scalar order.
KDEREG_TARGET_CLONES
void depositsOf(const Grid& g, const Scaled& u, const std::uint8_t* __restrict flags,
                Eigen::Index lo, Eigen::Index hi, double unit, std::int64_t* __restrict base,
                std::int64_t* __restrict q) {
  const Eigen::Index nx = g.n[0], nxy = g.n[0] * g.n[1];
  for (Eigen::Index i = lo; i < hi; ++i) {
    const bool in = (flags[i] & kInGrid) != 0;
    Eigen::Index c[3];
    double f[3];
#pragma GCC unroll 3
    for (int k = 0; k < 3; ++k) {
      // cell() of a residual in the grid, where 0 ≤ t < n − 1: the clamp changes nothing there;
      // for the others it keeps the conversion defined (their deposits are zeroed below).
      const double t = std::min(std::max(gridCoordinate(g, u, i, k), 0.0),
                                static_cast<double>(g.n[k] - 1));
      c[k] = splitCoordinate(g, k, t, f[k]);
    }
    const Eigen::Index j = i - lo;
    base[j] = in ? c[2] * nxy + c[1] * nx + c[0] : 0;
#pragma GCC unroll 2
    for (int dz = 0; dz < 2; ++dz) {
      const double wz = dz ? f[2] : 1.0 - f[2];
#pragma GCC unroll 2
      for (int dy = 0; dy < 2; ++dy) {
        const double wyz = wz * (dy ? f[1] : 1.0 - f[1]);
        const std::int64_t q0 = static_cast<std::int64_t>(wyz * (1.0 - f[0]) * unit + 0.5);
        const std::int64_t q1 = static_cast<std::int64_t>(wyz * f[0] * unit + 0.5);
        q[(4 * dz + 2 * dy) * kDepositChunk + j] = in ? q0 : 0;
        q[(4 * dz + 2 * dy + 1) * kDepositChunk + j] = in ? q1 : 0;
      }
    }
  }
}

// Deposits the trilinear weights of every residual inside the grid, in fixed point (integer
// multiples of 2^−shift, shift = 52 for a handful of residuals down to 41 at 10⁶): integer sums do
// not depend on their order, so the residuals are split into one contiguous index range per
// thread, each thread deposits its range into its own grid (thread 0 into `grid` itself, its
// doubles used as int64 storage), and the grids are added: the result is the same for any thread
// count, and every residual is read by one thread only. The rounding of each weight to 2^−shift is
// far below the evaluator's error (2^−41 ≈ 5·10⁻¹³ at 10⁶). With fewer residuals than 2 · nodes
// one thread deposits all (an extra grid would cost more than it saves). The region may get fewer
// threads than asked (nested inside a caller's parallel region): the ranges follow the threads it
// got, and the grids of threads that did not run stay empty.
void bin(const Grid& g, const Scaled& u, Eigen::Index n, const std::vector<std::uint8_t>& flags,
         std::vector<double>& grid) {
  const Eigen::Index nx = g.n[0], nxy = g.n[0] * g.n[1];
  const auto nodes = static_cast<std::size_t>(g.size());
  // Each deposit is at most 1, so a node sums to at most n · 2^shift < 4·10¹⁸ < 2⁶³.
  const double unit = std::ldexp(1.0, detail::fixedPointShift(static_cast<std::uint64_t>(n), 52));
  int threads = 1;
#ifdef _OPENMP
  if (static_cast<std::size_t>(n) >= 2 * nodes) threads = omp_get_max_threads();
#endif
  std::vector<std::vector<std::int64_t>> extra(static_cast<std::size_t>(threads - 1));
  const auto deposit = [](double* cell, std::int64_t q, std::int64_t* alt) {
    if (alt != nullptr) {
      *alt += q;
      return;
    }
    std::int64_t v;
    std::memcpy(&v, cell, sizeof v);
    v += q;
    std::memcpy(cell, &v, sizeof v);
  };
KDEREG_OMP(omp parallel num_threads(threads))
  {
#ifdef _OPENMP
    const int tid = omp_get_thread_num(), nt = omp_get_num_threads();
#else
    const int tid = 0, nt = 1;
#endif
    std::int64_t* alt = nullptr;
    if (tid > 0) {
      extra[static_cast<std::size_t>(tid - 1)].assign(nodes, 0);
      alt = extra[static_cast<std::size_t>(tid - 1)].data();
    }
    const Eigen::Index b = n * tid / nt, e = n * (tid + 1) / nt;
    // Per chunk: the deposits in one vector loop, then added to the nodes in a scalar loop (a
    // residual outside the grid deposits 0 at node 0, which changes nothing).
    std::vector<std::int64_t> base(kDepositChunk), q(8 * kDepositChunk);
    const Eigen::Index offset[8] = {0, 1, nx, nx + 1, nxy, nxy + 1, nxy + nx, nxy + nx + 1};
    for (Eigen::Index lo = b; lo < e; lo += kDepositChunk) {
      const Eigen::Index hi = std::min(e, lo + kDepositChunk);
      depositsOf(g, u, flags.data(), lo, hi, unit, base.data(), q.data());
      for (Eigen::Index j = 0; j < hi - lo; ++j) {
        const Eigen::Index at = base[static_cast<std::size_t>(j)];
        for (int k = 0; k < 8; ++k) {
          deposit(grid.data() + at + offset[k], q[static_cast<std::size_t>(k * kDepositChunk + j)],
                  alt ? alt + at + offset[k] : nullptr);
        }
      }
    }
  }
  const double inv_unit = 1.0 / unit;
KDEREG_OMP(omp parallel for schedule(static))
  for (std::size_t j = 0; j < nodes; ++j) {
    std::int64_t v;
    std::memcpy(&v, grid.data() + j, sizeof v);
    for (const auto& x : extra) v += x.empty() ? 0 : x[j];
    grid[j] = static_cast<double>(v) * inv_unit;
  }
}

// a[x] = Σ_{|t| ≤ m} taps[|t|] · c[x + t · stride] for x in [b, e), taps summed in a fixed order.
void convolveAcross(const double* c, Eigen::Index stride, const std::vector<double>& taps,
                    Eigen::Index b, Eigen::Index e, double* a) {
  for (Eigen::Index x = b; x < e; ++x) a[x] = taps[0] * c[x];
  for (std::size_t t = 1; t < taps.size(); ++t) {
    const double* lo = c - static_cast<Eigen::Index>(t) * stride;
    const double* hi = c + static_cast<Eigen::Index>(t) * stride;
    const double w = taps[t];
    for (Eigen::Index x = b; x < e; ++x) a[x] += w * (lo[x] + hi[x]);
  }
}

// Separable convolution with taps[0..m] (symmetric). Outputs are only needed on the nodes the
// interpolation reads, [margin − 1, n − margin + 1) per axis; inputs come from the whole grid.
void convolve(const Grid& g, const std::vector<double>& taps, std::vector<double>& grid) {
  const Eigen::Index nx = g.n[0], ny = g.n[1], nz = g.n[2], nxy = nx * ny;
  const Eigen::Index b = g.margin - 1;
  // The output ranges keep every tap inside the grid (b = half), so the loops need no bounds
  // checks. x pass: every line (y, z), outputs x in [b, nx − b).
KDEREG_OMP(omp parallel)
  {
    std::vector<double> line(static_cast<std::size_t>(nx));
    std::vector<double> acc(static_cast<std::size_t>(nx));
KDEREG_OMP(omp for schedule(static))
    for (Eigen::Index yz = 0; yz < ny * nz; ++yz) {
      double* p = grid.data() + yz * nx;
      std::copy(p, p + nx, line.begin());
      double* a = acc.data();
      convolveAcross(line.data(), 1, taps, b, nx - b, a);
      std::copy(a + b, a + (nx - b), p + b);
    }
  }
  // y pass: per z plane, outputs y in [b, ny − b), x in [b, nx − b).
KDEREG_OMP(omp parallel)
  {
    std::vector<double> plane(static_cast<std::size_t>(nxy));
    std::vector<double> acc(static_cast<std::size_t>(nx));
KDEREG_OMP(omp for schedule(static))
    for (Eigen::Index z = 0; z < nz; ++z) {
      double* p = grid.data() + z * nxy;
      std::copy(p, p + nxy, plane.begin());
      double* a = acc.data();
      for (Eigen::Index y = b; y < ny - b; ++y) {
        convolveAcross(plane.data() + y * nx, nx, taps, b, nx - b, a);
        std::copy(a + b, a + (nx - b), p + y * nx + b);
      }
    }
  }
  // z pass: per y row, outputs z in [b, nz − b), x in [b, nx − b).
KDEREG_OMP(omp parallel)
  {
    std::vector<double> slab(static_cast<std::size_t>(nz * nx));
    std::vector<double> acc(static_cast<std::size_t>(nx));
KDEREG_OMP(omp for schedule(static))
    for (Eigen::Index y = b; y < ny - b; ++y) {
      for (Eigen::Index z = 0; z < nz; ++z) {
        const double* p = grid.data() + z * nxy + y * nx;
        std::copy(p + b, p + (nx - b), slab.begin() + z * nx + b);
      }
      double* a = acc.data();
      for (Eigen::Index z = b; z < nz - b; ++z) {
        convolveAcross(slab.data() + z * nx, nx, taps, b, nx - b, a);
        std::copy(a + b, a + (nx - b), grid.data() + z * nxy + y * nx + b);
      }
    }
  }
}

// Exact truncated sums for the residuals outside the bulk box, against every residual within the
// truncation box: candidates are the residuals outside C shrunk by the cut-off, kept in a hashed
// cell list with cells of side 2 · cut-off, so a query box meets at most 2 cells per axis (8 in
// all). Buckets are filled in index order (counting sort) and entries carry their exact cell, so
// the sums have a fixed order and no entry is counted twice. Once sorted (and cls.candidates
// freed), the candidates' scaled coordinates are copied next to them in bucket order (24 bytes
// each), and the queries (candidates outside C) are visited in that order: a query's own cell
// and its coordinates are read from memory next to it, instead of one gather into the residuals
// (a cache miss at 10⁵ candidates) per entry. Which thread sums which query changes no sum.
Eigen::Index exactOutside(const Scaled& u, const Grid& g, bool has_grid, double cut,
                          Classified& cls, bool leave_one_out, Eigen::VectorXd& sums) {
  if (cls.outer == 0) return 0;
  std::size_t count = 0;
  for (const auto& part : cls.candidates) count += part.size();
  const double inv_side = 1.0 / (2.0 * cut);
  std::size_t buckets = 1;
  while (buckets < count) buckets <<= 1;
  const auto hash = [buckets](std::int64_t x, std::int64_t y, std::int64_t z) {
    const std::uint64_t h = static_cast<std::uint64_t>(x) * 0x9E3779B97F4A7C15ull ^
                            static_cast<std::uint64_t>(y) * 0xC2B2AE3D27D4EB4Full ^
                            static_cast<std::uint64_t>(z) * 0x165667B19E3779F9ull;
    return static_cast<std::size_t>((h ^ (h >> 29)) & (buckets - 1));
  };
  // Counting sort of the candidates by bucket, keeping index order within a bucket: after the
  // fill, bucket b is sorted[end[b − 1] .. end[b]) (from 0 for b = 0).
  std::vector<std::uint32_t> end(buckets, 0);
  // A filter of 16 bits per bucket (16–32 per candidate; a bit set for each candidate's cell, by a
  // second hash of the cell): a query tests its 8 cells here (cache-resident) and reads `end` and
  // `sorted` only when the bit is set. A clear bit means no candidate has that cell, so no sum
  // changes. An isolated gross error has 7 empty neighbour cells; with one bit per bucket (the
  // table's load factor, ~0.8) more than half of them hit a bucket of other cells, each lookup two
  // cache misses (10⁵ outliers among 10⁶ residuals: exact path 12.6–13.8 → 10.5–11.4 ms,
  // docs/BENCHMARKS.md).
  const std::size_t filter_bits = std::max<std::size_t>(64, 16 * buckets);
  int filter_shift = 64;
  for (std::size_t b = filter_bits; b > 1; b >>= 1) --filter_shift;
  const auto filter_bit = [filter_shift](std::int64_t x, std::int64_t y, std::int64_t z) {
    const std::uint64_t h = (static_cast<std::uint64_t>(x) * 0xD6E8FEB86659FD93ull) ^
                            (static_cast<std::uint64_t>(y) * 0xA0761D6478BD642Full) ^
                            (static_cast<std::uint64_t>(z) * 0xE7037ED1A0B428DBull);
    return static_cast<std::size_t>((h * 0x9FB21C651E98DF25ull) >> filter_shift);
  };
  std::vector<std::uint64_t> occupied(filter_bits / 64, 0);
  for (const auto& part : cls.candidates) {
    for (const Candidate& c : part) {
      ++end[hash(c.c[0], c.c[1], c.c[2])];
      const std::size_t bit = filter_bit(c.c[0], c.c[1], c.c[2]);
      occupied[bit >> 6] |= std::uint64_t(1) << (bit & 63);
    }
  }
  std::uint32_t running = 0;
  for (std::uint32_t& e : end) {
    const std::uint32_t in_bucket = e;
    e = running;
    running += in_bucket;
  }
  std::vector<Candidate> sorted(count);
  for (const auto& part : cls.candidates) {
    for (const Candidate& c : part) sorted[end[hash(c.c[0], c.c[1], c.c[2])]++] = c;
  }
  std::vector<std::vector<Candidate>>().swap(cls.candidates);
  const auto count_i = static_cast<std::ptrdiff_t>(count);
  std::vector<double> coords(3 * count);  // coords[3a + k] = u(sorted[a].i, k)
KDEREG_OMP(omp parallel for schedule(static))
  for (std::ptrdiff_t a = 0; a < count_i; ++a) {
    const auto at = static_cast<std::size_t>(a);
    for (int k = 0; k < 3; ++k) coords[3 * at + static_cast<std::size_t>(k)] = u(sorted[at].i, k);
  }
KDEREG_OMP(omp parallel for schedule(dynamic, 1024))
  for (std::ptrdiff_t q = 0; q < count_i; ++q) {
    const Candidate& query = sorted[static_cast<std::size_t>(q)];
    const double* ui = coords.data() + 3 * q;
    // classify()'s kInC test on the same values (reading the flag would be a random access).
    if (has_grid && inBox(ui, g.lo, g.hi)) continue;
    // The box [u − cut, u + cut] spans the cell of u and the neighbour on the nearer side.
    std::int64_t c0[3], c1[3];
    for (int k = 0; k < 3; ++k) {
      const double t = ui[k] * inv_side;
      c0[k] = floorToInt(t);
      c1[k] = t - static_cast<double>(c0[k]) < 0.5 ? c0[k] - 1 : c0[k] + 1;
      if (c1[k] < c0[k]) std::swap(c0[k], c1[k]);
    }
    double s = 0.0;
    for (std::int64_t z = c0[2]; z <= c1[2]; ++z) {
      for (std::int64_t y = c0[1]; y <= c1[1]; ++y) {
        for (std::int64_t x = c0[0]; x <= c1[0]; ++x) {
          const std::size_t bit = filter_bit(x, y, z);
          if (!((occupied[bit >> 6] >> (bit & 63)) & 1)) continue;
          const std::size_t bk = hash(x, y, z);
          for (std::uint32_t a = bk == 0 ? 0 : end[bk - 1]; a < end[bk]; ++a) {
            const Candidate& e = sorted[a];
            if (e.c[0] != x || e.c[1] != y || e.c[2] != z) continue;
            if (e.i == query.i && leave_one_out) continue;
            const double* ue = coords.data() + 3 * static_cast<std::size_t>(a);
            const double dx = ue[0] - ui[0], dy = ue[1] - ui[1], dz = ue[2] - ui[2];
            if (std::abs(dx) > cut || std::abs(dy) > cut || std::abs(dz) > cut) continue;
            // libm's exp here, not detail::gaussianKernel: in this scalar, gather-bound loop the
            // polynomial's serial chain is slower than glibc's table-driven exp.
            s += std::exp(-0.5 * (dx * dx + dy * dy + dz * dz));
          }
        }
      }
    }
    sums(query.i) = s;
  }
  return static_cast<Eigen::Index>(cls.outer);
}

// Residuals per call of interpolate() (a multiple of the widest vector, 8 lanes).
constexpr Eigen::Index kInterpolationBlock = 4096;

// For every residual i in [begin, end) inside C: sums[i] = the tricubic interpolation of the
// convolved grid at u_i, minus its own binned contribution (exact: the taps k0, k1, k2 between its
// two binning nodes and the interpolation nodes, per axis), floored at 0, plus `self`. Returns the
// count. Written without early exits so that the loop over i vectorises (8 residuals per AVX-512
// vector, grid values gathered); every lane does the scalar operations in the scalar order, so
// each clone gives the same values (the file is built with -ffp-contract=off).
KDEREG_TARGET_CLONES
Eigen::Index interpolate(const Grid& g, const Scaled& u, const double* __restrict grid, double k0,
                         double k1, double k2, const std::uint8_t* __restrict flags,
                         Eigen::Index begin, Eigen::Index end, double self,
                         double* __restrict sums) {
  const Eigen::Index nx = g.n[0], nxy = g.n[0] * g.n[1];
  Eigen::Index count = 0;
  for (Eigen::Index i = begin; i < end; ++i) {
    const bool in = (flags[i] & kInC) != 0;
    Eigen::Index c[3];
    double w[3][4];
    double own = 1.0;
#pragma GCC unroll 3
    for (int k = 0; k < 3; ++k) {
      // cell() of a residual in C, whose stencil c − 1 .. c + 2 lies inside the grid: the clamp
      // to [1, n − 3] changes nothing there; it keeps the others' reads inside the grid (their
      // sums are kept below).
      double x = 0.0;
      const double t = std::min(std::max(gridCoordinate(g, u, i, k), 1.0),
                                static_cast<double>(g.n[k] - 3));
      c[k] = splitCoordinate(g, k, t, x);
      // Cubic Lagrange weights on nodes c − 1 .. c + 2.
      w[k][0] = -x * (x - 1.0) * (x - 2.0) / 6.0;
      w[k][1] = (x + 1.0) * (x - 1.0) * (x - 2.0) / 2.0;
      w[k][2] = -(x + 1.0) * x * (x - 2.0) / 2.0;
      w[k][3] = (x + 1.0) * x * (x - 1.0) / 6.0;
      // Own contribution on this axis: binned mass (1 − x, x) on nodes (c, c + 1), kernel taps
      // between them and the interpolation nodes.
      const double m0 = 1.0 - x, m1 = x;
      own *= w[k][0] * (m0 * k1 + m1 * k2) + w[k][1] * (m0 * k0 + m1 * k1) +
             w[k][2] * (m0 * k1 + m1 * k0) + w[k][3] * (m0 * k2 + m1 * k1);
    }
    double v = 0.0;
#pragma GCC unroll 4
    for (int dz = 0; dz < 4; ++dz) {
#pragma GCC unroll 4
      for (int dy = 0; dy < 4; ++dy) {
        const Eigen::Index row = (c[2] - 1 + dz) * nxy + (c[1] - 1 + dy) * nx + (c[0] - 1);
        const double line = w[0][0] * grid[row] + w[0][1] * grid[row + 1] +
                            w[0][2] * grid[row + 2] + w[0][3] * grid[row + 3];
        v += w[2][dz] * w[1][dy] * line;
      }
    }
    const double value = std::max(v - own, 0.0) + self;
    const double before = sums[i];
    sums[i] = in ? value : before;
    count += in ? 1 : 0;
  }
  return count;
}

}  // namespace

Eigen::VectorXd densityWeightsExact(const Points& residuals, const Eigen::Vector3d& h,
                                    bool leave_one_out) {
  checkArgs(residuals, h, leave_one_out, "densityWeightsExact");
  const Eigen::Index n = residuals.cols();
  // Scaled residuals as three contiguous rows, so that a row of kernel values is one vector loop
  // (detail::gaussianKernelRowSum), each row padded with kKernelPad zeros for its whole vectors.
  Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor> u =
      Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>::Zero(3, n + detail::kKernelPad);
  u.leftCols(n) = h.cwiseInverse().asDiagonal() * residuals;
  const double* x = u.row(0).data();
  const double* y = u.row(1).data();
  const double* z = u.row(2).data();
  Eigen::VectorXd f(n);
  const double self = leave_one_out ? 0.0 : 1.0;
  const auto row_buffer = static_cast<std::size_t>(n + detail::kKernelPad);
  if (n < kParallelExactRows) {
    // Symmetric sum: each kernel value once, added to both rows.
    f.setConstant(self);
    std::vector<double> k(row_buffer);
    for (Eigen::Index i = 0; i + 1 < n; ++i) {
      const Eigen::Index m = n - i - 1;
      f(i) += detail::gaussianKernelRowSum(x + i + 1, y + i + 1, z + i + 1, m, x[i], y[i], z[i],
                                           k.data(), f.data() + i + 1);
    }
  } else {
KDEREG_OMP(omp parallel)
    {
      std::vector<double> k(row_buffer);
KDEREG_OMP(omp for schedule(dynamic, 32))
      for (Eigen::Index i = 0; i < n; ++i) {
        // Row i without its own kernel, as two runs: j < i and j > i.
        double s =
            self + detail::gaussianKernelRowSum(x, y, z, i, x[i], y[i], z[i], k.data(), nullptr);
        const Eigen::Index m = n - i - 1;
        s += detail::gaussianKernelRowSum(x + i + 1, y + i + 1, z + i + 1, m, x[i], y[i], z[i],
                                          k.data(), nullptr);
        f(i) = s;
      }
    }
  }
  return f * normaliser(n, h, leave_one_out);
}

Eigen::VectorXd densityWeightsBinned(const Points& residuals, const Eigen::Vector3d& h,
                                     bool leave_one_out, const BinnedDensityOptions& options,
                                     BinnedDensityStats* stats) {
  checkArgs(residuals, h, leave_one_out, "densityWeightsBinned");
  if (!(options.cells_per_bandwidth >= 0.5 && options.cells_per_bandwidth <= 16.0) ||
      !(options.truncation >= 2.0 && options.truncation <= 10.0) ||
      !(options.bulk_extent > 0.0) || !std::isfinite(options.bulk_extent) ||
      options.max_grid_nodes < 64 || !(options.grow_tail >= 0.0 && options.grow_tail < 0.5) ||
      !(options.grow_nodes_per_residual >= 0.0) ||
      !std::isfinite(options.grow_nodes_per_residual)) {
    std::ostringstream msg;
    msg << "kdereg::densityWeightsBinned: need cells_per_bandwidth in [0.5, 16] (is "
        << options.cells_per_bandwidth << "), truncation in [2, 10] (is " << options.truncation
        << "), bulk_extent > 0 (is " << options.bulk_extent << "), max_grid_nodes >= 64 (is "
        << options.max_grid_nodes << "), grow_tail in [0, 0.5) (is " << options.grow_tail
        << ") and grow_nodes_per_residual >= 0 (is " << options.grow_nodes_per_residual << ")";
    throw InvalidInput(msg.str());
  }
  const Eigen::Index n = residuals.cols();
  if (n > static_cast<Eigen::Index>(UINT32_MAX)) {
    throw InvalidInput("kdereg::densityWeightsBinned: " + std::to_string(n) +
                       " residuals are more than 2^32 - 1");
  }
  const Scaled u{residuals.data(), {1.0 / h(0), 1.0 / h(1), 1.0 / h(2)}};

  Grid g;
  g.delta = 1.0 / options.cells_per_bandwidth;
  g.inv_delta = options.cells_per_bandwidth;
  g.half = static_cast<Eigen::Index>(std::ceil(options.truncation / g.delta - 1e-9));
  g.margin = g.half + 1;
  bulkBox(u, n, options, g);
  // Shrink C to the residuals inside it (min and max are exact: any split over threads gives the
  // same box).
  double lo0 = HUGE_VAL, lo1 = HUGE_VAL, lo2 = HUGE_VAL, hi0 = -HUGE_VAL, hi1 = -HUGE_VAL,
         hi2 = -HUGE_VAL;
KDEREG_OMP(omp parallel for schedule(static) reduction(min : lo0, lo1, lo2) reduction(max : hi0, hi1, hi2))
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!inBox(u, i, g.lo, g.hi)) continue;
    const double x = u(i, 0), y = u(i, 1), z = u(i, 2);
    lo0 = std::min(lo0, x), lo1 = std::min(lo1, y), lo2 = std::min(lo2, z);
    hi0 = std::max(hi0, x), hi1 = std::max(hi1, y), hi2 = std::max(hi2, z);
  }
  const double lo[3] = {lo0, lo1, lo2}, hi[3] = {hi0, hi1, hi2};
  Eigen::VectorXd sums = Eigen::VectorXd::Zero(n);
  const bool has_grid = lo[0] <= hi[0];
  if (!has_grid) {
    // No residual in the bulk box (cannot happen for a box about the median; kept for safety).
    for (int k = 0; k < 3; ++k) g.lo[k] = g.hi[k] = HUGE_VAL;
  } else {
    for (int k = 0; k < 3; ++k) {
      g.lo[k] = lo[k];
      g.hi[k] = hi[k];
      const auto cells = static_cast<Eigen::Index>(std::max(1.0, std::ceil((hi[k] - lo[k]) / g.delta)));
      g.n[k] = cells + 1 + 2 * g.margin;
      g.origin[k] = lo[k] - static_cast<double>(g.margin) * g.delta;
    }
  }
  Classified cls = classify(g, u, n, options.truncation, has_grid);
  // The exact path first: it needs only the candidates, which are freed before the grid is made
  // (the two never take memory at the same time).
  const Eigen::Index exact =
      exactOutside(u, g, has_grid, options.truncation, cls, leave_one_out, sums);
  if (stats) stats->exact = exact;
  std::vector<std::vector<Candidate>>().swap(cls.candidates);
  if (has_grid) {
    const std::vector<std::uint8_t>& flags = cls.flags;
    std::vector<double> grid(static_cast<std::size_t>(g.size()), 0.0);
    bin(g, u, n, flags, grid);

    const double hg2 =
        options.variance_matched ? 1.0 - g.delta * g.delta / 6.0 : 1.0;  // scaled units
    std::vector<double> taps(static_cast<std::size_t>(g.half + 1));
    for (Eigen::Index t = 0; t <= g.half; ++t) {
      const double x = static_cast<double>(t) * g.delta;
      // Scaled by h / h_g so the shrunk kernel keeps the mass of the Gaussian of width h.
      taps[static_cast<std::size_t>(t)] =
          x <= options.truncation + 1e-12 ? std::exp(-0.5 * x * x / hg2) / std::sqrt(hg2) : 0.0;
    }
    convolve(g, taps, grid);
    const double k0 = taps[0], k1 = taps[1], k2 = taps[2];
    Eigen::Index interpolated = 0;
    const Eigen::Index blocks = (n + kInterpolationBlock - 1) / kInterpolationBlock;
KDEREG_OMP(omp parallel for schedule(static) reduction(+ : interpolated))
    for (Eigen::Index blk = 0; blk < blocks; ++blk) {
      const Eigen::Index first = blk * kInterpolationBlock;
      interpolated += interpolate(g, u, grid.data(), k0, k1, k2, flags.data(), first,
                                  std::min(n, first + kInterpolationBlock),
                                  leave_one_out ? 0.0 : 1.0, sums.data());
    }
    if (stats) {
      for (int k = 0; k < 3; ++k) stats->grid_nodes[k] = g.n[k];
      stats->binned = 0;
      for (const std::uint8_t f : flags) stats->binned += (f & kInGrid) ? 1 : 0;
      stats->interpolated = interpolated;
    }
  }
  sums *= normaliser(n, h, leave_one_out);
  return sums;
}

Eigen::VectorXd evaluateDensity(const Points& residuals, const Eigen::Vector3d& h,
                                const DensityParams& params) {
  switch (params.evaluator) {
    case DensityEvaluator::Exact:
      return densityWeightsExact(residuals, h, params.leave_one_out);
    case DensityEvaluator::Binned:
      return densityWeightsBinned(residuals, h, params.leave_one_out);
    case DensityEvaluator::Auto:
      break;
  }
  if (residuals.cols() >= kBinnedDensityMinResiduals) {
    return densityWeightsBinned(residuals, h, params.leave_one_out);
  }
  return densityWeightsExact(residuals, h, params.leave_one_out);
}

}  // namespace kdereg

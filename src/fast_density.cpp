// SPDX-License-Identifier: BSD-3-Clause
// The binned evaluator (densityWeightsBinned(): bulk box, linear binning, separable convolution,
// tricubic interpolation with the exact self term; its exact paths are in fast_density_exact.cpp)
// and evaluateDensity(), which picks the evaluator.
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

#include "fast_density_detail.h"
#include "kdereg/errors.h"
#include "parallel.h"
#include "robust_stats.h"
#include "fixed_point.h"
#include "sampling.h"
#include "target_clones.h"

namespace kdereg {
namespace {

using detail::binned::Candidate;
using detail::binned::cell;
using detail::binned::checkArgs;
using detail::binned::classify;
using detail::binned::Classified;
using detail::binned::exactOutside;
using detail::binned::gridCoordinate;
using detail::binned::Grid;
using detail::binned::inBox;
using detail::binned::kInC;
using detail::binned::kInGrid;
using detail::binned::normaliser;
using detail::binned::Scaled;
using detail::binned::splitCoordinate;

constexpr Eigen::Index kSubsample = 4096;            // residuals used for the bulk box

using detail::kMadToSigma;
constexpr const char* kWhere = "kdereg::densityWeightsBinned";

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

// SPDX-License-Identifier: BSD-3-Clause
// The exact evaluator (densityWeightsExact(), O(n²)) and the exact path of the binned one: the
// exact truncated sums by cell list for the residuals outside the density grid.
#include "kdereg/fast_density.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "fast_density_detail.h"
#include "gaussian_kernel.h"
#include "kdereg/errors.h"
#include "parallel.h"

namespace kdereg {
namespace {

constexpr double kTwoPiPow1_5 = 15.749609945722419;  // (2π)^{3/2}
constexpr Eigen::Index kParallelExactRows = 2048;    // exact sum: threads from this n on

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

}  // namespace

namespace detail::binned {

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

namespace {

// A residual of the exact path's cell list: its cell of side 2 · cut-off, its index, and whether
// it is a query (off the grid).
struct Candidate {
  std::int32_t c[3];
  std::uint32_t i;  // densityWeightsBinned() takes at most 2³² − 1 residuals
  std::uint8_t query;
};

// The candidates, collected with their cells in index order (each thread takes one contiguous
// range and the ranges are joined in order), and the count of queries.
struct Classified {
  std::vector<std::vector<Candidate>> candidates;  // per thread range, in range order
  std::size_t outer = 0;
};

bool inBox(const Scaled& u, Eigen::Index i, const double* lo, const double* hi) {
  for (int k = 0; k < 3; ++k) {
    const double v = u(i, k);
    if (!(v >= lo[k] && v <= hi[k])) return false;
  }
  return true;
}

Classified classify(const Scaled& u, Eigen::Index n, const std::uint8_t* outside,
                    const double* in_lo, const double* in_hi, double cut) {
  const bool has_inner = in_lo[0] < in_hi[0] && in_lo[1] < in_hi[1] && in_lo[2] < in_hi[2];
  const double inv_side = 1.0 / (2.0 * cut);
  Classified out;
  std::vector<std::vector<Candidate>>& parts = out.candidates;
  std::size_t outer = 0;
KDEREG_OMP(omp parallel reduction(+ : outer) if (n >= kParallelMinItems))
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
      const bool query = outside[i] != 0;
      if (query || !has_inner || !inBox(u, i, in_lo, in_hi)) {
        Candidate c;
        for (int k = 0; k < 3; ++k) c.c[k] = floorToInt(u(i, k) * inv_side);
        c.i = static_cast<std::uint32_t>(i);
        c.query = query ? 1 : 0;
        mine.push_back(c);
        outer += query ? 1 : 0;
      }
    }
    parts[static_cast<std::size_t>(tid)] = std::move(mine);
  }
  out.outer = outer;
  return out;
}

}  // namespace

// Exact truncated sums for the residuals outside the grid, against every residual within the
// truncation box: candidates are the residuals outside the grid's interior shrunk by the cut-off
// (and every query), kept in a hashed
// cell list with cells of side 2 · cut-off, so a query box meets at most 2 cells per axis (8 in
// all). Buckets are filled in index order (counting sort) and entries carry their exact cell, so
// the sums have a fixed order and no entry is counted twice. Once sorted (and cls.candidates
// freed), the candidates' scaled coordinates are copied next to them in bucket order (24 bytes
// each), and the queries (candidates outside C) are visited in that order: a query's own cell
// and its coordinates are read from memory next to it, instead of one gather into the residuals
// (a cache miss at 10⁵ candidates) per entry. Which thread sums which query changes no sum.
Eigen::Index exactOutside(const Scaled& u, Eigen::Index n, const std::uint8_t* outside,
                          const double* inner_lo, const double* inner_hi, double cut,
                          bool leave_one_out, Eigen::VectorXd& sums) {
  Classified cls = classify(u, n, outside, inner_lo, inner_hi, cut);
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
    if (!query.query) continue;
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

}  // namespace detail::binned

Eigen::VectorXd densityWeightsExact(const Points& residuals, const Eigen::Vector3d& h,
                                    bool leave_one_out) {
  detail::binned::checkArgs(residuals, h, leave_one_out, "densityWeightsExact");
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
  return f * detail::binned::normaliser(n, h, leave_one_out);
}

}  // namespace kdereg

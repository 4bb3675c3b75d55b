// SPDX-License-Identifier: BSD-3-Clause
// The one binned density grid (density_grid.h).
#include "density_grid.h"

#include <algorithm>
#include <cmath>

#include "fixed_point.h"
#include "parallel.h"
#include "robust_stats.h"
#include "target_clones.h"

namespace kdereg::detail {
namespace {

// Deposits in fixed point: 2³² parts per unit of mass (fewer for more than 9.3·10⁸ residuals).
constexpr int kFixedPointShift = 32;
// Residuals the grid's box is taken from: 1024 to 2047 of the round's sample (one per window): the
// box is a size, its quantiles need no more, and the selections cost the same as one median of the
// full sample.
constexpr Index kGridSample = 1024;

// One axis of the convolution as rows of `width` contiguous values: row i of `out` is
// taps[0]·row i + Σ_{j=1..reach} taps[j]·(row i−j + row i+j) of `in` (rows beyond the ends are
// zero), for rows 0 … len−1 at `pitch` apart. `nonzero[i]` says whether row i of `in` has a
// non-zero value: zero rows are left out of the sums (adding their zeros would change no value),
// and an output row with none in reach is zero (`out_nonzero[i]` says which are not). The inner
// loops run along the rows and vectorise; each node's terms are added in the order of j, whatever
// the axis.
KDEREG_TARGET_CLONES
void convolveRows(const double* __restrict in, double* __restrict out, Index len, Index width,
                  Index pitch, const double* __restrict taps, int reach,
                  const std::uint8_t* __restrict nonzero, std::uint8_t* __restrict out_nonzero) {
  for (Index i = 0; i < len; ++i) {
    double* __restrict o = out + i * pitch;
    bool any = false;
    for (Index j = std::max<Index>(0, i - reach); j <= std::min<Index>(len - 1, i + reach); ++j) {
      any = any || nonzero[j] != 0;
    }
    out_nonzero[i] = any ? 1 : 0;
    if (!any) {
      for (Index x = 0; x < width; ++x) o[x] = 0.0;
      continue;
    }
    const double* __restrict c = in + i * pitch;
    const double t0 = taps[0];
    if (nonzero[i]) {
      for (Index x = 0; x < width; ++x) o[x] = t0 * c[x];
    } else {
      for (Index x = 0; x < width; ++x) o[x] = 0.0;
    }
    for (int j = 1; j <= reach; ++j) {
      const double t = taps[j];
      const bool lo = i - j >= 0 && nonzero[i - j], hi = i + j < len && nonzero[i + j];
      const double* __restrict a = in + (i - j) * pitch;
      const double* __restrict b = in + (i + j) * pitch;
      if (lo && hi) {
        for (Index x = 0; x < width; ++x) o[x] += t * (a[x] + b[x]);
      } else if (lo) {
        for (Index x = 0; x < width; ++x) o[x] += t * a[x];
      } else if (hi) {
        for (Index x = 0; x < width; ++x) o[x] += t * b[x];
      }
    }
  }
}

// The first axis, along which the values are contiguous: each line is copied into a buffer padded
// with `reach` zeros on both sides, then convolved with the loop over the line innermost. Returns
// whether the line has a non-zero value (a zero line stays zero).
KDEREG_TARGET_CLONES
bool convolveLine(const double* __restrict in, double* __restrict out, Index len,
                  const double* __restrict taps, int reach, double* __restrict pad) {
  bool any = false;
  for (Index x = 0; x < len; ++x) any |= in[x] != 0.0;
  if (!any) {
    for (Index x = 0; x < len; ++x) out[x] = 0.0;
    return false;
  }
  for (int j = 0; j < reach; ++j) pad[j] = 0.0, pad[len + reach + j] = 0.0;
  for (Index x = 0; x < len; ++x) pad[x + reach] = in[x];
  const double* __restrict c = pad + reach;
  const double t0 = taps[0];
  for (Index x = 0; x < len; ++x) out[x] = t0 * c[x];
  for (int j = 1; j <= reach; ++j) {
    const double t = taps[j];
    for (Index x = 0; x < len; ++x) out[x] += t * (c[x - j] + c[x + j]);
  }
  return true;
}

}  // namespace

DensityGrid gridFor(const Points& sample, const Eigen::Vector3d& h, Index m,
                    const BinnedDensityOptions& o) {
  DensityGrid g;
  const Index max_nodes = o.max_grid_nodes;
  const double grow_budget = o.grow_nodes_per_residual * static_cast<double>(m);
  const double budget = std::min(grow_budget, static_cast<double>(max_nodes));
  double box[2][3], grown[2][3];
  const Index step = std::max<Index>(1, sample.cols() / kGridSample);
  std::vector<double> v(static_cast<std::size_t>((sample.cols() + step - 1) / step));
  for (int k = 0; k < 3; ++k) {
    for (std::size_t j = 0; j < v.size(); ++j) v[j] = sample(k, static_cast<Index>(j) * step);
    constexpr const char* kWhere = "kdereg::estimate";
    const double med = detail::upperMedian(v, kWhere);
    // The tails' quantiles on their side of the median only (the same values).
    const std::size_t mid = v.size() / 2;
    const double lo_q =
        detail::valueOfRankBeside(v, detail::lowerQuantileRank(v.size(), o.grow_tail), mid);
    const double hi_q =
        detail::valueOfRankBeside(v, detail::lowerQuantileRank(v.size(), 1.0 - o.grow_tail), mid);
    for (double& x : v) x = std::abs(x - med);
    const double sigma = std::max(detail::kMadToSigma * detail::upperMedian(v, kWhere), h(k));
    box[0][k] = med - o.bulk_extent * sigma;
    box[1][k] = med + o.bulk_extent * sigma;
    grown[0][k] = std::min(box[0][k], lo_q);
    grown[1][k] = std::max(box[1][k], hi_q);
  }
  const double margin = o.margin;  // bandwidths
  const auto nodesOf = [&](const double (*b)[3], Index* out) {
    double total = 1.0;
    for (int k = 0; k < 3; ++k) {
      const double span = (b[1][k] - b[0][k]) / h(k) + 2.0 * margin;
      out[k] = static_cast<Index>(std::ceil(span * o.cells_per_bandwidth)) + 2;
      total *= static_cast<double>(out[k]);
    }
    return total;
  };
  Index count[3];
  const double (*chosen)[3] = grown;
  if (nodesOf(grown, count) > budget) chosen = box;
  double lo[3], hi[3];
  for (int k = 0; k < 3; ++k) lo[k] = chosen[0][k], hi[k] = chosen[1][k];
  double total = nodesOf(chosen, count);
  if (total > static_cast<double>(max_nodes)) {
    // Shrink about the centre: the grid keeps the densest part, the rest lies outside it.
    const double f = std::cbrt(static_cast<double>(max_nodes) / total);
    for (int k = 0; k < 3; ++k) {
      const double c = 0.5 * (lo[k] + hi[k]);
      const double half = 0.5 * (hi[k] - lo[k]) * f;
      lo[k] = c - half;
      hi[k] = c + half;
    }
  }
  for (int k = 0; k < 3; ++k) {
    const double spacing = h(k) / o.cells_per_bandwidth;
    g.inv[k] = 1.0 / spacing;
    g.lo[k] = lo[k] - margin * h(k) - spacing;
    g.n[k] = std::max<Index>(
        2, static_cast<Index>(std::ceil((hi[k] - lo[k] + 2.0 * margin * h(k)) / spacing)) + 3);
  }
  return g;
}

GridTaps tapsFor(const DensityGrid& grid, const Eigen::Vector3d& h, const BinnedDensityOptions& o) {
  GridTaps t;
  for (int k = 0; k < 3; ++k) {
    const double spacing = 1.0 / grid.inv[k];
    const double added = o.cubic_interpolation ? 6.0 : 3.0;  // Δ² / added
    const double hg2 = o.variance_matched
                           ? std::max(h(k) * h(k) - spacing * spacing / added, 0.25 * h(k) * h(k))
                           : h(k) * h(k);
    const double scale = h(k) / std::sqrt(hg2);
    const int reach = static_cast<int>(std::ceil(o.truncation * h(k) / spacing));
    t.g[k].resize(static_cast<std::size_t>(reach + 1));
    for (int j = 0; j <= reach; ++j) {
      const double x = j * spacing;
      t.g[k][static_cast<std::size_t>(j)] = scale * std::exp(-0.5 * x * x / hg2);
    }
  }
  return t;
}

double depositUnit(std::uint64_t n) {
  return std::ldexp(1.0, fixedPointShift(n, kFixedPointShift));
}

void countsToValues(const std::vector<std::vector<std::int64_t>>& counts, int threads,
                    Index nodes, double unit, std::vector<double>& values) {
  const std::int64_t* total = counts[0].data();
  values.resize(static_cast<std::size_t>(nodes));
  double* out = values.data();
KDEREG_OMP(omp parallel for schedule(static) if (nodes >= kParallelMinItems))
  for (Index j = 0; j < nodes; ++j) {
    std::int64_t sum = total[j];
    for (int c = 1; c < threads; ++c) sum += counts[static_cast<std::size_t>(c)][static_cast<std::size_t>(j)];
    out[j] = static_cast<double>(sum) / unit;
  }
}

void convolveGrid(std::vector<double>& values, std::vector<double>& other,
                  std::vector<std::uint8_t>& rows, const DensityGrid& g, const GridTaps& taps) {
  const Index n0 = g.n[0], n1 = g.n[1], n2 = g.n[2];
  const Index plane = n0 * n1;
  other.resize(values.size());
  rows.resize(static_cast<std::size_t>(2 * n1 * n2));
  std::uint8_t* rows_a = rows.data();            // rows of the input of axes 0 and 2
  std::uint8_t* rows_b = rows.data() + n1 * n2;  // rows of the input of axis 1
  [[maybe_unused]] const bool parallel = g.nodes() >= kParallelMinItems;
  {  // axis 0: values → other
    const double* in = values.data();
    double* out = other.data();
    const int reach = static_cast<int>(taps.g[0].size()) - 1;
    const Index lines = n1 * n2;
KDEREG_OMP(omp parallel if (parallel))
    {
      std::vector<double> pad(static_cast<std::size_t>(n0 + 2 * reach));
KDEREG_OMP(omp for schedule(static))
      for (Index l = 0; l < lines; ++l) {
        rows_b[l] = convolveLine(in + l * n0, out + l * n0, n0, taps.g[0].data(), reach,
                                 pad.data()) ? 1 : 0;
      }
    }
  }
  {  // axis 1: other → values, rows of n0 within each plane
    const double* in = other.data();
    double* out = values.data();
    const int reach = static_cast<int>(taps.g[1].size()) - 1;
KDEREG_OMP(omp parallel for schedule(static) if (parallel))
    for (Index z = 0; z < n2; ++z) {
      convolveRows(in + z * plane, out + z * plane, n1, n0, n0, taps.g[1].data(), reach,
                   rows_b + z * n1, rows_a + z * n1);
    }
  }
  {  // axis 2: values → other, rows of whole planes, split into column ranges
    const double* in = values.data();
    double* out = other.data();
    const int reach = static_cast<int>(taps.g[2].size()) - 1;
    constexpr Index kColumns = 512;
    const Index parts = (plane + kColumns - 1) / kColumns;
KDEREG_OMP(omp parallel if (parallel))
    {
      std::vector<std::uint8_t> nonzero(static_cast<std::size_t>(n2)), unused(static_cast<std::size_t>(n2));
KDEREG_OMP(omp for schedule(static))
      for (Index part = 0; part < parts; ++part) {
        const Index x0 = part * kColumns;
        const Index width = std::min(kColumns, plane - x0);
        // The part's columns lie in the rows y0 … y1 of each plane.
        const Index y0 = x0 / n0, y1 = (x0 + width - 1) / n0;
        for (Index z = 0; z < n2; ++z) {
          std::uint8_t any = 0;
          for (Index y = y0; y <= y1; ++y) any |= rows_a[z * n1 + y];
          nonzero[static_cast<std::size_t>(z)] = any;
        }
        convolveRows(in + x0, out + x0, n2, width, plane, taps.g[2].data(), reach,
                     nonzero.data(), unused.data());
      }
    }
  }
  values.swap(other);
}

}  // namespace kdereg::detail

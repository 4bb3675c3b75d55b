// SPDX-License-Identifier: BSD-3-Clause
// estimate(const PairView&): the estimator on pairs read in place. From
// kStreamMinPairs usable pairs on (and for the settings it covers, see streamable()) every step is
// a pass over the pairs that recomputes the residuals instead of storing them:
//   pass 0       validity of each pair (one state byte), least-squares moments;
//   per round    a bandwidth from a deterministic subsample of residuals; pass A bins the
//                residuals (linear binning, fixed point) on a grid over their bulk; the grid is
//                convolved with the Gaussian; pass B interpolates each residual's density
//                (trilinear, its own kernel removed; a residual outside the grid, which is the
//                bulk's box plus one bandwidth, keeps its self term only) and accumulates
//                the weighted moments of the next fit and the moments of the acceptance start;
//   acceptance   one pass per round: the rule, the moments of the refit on the accepted pairs and
//                of their residual covariance under the refit, the residual norms and flags.
// Below kStreamMinPairs, and for the consensus start, the adaptive final loss and weight capping,
// the pairs are copied into 3×N doubles and estimated by the general path (estimator.cpp).
// Determinism: every floating-point sum is taken per block of kStreamBlock pairs and the
// blocks are added in order; the grid is summed in fixed point; so the thread count changes no
// value.
#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <type_traits>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "acceptance_rule.h"
#include "bandwidth.h"
#include "estimator_detail.h"
#include "fixed_point.h"
#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "kdereg/fast_density.h"
#include "parallel.h"
#include "pass_workspace.h"
#include "rigid_moments.h"
#include "sampling.h"
#include "target_clones.h"

namespace kdereg {

namespace {

using Index = std::ptrdiff_t;
using detail::kPassBlock;

// Usable pairs from which the passes run (the binned density's own switch point).
constexpr Index kStreamMinPairs = kBinnedDensityMinResiduals;
// Pairs per block of the passes (a multiple of the chunk): the unit of the fixed-order sums and
// of the threads' shares, small enough that the smallest sets the passes take are split over
// two threads (10⁴ pairs: 5 blocks).
constexpr Index kStreamBlock = 2048;
// State bits of a pair: usable (finite, index in range, valid prior: in every fit), accepted by
// the rule, sampled (usable with a positive prior: the pairs the bandwidth and the grid's box are
// taken from).
constexpr std::uint8_t kUsable = 1;
constexpr std::uint8_t kAccepted = 2;
constexpr std::uint8_t kSampled = 4;
// Grid: nodes per bandwidth, kernel cut-off in bandwidths, bulk box in robust σ, box growth
// quantile, node budget per pair (as BinnedDensityOptions' defaults).
constexpr double kCellsPerBandwidth = 1.5;
constexpr double kTruncation = 4.0;
constexpr double kBulkExtent = 4.0;
constexpr double kGrowTail = 0.005;
constexpr double kGridMargin = 1.0;  // bandwidths, see gridFor()
constexpr Index kMaxGridNodes = Index(1) << 22;
// Residuals the bandwidth rule and the grid's box are taken from: 4096 to 8191 (the scale's
// relative error is about 1/sqrt(4096) = 1.6%, well inside the rule's own uncertainty), so that
// the medians cost the same at any n.
constexpr Index kStreamSample = 4096;
// Of those, the grid's box is taken from 1024 to 2047 (one per window): the box is a size, its
// quantiles need no more, and the selections cost the same as one median of the full sample.
constexpr Index kGridSample = 1024;
constexpr double kMadToSigma = 1.482602218505602;
// Grid deposits in fixed point: 2³² parts per unit of mass up to 9.3·10⁸ pairs, fewer above
// (fixed_point.h), so that no node count can overflow at any size the view check accepts.
constexpr int kFixedPointShift = 32;

// The pairs of a view as typed pointers.
template <typename S>
struct Typed {
  const S* src;
  const S* tgt;
  Index ss, ts;
  const std::int32_t* si;
  const std::int32_t* ti;
  Index sis, tis;
  const S* prior;
  Index ps;

  explicit Typed(const PairView& v)
      : src(static_cast<const S*>(v.source)), tgt(static_cast<const S*>(v.target)),
        ss(v.source_stride), ts(v.target_stride), si(v.source_index), ti(v.target_index),
        sis(v.source_index_stride), tis(v.target_index_stride),
        prior(static_cast<const S*>(v.prior)), ps(v.prior_stride) {}
  const S* s(Index k) const { return src + (si ? static_cast<Index>(si[k * sis]) : k) * ss; }
  const S* d(Index k) const { return tgt + (ti ? static_cast<Index>(ti[k * tis]) : k) * ts; }
  double w(Index k) const { return prior ? static_cast<double>(prior[k * ps]) : 1.0; }
};

// The current transform, and the pair's coordinates relative to the reference pair.
struct Pose {
  double r[9];
  double t[3];
  explicit Pose(const Eigen::Isometry3d& x) {
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) r[3 * a + b] = x.linear()(a, b);
      t[a] = x.translation()(a);
    }
  }
  void residual(const double* s, const double* d, double* e) const {
    e[0] = r[0] * s[0] + r[1] * s[1] + r[2] * s[2] + t[0] - d[0];
    e[1] = r[3] * s[0] + r[4] * s[1] + r[5] * s[2] + t[1] - d[1];
    e[2] = r[6] * s[0] + r[7] * s[1] + r[8] * s[2] + t[2] - d[2];
  }
};

template <typename S>
inline void load(const Typed<S>& v, Index k, double* s, double* d) {
  const S* a = v.s(k);
  const S* b = v.d(k);
  s[0] = a[0], s[1] = a[1], s[2] = a[2];
  d[0] = b[0], d[1] = b[1], d[2] = b[2];
}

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

// The result of pass 0.
struct Validity {
  Fit fit;
  double count = 0.0;            // usable pairs
  double sampled = 0.0;          // usable pairs with a positive prior
  double sq[3] = {0, 0, 0};      // Σ q over usable pairs (target spread)
  double sqq = 0.0;              // Σ ‖q‖²
  double max_prior = 0.0;
  Index bad_index = -1;          // first pair with an index out of range
  Index bad_prior = -1;          // first usable pair with a negative or non-finite prior
  void add(const Validity& o) {
    fit.add(o.fit);
    count += o.count;
    sampled += o.sampled;
    for (int k = 0; k < 3; ++k) sq[k] += o.sq[k];
    sqq += o.sqq;
    max_prior = std::max(max_prior, o.max_prior);
    if (bad_index < 0) bad_index = o.bad_index;
    if (bad_prior < 0) bad_prior = o.bad_prior;
  }
};

// The density grid of one round: origin, nodes per unit length and node counts per axis (its
// values live in the workspace; chunkCells() maps residuals onto it).
struct Grid {
  double lo[3] = {0, 0, 0};
  double inv[3] = {1, 1, 1};
  Index n[3] = {0, 0, 0};
  Index nodes() const { return n[0] * n[1] * n[2]; }
};

double median(std::vector<double>& v) {
  if (v.empty()) throw InvalidInput("kdereg::estimate: the median of no residuals");
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}
double quantile(std::vector<double>& v, double q) {
  if (v.empty()) throw InvalidInput("kdereg::estimate: a quantile of no residuals");
  const auto at = v.begin() + static_cast<std::ptrdiff_t>(
                                  std::floor(q * static_cast<double>(v.size() - 1)));
  std::nth_element(v.begin(), at, v.end());
  return *at;
}

// The grid of a round from the sampled residuals (every step-th, about kGridSample of them): per
// axis the box median ± kBulkExtent robust σ (1.4826 MAD), grown to the kGrowTail quantiles where
// that keeps at most one node per pair, shrunk about its centre where even the MAD box exceeds
// kMaxGridNodes; then a margin of kGridMargin bandwidths on every side. The margin is not the
// kernel's cut-off: residuals beyond the box are in the tail (beyond 4 σ on an axis), their
// densities under 1 % of the peak, and at 10⁴ pairs the cut-off's margin made 2.1 times the
// nodes (41³ against 32³), the convolution being most of a round's fixed cost.
Grid gridFor(const Points& sample, const Eigen::Vector3d& h, Index m) {
  Grid g;
  const Index budget = std::min<Index>(m, kMaxGridNodes);
  double box[2][3], grown[2][3];
  const Index step = std::max<Index>(1, sample.cols() / kGridSample);
  std::vector<double> v(static_cast<std::size_t>((sample.cols() + step - 1) / step));
  for (int k = 0; k < 3; ++k) {
    for (std::size_t j = 0; j < v.size(); ++j) v[j] = sample(k, static_cast<Index>(j) * step);
    const double med = median(v);
    const double lo_q = quantile(v, kGrowTail);
    const double hi_q = quantile(v, 1.0 - kGrowTail);
    for (double& x : v) x = std::abs(x - med);
    const double sigma = std::max(kMadToSigma * median(v), h(k));
    box[0][k] = med - kBulkExtent * sigma;
    box[1][k] = med + kBulkExtent * sigma;
    grown[0][k] = std::min(box[0][k], lo_q);
    grown[1][k] = std::max(box[1][k], hi_q);
  }
  const double margin = kGridMargin;  // bandwidths
  const auto nodesOf = [&](const double (*b)[3], Index* out) {
    double total = 1.0;
    for (int k = 0; k < 3; ++k) {
      const double span = (b[1][k] - b[0][k]) / h(k) + 2.0 * margin;
      out[k] = static_cast<Index>(std::ceil(span * kCellsPerBandwidth)) + 2;
      total *= static_cast<double>(out[k]);
    }
    return total;
  };
  Index count[3];
  const double (*chosen)[3] = grown;
  if (nodesOf(grown, count) > static_cast<double>(budget)) chosen = box;
  double lo[3], hi[3];
  for (int k = 0; k < 3; ++k) lo[k] = chosen[0][k], hi[k] = chosen[1][k];
  double total = nodesOf(chosen, count);
  if (total > static_cast<double>(kMaxGridNodes)) {
    // Shrink about the centre: the grid keeps the densest part, the rest takes the exact path.
    const double f = std::cbrt(static_cast<double>(kMaxGridNodes) / total);
    for (int k = 0; k < 3; ++k) {
      const double c = 0.5 * (lo[k] + hi[k]);
      const double half = 0.5 * (hi[k] - lo[k]) * f;
      lo[k] = c - half;
      hi[k] = c + half;
    }
  }
  for (int k = 0; k < 3; ++k) {
    const double spacing = h(k) / kCellsPerBandwidth;
    g.inv[k] = 1.0 / spacing;
    g.lo[k] = lo[k] - margin * h(k) - spacing;
    g.n[k] = std::max<Index>(
        2, static_cast<Index>(std::ceil((hi[k] - lo[k] + 2.0 * margin * h(k)) / spacing)) + 3);
  }
  return g;
}

// Separable convolution of the binned counts with the sampled Gaussian of variance h² − Δ²/3 per
// axis (linear binning and linear interpolation each add Δ²/6), scaled to keep the kernel's mass,
// cut off at kTruncation bandwidths. Values are in units of one residual's peak kernel.
struct Taps {
  std::vector<double> g[3];
};
Taps tapsFor(const Grid& grid, const Eigen::Vector3d& h) {
  Taps t;
  for (int k = 0; k < 3; ++k) {
    const double spacing = 1.0 / grid.inv[k];
    const double hg2 = std::max(h(k) * h(k) - spacing * spacing / 3.0, 0.25 * h(k) * h(k));
    const double scale = h(k) / std::sqrt(hg2);
    const int reach = static_cast<int>(std::ceil(kTruncation * h(k) / spacing));
    t.g[k].resize(static_cast<std::size_t>(reach + 1));
    for (int j = 0; j <= reach; ++j) {
      const double x = j * spacing;
      t.g[k][static_cast<std::size_t>(j)] = scale * std::exp(-0.5 * x * x / hg2);
    }
  }
  return t;
}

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

// The separable convolution of the grid's values, axis by axis, between `values` and `other`
// (same size); the result ends in `values`. The rows of n0 values that are zero are tracked from
// axis to axis (`rows`, one flag per row), so that the empty parts of the grid cost one pass.
// Every node's sum is the same for any thread count.
void convolveGrid(std::vector<double>& values, std::vector<double>& other,
                  std::vector<std::uint8_t>& rows, const Grid& g, const Taps& taps) {
  const Index n0 = g.n[0], n1 = g.n[1], n2 = g.n[2];
  const Index plane = n0 * n1;
  other.resize(values.size());
  rows.resize(static_cast<std::size_t>(2 * n1 * n2));
  std::uint8_t* rows_a = rows.data();            // rows of the input of axes 0 and 2
  std::uint8_t* rows_b = rows.data() + n1 * n2;  // rows of the input of axis 1
  const bool parallel = g.nodes() > 8192;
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

// Pairs of one block are handled in chunks of kChunk: loaded (relative to the reference pair) into
// arrays, then residuals, weights and moment sums as loops over the arrays that vectorise (the
// moment sums in vector lanes; their order is fixed by the chunk, so the thread count changes no
// value, while machines with other vector widths differ in the last bits).
constexpr int kChunk = 256;
static_assert(kStreamBlock % kChunk == 0, "blocks are whole chunks");
struct Chunk {
  alignas(64) double p[3][kChunk];
  alignas(64) double q[3][kChunk];
  alignas(64) double e[3][kChunk];
  alignas(64) double w[kChunk];    // weight of each pair in the sums (0: not summed)
  alignas(64) double sel[kChunk];  // 1 for the pairs of the selected set's scatter
  int len = 0;
};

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

// Grid cells of a chunk's residuals: the node index of the cell's lower corner and the fractional
// position per axis; cell = −1 for residuals outside the grid and for pairs with w = 0. Grid
// coordinates are clamped to [−1, top] before the conversion, so it stays in range; indices fit in
// 32 bits (kMaxGridNodes).
struct Cells {
  alignas(64) std::int32_t cell[kChunk];
  alignas(64) double f[3][kChunk];
};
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

// The fixed-point linear-binning masses (in units of 1 / unit) of a chunk's residuals at the 8
// corners of their cells (corner j = dx + 2 dy + 4 dz), in a loop that vectorises.
struct Masses {
  alignas(64) std::int64_t q[8][kChunk];
};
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

// Everything one estimate on a typed view needs across its passes.
template <typename S>
class Passes {
 public:
  Passes(const PairView& view, const Params& params)
      : v_(view), params_(params), n_(static_cast<Index>(view.size)),
        ws_(detail::passWorkspace()), state_(ws_.state), counts_(ws_.counts) {
    state_.assign(view.size, 0);
    blocks_ = (n_ + kStreamBlock - 1) / kStreamBlock;
  }

  // Pass 0: state bytes, least-squares moments, the target spread's sums, the first bad index
  // or prior.
  Validity validate(const PairView& view) {
    const auto inRange = [&](Index k) {
      if (v_.si) {
        const std::int32_t a = v_.si[k * v_.sis];
        if (a < 0 || static_cast<std::size_t>(a) >= view.source_points) return false;
      }
      if (v_.ti) {
        const std::int32_t b = v_.ti[k * v_.tis];
        if (b < 0 || static_cast<std::size_t>(b) >= view.target_points) return false;
      }
      return true;
    };
    const auto finite = [](const double* s, const double* d) {
      return std::isfinite(s[0]) && std::isfinite(s[1]) && std::isfinite(s[2]) &&
             std::isfinite(d[0]) && std::isfinite(d[1]) && std::isfinite(d[2]);
    };
    // Reference pair: the first usable one (its coordinates are the offset of all moments).
    for (Index k = 0; k < n_; ++k) {
      if (!inRange(k)) break;
      double s[3], d[3];
      load(v_, k, s, d);
      if (finite(s, d)) {
        for (int a = 0; a < 3; ++a) p0_[a] = s[a], q0_[a] = d[a];
        break;
      }
    }
    if (!v_.si && !v_.ti && !v_.prior) {
      // Strided pairs without index lists or priors: the chunk is loaded as if usable, and the
      // (rare) non-finite pairs are then marked and zeroed; the unweighted fit moments are also
      // the target spread's sums.
      return blocks([&](Index b, Index e) {
        Validity out;
        Chunk c;
        for (Index k0 = b; k0 < e; k0 += kChunk) {
          const int len = static_cast<int>(std::min<Index>(kChunk, e - k0));
          std::fill(state_.begin() + k0, state_.begin() + k0 + len, kUsable | kSampled);
          loadChunk(k0, len, c);
          const double bad = nonFinite(c);
          if (bad > 0.0) {
            for (int i = 0; i < len; ++i) {
              const bool ok = std::isfinite(c.p[0][i]) && std::isfinite(c.p[1][i]) &&
                              std::isfinite(c.p[2][i]) && std::isfinite(c.q[0][i]) &&
                              std::isfinite(c.q[1][i]) && std::isfinite(c.q[2][i]);
              if (ok) continue;
              state_[static_cast<std::size_t>(k0 + i)] = 0;
              for (int a = 0; a < 3; ++a) c.p[a][i] = 0.0, c.q[a][i] = 0.0;
              c.w[i] = 0.0;
            }
          }
          chunkFit(c, out.fit.v);
        }
        const double* f = out.fit.v;
        out.count = f[0];
        out.sampled = f[0];
        out.sq[0] = f[4], out.sq[1] = f[5], out.sq[2] = f[6];
        out.sqq = f[13] + f[16] + f[18];
        out.max_prior = out.count > 0.0 ? 1.0 : 0.0;
        return out;
      });
    }
    return blocks([&](Index b, Index e) {
      Validity out;
      Chunk c;
      for (Index k0 = b; k0 < e; k0 += kChunk) {
        c.len = static_cast<int>(std::min<Index>(kChunk, e - k0));
        for (int i = 0; i < c.len; ++i) {
          const Index k = k0 + i;
          c.w[i] = 0.0;
          for (int a = 0; a < 3; ++a) c.p[a][i] = 0.0, c.q[a][i] = 0.0;
          if (!inRange(k)) {
            if (out.bad_index < 0) out.bad_index = k;
            continue;
          }
          double s[3], d[3];
          load(v_, k, s, d);
          if (!finite(s, d)) continue;
          const double w = v_.w(k);
          if (!(w >= 0.0) || !std::isfinite(w)) {
            if (out.bad_prior < 0) out.bad_prior = k;
            continue;
          }
          state_[static_cast<std::size_t>(k)] = w > 0.0 ? kUsable | kSampled : kUsable;
          for (int a = 0; a < 3; ++a) c.p[a][i] = s[a] - p0_[a], c.q[a][i] = d[a] - q0_[a];
          out.count += 1.0;
          out.sampled += w > 0.0 ? 1.0 : 0.0;
          for (int a = 0; a < 3; ++a) out.sq[a] += c.q[a][i];
          out.sqq += c.q[0][i] * c.q[0][i] + c.q[1][i] * c.q[1][i] + c.q[2][i] * c.q[2][i];
          out.max_prior = std::max(out.max_prior, w);
          c.w[i] = w;
        }
        chunkFit(c, out.fit.v);
      }
      return out;
    });
  }

  // Residuals under t of a deterministic subsample of the `sampled` pairs with a positive prior
  // (sampling.h: one per window of sampled / kStreamSample of them, all below 2 · kStreamSample).
  Points sampleResiduals(const Eigen::Isometry3d& t, Index sampled) const {
    const Pose x(t);
    const std::vector<Index> picks =
        detail::sampleFlagged(state_.data(), n_, kSampled, sampled, kStreamSample);
    Points e(3, static_cast<Index>(picks.size()));
    for (std::size_t j = 0; j < picks.size(); ++j) {
      double s[3], d[3];
      load(v_, picks[j], s, d);
      x.residual(s, d, e.col(static_cast<Index>(j)).data());
    }
    return e;
  }

  // One density round from transform t: the weighted fit's moments, the acceptance start's
  // moments of the pairs with weight ≥ cut · (bound on the largest weight), the largest weight.
  struct Round {
    Fit fit;
    Scatter selected;
    double max_weight = 0.0;
  };
  // `scatter`: whether to sum the acceptance start's moments (only the last round's are used).
  Round densityRound(const Eigen::Isometry3d& t, const Points& sample, const Eigen::Vector3d& h,
                     Index m, double max_prior, double cut, double* weights_out, bool scatter) {
    Grid g = gridFor(sample, h, m);
    const Index nodes = g.nodes();
    double r[9], c0[3];
    relativePose(t, r, c0);
    // Pass A: linear binning into one fixed-point grid per thread (integer sums are exact in any
    // order); residuals outside the grid are not binned.
    int threads = 1;
#ifdef _OPENMP
    threads = blocks_ > 1 ? omp_get_max_threads() : 1;
#endif
    const double unit =
        std::ldexp(1.0, detail::fixedPointShift(static_cast<std::uint64_t>(n_), kFixedPointShift));
    counts_.resize(static_cast<std::size_t>(threads));
    for (auto& cn : counts_) cn.assign(static_cast<std::size_t>(nodes), 0);
    ws_.largest_grid = std::max(ws_.largest_grid, static_cast<std::size_t>(nodes));
    const std::int32_t n0 = static_cast<std::int32_t>(g.n[0]);
    const std::int32_t n01 = static_cast<std::int32_t>(g.n[0] * g.n[1]);
    const double top[3] = {static_cast<double>(g.n[0] - 1), static_cast<double>(g.n[1] - 1),
                           static_cast<double>(g.n[2] - 1)};
    forBlocks([&](Index, Index b, Index e, int tid) {
      std::int64_t* cnt = counts_[static_cast<std::size_t>(tid)].data();
      Chunk c;
      Cells cells;
      Masses masses;
      for (Index k0 = b; k0 < e; k0 += kChunk) {
        loadChunk(k0, std::min<Index>(kChunk, e - k0), c);
        chunkResiduals(c, r, c0);
        chunkCells(c, g.lo, g.inv, top, n0, n01, cells);
        chunkMasses(cells, c.len, unit, masses);
        for (int i = 0; i < c.len; ++i) {
          if (cells.cell[i] < 0) continue;
          std::int64_t* at = cnt + cells.cell[i];
          at[0] += masses.q[0][i];
          at[1] += masses.q[1][i];
          at[n0] += masses.q[2][i];
          at[n0 + 1] += masses.q[3][i];
          at[n01] += masses.q[4][i];
          at[n01 + 1] += masses.q[5][i];
          at[n01 + n0] += masses.q[6][i];
          at[n01 + n0 + 1] += masses.q[7][i];
        }
      }
    });
    // The threads' counts summed exactly (in integers) and converted to the grid's values.
    const std::int64_t* total = counts_[0].data();
    ws_.values.resize(static_cast<std::size_t>(nodes));
    double* values = ws_.values.data();
    {
      const auto& cs = counts_;
      const int nt = threads;
KDEREG_OMP(omp parallel for schedule(static) if (nodes > 65536))
      for (Index j = 0; j < nodes; ++j) {
        std::int64_t sum = total[j];
        for (int cc = 1; cc < nt; ++cc) sum += cs[static_cast<std::size_t>(cc)][static_cast<std::size_t>(j)];
        values[j] = static_cast<double>(sum) / unit;
      }
    }
    const Taps taps = tapsFor(g, h);
    convolveGrid(ws_.values, ws_.other, ws_.rows, g, taps);
    values = ws_.values.data();
    double grid_max = 0.0;
    for (Index j = 0; j < nodes; ++j) grid_max = std::max(grid_max, values[j]);
    const bool loo = params_.density.leave_one_out;
    const double self_add = loo ? 0.0 : 1.0;
    const double cut_weight = cut * (grid_max + self_add) * max_prior;
    const double g0[3] = {taps.g[0][0], taps.g[1][0], taps.g[2][0]};
    const double g1[3] = {taps.g[0].size() > 1 ? taps.g[0][1] : 0.0,
                          taps.g[1].size() > 1 ? taps.g[1][1] : 0.0,
                          taps.g[2].size() > 1 ? taps.g[2][1] : 0.0};
    // Pass B.
    return blocksIndexed([&](Index, Index b, Index e) {
      Round out;
      Chunk c;
      Cells cells;
      alignas(64) double prior[kChunk];
      for (Index k0 = b; k0 < e; k0 += kChunk) {
        loadChunk(k0, std::min<Index>(kChunk, e - k0), c);
        chunkResiduals(c, r, c0);
        chunkCells(c, g.lo, g.inv, top, n0, n01, cells);
        for (int i = 0; i < c.len; ++i) prior[i] = v_.prior ? v_.w(k0 + i) : 1.0;
        chunkDensity(c, cells, values, n0, n01, g0, g1, self_add, prior);
        double mx = out.max_weight;
        for (int i = 0; i < c.len; ++i) mx = std::max(mx, c.w[i]);
        out.max_weight = mx;
        if (weights_out) std::copy(c.w, c.w + c.len, weights_out + k0);
        chunkFit(c, out.fit.v);
        if (scatter) {
          for (int i = 0; i < c.len; ++i) {
            c.sel[i] = c.w[i] >= cut_weight && c.w[i] > 0.0 ? 1.0 : 0.0;
          }
          chunkScatter(c, out.selected.v);
        }
      }
      return out;
    }, [](Round& a, const Round& o) {
      a.fit.add(o.fit);
      a.selected.add(o.selected);
      a.max_weight = std::max(a.max_weight, o.max_weight);
    });
  }

  // One round of the acceptance rule under t with Σ⁻¹ = `inv`: flags, residual norms, the refit's
  // moments on the accepted pairs (times the prior) and their scatter moments.
  struct Rule {
    Fit fit;
    Scatter scatter;
    double changed = 0.0;
    double accepted = 0.0;
    double sum_r2 = 0.0;    // Σ r² over usable pairs
    double sum_wr2 = 0.0;   // Σ w r² over accepted pairs (w = prior)
    double sum_w = 0.0;
  };
  Rule rule(const Eigen::Isometry3d& t, const Eigen::Matrix3d& inv, double c2, double* norms) {
    double r[9], c0[3];
    relativePose(t, r, c0);
    const double iv[6] = {inv(0, 0), inv(0, 1), inv(0, 2), inv(1, 1), inv(1, 2), inv(2, 2)};
    return blocksIndexed([&](Index, Index b, Index e) {
      Rule out;
      Chunk c;
      alignas(64) double usable[kChunk], prior[kChunk], was[kChunk], now[kChunk];
      for (Index k0 = b; k0 < e; k0 += kChunk) {
        loadChunk(k0, std::min<Index>(kChunk, e - k0), c);
        chunkResiduals(c, r, c0);
        const std::uint8_t* st = state_.data() + k0;
        stateFlags(st, c.len, usable, was);
        if (v_.prior) {
          for (int i = 0; i < c.len; ++i) prior[i] = usable[i] != 0.0 ? v_.w(k0 + i) : 0.0;
        } else {
          std::copy(usable, usable + c.len, prior);
        }
        double sums[5] = {0, 0, 0, 0, 0};
        chunkRule(c, iv, c2, usable, prior, was, now, norms + k0, sums);
        out.changed += sums[0];
        out.accepted += sums[1];
        out.sum_r2 += sums[2];
        out.sum_w += sums[3];
        out.sum_wr2 += sums[4];
        storeAccepted(now, c.len, state_.data() + k0);
        chunkFit(c, out.fit.v);
        chunkScatter(c, out.scatter.v);
      }
      return out;
    }, [](Rule& a, const Rule& o) {
      a.fit.add(o.fit);
      a.scatter.add(o.scatter);
      a.changed += o.changed;
      a.accepted += o.accepted;
      a.sum_r2 += o.sum_r2;
      a.sum_wr2 += o.sum_wr2;
      a.sum_w += o.sum_w;
    });
  }

  // Residual norms under t, and Σ r², Σ w r², Σ w with w = weights.
  struct Norms {
    double sum_r2 = 0.0, sum_wr2 = 0.0, sum_w = 0.0;
  };
  // With fill_prior the weights are first set to the prior of usable pairs, 0 for the others.
  Norms norms(const Eigen::Isometry3d& t, double* weights, double* out_norms,
              bool fill_prior = false) {
    double r[9], c0[3];
    relativePose(t, r, c0);
    return blocksIndexed([&](Index, Index b, Index e) {
      Norms out;
      Chunk c;
      for (Index k0 = b; k0 < e; k0 += kChunk) {
        loadChunk(k0, std::min<Index>(kChunk, e - k0), c);
        chunkResiduals(c, r, c0);
        if (fill_prior) {
          for (int i = 0; i < c.len; ++i) {
            weights[k0 + i] = v_.prior && c.w[i] != 0.0 ? v_.w(k0 + i) : c.w[i];
          }
        }
        double sums[3] = {0, 0, 0};
        chunkNorms(c, weights + k0, out_norms + k0, sums);
        out.sum_r2 += sums[0];
        out.sum_wr2 += sums[1];
        out.sum_w += sums[2];
      }
      return out;
    }, [](Norms& a, const Norms& o) {
      a.sum_r2 += o.sum_r2;
      a.sum_wr2 += o.sum_wr2;
      a.sum_w += o.sum_w;
    });
  }

  const std::vector<std::uint8_t>& state() const { return state_; }
  Eigen::Vector3d p0() const { return Eigen::Vector3d(p0_[0], p0_[1], p0_[2]); }
  Eigen::Vector3d q0() const { return Eigen::Vector3d(q0_[0], q0_[1], q0_[2]); }
  double prior(Index k) const { return v_.w(k); }

 private:
  // Pairs [k0, k0 + len) relative to the reference pair; w = 1 for usable pairs, 0 (and zero
  // coordinates) for the others.
  void loadChunk(Index k0, Index len, Chunk& c) const {
    if (!v_.si && !v_.ti && v_.ss == v_.ts) {
      const double ref[6] = {p0_[0], p0_[1], p0_[2], q0_[0], q0_[1], q0_[2]};
      const S* a = v_.src + k0 * v_.ss;
      const S* b = v_.tgt + k0 * v_.ts;
      const std::uint8_t* st = state_.data() + k0;
      const int n = static_cast<int>(len);
      if constexpr (std::is_same<S, float>::value) {
        if (v_.ss == 4) return loadFloat4(a, b, st, n, ref, c);
        if (v_.ss == 8) return loadFloat8(a, b, st, n, ref, c);
      } else {
        if (v_.ss == 3) return loadDouble3(a, b, st, n, ref, c);
      }
    }
    c.len = static_cast<int>(len);
    for (int i = 0; i < c.len; ++i) {
      const Index k = k0 + i;
      if (!(state_[static_cast<std::size_t>(k)] & kUsable)) {
        for (int a = 0; a < 3; ++a) c.p[a][i] = 0.0, c.q[a][i] = 0.0;
        c.w[i] = 0.0;
        continue;
      }
      const S* s = v_.s(k);
      const S* d = v_.d(k);
      for (int a = 0; a < 3; ++a) {
        c.p[a][i] = static_cast<double>(s[a]) - p0_[a];
        c.q[a][i] = static_cast<double>(d[a]) - q0_[a];
      }
      c.w[i] = 1.0;
    }
  }
  // R and c0 = R p0 + t − q0 of the residual from relative coordinates.
  void relativePose(const Eigen::Isometry3d& t, double* r, double* c0) const {
    const Eigen::Matrix3d& rot = t.linear();
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) r[3 * a + b] = rot(a, b);
    }
    const Eigen::Vector3d c = rot * Eigen::Vector3d(p0_[0], p0_[1], p0_[2]) + t.translation() -
                              Eigen::Vector3d(q0_[0], q0_[1], q0_[2]);
    for (int a = 0; a < 3; ++a) c0[a] = c(a);
  }
  template <typename Pass>
  auto blocks(const Pass& pass) {
    return blocksIndexed([&](Index, Index b, Index e) { return pass(b, e); },
                         [](auto& a, const auto& b) { a.add(b); });
  }
  // pass(block, begin, end) per block, results added in block order.
  template <typename Pass, typename Add>
  auto blocksIndexed(const Pass& pass, const Add& add) {
    using R = decltype(pass(Index(0), Index(0), Index(0)));
    if (blocks_ <= 1) return pass(0, 0, n_);
    std::vector<R> part(static_cast<std::size_t>(blocks_));
KDEREG_OMP(omp parallel for schedule(static, 1))
    for (Index blk = 0; blk < blocks_; ++blk) {
      const Index lo = blk * kStreamBlock;
      part[static_cast<std::size_t>(blk)] = pass(blk, lo, std::min(n_, lo + kStreamBlock));
    }
    R sum = part[0];
    for (std::size_t blk = 1; blk < part.size(); ++blk) add(sum, part[blk]);
    return sum;
  }
  // fn(block, begin, end, thread) per block.
  template <typename Fn>
  void forBlocks(const Fn& fn) {
    if (blocks_ <= 1) {
      fn(0, 0, n_, 0);
      return;
    }
KDEREG_OMP(omp parallel for schedule(static, 1))
    for (Index blk = 0; blk < blocks_; ++blk) {
      int tid = 0;
#ifdef _OPENMP
      tid = omp_get_thread_num();
#endif
      const Index lo = blk * kStreamBlock;
      fn(blk, lo, std::min(n_, lo + kStreamBlock), tid);
    }
  }

  Typed<S> v_;
  const Params& params_;
  Index n_;
  Index blocks_ = 0;
  detail::PassWorkspace& ws_;
  std::vector<std::uint8_t>& state_;
  std::vector<std::vector<std::int64_t>>& counts_;
  double p0_[3] = {0, 0, 0}, q0_[3] = {0, 0, 0};
};

// The settings the passes cover; the others go to the general path.
bool streamable(const Params& p) {
  if (p.max_iterations == 0) return true;
  return !p.consensus.enabled && p.weight_cap == 0.0 &&
         p.density.evaluator != DensityEvaluator::Exact &&
         !(p.acceptance.enabled && p.acceptance.adaptive_loss);
}

// The general path on a copy of the view's pairs (out-of-range indices are errors).
template <typename S>
Result generalPath(const PairView& view, const Params& params) {
  const Typed<S> v(view);
  const Index n = static_cast<Index>(view.size);
  Points s(3, n), d(3, n);
  Eigen::VectorXd w;
  if (view.prior) w.resize(n);
  for (Index k = 0; k < n; ++k) {
    const std::int32_t a = v.si ? v.si[k * v.sis] : 0;
    const std::int32_t b = v.ti ? v.ti[k * v.tis] : 0;
    if ((v.si && (a < 0 || static_cast<std::size_t>(a) >= view.source_points)) ||
        (v.ti && (b < 0 || static_cast<std::size_t>(b) >= view.target_points))) {
      std::ostringstream msg;
      msg << "kdereg::estimate: pair " << k << " indexes point " << (v.si ? a : k) << " -> "
          << (v.ti ? b : k) << ", outside the " << view.source_points << " source and "
          << view.target_points << " target points";
      throw InvalidInput(msg.str());
    }
    const S* ps = v.s(k);
    const S* pd = v.d(k);
    s.col(k) << ps[0], ps[1], ps[2];
    d.col(k) << pd[0], pd[1], pd[2];
    if (view.prior) w(k) = v.w(k);
  }
  return detail::estimatePoints(s, d, params, w);
}

template <typename S>
void streamPath(const PairView& view, const Params& params, Result& result) {
  detail::PassWorkspace& ws = detail::passWorkspace();
  ws.largest_grid = 0;
  const detail::TrimOnExit trim{ws};  // after `passes`, which uses the workspace
  Passes<S> passes(view, params);
  const Validity valid = passes.validate(view);
  const Index n = static_cast<Index>(view.size);
  if (valid.bad_index >= 0 || valid.bad_prior >= 0 || valid.count < kStreamMinPairs ||
      !streamable(params)) {
    // Errors are reported, and small sets estimated, by the general path, as for 3×N input.
    result = generalPath<S>(view, params);
    return;
  }
  const Index m = static_cast<Index>(valid.count);
  // The pairs with a positive prior: the bandwidth rule's n and the subsample's population.
  const Index sampled = static_cast<Index>(valid.sampled);
  // Every field is set below; the per-pair vectors keep their storage when their size matches
  // (every entry is written).
  {
    Eigen::VectorXd weights = std::move(result.weights), residuals = std::move(result.residuals);
    std::vector<bool> accepted = std::move(result.accepted);
    std::vector<Eigen::Vector3d> bandwidths = std::move(result.bandwidths);
    result = Result{};
    result.weights = std::move(weights);
    result.residuals = std::move(residuals);
    result.accepted = std::move(accepted);
    result.accepted.clear();
    result.bandwidths = std::move(bandwidths);
    result.bandwidths.clear();
  }
  result.used_pairs = static_cast<std::size_t>(m);
  result.skipped_nonfinite = static_cast<std::size_t>(n - m);
  const Eigen::Vector3d p0 = passes.p0(), q0 = passes.q0();
  if (!(valid.fit.v[0] > 0.0)) throw DegenerateInput("kdereg::estimate: all prior weights are zero");
  Eigen::Isometry3d t = detail::rigidFromMoments(valid.fit.moments(), p0, q0, params.degeneracy_ratio);
  const double md = static_cast<double>(m);
  const Eigen::Vector3d mean_q(valid.sq[0] / md, valid.sq[1] / md, valid.sq[2] / md);
  const double target_spread = std::sqrt(std::max(valid.sqq / md - mean_q.squaredNorm(), 0.0));
  const double scale_floor = 1e-9 * target_spread;

  result.weights.resize(n);
  result.residuals.resize(n);
  const auto& state = passes.state();

  const bool rounds = params.max_iterations > 0 && m >= params.min_pairs_for_density;
  result.termination = params.max_iterations == 0 ? Termination::LeastSquares
                                                  : (rounds ? Termination::MaxIterations
                                                            : Termination::TooFewPairs);
  result.converged = !rounds;
  const bool accept = params.acceptance.enabled && rounds;
  const double c = params.acceptance.threshold;
  const double cut = std::exp(-0.5 * c * c);
  typename Passes<S>::Round last;
  // Without the acceptance refit the weights are the last successful round's: written to scratch,
  // swapped in when the round's fit succeeds.
  Eigen::VectorXd scratch;
  if (!accept && rounds) scratch = Eigen::VectorXd::Zero(n);
  Eigen::Isometry3d last_from = t;  // the transform the last round's residuals were taken under
  Points last_sample;               // and its bandwidth rule's sample
  bool have_round = false;
  if (rounds) {
    for (int it = 0; it < params.max_iterations; ++it) {
      const Points sample = passes.sampleResiduals(t, sampled);
      const Eigen::Vector3d h =
          detail::bandwidthOfSample(sample, sampled, params.density, scale_floor);
      const bool final_round = it + 1 == params.max_iterations;
      typename Passes<S>::Round round = passes.densityRound(
          t, sample, h, m, valid.max_prior, cut, accept ? nullptr : scratch.data(),
          accept && final_round);
      if (!(round.max_weight > 0.0) || !std::isfinite(round.max_weight)) {
        detail::throwAllWeightsZero(it + 1, h);
      }
      Eigen::Isometry3d next;
      try {
        next = detail::rigidFromMoments(round.fit.moments(), p0, q0, params.degeneracy_ratio);
      } catch (const DegenerateInput&) {
        result.termination = Termination::DegenerateWeights;
        if (accept && have_round) {
          // The kept round was not the final one, so its pass did not sum the acceptance start:
          // that round again, as on an early stop below.
          last.selected = passes.densityRound(last_from, last_sample, result.bandwidths.back(), m,
                                              valid.max_prior, cut, nullptr, true).selected;
        }
        break;
      }
      result.bandwidths.push_back(h);
      result.iterations = it + 1;
      last = round;
      last_from = t;
      if (accept) last_sample = sample;
      have_round = true;
      if (!accept) result.weights = scratch;  // a copy: the result's own storage is kept
      const bool small = detail::roundIsSmall(next, t, params, target_spread);
      t = next;
      result.converged = small;
      if (small && params.early_stop) {
        result.termination = Termination::Converged;
        if (accept && !final_round) {
          // The acceptance start's moments of this round, which the pass above did not sum: the
          // same round again (same transform, sample and bandwidth, so the same grid).
          last.selected = passes.densityRound(last_from, sample, h, m, valid.max_prior, cut,
                                              nullptr, true).selected;
        }
        break;
      }
    }
  }

  if (accept && have_round) {
    const AcceptanceParams& ap = params.acceptance;
    const double c2 = c * c;
    const double kappa = detail::chi5Cdf(c2) / detail::chi3Cdf(c2);
    const Eigen::Matrix3d reg = scale_floor * scale_floor * Eigen::Matrix3d::Identity();
    const std::size_t sel = last.selected.count();
    Eigen::Matrix3d cov;
    if (sel >= 3) {
      cov = detail::shrink(
                last.selected.under(last_from, t, p0) / (static_cast<double>(sel) * kappa), sel,
                ap) + reg;
    } else {
      // No pair reached the cut (the largest weight is only bounded, not known, in the pass):
      // start from a covariance that accepts the bulk, 100 last bandwidths wide.
      const double wide = 100.0 * result.bandwidths.back().maxCoeff();
      cov = Eigen::Matrix3d::Identity() * wide * wide + reg;
    }
    for (int round = 0; round <= ap.max_rounds; ++round) {

      const Eigen::Matrix3d inv = cov.inverse();
      const typename Passes<S>::Rule r = passes.rule(t, inv, c2, result.residuals.data());
      result.accepted_count = static_cast<std::size_t>(r.accepted);
      result.residual_covariance = cov;
      result.rms = std::sqrt(r.sum_r2 / md);
      result.weighted_rms = r.sum_w > 0.0 ? std::sqrt(r.sum_wr2 / r.sum_w) : 0.0;
      if (round > 0 && r.changed <= static_cast<double>(detail::settledChanges(
                                         ap, static_cast<std::size_t>(r.accepted)))) {
        break;
      }
      if (round == ap.max_rounds || r.accepted < 3.0 || !(r.fit.v[0] > 0.0)) break;
      Eigen::Isometry3d next;
      try {
        next = detail::rigidFromMoments(r.fit.moments(), p0, q0, params.degeneracy_ratio);
      } catch (const DegenerateInput&) {
        break;
      }
      const std::size_t acc = r.scatter.count();
      cov = detail::shrink(r.scatter.under(t, next, p0) / (static_cast<double>(acc) * kappa), acc,
                           ap) + reg;
      t = next;
    }
    const double wmax_found = detail::blockSum(
        0, n,
        [&](Index b, Index e) {
          double mx = 0.0;
          for (Index k = b; k < e; ++k) {
            const bool acc = (state[static_cast<std::size_t>(k)] & kAccepted) != 0;
            result.weights(k) = acc ? passes.prior(k) : 0.0;
            mx = std::max(mx, result.weights(k));
          }
          return mx;
        },
        [](double& x, double y) { x = std::max(x, y); });
    // The public bit vector from the state bytes, serially (threads never share its words).
    result.accepted.assign(static_cast<std::size_t>(n), false);
    for (std::size_t k = 0; k < static_cast<std::size_t>(n); ++k) {
      result.accepted[k] = (state[k] & kAccepted) != 0;
    }
    double wmax = wmax_found;
    if (!(wmax > 0.0)) {  // the rule accepted nothing with a positive prior
      for (Index k = 0; k < n; ++k) {
        result.weights(k) = (state[static_cast<std::size_t>(k)] & kUsable) ? passes.prior(k) : 0.0;
      }
      wmax = result.weights.maxCoeff();
      const auto sums = passes.norms(t, result.weights.data(), result.residuals.data());
      result.weighted_rms = std::sqrt(sums.sum_wr2 / sums.sum_w);
    }
    result.weights /= wmax;
  } else {
    const auto sums =
        passes.norms(t, result.weights.data(), result.residuals.data(), !have_round);
    result.rms = std::sqrt(sums.sum_r2 / md);
    result.weighted_rms = std::sqrt(sums.sum_wr2 / sums.sum_w);
    result.weights /= result.weights.maxCoeff();
  }
  result.T_target_source = t;
}

}  // namespace

void estimate(const PairView& pairs, const Params& params, Result& result) {
  detail::validateParams(params);
  detail::validateView(pairs);
  if (pairs.type == PairView::Type::Float) {
    streamPath<float>(pairs, params, result);
  } else {
    streamPath<double>(pairs, params, result);
  }
}

Result estimate(const PairView& pairs, const Params& params) {
  Result result;
  estimate(pairs, params, result);
  return result;
}

}  // namespace kdereg

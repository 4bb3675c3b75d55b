// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Passes<S>: the passes over the pairs of a PairView with coordinates of type S, each a sweep that
// recomputes the residuals it needs instead of storing them (per-pair state: one byte): pass 0
// (validity, least-squares moments), a density round (binning, convolution, interpolation, the
// weighted fit's moments), a round of the acceptance rule, the residual norms. Every sum is taken
// per block of kStreamBlock pairs in chunks of kChunk (pass_kernels.h) and the blocks are added in
// order (detail::blockReduce()); the grid is summed in fixed point; so the thread count changes no
// value. Included by the estimator's driver only. Private to src/.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "density_grid.h"
#include "kdereg/estimator.h"
#include "kdereg/pair_view.h"
#include "parallel.h"
#include "pass_kernels.h"
#include "pass_workspace.h"
#include "sampling.h"

namespace kdereg::detail {

// Pairs per block of the passes (a multiple of the chunk): the unit of the fixed-order sums and
// of the threads' shares (on all threads from kParallelMinItems pairs, 32 blocks).
inline constexpr Index kStreamBlock = 2048;
static_assert(kStreamBlock % kChunk == 0, "blocks are whole chunks");
// Residuals the bandwidth rule and the grid's box are taken from: 4096 to 8191 (the scale's
// relative error is about 1/sqrt(4096) = 1.6%, well inside the rule's own uncertainty), so that
// the medians cost the same at any n.
inline constexpr Index kStreamSample = 4096;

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
struct PassPose {
  double r[9];
  double t[3];
  explicit PassPose(const Eigen::Isometry3d& x) {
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
  double weight() const { return fit.v[0]; }  // Σ prior over usable pairs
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

// Pairs of a view copied into 3×k doubles: the sample the consensus start, the density rounds on
// copied pairs and the adaptive loss' statistics work on (Passes::samplePairs()).
struct PairSample {
  Points s, d;
  Eigen::VectorXd prior;      // empty when the view has no prior
  std::vector<Index> index;   // the view's pair of each column, ascending
};

// Everything one estimate on a typed view needs across its passes.
template <typename S>
class Passes {
 public:
  // The state bytes live in the calling thread's workspace, or in `state` when given (a second
  // Passes alive at the same time, e.g. over the driver's sample, keeps its own; the grids are
  // shared, so the two must not run passes at the same time).
  Passes(const PairView& view, const Params& params, std::vector<std::uint8_t>* state = nullptr)
      : v_(view), params_(params), n_(static_cast<Index>(view.size)),
        ws_(passWorkspace()), state_(state ? *state : ws_.state), counts_(ws_.counts) {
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
    const PassPose x(t);
    const std::vector<Index> picks =
        sampleFlagged(state_.data(), n_, kSampled, sampled, kStreamSample);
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
    const BinnedDensityOptions grid_options = passGridOptions();
    DensityGrid g = gridFor(sample, h, m, grid_options);
    const Index nodes = g.nodes();
    double r[9], c0[3];
    relativePose(t, r, c0);
    // Pass A: linear binning into one fixed-point grid per thread (integer sums are exact in any
    // order, so that no node count can overflow at any size the view check accepts: fixed_point.h);
    // residuals outside the grid are not binned.
    int threads = 1;
#ifdef _OPENMP
    threads = blocks_ > 1 && n_ >= kParallelMinItems ? omp_get_max_threads() : 1;
#endif
    const double unit = depositUnit(static_cast<std::uint64_t>(n_));
    counts_.resize(static_cast<std::size_t>(threads));
    for (auto& cn : counts_) cn.assign(static_cast<std::size_t>(nodes), 0);
    ws_.largest_grid = std::max(ws_.largest_grid, static_cast<std::size_t>(nodes));
    const std::int32_t n0 = static_cast<std::int32_t>(g.n[0]);
    const std::int32_t n01 = static_cast<std::int32_t>(g.n[0] * g.n[1]);
    double top[3];
    gridTop(g, top);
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
        depositChunk(cells, masses, c.len, cnt, n0, n01);
      }
    });
    countsToValues(counts_, threads, nodes, unit, ws_.values);
    const GridTaps taps = tapsFor(g, h, grid_options);
    convolveGrid(ws_.values, ws_.other, ws_.rows, g, taps);
    const double* values = ws_.values.data();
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

  // A deterministic stratified sample of the m usable pairs (sampling.h): all of them when
  // m < 2 · half, else one per window of m / half of them (half to 2 · half − 1 pairs), copied.
  PairSample samplePairs(Index m, Index half) const {
    PairSample out;
    out.index = sampleFlagged(state_.data(), n_, kUsable, m, half);
    const Index k = static_cast<Index>(out.index.size());
    out.s.resize(3, k);
    out.d.resize(3, k);
    if (v_.prior) out.prior.resize(k);
    for (Index j = 0; j < k; ++j) {
      const Index i = out.index[static_cast<std::size_t>(j)];
      load(v_, i, out.s.col(j).data(), out.d.col(j).data());
      if (v_.prior) out.prior(j) = v_.w(i);
    }
    return out;
  }

  // One pass of the adaptive final loss under t: w = prior · ψ(u)/u, u = ‖L⁻¹ e‖ / scale, for the
  // accepted pairs, 0 for the others (into weights_out when given); the fit's moments and the
  // largest w.
  struct LossRound {
    Fit fit;
    double max_weight = 0.0;
  };
  LossRound lossRound(const Eigen::Isometry3d& t, const Eigen::Matrix3d& l_inv, double scale,
                      bool tukey, double k, double* weights_out) {
    double r[9], c0[3], li[9];
    relativePose(t, r, c0);
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) li[3 * a + b] = l_inv(a, b);
    }
    return blocksIndexed([&](Index, Index b, Index e) {
      LossRound out;
      Chunk c;
      alignas(64) double usable[kChunk], was[kChunk];
      for (Index k0 = b; k0 < e; k0 += kChunk) {
        loadChunk(k0, std::min<Index>(kChunk, e - k0), c);
        chunkResiduals(c, r, c0);
        stateFlags(state_.data() + k0, c.len, usable, was);
        if (v_.prior) {
          for (int i = 0; i < c.len; ++i) was[i] = was[i] != 0.0 ? v_.w(k0 + i) : 0.0;
        }
        chunkLossWeights(c, li, scale, tukey, k, was);
        double mx = out.max_weight;
        for (int i = 0; i < c.len; ++i) mx = std::max(mx, c.w[i]);
        out.max_weight = mx;
        if (weights_out) std::copy(c.w, c.w + c.len, weights_out + k0);
        chunkFit(c, out.fit.v);
      }
      return out;
    }, [](LossRound& a, const LossRound& o) {
      a.fit.add(o.fit);
      a.max_weight = std::max(a.max_weight, o.max_weight);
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
  // pass(block, begin, end) per block, results added in block order (blockReduce()).
  template <typename Pass, typename Add>
  auto blocksIndexed(const Pass& pass, const Add& add) {
    return blockReduce(0, n_, kStreamBlock, pass, add);
  }
  // fn(block, begin, end, thread) per block (forEachBlock()).
  template <typename Fn>
  void forBlocks(const Fn& fn) {
    forEachBlock(0, n_, kStreamBlock, fn);
  }

  Typed<S> v_;
  const Params& params_;
  Index n_;
  Index blocks_ = 0;
  PassWorkspace& ws_;
  std::vector<std::uint8_t>& state_;
  std::vector<std::vector<std::int64_t>>& counts_;
  double p0_[3] = {0, 0, 0}, q0_[3] = {0, 0, 0};
};

}  // namespace kdereg::detail

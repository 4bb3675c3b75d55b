// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What the two files of the density evaluators share (private to src/): the check of their
// arguments and the kernel's normaliser, the scaled residuals and the binned evaluator's grid, and
// the per-residual classification with the exact truncated sums for the residuals outside the
// bulk box (fast_density_exact.cpp), which the binned evaluator (fast_density.cpp) calls.
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "kdereg/fast_density.h"

namespace kdereg::detail::binned {

// Throws InvalidInput, naming `fn`, for a non-positive bandwidth or too few residuals.
void checkArgs(const Points& e, const Eigen::Vector3d& h, bool leave_one_out, const char* fn);

// 1 / ((n − 1 or n) (2π)^{3/2} h_x h_y h_z): the sums of kernel values as densities.
double normaliser(Eigen::Index n, const Eigen::Vector3d& h, bool leave_one_out);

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

inline bool inBox(const double* v, const double* lo, const double* hi) {
  for (int k = 0; k < 3; ++k) {
    if (!(v[k] >= lo[k] && v[k] <= hi[k])) return false;
  }
  return true;
}

inline bool inBox(const Scaled& u, Eigen::Index i, const double* lo, const double* hi) {
  const double v[3] = {u(i, 0), u(i, 1), u(i, 2)};
  return inBox(v, lo, hi);
}

// Grid coordinate of residual i on axis k: its position in nodes from the grid's origin.
inline double gridCoordinate(const Grid& g, const Scaled& u, Eigen::Index i, int k) {
  return (u(i, k) - g.origin[k]) * g.inv_delta;
}

// The node a ≤ n[k] − 2 of grid coordinate t ≥ 0 on axis k, and the fraction t − a.
inline Eigen::Index splitCoordinate(const Grid& g, int k, double t, double& fraction) {
  Eigen::Index a = static_cast<Eigen::Index>(t);
  a = a > g.n[k] - 2 ? g.n[k] - 2 : a;
  fraction = t - static_cast<double>(a);
  return a;
}

// Cell of a scaled coordinate and fractional position; false when the 8 corners leave the grid.
inline bool cell(const Grid& g, const Scaled& u, Eigen::Index i, Eigen::Index* c, double* f) {
  for (int k = 0; k < 3; ++k) {
    const double t = gridCoordinate(g, u, i, k);
    if (!(t >= 0.0 && t < static_cast<double>(g.n[k] - 1))) return false;
    c[k] = splitCoordinate(g, k, t, f[k]);
  }
  return true;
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

Classified classify(const Grid& g, const Scaled& u, Eigen::Index n, double cut, bool has_grid);

// Exact truncated sums into `sums` for the residuals outside the bulk box (a cell list of the
// candidates, which it frees); returns their count.
Eigen::Index exactOutside(const Scaled& u, const Grid& g, bool has_grid, double cut,
                          Classified& cls, bool leave_one_out, Eigen::VectorXd& sums);

}  // namespace kdereg::detail::binned

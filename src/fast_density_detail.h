// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What the two files of the density evaluators share (private to src/): the check of their
// arguments and the kernel's normaliser, the scaled residuals, and the exact truncated sums for
// the residuals outside the density grid (fast_density_exact.cpp), which the binned evaluator
// (fast_density.cpp) calls.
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

// Exact truncated sums into `sums`, in units of one residual's peak kernel, for the n residuals
// with outside[i] ≠ 0 (those off the density grid), against every residual within `cut`
// bandwidths on each axis. inner_lo / inner_hi: a box in scaled units that every residual within
// `cut` of an outside one lies beyond (the grid's interior shrunk by the cut-off); the residuals
// outside it (or flagged) are kept in a cell list. Returns the count of outside residuals.
Eigen::Index exactOutside(const Scaled& u, Eigen::Index n, const std::uint8_t* outside,
                          const double* inner_lo, const double* inner_hi, double cut,
                          bool leave_one_out, Eigen::VectorXd& sums);

}  // namespace kdereg::detail::binned

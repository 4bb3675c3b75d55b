// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// numpy <-> core conversions shared by the module's binding files: point rows (N×3) read in place
// or copied, the pairs of the estimators as a PairView, the estimator options, and the arrays the
// results go back as.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <vector>

#include "kdereg/estimator.h"
#include "kdereg/pair_view.h"

namespace kdereg::python {

namespace py = pybind11;

using Doubles = py::array_t<double, py::array::c_style | py::array::forcecast>;

/// "(3, 4)", "(5,)": an array's shape for error messages.
std::string shapeOf(const py::array& a);

/// Any array-like (list, tuple, array of any numeric dtype) as C-contiguous doubles.
/// \throws InvalidInput naming `name` when it is not one
Doubles doubles(const py::handle& obj, const std::string& name);

/// N×3 rows (a list of 3-vectors or an array) as the core's 3×N columns.
/// \throws InvalidInput naming `name` and the shape for any other shape
Points rowsToPoints(const py::handle& obj, const std::string& name);

/// The pairs source[i] ↔ target[i] of estimate() and estimate_point_to_plane(), with the normal
/// normals[i] at target[i] and the weight prior[i] when given. Read in place when every array is
/// float32 (or every one float64) with contiguous rows; otherwise all of them are copied once into
/// float64. `view` points into `arrays`, which keep that memory alive.
struct PairArrays {
  py::array arrays[4];  // source, target, normals, prior
  PairView view;
};

/// \throws InvalidInput naming the argument and the shapes: not N×3, a row count that differs
/// from source's, a prior that is not one weight per pair
PairArrays pairArrays(const py::handle& source, const py::handle& target,
                      const py::handle& normals, const py::object& prior);

/// The preset (or `params`), then each keyword override set as an attribute of the Params
/// object, so an unknown name or a wrong type fails as it would on kdereg.Params.
Params paramsOf(const std::string& preset, const py::object& params, const py::kwargs& overrides);

/// A numpy bool array of `v`.
py::array_t<bool> boolArray(const std::vector<bool>& v);

/// k×3 rows of `v`.
Eigen::MatrixX3d rowsOf(const std::vector<Eigen::Vector3d>& v);

/// The outlier flags of every report: rejected by the estimator's acceptance rule (weight 0);
/// none when the rule did not run (least squares and the paper preset reject nothing).
std::vector<bool> rejected(const std::vector<bool>& accepted, std::size_t n);

}  // namespace kdereg::python

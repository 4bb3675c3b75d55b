// SPDX-License-Identifier: BSD-3-Clause
// The estimators on point pairs: kdereg.Result, kdereg.estimate (kdereg::estimate) and
// kdereg.estimate_point_to_plane (kdereg::estimatePointToPlane). numpy in through convert.h, the
// core's Result out; no arithmetic of its own.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>

#include "convert.h"
#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "kdereg/point_to_plane.h"

namespace kdereg::python {
namespace {

using namespace py::literals;

constexpr const char* kEstimateDoc = R"(estimate(source, target, *, preset="default", params=None, prior=None, **overrides) -> Result

Robust rigid transform from point pairs: source[i] (source frame) <-> target[i] (target frame),
target[i] ~ R source[i] + t, by kernel-density weighting of the residuals (kdereg::estimate).

source, target: N x 3 arrays (rows = points), float32 or float64 read in place when both have
    the same dtype and contiguous rows; other array-likes are copied into float64. Pairs with a
    NaN or infinite coordinate are skipped and counted (Result.skipped_nonfinite).
preset: "default" | "paper" | "least-squares" | "icp" | "high-breakdown" (kdereg.Params.preset).
params: a kdereg.Params used instead of the preset.
prior: optional N weights >= 0 multiplied into every round.
**overrides: fields of kdereg.Params set on the preset, e.g. max_iterations=5, tolerance=1e-12.

Returns a kdereg.Result: T_target_source (4x4), R, t, weights, accepted, residuals, iterations, ...
The GIL is released during the computation.)";

constexpr const char* kPointToPlaneDoc = R"(estimate_point_to_plane(source, target, normals, *, preset="icp", params=None, prior=None, **overrides) -> Result

Robust point-to-plane transform from point pairs with target normals: source[i] (source frame)
<-> target[i] (target frame) with normals[i], the normal of the target surface at target[i]
(target frame), by kernel-density weighting of the signed distances along the normals,
r_i = normals[i] . (R source[i] + t - target[i]) (kdereg::estimatePointToPlane). Each round is
one weighted linearised least-squares step, as PCL's TransformationEstimationPointToPlaneLLS
computes it, so a large rotation needs several calls (as inside ICP).

source, target, normals: N x 3 arrays (rows = points), read in place when all three are float32
    or all float64 with contiguous rows; other array-likes are copied into float64. Normals are
    used as given (not renormalised). Pairs with a NaN or infinite coordinate or normal are
    skipped and counted (Result.skipped_nonfinite). At least 6 usable pairs, on surfaces whose
    normals fix all six degrees of freedom (not one plane).
preset: as estimate(); the default "icp" is the C++ default of estimatePointToPlane. Not
    supported: weight_cap > 0. The consensus start and the adaptive final loss are point-to-point
    only and not used here.
params, prior, **overrides: as estimate().

Returns a kdereg.Result: T_target_source (4x4), R, t, weights, accepted, residuals |r_i|, ...
The GIL is released during the computation.)";

}  // namespace

void bindEstimators(py::module_& m) {
  py::class_<Result>(m, "Result",
                     "What estimate() or estimate_point_to_plane() found (kdereg::Result); per-pair "
                     "arrays in input order.")
      .def_property_readonly("T_target_source", [](const Result& r) { return Eigen::Matrix4d(r.T_target_source.matrix()); },
                             "4x4: target ~ T_target_source @ [source, 1]")
      .def_property_readonly("R", [](const Result& r) { return Eigen::Matrix3d(r.T_target_source.linear()); })
      .def_property_readonly("t", [](const Result& r) { return Eigen::Vector3d(r.T_target_source.translation()); })
      .def_readonly("weights", &Result::weights, "final weight of each pair, largest 1; 0 for rejected and skipped pairs")
      .def_property_readonly("accepted", [](const Result& r) { return boolArray(r.accepted); },
                             "acceptance rule's decision per pair (empty when the rule did not run)")
      .def_property_readonly("outlier", [](const Result& r) {
            return boolArray(rejected(r.accepted, static_cast<std::size_t>(r.weights.size())));
          }, "rejected by the acceptance rule (all False when it did not run)")
      .def_readonly("residuals", &Result::residuals, "|T s_i - d_i|, point to plane |n_i . (T s_i - d_i)| (NaN for skipped pairs)")
      .def_property_readonly("bandwidths", [](const Result& r) { return rowsOf(r.bandwidths); },
                             "k x 3: bandwidth of each round (point to plane: (h, 0, 0))")
      .def_readonly("iterations", &Result::iterations)
      .def_readonly("converged", &Result::converged)
      .def_property_readonly("termination", [](const Result& r) { return std::string(toString(r.termination)); })
      .def_readonly("rms", &Result::rms)
      .def_readonly("weighted_rms", &Result::weighted_rms)
      .def_readonly("skipped_nonfinite", &Result::skipped_nonfinite)
      .def_readonly("used_pairs", &Result::used_pairs)
      .def_readonly("accepted_count", &Result::accepted_count)
      .def_readonly("residual_covariance", &Result::residual_covariance)
      .def_property_readonly("final_loss", [](const Result& r) { return std::string(toString(r.final_loss)); })
      .def_readonly("final_loss_k", &Result::final_loss_k)
      .def_readonly("consensus_samples", &Result::consensus_samples)
      .def("__repr__", [](const Result& r) {
        return "<kdereg.Result " + std::to_string(r.used_pairs) + " pairs, " +
               std::to_string(r.accepted_count) + " accepted, " + std::to_string(r.iterations) +
               " rounds, " + toString(r.termination) + ", rms " + std::to_string(r.rms) + ">";
      });

  m.def("estimate",
        [](const py::handle& source, const py::handle& target, const std::string& preset,
           const py::object& params, const py::object& prior, const py::kwargs& overrides) {
          const Params p = paramsOf(preset, params, overrides);
          const PairArrays pairs = pairArrays(source, target, py::none(), prior);
          py::gil_scoped_release release;
          return estimate(pairs.view, p);
        },
        kEstimateDoc, "source"_a, "target"_a, py::kw_only(), "preset"_a = "default",
        "params"_a = py::none(), "prior"_a = py::none());

  m.def("estimate_point_to_plane",
        [](const py::handle& source, const py::handle& target, const py::handle& normals,
           const std::string& preset, const py::object& params, const py::object& prior,
           const py::kwargs& overrides) {
          if (normals.is_none()) {
            throw InvalidInput("normals: expected N x 3 rows (the target normal of each pair), got None");
          }
          const Params p = paramsOf(preset, params, overrides);
          const PairArrays pairs = pairArrays(source, target, normals, prior);
          py::gil_scoped_release release;
          return estimatePointToPlane(pairs.view, p);
        },
        kPointToPlaneDoc, "source"_a, "target"_a, "normals"_a, py::kw_only(), "preset"_a = "icp",
        "params"_a = py::none(), "prior"_a = py::none());
}

}  // namespace kdereg::python

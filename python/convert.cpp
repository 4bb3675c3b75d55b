// SPDX-License-Identifier: BSD-3-Clause
// numpy <-> core conversions (convert.h).
#include "convert.h"

#include <optional>

#include "kdereg/errors.h"

namespace kdereg::python {
namespace {

// Points read in place by the core's PairView when every array is float32 or float64 with
// contiguous rows; otherwise copied once into doubles.
struct PointRows {
  py::array array;  // keeps the memory the view points at alive
  PairView::Type type = PairView::Type::Double;
  std::ptrdiff_t stride = 3;
  std::size_t rows = 0;
};

std::optional<PointRows> inPlace(const py::handle& obj) {
  if (!py::isinstance<py::array>(obj)) return std::nullopt;
  const auto a = py::reinterpret_borrow<py::array>(obj);
  const bool f32 = a.dtype().is(py::dtype::of<float>());
  const bool f64 = a.dtype().is(py::dtype::of<double>());
  const auto item = static_cast<py::ssize_t>(a.itemsize());
  if (!(f32 || f64) || a.ndim() != 2 || a.shape(1) != 3 || a.strides(1) != item ||
      a.strides(0) % item != 0 || a.strides(0) < 0) {
    return std::nullopt;
  }
  PointRows r;
  r.array = a;
  r.type = f32 ? PairView::Type::Float : PairView::Type::Double;
  r.stride = a.shape(0) > 1 ? a.strides(0) / item : 3;
  r.rows = static_cast<std::size_t>(a.shape(0));
  return r;
}

PointRows copiedRows(const py::handle& obj, const std::string& name) {
  const Doubles a = doubles(obj, name);
  if (a.ndim() != 2 || a.shape(1) != 3) {
    throw InvalidInput(name + ": expected N x 3 rows (one point per row), got shape " + shapeOf(a));
  }
  PointRows r;
  r.array = a;
  r.rows = static_cast<std::size_t>(a.shape(0));
  return r;
}

}  // namespace

std::string shapeOf(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t k = 0; k < a.ndim(); ++k) s += (k ? ", " : "") + std::to_string(a.shape(k));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

Doubles doubles(const py::handle& obj, const std::string& name) {
  try {
    return Doubles(py::reinterpret_borrow<py::object>(obj));
  } catch (const py::error_already_set&) {
    throw InvalidInput(name + ": expected an array of numbers");
  }
}

Points rowsToPoints(const py::handle& obj, const std::string& name) {
  const Doubles a = doubles(obj, name);
  if (a.ndim() != 2 || a.shape(1) != 3) {
    throw InvalidInput(name + ": expected N x 3 rows (one point per row), got shape " + shapeOf(a));
  }
  // C-contiguous N×3 doubles are a column-major 3×N matrix.
  return Eigen::Map<const Points>(a.data(), 3, a.shape(0));
}

PairArrays pairArrays(const py::handle& source, const py::handle& target,
                      const py::handle& normals, const py::object& prior) {
  const bool with_normals = !normals.is_none();
  std::optional<PointRows> s = inPlace(source), d = inPlace(target), n;
  if (with_normals) n = inPlace(normals);
  if (!s || !d || s->type != d->type || (with_normals && (!n || n->type != d->type))) {
    s = copiedRows(source, "source");
    d = copiedRows(target, "target");
    if (with_normals) n = copiedRows(normals, "normals");
  }
  if (s->rows != d->rows) {
    throw InvalidInput("target: " + std::to_string(d->rows) + " points, but source has " +
                       std::to_string(s->rows) + "; row i of one pairs with row i of the other");
  }
  PairArrays out;
  PairView& view = out.view;
  view.type = s->type;
  view.size = s->rows;
  view.source = s->array.data();
  view.target = d->array.data();
  view.source_stride = s->stride;
  view.target_stride = d->stride;
  view.source_points = s->rows;
  view.target_points = d->rows;
  out.arrays[0] = s->array;
  out.arrays[1] = d->array;
  if (with_normals) {
    // The core reads one normal per target point: a shorter array would be read past its end.
    if (n->rows != d->rows) {
      throw InvalidInput("normals: " + std::to_string(n->rows) + " rows, but target has " +
                         std::to_string(d->rows) + " points; normals[i] is the normal at target[i]");
    }
    view.target_normals = n->array.data();
    view.target_normal_stride = n->stride;
    out.arrays[2] = n->array;
  }
  if (!prior.is_none()) {
    py::array w;
    if (view.type == PairView::Type::Float) {
      w = py::array_t<float, py::array::c_style | py::array::forcecast>(prior);
    } else {
      w = py::array_t<double, py::array::c_style | py::array::forcecast>(prior);
    }
    if (w.ndim() != 1 || static_cast<std::size_t>(w.shape(0)) != view.size) {
      throw InvalidInput("prior: expected " + std::to_string(view.size) +
                         " weights (one per pair), got shape " + shapeOf(w));
    }
    view.prior = w.data();
    out.arrays[3] = w;
  }
  return out;
}

Params paramsOf(const std::string& preset, const py::object& params, const py::kwargs& overrides) {
  py::object p = params.is_none() ? py::cast(Params::preset(preset)) : py::cast(params.cast<Params>());
  for (const auto& [key, value] : overrides) {
    const auto name = key.cast<std::string>();
    if (!py::hasattr(p, name.c_str()) || name.rfind('_', 0) == 0) {
      throw InvalidInput("unknown option '" + name + "': the keyword options are the fields of "
                         "kdereg.Params (max_iterations, tolerance, density, consensus, acceptance, ...)");
    }
    py::setattr(p, name.c_str(), value);
  }
  return p.cast<Params>();
}

py::array_t<bool> boolArray(const std::vector<bool>& v) {
  py::array_t<bool> a(static_cast<py::ssize_t>(v.size()));
  auto m = a.mutable_unchecked<1>();
  for (std::size_t k = 0; k < v.size(); ++k) m(static_cast<py::ssize_t>(k)) = v[k];
  return a;
}

Eigen::MatrixX3d rowsOf(const std::vector<Eigen::Vector3d>& v) {
  Eigen::MatrixX3d m(static_cast<Eigen::Index>(v.size()), 3);
  for (std::size_t k = 0; k < v.size(); ++k) m.row(static_cast<Eigen::Index>(k)) = v[k].transpose();
  return m;
}

std::vector<bool> rejected(const std::vector<bool>& accepted, std::size_t n) {
  std::vector<bool> out(n, false);
  for (std::size_t k = 0; k < accepted.size() && k < n; ++k) out[k] = !accepted[k];
  return out;
}

}  // namespace kdereg::python

// SPDX-License-Identifier: BSD-3-Clause
// PairView::of() and the check of a view's fields against the memory they index, run before the
// estimator reads any coordinate.
#include "kdereg/pair_view.h"

#include <cstdint>
#include <limits>
#include <sstream>

#include "estimator_detail.h"
#include "kdereg/errors.h"

namespace kdereg {

PairView PairView::of(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target,
                      const Eigen::VectorXd& prior) {
  if (target.cols() != source.cols() || (prior.size() != 0 && prior.size() != source.cols())) {
    std::ostringstream msg;
    msg << "kdereg::PairView::of: " << source.cols() << " source points, " << target.cols()
        << " target points and " << prior.size()
        << " prior weights; pairs match one to one and the prior is empty or one per pair";
    throw InvalidInput(msg.str());
  }
  PairView v;
  v.type = Type::Double;
  v.size = static_cast<std::size_t>(source.cols());
  v.source = source.data();
  v.target = target.data();
  v.source_stride = 3;
  v.target_stride = 3;
  v.source_points = static_cast<std::size_t>(source.cols());
  v.target_points = static_cast<std::size_t>(target.cols());
  if (prior.size() != 0) v.prior = prior.data();
  return v;
}

namespace detail {

namespace {
// Whether count elements `stride` apart stay addressable from their base pointer.
bool addressable(std::size_t count, std::ptrdiff_t stride) {
  const auto most = static_cast<std::size_t>(std::numeric_limits<std::ptrdiff_t>::max());
  return count <= most / static_cast<std::size_t>(stride);
}
}  // namespace

void validateView(const PairView& v) {
  std::ostringstream msg;
  msg << "kdereg::estimate: ";
  if (v.type != PairView::Type::Float && v.type != PairView::Type::Double) {
    msg << "the pair view's type is neither Float nor Double";
  } else if (v.size > PairView::kMaxPairs) {
    msg << v.size << " pairs are too many (at most " << PairView::kMaxPairs << ")";
  } else if (v.size > 0 && (v.source == nullptr || v.target == nullptr)) {
    msg << "the pair view has " << v.size << " pairs but no coordinates";
  } else if (v.source_stride < 3 || v.target_stride < 3) {
    msg << "point strides " << v.source_stride << " and " << v.target_stride
        << " must be at least 3 (x, y, z)";
  } else if ((v.source_index && v.source_index_stride < 1) ||
             (v.target_index && v.target_index_stride < 1) || (v.prior && v.prior_stride < 1)) {
    msg << "index and prior strides must be at least 1";
  } else if (!v.source_index && v.size > v.source_points) {
    msg << "the pair view has " << v.size << " pairs but " << v.source_points
        << " source points (source_points); without source_index pair k reads source point k";
  } else if (!v.target_index && v.size > v.target_points) {
    msg << "the pair view has " << v.size << " pairs but " << v.target_points
        << " target points (target_points); without target_index pair k reads target point k";
  } else if (!addressable(v.source_points, v.source_stride) ||
             !addressable(v.target_points, v.target_stride) ||
             (v.source_index && !addressable(v.size, v.source_index_stride)) ||
             (v.target_index && !addressable(v.size, v.target_index_stride)) ||
             (v.prior && !addressable(v.size, v.prior_stride))) {
    msg << "the pair view's points or strides reach beyond the address space";
  } else {
    return;
  }
  throw InvalidInput(msg.str());
}

}  // namespace detail
}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file pair_view.h
/// \brief A read-only view of point pairs where they already are: float or double coordinates at a
/// fixed stride (PCL's point layout, Eigen's 3×N matrices), optionally through index lists (PCL's
/// indices or correspondences), with optional per-pair prior weights. estimate(const PairView&)
/// reads the pairs through it without copying them.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>

namespace kdereg {

/// \brief Pairs (source_k, target_k), k = 0..size−1, read in place.
///
/// Pair k is source point a = (source_index ? source_index[k · source_index_stride] : k) and
/// target point b likewise; point a's coordinates are source[a · source_stride + 0..2] (x, y, z).
/// Strides are in elements of the coordinate type (4 for pcl::PointXYZ's x, y, z, pad; 3 for a
/// Matrix3Xd). The prior weight of pair k is prior[k · prior_stride] (same type as the
/// coordinates). The view owns nothing: the memory must outlive the call that reads it.
///
/// Every field bounds what the estimator reads, and estimate() checks each one before reading a
/// coordinate (InvalidInput otherwise): `source_points` / `target_points` are the points readable
/// at `source` / `target` — mandatory, never "unknown": 0 means no point, so a view of size > 0
/// needs them. Without an index list pair k reads point k, so `size` must not exceed the points;
/// with one, every index must lie in [0, points). Point strides are ≥ 3, index and prior strides
/// ≥ 1 (the prior's only when `prior` is set), and the last element any of them reaches must be
/// addressable (points · stride and size · stride below PTRDIFF_MAX). At most kMaxPairs pairs.
struct PairView {
  enum class Type { Float, Double };
  Type type = Type::Double;
  std::size_t size = 0;                     ///< pairs
  const void* source = nullptr;             ///< first coordinate of source point 0
  const void* target = nullptr;             ///< first coordinate of target point 0
  std::ptrdiff_t source_stride = 3;         ///< elements between consecutive source points
  std::ptrdiff_t target_stride = 3;
  std::size_t source_points = 0;            ///< points readable at `source` (required, see above)
  std::size_t target_points = 0;            ///< points readable at `target`
  const std::int32_t* source_index = nullptr;  ///< optional: source point of each pair
  const std::int32_t* target_index = nullptr;  ///< optional: target point of each pair
  std::ptrdiff_t source_index_stride = 1;      ///< int32 elements between consecutive indices
  std::ptrdiff_t target_index_stride = 1;
  const void* prior = nullptr;              ///< optional: one weight ≥ 0 per pair
  std::ptrdiff_t prior_stride = 1;
  /// Optional: the unit normal of each target point, read at target_normals[b · target_normal_stride
  /// + 0..2] for target point b (same type as the coordinates, one per target point, so
  /// `target_points` bounds it too). Read by estimatePointToPlane() (point_to_plane.h), which needs
  /// it; estimate() ignores it. PCL's PointNormal: &cloud[0].normal_x, stride sizeof(PointNormal) / 4.
  const void* target_normals = nullptr;
  std::ptrdiff_t target_normal_stride = 3;  ///< elements between consecutive normals (≥ 3)

  /// \brief Largest `size` estimate() accepts (8.6·10⁹ pairs, 200 GiB of double coordinates).
  /// The density grid's fixed-point node counts scale with the number of pairs (2³² parts per unit
  /// of mass up to 9·10⁸ pairs, fewer above: src/fixed_point.h), so no count can overflow at any
  /// size up to this one.
  static constexpr std::size_t kMaxPairs = std::size_t(4) * 2147483647u;

  /// \brief Pairs source.col(k) ↔ target.col(k) (and prior(k) when `prior` is not empty).
  /// \throws InvalidInput when target or a non-empty prior has another count than source
  static PairView of(const Eigen::Matrix3Xd& source, const Eigen::Matrix3Xd& target,
                     const Eigen::VectorXd& prior = Eigen::VectorXd());
};

}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The clouds kdereg_icp runs ICP on: the finite points of a file, voxel-downsampled, and for the
// point-to-plane metrics with normals read from the file or estimated. See docs/TOOLS.md.

#include <nlohmann/json.hpp>
#include <string>

#include "cloud_io.h"
#include "kdereg_icp_align.h"

namespace kdereg::apps {

/// --normals auto|file|estimate, --normals-k, --normals-radius.
struct NormalOptions {
  std::string mode = "auto";  ///< auto: from the file if it has normal_x/y/z, else estimated
  int k = 20;                 ///< nearest neighbours of pcl::NormalEstimation (radius 0)
  double radius = 0.0;        ///< > 0: neighbours within this distance instead of k
};

/// How one cloud's normals were obtained.
struct NormalsReport {
  bool from_file = false;
  int k = 0;            ///< estimated from the k nearest neighbours (0 if by radius or from file)
  double radius = 0.0;  ///< estimated from the neighbours within radius
  std::size_t dropped = 0;  ///< points without a usable (finite, non-zero) normal, left out
  /// "normals from the file (normal_x normal_y normal_z)" or "normals estimated with
  /// pcl::NormalEstimation from ...", and the points dropped.
  std::string describe() const;
  nlohmann::json json() const;
};

/// `cloud` voxel-downsampled with leaf size `leaf` (unchanged when leaf is 0).
Cloud::Ptr downsample(const Cloud::Ptr& cloud, double leaf);

/// The finite points of `cloud` with a normal each, voxel-downsampled with `leaf` (> 0): normals
/// from the file's normal_x normal_y normal_z (averaged per voxel) or estimated after the
/// downsampling, as `options` says; every normal scaled to unit length. Points whose normal is
/// NaN, infinite or zero are left out and counted in `report`.
/// \throws kdereg::InvalidInput "PATH: ..." for --normals file on a cloud without normals, or when
///         no point keeps a normal
NormalCloud::Ptr cloudWithNormals(const LoadedCloud& cloud, double leaf,
                                  const NormalOptions& options, NormalsReport& report);

}  // namespace kdereg::apps

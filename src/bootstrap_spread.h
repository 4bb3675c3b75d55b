// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The spread of bootstrap replicates about an estimate, shared by the hand-eye bootstraps.
// Private to src/.
#include <Eigen/Geometry>
#include <cmath>
#include <string>

#include "kdereg/errors.h"
#include "kdereg/handeye.h"
#include "kdereg/rigid_fit.h"

namespace kdereg::detail {

/// Sums the replicates' deviations from `estimate` and turns them into Uncertainty's RMS figures:
/// rotation as the RMS geodesic angle (degrees), translation per axis and as a norm.
class TransformSpread {
 public:
  explicit TransformSpread(const Eigen::Isometry3d& estimate) : estimate_(estimate) {}

  void add(const Eigen::Isometry3d& replicate) {
    const double a = rotationAngle(replicate, estimate_) * 180.0 / 3.14159265358979323846;
    const Eigen::Vector3d dt = replicate.translation() - estimate_.translation();
    angle_sq_ += a * a;
    dt_sq_ += dt.squaredNorm();
    axis_sq_ += dt.cwiseAbs2();
  }

  /// Fills u's rotation and translation figures from u.replicates replicates.
  /// \throws DegenerateInput naming `who` when there were none
  void finish(Uncertainty& u, const std::string& who, int requested) const {
    if (u.replicates == 0) {
      throw DegenerateInput(who + ": all " + std::to_string(requested) +
                            " bootstrap replicates were degenerate");
    }
    const double nb = u.replicates;
    u.rotation_deg = std::sqrt(angle_sq_ / nb);
    u.translation_norm = std::sqrt(dt_sq_ / nb);
    u.translation = (axis_sq_ / nb).cwiseSqrt();
  }

 private:
  Eigen::Isometry3d estimate_;
  double angle_sq_ = 0.0, dt_sq_ = 0.0;
  Eigen::Vector3d axis_sq_ = Eigen::Vector3d::Zero();
};

}  // namespace kdereg::detail

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The reference pose of PCL's bun4 scan relative to bun0, shared by the ICP tests and the ICP basin
// study (bench/icp_basin). Eigen only.
#include <Eigen/Geometry>

namespace kdereg::test {

/// bun0 -> bun4 truth from the Stanford 3D Scanning Repository's bun.conf line for bun045
/// (translation, quaternion x y z w = 0.00548449 -0.294635 -0.0038555 0.955586; bun000 is the
/// identity). Of the four readings (quaternion or its conjugate, transform or its inverse) only
/// T_bun4_bun0 = (R(q̄), t)⁻¹ fits the points (lower-quartile nearest-neighbour distance 2.2 mm
/// against 19-26 mm; PCL's SVD reference pose gives 2.9 mm), and trimmed ICP started there stays
/// within 0.8° / 0.8 mm of it. See data/pcl/README.md.
inline Eigen::Isometry3d stanfordBun4FromBun0() {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() =
      Eigen::Quaterniond(0.955586, -0.00548449, 0.294635, 0.0038555).normalized().toRotationMatrix();
  t.translation() = Eigen::Vector3d(-0.0520211, -0.000383981, -0.0109223);
  return t.inverse();
}

}  // namespace kdereg::test

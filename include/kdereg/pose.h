// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file pose.h
/// \brief Pose conventions: x y z + roll pitch yaw (named Euler order), x y z + quaternion,
/// x y z + rotation vector, row-major 4×4. A robot pose maps tool coordinates into the base frame,
/// p_base = R p_tool + t; a target pose maps target coordinates into the camera frame.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <string>
#include <vector>

namespace kdereg {

/// \brief How one pose is written as a row of numbers.
enum class PoseFormat {
  XyzRpy,     ///< x y z roll pitch yaw, angles in radians (6 numbers)
  XyzRpyDeg,  ///< x y z roll pitch yaw, angles in degrees (6 numbers)
  XyzQuat,    ///< x y z qx qy qz qw, unit quaternion (7 numbers)
  Matrix,     ///< the 16 entries of the 4×4 homogeneous matrix, row-major
  XyzRvec,    ///< x y z rx ry rz: translation, then rotation vector (axis · angle, radians);
              ///< OpenCV's tvec/rvec, ViSP's θu (6 numbers)
};

/// \brief Order in which the three elementary rotations are multiplied. roll is always the angle
/// about x, pitch about y, yaw about z; the convention only fixes the product order, named by the
/// axes from left to right. ZYX (the default) is R = Rz(yaw)·Ry(pitch)·Rx(roll): rotate about the
/// fixed x axis first, then y, then z (ROS/URDF rpy, Fanuc W P R, the Jin 2023 dataset).
enum class EulerOrder { ZYX, ZXY, YXZ, YZX, XYZ, XZY };

/// \brief Number of numbers one pose takes in `format` (6, 7 or 16).
int poseColumns(PoseFormat format);

/// \brief Parses "xyzrpy", "xyzrpy-deg", "xyzq", "matrix" or "rvec".
/// \throws InvalidInput naming the accepted values
PoseFormat parsePoseFormat(const std::string& name);
/// \brief The name parsePoseFormat() accepts.
const char* toString(PoseFormat format);

/// \brief Parses "zyx", "zxy", "yxz", "yzx", "xyz" or "xzy" (case-insensitive).
/// \throws InvalidInput naming the accepted values
EulerOrder parseEulerOrder(const std::string& name);
/// \brief Lower-case axis letters of the order ("zyx" ...).
const char* toString(EulerOrder order);
/// \brief The formula of the order, e.g. "R = Rz(yaw)·Ry(pitch)·Rx(roll)".
std::string describe(EulerOrder order);

/// \brief Rotation from roll (about x), pitch (about y), yaw (about z), in radians, multiplied in
/// `order`.
Eigen::Matrix3d rotationFromRpy(double roll, double pitch, double yaw,
                                EulerOrder order = EulerOrder::ZYX);

/// \brief Inverse of rotationFromRpy(): (roll, pitch, yaw) in radians with the middle angle of the
/// product in [−π/2, π/2] and the others in (−π, π]. At the singularity (middle angle ±π/2) one of
/// the outer angles is chosen; the returned angles always reproduce R.
Eigen::Vector3d rpyFromRotation(const Eigen::Matrix3d& R, EulerOrder order = EulerOrder::ZYX);

/// \brief Pose from one row of numbers.
/// \param[in] values  poseColumns(format) numbers
/// \param[in] format  layout of the row
/// \param[in] order   Euler order for the xyzrpy formats (ignored otherwise)
/// \param[in] where   prefix of error messages, e.g. "poses.txt:12"
/// \throws InvalidInput wrong count, non-finite value, quaternion whose norm is not 1 within 1 %,
///         a rotation vector whose length overflows, a matrix whose last row is not 0 0 0 1 or
///         whose rotation block is not orthonormal with determinant +1 within 1e-4 (|RᵀR − I| and
///         |det R − 1|; rotations within tolerance are re-orthonormalised)
Eigen::Isometry3d poseFromValues(const std::vector<double>& values, PoseFormat format,
                                 EulerOrder order = EulerOrder::ZYX,
                                 const std::string& where = "pose");

/// \brief Row of numbers of a pose; poseFromValues() of it gives the pose back.
std::vector<double> poseToValues(const Eigen::Isometry3d& pose, PoseFormat format,
                                 EulerOrder order = EulerOrder::ZYX);

}  // namespace kdereg

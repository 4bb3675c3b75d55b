// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/pose.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <sstream>

#include "kdereg/errors.h"
#include "rotation_util.h"

namespace kdereg {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct OrderInfo {
  EulerOrder order;
  const char* name;
  std::array<int, 3> axes;  // axis index (0 = x, 1 = y, 2 = z) of each factor, left to right
};

constexpr std::array<OrderInfo, 6> kOrders{{{EulerOrder::ZYX, "zyx", {2, 1, 0}},
                                            {EulerOrder::ZXY, "zxy", {2, 0, 1}},
                                            {EulerOrder::YXZ, "yxz", {1, 0, 2}},
                                            {EulerOrder::YZX, "yzx", {1, 2, 0}},
                                            {EulerOrder::XYZ, "xyz", {0, 1, 2}},
                                            {EulerOrder::XZY, "xzy", {0, 2, 1}}}};

const OrderInfo& info(EulerOrder order) {
  for (const auto& o : kOrders) {
    if (o.order == order) return o;
  }
  throw InvalidInput("kdereg: unknown Euler order");
}

double wrapAngle(double a) {
  a = std::remainder(a, 2.0 * kPi);
  return a <= -kPi ? a + 2.0 * kPi : a;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

}  // namespace

int poseColumns(PoseFormat format) {
  switch (format) {
    case PoseFormat::XyzRpy:
    case PoseFormat::XyzRpyDeg:
    case PoseFormat::XyzRvec: return 6;
    case PoseFormat::XyzQuat: return 7;
    case PoseFormat::Matrix: return 16;
  }
  return 0;
}

PoseFormat parsePoseFormat(const std::string& name) {
  for (PoseFormat f : {PoseFormat::XyzRpy, PoseFormat::XyzRpyDeg, PoseFormat::XyzQuat,
                       PoseFormat::Matrix, PoseFormat::XyzRvec}) {
    if (name == toString(f)) return f;
  }
  throw InvalidInput("pose format '" + name +
                     "' is not one of xyzrpy, xyzrpy-deg, xyzq, matrix, rvec");
}

const char* toString(PoseFormat format) {
  switch (format) {
    case PoseFormat::XyzRpy: return "xyzrpy";
    case PoseFormat::XyzRpyDeg: return "xyzrpy-deg";
    case PoseFormat::XyzQuat: return "xyzq";
    case PoseFormat::Matrix: return "matrix";
    case PoseFormat::XyzRvec: return "rvec";
  }
  return "unknown";
}

EulerOrder parseEulerOrder(const std::string& name) {
  const std::string n = lower(name);
  for (const auto& o : kOrders) {
    if (n == o.name) return o.order;
  }
  throw InvalidInput("Euler order '" + name + "' is not one of zyx, zxy, yxz, yzx, xyz, xzy");
}

const char* toString(EulerOrder order) { return info(order).name; }

std::string describe(EulerOrder order) {
  static const char* const kFactor[3] = {"Rx(roll)", "Ry(pitch)", "Rz(yaw)"};
  const auto& a = info(order).axes;
  return std::string("R = ") + kFactor[a[0]] + "·" + kFactor[a[1]] + "·" + kFactor[a[2]];
}

Eigen::Matrix3d rotationFromRpy(double roll, double pitch, double yaw, EulerOrder order) {
  const double angle[3] = {roll, pitch, yaw};
  Eigen::Matrix3d r = Eigen::Matrix3d::Identity();
  for (int axis : info(order).axes) {
    r = r * Eigen::AngleAxisd(angle[axis], Eigen::Vector3d::Unit(axis)).toRotationMatrix();
  }
  return r;
}

Eigen::Vector3d rpyFromRotation(const Eigen::Matrix3d& R, EulerOrder order) {
  const auto& a = info(order).axes;
  // Eigen returns the first angle in [0, π]; for Tait-Bryan angles (a0, a1, a2) and
  // (a0 + π, π − a1, a2 + π) give the same rotation, and we keep the one with |a1| ≤ π/2.
  Eigen::Vector3d e = R.eulerAngles(a[0], a[1], a[2]);
  if (std::abs(e[1]) > kPi / 2.0) e = Eigen::Vector3d(e[0] + kPi, kPi - e[1], e[2] + kPi);
  Eigen::Vector3d rpy;
  for (int k = 0; k < 3; ++k) rpy[a[static_cast<std::size_t>(k)]] = wrapAngle(e[k]);
  return rpy;
}

Eigen::Isometry3d poseFromValues(const std::vector<double>& v, PoseFormat format,
                                 EulerOrder order, const std::string& where) {
  const int need = poseColumns(format);
  if (static_cast<int>(v.size()) != need) {
    throw InvalidInput(where + ": expected " + std::to_string(need) + " numbers for pose format " +
                       toString(format) + ", found " + std::to_string(v.size()));
  }
  for (std::size_t k = 0; k < v.size(); ++k) {
    if (!std::isfinite(v[k])) {
      throw InvalidInput(where + ": field " + std::to_string(k + 1) + " is not finite");
    }
  }
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  std::ostringstream msg;
  msg << where << ": ";
  switch (format) {
    case PoseFormat::XyzRpy:
    case PoseFormat::XyzRpyDeg: {
      const double s = format == PoseFormat::XyzRpyDeg ? kPi / 180.0 : 1.0;
      pose.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
      pose.linear() = rotationFromRpy(s * v[3], s * v[4], s * v[5], order);
      break;
    }
    case PoseFormat::XyzQuat: {
      Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
      const double norm = q.norm();
      if (!(std::abs(norm - 1.0) <= 0.01)) {
        msg << "quaternion (qx qy qz qw) has norm " << norm << ", expected 1";
        throw InvalidInput(msg.str());
      }
      pose.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
      pose.linear() = q.normalized().toRotationMatrix();
      break;
    }
    case PoseFormat::Matrix: {
      const Eigen::Matrix4d m = Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(
          v.data());
      const double last_row_error = (m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff();
      if (last_row_error > 1e-9) {
        msg << "last row of the 4x4 matrix is " << m.row(3) << ", expected 0 0 0 1";
        throw InvalidInput(msg.str());
      }
      const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
      const double ortho = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
      if (ortho > 1e-4 || !(std::abs(r.determinant() - 1.0) <= 1e-4)) {
        msg << "rotation block of the 4x4 matrix is not a rotation (|R^T R - I| = " << ortho
            << ", det = " << r.determinant() << ")";
        throw InvalidInput(msg.str());
      }
      Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
      pose.linear() = svd.matrixU() * svd.matrixV().transpose();
      pose.translation() = m.topRightCorner<3, 1>();
      break;
    }
    case PoseFormat::XyzRvec: {
      const Eigen::Vector3d rv(v[3], v[4], v[5]);
      const double angle = rv.norm();
      if (!std::isfinite(angle)) {
        msg << "rotation vector (rx ry rz) has a non-finite length";
        throw InvalidInput(msg.str());
      }
      pose.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
      if (angle > 0.0) pose.linear() = Eigen::AngleAxisd(angle, rv / angle).toRotationMatrix();
      break;
    }
  }
  return pose;
}

std::vector<double> poseToValues(const Eigen::Isometry3d& pose, PoseFormat format,
                                 EulerOrder order) {
  const Eigen::Vector3d t = pose.translation();
  switch (format) {
    case PoseFormat::XyzRpy:
    case PoseFormat::XyzRpyDeg: {
      const double s = format == PoseFormat::XyzRpyDeg ? 180.0 / kPi : 1.0;
      const Eigen::Vector3d a = s * rpyFromRotation(pose.linear(), order);
      return {t.x(), t.y(), t.z(), a.x(), a.y(), a.z()};
    }
    case PoseFormat::XyzQuat: {
      const Eigen::Quaterniond q(pose.linear());
      return {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()};
    }
    case PoseFormat::XyzRvec: {
      const Eigen::Vector3d rv = detail::rotationVector(pose.linear());
      return {t.x(), t.y(), t.z(), rv.x(), rv.y(), rv.z()};
    }
    case PoseFormat::Matrix: {
      std::vector<double> out(16);
      Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(out.data()) = pose.matrix();
      return out;
    }
  }
  return {};
}

}  // namespace kdereg

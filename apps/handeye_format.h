// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Numbers as kdereg_handeye's summary and rule descriptions print them: fixed-point text.

#include <Eigen/Core>
#include <iomanip>
#include <sstream>
#include <string>

namespace kdereg::apps::handeye {

inline std::string fixed(double v, int digits = 3) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << v;
  return s.str();
}

inline std::string vec3(const Eigen::Vector3d& v, int digits = 3) {
  return fixed(v.x(), digits) + " " + fixed(v.y(), digits) + " " + fixed(v.z(), digits);
}

}  // namespace kdereg::apps::handeye

// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: arbitrary bytes as a robot pose file (kdereg_handeye --poses): the table parser,
// then every row as a pose in the format and Euler order chosen by the first byte. Each row must
// give a finite rigid transform (orthonormal rotation, det +1, last row 0 0 0 1) that round-trips
// through poseToValues(), or throw InvalidInput.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>

#include "kdereg/errors.h"
#include "kdereg/pose.h"
#include "kdereg/table_reader.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  using kdereg::PoseFormat;
  const PoseFormat formats[] = {PoseFormat::XyzRpy, PoseFormat::XyzRpyDeg, PoseFormat::XyzQuat,
                                PoseFormat::Matrix};
  const PoseFormat format = formats[data[0] % 4];
  const auto order = static_cast<kdereg::EulerOrder>((data[0] >> 2) % 6);
  kdereg::TableOptions options;
  options.columns = kdereg::poseColumns(format);
  options.require_finite = true;
  std::istringstream in(std::string(reinterpret_cast<const char*>(data + 1), size - 1));
  try {
    const kdereg::Table t = kdereg::readTable(in, "poses", options);
    for (std::size_t i = 0; i < t.rows.size(); ++i) {
      Eigen::Isometry3d pose;
      try {
        pose = kdereg::poseFromValues(t.rows[i], format, order, "poses:" + std::to_string(t.lines[i]));
      } catch (const kdereg::InvalidInput&) {
        continue;
      }
      const Eigen::Matrix4d m = pose.matrix();
      if (!m.allFinite()) std::abort();
      const Eigen::Matrix3d r = pose.linear();
      if (!((r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-9)) std::abort();
      if (!(std::abs(r.determinant() - 1.0) < 1e-9)) std::abort();
      if (m.row(3) != Eigen::RowVector4d(0, 0, 0, 1)) std::abort();
      // Round trip; huge translations lose relative precision only.
      const Eigen::Isometry3d back =
          kdereg::poseFromValues(kdereg::poseToValues(pose, format, order), format, order);
      const double scale = 1.0 + pose.translation().norm();
      if (!((back.matrix() - m).cwiseAbs().maxCoeff() < 1e-6 * scale)) std::abort();
    }
  } catch (const kdereg::InvalidInput&) {
  }
  return 0;
}

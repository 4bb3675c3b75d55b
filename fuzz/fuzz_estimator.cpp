// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: arbitrary finite and non-finite coordinates into kdereg::estimate(). It must
// return a proper rotation with finite translation, finite weights in [0, 1] and residuals, or
// throw a kdereg::Error. Never crash, hang or return NaN silently.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>

#include "kdereg/errors.h"
#include "kdereg/estimator.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 2) return 0;
  kdereg::Params params;
  const uint8_t flags = data[0];
  params.max_iterations = flags % 5;
  params.density.leave_one_out = (flags & 8) != 0;
  params.density.rule = (flags & 16) ? kdereg::BandwidthRule::RobustScottPerAxis
                                     : kdereg::BandwidthRule::RobustScottIsotropic;
  if (flags & 32) params.density.bandwidth = std::ldexp(1.0, static_cast<int>(data[1] % 64) - 32);
  data += 2;
  size -= 2;
  // Each pair: 6 floats (as float bits, so NaN, inf, denormals and huge values all occur).
  const std::size_t n = std::min<std::size_t>(size / 24, 400);
  kdereg::Points s(3, static_cast<Eigen::Index>(n)), d(3, static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    float v[6];
    std::memcpy(v, data + 24 * i, sizeof v);
    for (int k = 0; k < 3; ++k) {
      s(k, static_cast<Eigen::Index>(i)) = v[k];
      d(k, static_cast<Eigen::Index>(i)) = v[3 + k];
    }
  }
  try {
    const kdereg::Result r = kdereg::estimate(s, d, params);
    const Eigen::Matrix3d rot = r.T_target_source.linear();
    if (!rot.allFinite() || !r.T_target_source.translation().allFinite()) std::abort();
    if (std::abs(rot.determinant() - 1.0) > 1e-6) std::abort();
    if (!(rot.transpose() * rot).isIdentity(1e-6)) std::abort();
    for (Eigen::Index i = 0; i < r.weights.size(); ++i) {
      const double w = r.weights(i);
      if (!(w >= 0.0 && w <= 1.0)) std::abort();
    }
    if (r.used_pairs + r.skipped_nonfinite != n) std::abort();
  } catch (const kdereg::Error&) {
  }
  return 0;
}

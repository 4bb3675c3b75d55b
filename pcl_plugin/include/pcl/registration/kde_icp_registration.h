// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file kde_icp_registration.h
/// \brief The state the plugin's estimators keep for one ICP registration per calling thread: the
/// core's least-squares probe and what the next call's clouds must be to continue it. Kept by
/// TransformationEstimationKDEBase for both estimators.

#include <pcl/point_cloud.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cstddef>
#include <map>
#include <thread>

#include "kdereg/estimator.h"
#include "kdereg/icp_probe.h"
#include "kdereg/pair_view.h"

namespace pcl {
namespace registration {
namespace detail_kde {

/// One thread's registration: the probe, and what the next call's clouds must be to continue it
/// (sizes, the target's address, up to 8 source points where the returned transform moved them).
template <typename PointSource, typename PointTarget>
struct IcpRegistration {
  kdereg::IcpProbe probe;
  bool valid = false;
  const void* target = nullptr;
  std::size_t source_size = 0, target_size = 0;
  int samples = 0;
  std::array<std::size_t, 8> at{};
  std::array<Eigen::Vector3f, 8> next{};

  /// Whether `src` is the previous call's source moved by the returned transform (to float
  /// rounding), onto the same target.
  bool continues(const pcl::PointCloud<PointSource>& src,
                 const pcl::PointCloud<PointTarget>& tgt) const {
    if (!valid || src.size() != source_size || tgt.size() != target_size ||
        static_cast<const void*>(&tgt) != target) {
      return false;
    }
    for (int k = 0; k < samples; ++k) {
      const PointSource& p = src[at[static_cast<std::size_t>(k)]];
      const Eigen::Vector3f q(p.x, p.y, p.z);
      const Eigen::Vector3f& e = next[static_cast<std::size_t>(k)];
      if (!q.allFinite() || !e.allFinite()) {
        if (q.allFinite() != e.allFinite()) return false;
        continue;
      }
      // PCL moves the cloud in float: allow its rounding, relative to the coordinates' size.
      if ((q - e).norm() > 1e-5f * (e.norm() + q.norm() + 1e-6f)) return false;
    }
    return true;
  }

  /// Records the clouds of a successful call and where `moved` takes the sampled source points.
  void remember(const pcl::PointCloud<PointSource>& src, const pcl::PointCloud<PointTarget>& tgt,
                const Eigen::Isometry3d& moved) {
    valid = true;
    target = &tgt;
    source_size = src.size();
    target_size = tgt.size();
    samples = static_cast<int>(std::min<std::size_t>(8, src.size()));
    const Eigen::Matrix4f m = moved.matrix().cast<float>();
    for (int k = 0; k < samples; ++k) {
      const std::size_t i = samples > 1 ? static_cast<std::size_t>(k) * (src.size() - 1) /
                                              static_cast<std::size_t>(samples - 1)
                                        : 0;
      at[static_cast<std::size_t>(k)] = i;
      const PointSource& p = src[i];
      next[static_cast<std::size_t>(k)] =
          m.topLeftCorner<3, 3>() * Eigen::Vector3f(p.x, p.y, p.z) + m.topRightCorner<3, 1>();
    }
  }
};

/// The calling thread's registration in `registrations`, created with the `probe` options on its
/// first call; the caller holds the lock that guards the map. std::map keeps its nodes in place,
/// so the entry stays valid outside the lock; only this thread uses it.
template <typename PointSource, typename PointTarget>
IcpRegistration<PointSource, PointTarget>* threadRegistration(
    std::map<std::thread::id, IcpRegistration<PointSource, PointTarget>>& registrations,
    const kdereg::ProbeParams& probe) {
  const std::thread::id self = std::this_thread::get_id();
  auto it = registrations.find(self);
  if (it == registrations.end()) {
    it = registrations.emplace(self, IcpRegistration<PointSource, PointTarget>{kdereg::IcpProbe(probe)})
             .first;
  }
  return &it->second;
}

/// One ICP call through the thread's registration `reg`: a new registration unless the clouds
/// continue it, the probe's step on `view` (into `result`), the clouds remembered; returns the
/// increment and sets `kind` to the probe's step.
template <typename PointSource, typename PointTarget>
Eigen::Isometry3d probeStep(IcpRegistration<PointSource, PointTarget>& reg,
                            const kdereg::PairView& view,
                            const pcl::PointCloud<PointSource>& cloud_src,
                            const pcl::PointCloud<PointTarget>& cloud_tgt,
                            const kdereg::Params& params, kdereg::Result& result,
                            kdereg::ProbeStep& kind) {
  if (!reg.continues(cloud_src, cloud_tgt)) reg.probe.reset();
  reg.valid = false;  // until this call succeeds
  const Eigen::Isometry3d step = reg.probe.step(view, cloud_src.size(), params, result);
  kind = reg.probe.lastStep();
  reg.remember(cloud_src, cloud_tgt, step);
  return step;
}

}  // namespace detail_kde
}  // namespace registration
}  // namespace pcl

// SPDX-License-Identifier: BSD-3-Clause
// kdereg_icp's clouds (kdereg_icp_clouds.h).
#include "kdereg_icp_clouds.h"

#include <pcl/filters/voxel_grid.h>
#include <pcl/registration/icp_normals.h>

#include <cmath>
#include <sstream>

#include "kdereg/errors.h"

namespace kdereg::apps {
namespace {

template <typename P>
typename pcl::PointCloud<P>::Ptr voxelGrid(const typename pcl::PointCloud<P>::Ptr& cloud,
                                           double leaf) {
  if (leaf <= 0.0) return cloud;
  pcl::VoxelGrid<P> grid;
  grid.setInputCloud(cloud);
  const auto l = static_cast<float>(leaf);
  grid.setLeafSize(l, l, l);
  auto out = pcl::make_shared<pcl::PointCloud<P>>();
  grid.filter(*out);
  return out;
}

}  // namespace

std::string NormalsReport::describe() const {
  std::ostringstream s;
  if (from_file) {
    s << "normals from the file (normal_x normal_y normal_z)";
  } else if (radius > 0.0) {
    s << "normals estimated with pcl::NormalEstimation from the neighbours within " << radius;
  } else {
    s << "normals estimated with pcl::NormalEstimation from the " << k << " nearest neighbours";
  }
  if (dropped > 0) s << "; left out " << dropped << " points without a usable normal";
  return s.str();
}

nlohmann::json NormalsReport::json() const {
  nlohmann::json j = {{"from", from_file ? "file" : "estimated"}, {"dropped", dropped}};
  if (!from_file) {
    j["k"] = radius > 0.0 ? nlohmann::json() : nlohmann::json(k);
    j["radius"] = radius > 0.0 ? nlohmann::json(radius) : nlohmann::json();
  }
  return j;
}

Cloud::Ptr downsample(const Cloud::Ptr& cloud, double leaf) {
  return voxelGrid<Point>(cloud, leaf);
}

NormalCloud::Ptr cloudWithNormals(const LoadedCloud& cloud, double leaf,
                                  const NormalOptions& options, NormalsReport& report) {
  Points normals;
  const bool in_file = options.mode != "estimate" && fileNormals(cloud, normals);
  if (options.mode == "file" && !in_file) {
    throw InvalidInput(cloud.path +
                       ": no floating-point normal_x normal_y normal_z fields for "
                       "--normals file (the file has: " +
                       cloudJson(cloud)["fields"].get<std::string>() +
                       "); --normals estimate computes them");
  }
  report = NormalsReport{};
  report.from_file = in_file;
  NormalCloud::Ptr with;
  if (in_file) {
    with = pcl::make_shared<NormalCloud>();
    with->reserve(cloud.finite);
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      if (!cloud.isFinite(i)) continue;
      const auto c = static_cast<Eigen::Index>(i);
      NormalPoint p;
      p.getVector3fMap() = cloud.points.col(c).cast<float>();
      p.getNormalVector3fMap() = normals.col(c).cast<float>();
      p.curvature = 0.f;
      with->push_back(p);
    }
    with = voxelGrid<NormalPoint>(with, leaf);
  } else {
    pcl::registration::NormalSearch search;
    search.k = options.k;
    search.radius = options.radius;
    report.k = options.radius > 0.0 ? 0 : options.k;
    report.radius = options.radius;
    with = pcl::registration::estimateNormalsForIcp(*downsample(finitePoints(cloud), leaf), search);
  }
  auto out = pcl::make_shared<NormalCloud>();
  out->reserve(with->size());
  for (NormalPoint p : *with) {
    const Eigen::Vector3f n = p.getNormalVector3fMap();
    const float length = n.norm();
    if (!n.allFinite() || !(length > 1e-6f)) {
      ++report.dropped;
      continue;
    }
    p.getNormalVector3fMap() = n / length;
    out->push_back(p);
  }
  if (out->empty()) {
    throw InvalidInput(cloud.path + ": no point has a usable normal (" + report.describe() + ")");
  }
  return out;
}

}  // namespace kdereg::apps

// SPDX-License-Identifier: BSD-3-Clause
// estimateNormalsForIcp (icp_normals.h).
#include <pcl/common/io.h>
#include <pcl/features/normal_3d.h>
#include <pcl/registration/icp_normals.h>
#include <pcl/search/kdtree.h>

#include <cmath>
#include <stdexcept>
#include <string>

namespace pcl {
namespace registration {

pcl::PointCloud<pcl::PointNormal>::Ptr estimateNormalsForIcp(
    const pcl::PointCloud<pcl::PointXYZ>& cloud, const NormalSearch& search) {
  if (!(search.radius >= 0.0) || !std::isfinite(search.radius)) {
    throw std::invalid_argument("estimateNormalsForIcp: radius must be >= 0 and finite, not " +
                                std::to_string(search.radius));
  }
  if (search.radius == 0.0 && search.k < 3) {
    throw std::invalid_argument(
        "estimateNormalsForIcp: k must be >= 3 (a plane needs 3 points), "
        "not " +
        std::to_string(search.k));
  }
  const auto input = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>(cloud);
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> estimation;
  estimation.setInputCloud(input);
  estimation.setSearchMethod(pcl::make_shared<pcl::search::KdTree<pcl::PointXYZ>>());
  if (search.radius > 0.0) {
    estimation.setRadiusSearch(search.radius);
  } else {
    estimation.setKSearch(search.k);
  }
  pcl::PointCloud<pcl::Normal> normals;
  estimation.compute(normals);
  auto out = pcl::make_shared<pcl::PointCloud<pcl::PointNormal>>();
  pcl::concatenateFields(cloud, normals, *out);
  return out;
}

}  // namespace registration
}  // namespace pcl

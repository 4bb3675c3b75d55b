// SPDX-License-Identifier: BSD-3-Clause
// ICP with TransformationEstimationKDE as a drop-in estimator, built against the installed package.
#include <pcl/io/pcd_io.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include <iostream>

int main(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: icp_with_kdereg SOURCE.pcd TARGET.pcd\n";
    return 2;
  }
  using Cloud = pcl::PointCloud<pcl::PointXYZ>;
  Cloud::Ptr src(new Cloud), tgt(new Cloud);
  if (pcl::io::loadPCDFile(argv[1], *src) != 0 || pcl::io::loadPCDFile(argv[2], *tgt) != 0) {
    std::cerr << "icp_with_kdereg: cannot read the input clouds\n";
    return 1;
  }
  pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
  auto kde = pcl::make_shared<pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ>>();
  icp.setTransformationEstimation(kde);
  icp.setInputSource(src);
  icp.setInputTarget(tgt);
  icp.setMaxCorrespondenceDistance(0.05);
  icp.setMaximumIterations(50);
  icp.setTransformationEpsilon(1e-8);
  Cloud aligned;
  icp.align(aligned);
  if (!icp.hasConverged()) {
    std::cerr << "icp_with_kdereg: ICP did not converge\n";
    return 1;
  }
  std::cout << icp.getFinalTransformation() << "\n";
  return 0;
}

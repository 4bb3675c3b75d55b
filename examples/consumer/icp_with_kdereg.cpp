// SPDX-License-Identifier: BSD-3-Clause
// ICP with TransformationEstimationKDE as a drop-in estimator, and pcl::IterativeClosestPointKDE
// (robust phase + least-squares refinement), built against the installed package.
#include <pcl/io/pcd_io.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/icp_kde.h>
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

  pcl::IterativeClosestPointKDE<pcl::PointXYZ, pcl::PointXYZ> two_phase;
  two_phase.setInputSource(src);
  two_phase.setInputTarget(tgt);
  two_phase.setMaxCorrespondenceDistance(0.05);
  two_phase.setMaximumIterations(50);
  two_phase.setTransformationEpsilon(1e-8);
  two_phase.align(aligned);
  if (!two_phase.hasConverged()) {
    std::cerr << "icp_with_kdereg: IterativeClosestPointKDE did not converge\n";
    return 1;
  }
  std::cout << "IterativeClosestPointKDE (" << two_phase.getFinalNumIterations() << " iterations, "
            << (two_phase.getChosenPhase() == decltype(two_phase)::Phase::Refined ? "refined" : "robust")
            << " pose kept):\n" << two_phase.getFinalTransformation() << "\n";
  return 0;
}

// SPDX-License-Identifier: BSD-3-Clause
// ICP with TransformationEstimationKDE as a drop-in estimator, pcl::IterativeClosestPointKDE
// (robust phase + least-squares refinement), and point-to-plane ICP
// (pcl::IterativeClosestPointWithNormals) with TransformationEstimationPointToPlaneKDE, built
// against the installed package.
#include <pcl/common/io.h>
#include <pcl/features/normal_3d.h>
#include <pcl/io/pcd_io.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/icp_kde.h>
#include <pcl/registration/transformation_estimation_kde.h>
#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>
#include <pcl/search/kdtree.h>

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

  // Point-to-plane: both clouds need normals (PCL's NormalEstimation, 10 neighbours); the estimator
  // reads the target's.
  using NormalCloud = pcl::PointCloud<pcl::PointNormal>;
  NormalCloud::Ptr src_n(new NormalCloud), tgt_n(new NormalCloud);
  pcl::copyPointCloud(*src, *src_n);
  pcl::copyPointCloud(*tgt, *tgt_n);
  pcl::NormalEstimation<pcl::PointNormal, pcl::PointNormal> normals;
  normals.setSearchMethod(pcl::make_shared<pcl::search::KdTree<pcl::PointNormal>>());
  normals.setKSearch(10);
  for (const NormalCloud::Ptr& cloud : {src_n, tgt_n}) {
    normals.setInputCloud(cloud);
    normals.compute(*cloud);
  }
  pcl::IterativeClosestPointWithNormals<pcl::PointNormal, pcl::PointNormal> plane_icp;
  using PlaneKde =
      pcl::registration::TransformationEstimationPointToPlaneKDE<pcl::PointNormal, pcl::PointNormal>;
  auto plane_kde = pcl::make_shared<PlaneKde>();
  plane_icp.setTransformationEstimation(plane_kde);  // after setUseSymmetricObjective, if called
  plane_icp.setInputSource(src_n);
  plane_icp.setInputTarget(tgt_n);
  plane_icp.setMaxCorrespondenceDistance(0.05);
  plane_icp.setMaximumIterations(50);
  plane_icp.setTransformationEpsilon(1e-8);
  NormalCloud aligned_n;
  plane_icp.align(aligned_n);
  if (!plane_icp.hasConverged() || !plane_kde->lastEstimateSucceeded()) {
    std::cerr << "icp_with_kdereg: point-to-plane ICP failed: "
              << (plane_icp.hasConverged() ? plane_kde->getLastError() : "did not converge")
              << "\n";
    return 1;
  }
  std::cout << "point-to-plane ICP with TransformationEstimationPointToPlaneKDE (fitness "
            << plane_icp.getFitnessScore() << "):\n" << plane_icp.getFinalTransformation() << "\n";
  return 0;
}

// SPDX-License-Identifier: BSD-3-Clause
// TransformationEstimationKDE as the estimator of PCL's sample-consensus alignments, which call it
// on 3-point samples (the least-squares fallback) and for the final refit on the inliers.
#include <gtest/gtest.h>
#include <pcl/common/transforms.h>
#include <pcl/features/fpfh.h>
#include <pcl/io/pcd_io.h>
#include <pcl/registration/ia_ransac.h>
#include <pcl/registration/sample_consensus_prerejective.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include "pcl/pcl_test_utils.h"
#include "test_utils.h"

namespace {
using PointT = pcl::PointNormal;
using Cloud = pcl::PointCloud<PointT>;
using Features = pcl::PointCloud<pcl::FPFHSignature33>;
using Kde = pcl::registration::TransformationEstimationKDE<PointT, PointT>;

struct Scene {
  Cloud::Ptr src{new Cloud}, tgt{new Cloud};
  Features::Ptr f_src{new Features}, f_tgt{new Features};
  Eigen::Isometry3d truth = Eigen::Isometry3d::Identity();
};

Features::Ptr fpfh(const Cloud::Ptr& cloud) {
  pcl::FPFHEstimation<PointT, PointT, pcl::FPFHSignature33> est;
  est.setInputCloud(cloud);
  est.setInputNormals(cloud);
  est.setRadiusSearch(0.02);
  Features::Ptr f(new Features);
  est.compute(*f);
  return f;
}

// bun0 (with its normals) against a copy moved by 60° and 5 cm: a pose ICP alone cannot reach.
Scene makeScene() {
  Scene s;
  s.src = kdereg::test::loadTestCloud<PointT>("bun0.pcd");
  s.truth.linear() = Eigen::AngleAxisd(M_PI / 3.0, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  s.truth.translation() = Eigen::Vector3d(0.05, -0.02, 0.03);
  pcl::transformPointCloudWithNormals(*s.src, *s.tgt, s.truth.matrix().cast<float>());
  s.f_src = fpfh(s.src);
  s.f_tgt = fpfh(s.tgt);
  return s;
}

using kdereg::test::toIsometry;

TEST(SampleConsensus, PrerejectiveWithKdeEstimatorFindsTheTransform) {
  const Scene s = makeScene();
  pcl::SampleConsensusPrerejective<PointT, PointT, pcl::FPFHSignature33> align;
  align.setTransformationEstimation(pcl::make_shared<Kde>());
  align.setInputSource(s.src);
  align.setSourceFeatures(s.f_src);
  align.setInputTarget(s.tgt);
  align.setTargetFeatures(s.f_tgt);
  align.setMaximumIterations(5000);
  align.setNumberOfSamples(3);
  align.setCorrespondenceRandomness(2);
  align.setSimilarityThreshold(0.9f);
  align.setMaxCorrespondenceDistance(0.005);
  align.setInlierFraction(0.25f);
  Cloud out;
  align.align(out);
  ASSERT_TRUE(align.hasConverged());
  EXPECT_TRUE(kdereg::test::posesNear(toIsometry(align.getFinalTransformation()), s.truth,
                                      2.0 * M_PI / 180.0, 0.005));
}

TEST(SampleConsensus, InitialAlignmentWithKdeEstimatorFindsTheTransform) {
  const Scene s = makeScene();
  pcl::SampleConsensusInitialAlignment<PointT, PointT, pcl::FPFHSignature33> align;
  align.setTransformationEstimation(pcl::make_shared<Kde>());
  align.setInputSource(s.src);
  align.setSourceFeatures(s.f_src);
  align.setInputTarget(s.tgt);
  align.setTargetFeatures(s.f_tgt);
  align.setMinSampleDistance(0.01f);
  align.setMaxCorrespondenceDistance(0.01);
  align.setMaximumIterations(1000);
  Cloud out;
  align.align(out);
  ASSERT_TRUE(align.hasConverged());
  EXPECT_TRUE(kdereg::test::posesNear(toIsometry(align.getFinalTransformation()), s.truth,
                                      2.0 * M_PI / 180.0, 0.005));
}

}  // namespace

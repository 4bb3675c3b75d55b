// SPDX-License-Identifier: BSD-3-Clause
// A user's own point type: the template bodies come from the impl header under PCL_NO_PRECOMPILE.
#define PCL_NO_PRECOMPILE
#include <gtest/gtest.h>
#include <pcl/point_types.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include "test_utils.h"

struct EIGEN_ALIGN16 MarkerPoint {
  PCL_ADD_POINT4D;
  int marker_id;
  PCL_MAKE_ALIGNED_OPERATOR_NEW
};
POINT_CLOUD_REGISTER_POINT_STRUCT(MarkerPoint, (float, x, x)(float, y, y)(float, z, z)(int, marker_id, marker_id))

namespace {

TEST(CustomPointType, EstimatesThroughTheImplHeader) {
  std::mt19937 rng(90);
  const Eigen::Isometry3d truth = kdereg::test::randomTransform(rng, 1.0);
  const kdereg::Points s = kdereg::test::randomPoints(rng, 40, 1.0);
  const kdereg::Points d = kdereg::test::transformPoints(truth, s);
  pcl::PointCloud<MarkerPoint> src, tgt;
  for (Eigen::Index i = 0; i < s.cols(); ++i) {
    MarkerPoint a, b;
    a.getVector3fMap() = s.col(i).cast<float>();
    b.getVector3fMap() = d.col(i).cast<float>();
    a.marker_id = b.marker_id = static_cast<int>(i);
    src.push_back(a);
    tgt.push_back(b);
  }
  pcl::registration::TransformationEstimationKDE<MarkerPoint, MarkerPoint, double> kde;
  Eigen::Matrix4d m;
  kde.estimateRigidTransformation(src, tgt, m);
  Eigen::Isometry3d t;
  t.matrix() = m;
  EXPECT_TRUE(kdereg::test::posesNear(t, truth, 1e-4, 1e-4));
}

}  // namespace

// SPDX-License-Identifier: BSD-3-Clause
// A user's own point types: the template bodies come from the impl headers under PCL_NO_PRECOMPILE.
#define PCL_NO_PRECOMPILE
#include <gtest/gtest.h>
#include <pcl/point_types.h>
#include <pcl/registration/correspondence_rejection_kde.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include <algorithm>
#include <vector>

#include "test_utils.h"

struct EIGEN_ALIGN16 MarkerPoint {
  PCL_ADD_POINT4D;
  int marker_id;
  PCL_MAKE_ALIGNED_OPERATOR_NEW
};
POINT_CLOUD_REGISTER_POINT_STRUCT(MarkerPoint, (float, x, x)(float, y, y)(float, z, z)(int, marker_id, marker_id))

// x, y, z not three consecutive floats: the plugin copies them instead of reading them in place.
struct ScatteredPoint {
  float z;
  int id;
  float x, y;
};
POINT_CLOUD_REGISTER_POINT_STRUCT(ScatteredPoint, (float, z, z)(int, id, id)(float, x, x)(float, y, y))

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

// The rejector on both layouts: the same decision, and the gross pairs (20 %) dropped.
TEST(CustomPointType, RejectorReadsScatteredCoordinatesLikeInPlaceOnes) {
  std::mt19937 rng(91);
  const Eigen::Isometry3d truth = kdereg::test::randomTransform(rng, 1.0);
  const kdereg::Points s = kdereg::test::randomPoints(rng, 60, 1.0);
  kdereg::Points d = kdereg::test::addNoise(rng, kdereg::test::transformPoints(truth, s), 0.01);
  const std::vector<Eigen::Index> gross = kdereg::test::addGrossErrors(rng, d, 0.2, 1.0);
  auto src = pcl::make_shared<pcl::PointCloud<ScatteredPoint>>();
  auto tgt = pcl::make_shared<pcl::PointCloud<ScatteredPoint>>();
  auto src_in_place = pcl::make_shared<pcl::PointCloud<MarkerPoint>>();
  auto tgt_in_place = pcl::make_shared<pcl::PointCloud<MarkerPoint>>();
  pcl::Correspondences pairs;
  for (Eigen::Index i = 0; i < s.cols(); ++i) {
    const Eigen::Vector3f a = s.col(i).cast<float>(), b = d.col(i).cast<float>();
    src->push_back(ScatteredPoint{a.z(), 0, a.x(), a.y()});
    tgt->push_back(ScatteredPoint{b.z(), 0, b.x(), b.y()});
    MarkerPoint p, q;
    p.getVector3fMap() = a;
    q.getVector3fMap() = b;
    src_in_place->push_back(p);
    tgt_in_place->push_back(q);
    pairs.emplace_back(static_cast<int>(i), static_cast<int>(i), 0.f);
  }
  pcl::registration::CorrespondenceRejectorKDE scattered, in_place;
  scattered.setInputSource<ScatteredPoint>(src);
  scattered.setInputTarget<ScatteredPoint>(tgt);
  in_place.setInputSource<MarkerPoint>(src_in_place);
  in_place.setInputTarget<MarkerPoint>(tgt_in_place);
  pcl::Correspondences kept, kept_in_place;
  scattered.getRemainingCorrespondences(pairs, kept);
  in_place.getRemainingCorrespondences(pairs, kept_in_place);
  ASSERT_EQ(kept.size(), kept_in_place.size());
  for (std::size_t k = 0; k < kept.size(); ++k) {
    EXPECT_EQ(kept[k].index_query, kept_in_place[k].index_query);
  }
  EXPECT_GE(kept.size(), static_cast<std::size_t>(s.cols()) - gross.size() - 2);
  for (const auto& c : kept) {
    EXPECT_EQ(std::count(gross.begin(), gross.end(), Eigen::Index{c.index_query}), 0)
        << "gross pair " << c.index_query << " kept";
  }
}

}  // namespace

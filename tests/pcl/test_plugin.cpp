// SPDX-License-Identifier: BSD-3-Clause
// TransformationEstimationKDE as a PCL TransformationEstimation: oracle against PCL's SVD
// estimator, the four overloads, point types, and the defined outcome on bad input.
#include <gtest/gtest.h>
#include <pcl/console/print.h>
#include <pcl/point_types.h>
#include <pcl/registration/transformation_estimation_kde.h>
#include <pcl/registration/transformation_estimation_svd.h>

#include <numeric>

#include "pcl/pcl_test_utils.h"
#include "test_utils.h"

namespace {
using kdereg::test::posesNear;

template <typename PointT>
pcl::PointCloud<PointT> toCloud(const kdereg::Points& p) {
  pcl::PointCloud<PointT> cloud;
  cloud.resize(static_cast<std::size_t>(p.cols()));
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    auto& q = cloud[static_cast<std::size_t>(i)];
    q.x = static_cast<float>(p(0, i));
    q.y = static_cast<float>(p(1, i));
    q.z = static_cast<float>(p(2, i));
  }
  return cloud;
}

using kdereg::test::toIsometry;

struct Clouds {
  Eigen::Isometry3d truth;
  pcl::PointCloud<pcl::PointXYZ> src, tgt;
};

Clouds makeClouds(unsigned seed, Eigen::Index n, double sigma, double outliers) {
  std::mt19937 rng(seed);
  Clouds c;
  c.truth = kdereg::test::randomTransform(rng, 2.0);
  const kdereg::Points s = kdereg::test::randomPoints(rng, n, 1.0);
  kdereg::Points d = kdereg::test::addNoise(rng, kdereg::test::transformPoints(c.truth, s), sigma);
  kdereg::test::addGrossErrors(rng, d, outliers, 30.0 * sigma);
  c.src = toCloud<pcl::PointXYZ>(s);
  c.tgt = toCloud<pcl::PointXYZ>(d);
  return c;
}

template <typename Scalar>
class PluginTest : public ::testing::Test {};
using Scalars = ::testing::Types<float, double>;
class ScalarNames {
 public:
  template <typename T>
  static std::string GetName(int) {
    return std::is_same<T, float>::value ? "float" : "double";
  }
};
TYPED_TEST_SUITE(PluginTest, Scalars, ScalarNames);

TYPED_TEST(PluginTest, ZeroIterationsEqualsTransformationEstimationSVD) {
  using Scalar = TypeParam;
  const double tol = std::is_same<Scalar, double>::value ? 1e-9 : 1e-5;
  for (unsigned seed = 0; seed < 10; ++seed) {
    const Clouds c = makeClouds(seed, 100, 0.01, 0.2);
    pcl::registration::TransformationEstimationSVD<pcl::PointXYZ, pcl::PointXYZ, Scalar> svd;
    pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ, Scalar> kde;
    kde.setMaximumIterations(0);
    Eigen::Matrix<Scalar, 4, 4> m_svd, m_kde;
    svd.estimateRigidTransformation(c.src, c.tgt, m_svd);
    kde.estimateRigidTransformation(c.src, c.tgt, m_kde);
    EXPECT_TRUE(posesNear(toIsometry(m_kde), toIsometry(m_svd), tol, tol)) << "seed " << seed;
  }
}

TYPED_TEST(PluginTest, RecoversNoiseFreeTransforms) {
  using Scalar = TypeParam;
  const double tol = std::is_same<Scalar, double>::value ? 1e-5 : 1e-4;
  for (unsigned seed = 20; seed < 30; ++seed) {
    const Clouds c = makeClouds(seed, 60, 0.0, 0.0);
    pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ, Scalar> kde;
    Eigen::Matrix<Scalar, 4, 4> m;
    kde.estimateRigidTransformation(c.src, c.tgt, m);
    // Input is float (PointXYZ): 1e-7 relative rounding of unit-size clouds.
    EXPECT_TRUE(posesNear(toIsometry(m), c.truth, tol, tol)) << "seed " << seed;
    EXPECT_TRUE(kde.lastEstimateSucceeded());
  }
}

TYPED_TEST(PluginTest, AllFourOverloadsAgree) {
  using Scalar = TypeParam;
  const Clouds c = makeClouds(40, 120, 0.01, 0.2);
  pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ, Scalar> kde;
  Eigen::Matrix<Scalar, 4, 4> m1, m2, m3, m4;
  kde.estimateRigidTransformation(c.src, c.tgt, m1);
  const Eigen::VectorXd w1 = kde.getWeights();

  // Embed the pairs in larger clouds, shuffled, and address them by indices / correspondences.
  std::mt19937 rng(40);
  std::vector<int> perm(120);
  std::iota(perm.begin(), perm.end(), 0);
  std::shuffle(perm.begin(), perm.end(), rng);
  pcl::PointCloud<pcl::PointXYZ> big_src(200, 1), big_tgt(200, 1);
  pcl::Indices is, it;
  pcl::Correspondences corr;
  for (int k = 0; k < 120; ++k) {
    const int slot_s = 199 - perm[static_cast<std::size_t>(k)];
    const int slot_t = perm[static_cast<std::size_t>(k)];
    big_src[static_cast<std::size_t>(slot_s)] = c.src[static_cast<std::size_t>(k)];
    big_tgt[static_cast<std::size_t>(slot_t)] = c.tgt[static_cast<std::size_t>(k)];
    is.push_back(slot_s);
    it.push_back(slot_t);
    corr.emplace_back(slot_s, slot_t, 123.0f);  // the union's value must be ignored by default
  }
  kde.estimateRigidTransformation(big_src, is, c.tgt, m2);
  kde.estimateRigidTransformation(big_src, is, big_tgt, it, m3);
  kde.estimateRigidTransformation(big_src, big_tgt, corr, m4);
  const Eigen::VectorXd w4 = kde.getWeights();
  const double tol = std::is_same<Scalar, double>::value ? 1e-12 : 1e-6;
  EXPECT_TRUE(posesNear(toIsometry(m2), toIsometry(m1), tol, tol));
  EXPECT_TRUE(posesNear(toIsometry(m3), toIsometry(m1), tol, tol));
  EXPECT_TRUE(posesNear(toIsometry(m4), toIsometry(m1), tol, tol));
  ASSERT_EQ(w4.size(), 120);
  EXPECT_LT((w4 - w1).cwiseAbs().maxCoeff(), 1e-9);  // weights in input (correspondence) order
}

TYPED_TEST(PluginTest, BadInputGivesIdentityAndAnError) {
  using Scalar = TypeParam;
  const Clouds c = makeClouds(50, 30, 0.01, 0.0);
  pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ, Scalar> kde;
  const auto level = pcl::console::getVerbosityLevel();
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  Eigen::Matrix<Scalar, 4, 4> m;
  auto check = [&](const char* what) {
    EXPECT_TRUE(m.isIdentity(0)) << what;
    EXPECT_FALSE(kde.lastEstimateSucceeded()) << what;
    EXPECT_FALSE(kde.getLastError().empty()) << what;
    EXPECT_EQ(kde.getWeights().size(), 0) << what;
  };
  pcl::PointCloud<pcl::PointXYZ> shorter = c.tgt;
  shorter.resize(29);
  m.setConstant(7);
  kde.estimateRigidTransformation(c.src, shorter, m);
  check("size mismatch");
  m.setConstant(7);
  kde.estimateRigidTransformation(c.src, pcl::Indices{0, 1, 99}, c.tgt, pcl::Indices{0, 1, 2}, m);
  check("index out of range");
  m.setConstant(7);
  pcl::Correspondences corr{pcl::Correspondence(0, 1, 0.f), pcl::Correspondence(-1, 2, 0.f)};
  kde.estimateRigidTransformation(c.src, c.tgt, corr, m);
  check("negative correspondence index");
  m.setConstant(7);
  kde.estimateRigidTransformation(c.src, c.tgt, pcl::Correspondences(2), m);
  check("two pairs");
  pcl::PointCloud<pcl::PointXYZ> line(10, 1);
  for (std::size_t i = 0; i < 10; ++i) line[i] = pcl::PointXYZ(float(i), 2.f * float(i), 0.f);
  m.setConstant(7);
  kde.estimateRigidTransformation(line, line, m);
  check("collinear");
  EXPECT_NE(kde.getLastError().find("collinear"), std::string::npos) << kde.getLastError();
  pcl::console::setVerbosityLevel(level);
  // The next good estimate clears the error.
  kde.estimateRigidTransformation(c.src, c.tgt, m);
  EXPECT_TRUE(kde.lastEstimateSucceeded());
  EXPECT_TRUE(kde.getLastError().empty());
}

TEST(Plugin, SkipsNaNPointsLikeAnOrganizedCloud) {
  Clouds c = makeClouds(60, 80, 0.01, 0.0);
  c.src[3].x = std::numeric_limits<float>::quiet_NaN();
  c.tgt[9].z = std::numeric_limits<float>::quiet_NaN();
  pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ> kde;
  Eigen::Matrix4f m;
  kde.estimateRigidTransformation(c.src, c.tgt, m);
  EXPECT_TRUE(m.allFinite());
  EXPECT_EQ(kde.getLastResult().skipped_nonfinite, 2u);
  EXPECT_EQ(kde.getWeights()(3), 0.0);
  EXPECT_TRUE(posesNear(toIsometry(m), c.truth, 0.01, 0.01));
}

TEST(Plugin, OptionsRoundTripAndCorrespondenceWeightsAreOptIn) {
  pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ> kde;
  EXPECT_EQ(kde.getMaximumIterations(), 3);
  EXPECT_EQ(kde.getBandwidth(), 0.0);
  EXPECT_TRUE(kde.getLeaveOneOut());
  EXPECT_FALSE(kde.getUseCorrespondenceWeights());
  kde.setMaximumIterations(5);
  kde.setBandwidth(0.5);
  kde.setLeaveOneOut(false);
  EXPECT_EQ(kde.getMaximumIterations(), 5);
  EXPECT_EQ(kde.getBandwidth(), 0.5);
  EXPECT_FALSE(kde.getLeaveOneOut());

  // With correspondence weights on, a zero weight removes the pair.
  Clouds c = makeClouds(70, 60, 0.0, 0.0);
  pcl::Correspondences corr;
  for (int i = 0; i < 60; ++i) corr.emplace_back(i, i, 1.0f);
  for (int i = 0; i < 10; ++i) {
    c.tgt[static_cast<std::size_t>(i)].x += 0.05f;
    corr[static_cast<std::size_t>(i)].weight = 0.0f;
  }
  pcl::registration::TransformationEstimationKDE<pcl::PointXYZ, pcl::PointXYZ> lsq;
  lsq.setMaximumIterations(0);
  lsq.setUseCorrespondenceWeights(true);
  Eigen::Matrix4f m;
  lsq.estimateRigidTransformation(c.src, c.tgt, corr, m);
  EXPECT_TRUE(posesNear(toIsometry(m), c.truth, 1e-4, 1e-4));
}

// Every instantiated point type works through the precompiled library.
template <typename PointT>
class PointTypeTest : public ::testing::Test {};
using PointTypes = ::testing::Types<pcl::PointXYZ, pcl::PointXYZI, pcl::PointXYZRGB, pcl::PointXYZRGBA,
                                    pcl::PointNormal, pcl::PointXYZINormal, pcl::PointXYZRGBNormal>;
TYPED_TEST_SUITE(PointTypeTest, PointTypes);

TYPED_TEST(PointTypeTest, EstimatesWithFloatAndDouble) {
  std::mt19937 rng(80);
  const Eigen::Isometry3d truth = kdereg::test::randomTransform(rng, 1.0);
  const kdereg::Points s = kdereg::test::randomPoints(rng, 50, 1.0);
  const auto src = toCloud<TypeParam>(s);
  const auto tgt = toCloud<TypeParam>(kdereg::test::transformPoints(truth, s));
  pcl::registration::TransformationEstimationKDE<TypeParam, TypeParam, float> kf;
  pcl::registration::TransformationEstimationKDE<TypeParam, TypeParam, double> kd;
  Eigen::Matrix4f mf;
  Eigen::Matrix4d md;
  kf.estimateRigidTransformation(src, tgt, mf);
  kd.estimateRigidTransformation(src, tgt, md);
  EXPECT_TRUE(posesNear(toIsometry(mf), truth, 1e-4, 1e-4));
  EXPECT_TRUE(posesNear(toIsometry(md), truth, 1e-4, 1e-4));
}

}  // namespace

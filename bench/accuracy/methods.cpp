// SPDX-License-Identifier: BSD-3-Clause
#include "methods.h"

#include <pcl/console/print.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/transformation_estimation_svd.h>
#include <pcl/sample_consensus/ransac.h>
#include <pcl/sample_consensus/sac_model_registration.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <vector>

#include "kdereg/errors.h"

namespace kdereg::bench {
namespace {

Points residualVectors(const Eigen::Isometry3d& t, const Points& s, const Points& d) {
  return (t.linear() * s).colwise() + t.translation() - d;
}

double spread(const Points& d) {
  return std::sqrt((d.colwise() - d.rowwise().mean()).squaredNorm() / static_cast<double>(d.cols()));
}

bool small(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double scale) {
  return rotationAngle(a, b) < 1e-10 && (a.translation() - b.translation()).norm() < 1e-10 * scale;
}

double median(std::vector<double> v) {
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  return v[mid];
}

// Weighted fit that keeps `fallback` when the weights leave a degenerate set.
Eigen::Isometry3d fitOr(const Points& s, const Points& d, const Eigen::VectorXd& w,
                        const Eigen::Isometry3d& fallback) {
  try {
    return fitRigid(s, d, w);
  } catch (const Error&) {
    return fallback;
  }
}

pcl::PointCloud<pcl::PointXYZ>::Ptr toCloud(const Points& p) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr c(new pcl::PointCloud<pcl::PointXYZ>);
  c->resize(static_cast<std::size_t>(p.cols()));
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    (*c)[static_cast<std::size_t>(i)] = pcl::PointXYZ(static_cast<float>(p(0, i)),
                                                      static_cast<float>(p(1, i)),
                                                      static_cast<float>(p(2, i)));
  }
  return c;
}

}  // namespace

Eigen::Isometry3d hornQuaternion(const Points& source, const Points& target) {
  const Eigen::Vector3d sm = source.rowwise().mean();
  const Eigen::Vector3d dm = target.rowwise().mean();
  const Eigen::Matrix3d m = (source.colwise() - sm) * (target.colwise() - dm).transpose();
  const double sxx = m(0, 0), sxy = m(0, 1), sxz = m(0, 2), syx = m(1, 0), syy = m(1, 1),
               syz = m(1, 2), szx = m(2, 0), szy = m(2, 1), szz = m(2, 2);
  Eigen::Matrix4d n;
  n << sxx + syy + szz, syz - szy, szx - sxz, sxy - syx,
       syz - szy, sxx - syy - szz, sxy + syx, szx + sxz,
       szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy,
       sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(n);
  const Eigen::Vector4d v = eig.eigenvectors().col(3);
  const Eigen::Quaterniond q(v(0), v(1), v(2), v(3));
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = q.normalized().toRotationMatrix();
  t.translation() = dm - t.linear() * sm;
  return t;
}

double residualScale(const Points& e) {
  const Eigen::Index n = e.cols();
  std::vector<double> buf(static_cast<std::size_t>(3 * n));
  for (int k = 0; k < 3; ++k) {
    std::vector<double> axis(static_cast<std::size_t>(n));
    for (Eigen::Index i = 0; i < n; ++i) axis[static_cast<std::size_t>(i)] = e(k, i);
    const double med = median(axis);
    for (Eigen::Index i = 0; i < n; ++i) {
      buf[static_cast<std::size_t>(k * n + i)] = std::abs(e(k, i) - med);
    }
  }
  return 1.482602218505602 * median(buf);
}

Eigen::VectorXd tlsWeights(const Eigen::VectorXd& r2, double mu, double c2) {
  const double lo = mu / (mu + 1.0) * c2, hi = (mu + 1.0) / mu * c2;
  Eigen::VectorXd w(r2.size());
  for (Eigen::Index i = 0; i < r2.size(); ++i) {
    if (r2(i) >= hi) w(i) = 0.0;
    else if (r2(i) <= lo) w(i) = 1.0;
    else w(i) = std::sqrt(c2 * mu * (mu + 1.0) / r2(i)) - mu;
  }
  return w;
}

Eigen::VectorXd mEstimatorWeights(const Points& e, MKernel kernel, double scale_floor) {
  const Eigen::Index n = e.cols();
  const double sigma = std::max(residualScale(e), scale_floor);
  Eigen::VectorXd w(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double u = e.col(i).norm() / sigma;
    if (kernel == MKernel::Huber) {
      constexpr double k = 1.345;
      w(i) = u <= k ? 1.0 : k / u;
    } else {
      constexpr double c = 4.685;
      const double a = u / c;
      w(i) = a < 1.0 ? (1.0 - a * a) * (1.0 - a * a) : 0.0;
    }
  }
  return w;
}

Eigen::VectorXd welschWeights(const Points& e) {
  const Eigen::VectorXd d2 = e.colwise().squaredNorm().transpose();
  const double sigma2 = d2.maxCoeff() / 9.0;
  if (!(sigma2 > 0.0)) return Eigen::VectorXd::Ones(e.cols());
  return (-d2.array() / (2.0 * sigma2)).exp().matrix();
}

Eigen::Isometry3d irls(const Points& source, const Points& target, MKernel kernel) {
  const double sc = spread(target);
  Eigen::Isometry3d t = fitRigid(source, target);
  for (int it = 0; it < 50; ++it) {
    const Eigen::VectorXd w = mEstimatorWeights(residualVectors(t, source, target), kernel, 1e-12 * sc);
    const Eigen::Isometry3d next = fitOr(source, target, w, t);
    const bool done = small(next, t, sc);
    t = next;
    if (done) break;
  }
  return t;
}

Eigen::Isometry3d gncTls(const Points& source, const Points& target, double noise_bound) {
  const double c2 = noise_bound * noise_bound;
  Eigen::Isometry3d t = fitRigid(source, target);
  Eigen::VectorXd r2 = residualVectors(t, source, target).colwise().squaredNorm().transpose();
  const double denom = 2.0 * r2.maxCoeff() - c2;
  if (!(denom > 0.0)) return t;  // every residual is within the bound: least squares is TLS
  double mu = c2 / denom;
  for (int it = 0; it < 1000; ++it) {
    const Eigen::VectorXd w = tlsWeights(r2, mu, c2);
    t = fitOr(source, target, w, t);
    r2 = residualVectors(t, source, target).colwise().squaredNorm().transpose();
    const double binary = (w.array() * (1.0 - w.array())).sum();
    if (binary < 1e-6 && it > 0) break;
    mu *= 1.4;
  }
  return t;
}

Eigen::Isometry3d welschPcl(const Points& source, const Points& target) {
  const double sc = spread(target);
  Eigen::Isometry3d t = fitRigid(source, target);
  for (int it = 0; it < 50; ++it) {
    const Points e = residualVectors(t, source, target);
    if (!(e.colwise().squaredNorm().maxCoeff() > 0.0)) break;
    const Eigen::VectorXd w = welschWeights(e);
    const Eigen::Isometry3d next = fitOr(source, target, w / w.sum(), t);
    const bool done = small(next, t, sc);
    t = next;
    if (done) break;
  }
  return t;
}

Eigen::Isometry3d pclRansac(const Points& source, const Points& target, double threshold) {
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  const auto src = toCloud(source);
  const auto tgt = toCloud(target);
  pcl::SampleConsensusModelRegistration<pcl::PointXYZ>::Ptr model(
      new pcl::SampleConsensusModelRegistration<pcl::PointXYZ>(src));
  model->setInputTarget(tgt);
  pcl::RandomSampleConsensus<pcl::PointXYZ> ransac(model, threshold);
  if (!ransac.computeModel()) return fitRigid(source, target);
  pcl::Indices inliers;
  ransac.getInliers(inliers);
  Eigen::VectorXf coeff, refined;
  ransac.getModelCoefficients(coeff);
  if (inliers.size() >= 3) {
    model->optimizeModelCoefficients(inliers, coeff, refined);
  } else {
    refined = coeff;
  }
  if (refined.size() != 16) return fitRigid(source, target);
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = static_cast<double>(refined(r * 4 + c));
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  // Re-orthonormalise the float matrix so rotation errors are not polluted by float round-off.
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m.topLeftCorner<3, 3>(),
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  t.linear() = svd.matrixU() * svd.matrixV().transpose();
  t.translation() = m.topRightCorner<3, 1>();
  return t;
}

Eigen::Isometry3d pclSvd(const Points& source, const Points& target) {
  pcl::PointCloud<pcl::PointXYZ> src, tgt;
  for (Eigen::Index i = 0; i < source.cols(); ++i) {
    src.push_back(pcl::PointXYZ(static_cast<float>(source(0, i)), static_cast<float>(source(1, i)),
                                static_cast<float>(source(2, i))));
    tgt.push_back(pcl::PointXYZ(static_cast<float>(target(0, i)), static_cast<float>(target(1, i)),
                                static_cast<float>(target(2, i))));
  }
  pcl::registration::TransformationEstimationSVD<pcl::PointXYZ, pcl::PointXYZ, double> svd;
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  svd.estimateRigidTransformation(src, tgt, m);
  Eigen::Isometry3d t;
  t.matrix() = m;
  return t;
}

}  // namespace kdereg::bench

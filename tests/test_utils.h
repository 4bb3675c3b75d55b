// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Shared helpers of the test suites: seeded random data and pose comparisons.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <vector>

#include "kdereg/rigid_fit.h"

namespace kdereg::test {

inline Eigen::Isometry3d randomTransform(std::mt19937& rng, double max_translation = 10.0) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(-max_translation, max_translation);
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  q.normalize();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = q.toRotationMatrix();
  t.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return t;
}

/// n points uniform in a cube of half-size `extent`.
inline Points randomPoints(std::mt19937& rng, Eigen::Index n, double extent = 1.0) {
  std::uniform_real_distribution<double> u(-extent, extent);
  Points p(3, n);
  for (Eigen::Index i = 0; i < n; ++i) p.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return p;
}

inline Points transformPoints(const Eigen::Isometry3d& t, const Points& p) {
  return (t.linear() * p).colwise() + t.translation();
}

inline Points addNoise(std::mt19937& rng, const Points& p, double sigma) {
  std::normal_distribution<double> g(0.0, sigma);
  Points q = p;
  for (Eigen::Index i = 0; i < q.size(); ++i) q.data()[i] += g(rng);
  return q;
}

/// Replaces a `fraction` of the target points by gross errors: offsets of `magnitude` in a random
/// direction. Returns the indices replaced.
inline std::vector<Eigen::Index> addGrossErrors(std::mt19937& rng, Points& target, double fraction,
                                                double magnitude) {
  std::vector<Eigen::Index> idx(static_cast<std::size_t>(target.cols()));
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<Eigen::Index>(i);
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(static_cast<std::size_t>(std::lround(fraction * static_cast<double>(target.cols()))));
  std::normal_distribution<double> g(0.0, 1.0);
  for (Eigen::Index i : idx) {
    Eigen::Vector3d dir(g(rng), g(rng), g(rng));
    target.col(i) += magnitude * dir.normalized();
  }
  return idx;
}

/// Gross errors that bias least squares, on a `fraction` of the pairs: the target point moves by
/// 30σ along a random direction n plus 20σ · x along a direction m ⟂ n, with x the source point's
/// first coordinate about the sources' mean over `extent` (about −1 to 1) — a common shift and a
/// shear, so least squares' translation and rotation both move — plus a uniform scatter of up to
/// 10σ per axis, so that the gross errors do not form a dense cluster of their own. Every
/// displacement is at least 12σ. Returns a flag per pair (1 inlier, 0 outlier): the weights of
/// the inlier oracle.
inline Eigen::VectorXd addBiasedGrossErrors(std::mt19937& rng, const Points& source, Points& target,
                                            double fraction, double sigma, double extent) {
  std::vector<Eigen::Index> idx(static_cast<std::size_t>(target.cols()));
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<Eigen::Index>(i);
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(static_cast<std::size_t>(std::lround(fraction * static_cast<double>(target.cols()))));
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(-10.0 * sigma, 10.0 * sigma);
  const Eigen::Vector3d n = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  const Eigen::Vector3d m = n.unitOrthogonal();
  const double mean_x = source.row(0).mean();
  Eigen::VectorXd inlier = Eigen::VectorXd::Ones(target.cols());
  for (Eigen::Index i : idx) {
    const double x = (source(0, i) - mean_x) / extent;
    target.col(i) += 30.0 * sigma * n + 20.0 * sigma * x * m + Eigen::Vector3d(u(rng), u(rng), u(rng));
    inlier(i) = 0.0;
  }
  return inlier;
}

/// sqrt(mean ‖a s − b s‖²) over the points s: one number for a pose error (rotation and
/// translation) in the points' units.
inline double pointRms(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, const Points& s) {
  const Points diff =
      ((a.linear() - b.linear()) * s).colwise() + (a.translation() - b.translation());
  return std::sqrt(diff.squaredNorm() / static_cast<double>(s.cols()));
}

inline double translationError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}

/// Compares poses by geodesic angle and translation distance; prints both matrices on failure.
inline ::testing::AssertionResult posesNear(const Eigen::Isometry3d& actual,
                                            const Eigen::Isometry3d& expected, double max_angle,
                                            double max_translation) {
  const double angle = rotationAngle(actual, expected);
  const double dt = translationError(actual, expected);
  if (angle <= max_angle && dt <= max_translation) return ::testing::AssertionSuccess();
  std::ostringstream msg;
  msg << "angle " << angle << " (max " << max_angle << "), translation " << dt << " (max "
      << max_translation << ")\nactual:\n"
      << actual.matrix() << "\nexpected:\n"
      << expected.matrix();
  return ::testing::AssertionFailure() << msg.str();
}

}  // namespace kdereg::test

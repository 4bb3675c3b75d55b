#include "kdereg/rigid_fit.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>
#include <sstream>

#include "kdereg/errors.h"

namespace kdereg {
namespace {

// Throws when a weighted point set does not span at least a plane.
void checkSpread(const Eigen::Matrix3d& covariance, const Eigen::Vector3d& centroid,
                 double degeneracy_ratio, const char* which) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(covariance, Eigen::EigenvaluesOnly);
  // Eigenvalues ascending; clamp round-off negatives.
  const double s1 = std::sqrt(std::max(eig.eigenvalues()(2), 0.0));
  const double s2 = std::sqrt(std::max(eig.eigenvalues()(1), 0.0));
  if (!(s1 > 1e-12 * centroid.norm()) || s1 == 0.0) {
    std::ostringstream msg;
    msg << "kdereg: the weighted " << which << " points are coincident (spread " << s1
        << " at centroid distance " << centroid.norm() << "); a rigid transform needs 3 points"
        << " spanning a plane";
    throw DegenerateInput(msg.str());
  }
  if (s2 <= degeneracy_ratio * s1) {
    std::ostringstream msg;
    msg << "kdereg: the weighted " << which << " points are (near-)collinear: principal spreads "
        << s1 << " and " << s2 << " (ratio " << s2 / s1 << " <= " << degeneracy_ratio
        << "), so the rotation about their line is undetermined";
    throw DegenerateInput(msg.str());
  }
}

}  // namespace

Eigen::Isometry3d fitRigid(const Points& source, const Points& target,
                           const Eigen::VectorXd& weights, double degeneracy_ratio) {
  const Eigen::Index n = source.cols();
  if (target.cols() != n || weights.size() != n) {
    std::ostringstream msg;
    msg << "kdereg::fitRigid: sizes differ: " << n << " source points, " << target.cols()
        << " target points, " << weights.size() << " weights";
    throw InvalidInput(msg.str());
  }
  if (n < 3) {
    throw InvalidInput("kdereg::fitRigid: " + std::to_string(n) +
                       " pairs given, at least 3 are needed");
  }
  Eigen::Index ref = -1;
  Eigen::Index positive = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double w = weights(i);
    if (!std::isfinite(w) || w < 0.0) {
      std::ostringstream msg;
      msg << "kdereg::fitRigid: weight " << i << " is " << w
          << "; weights must be finite and non-negative";
      throw InvalidInput(msg.str());
    }
    if (w > 0.0) {
      if (!source.col(i).allFinite() || !target.col(i).allFinite()) {
        throw InvalidInput("kdereg::fitRigid: pair " + std::to_string(i) +
                           " has a non-finite coordinate");
      }
      if (ref < 0) ref = i;
      ++positive;
    }
  }
  if (ref < 0) throw DegenerateInput("kdereg::fitRigid: all weights are zero");
  if (positive < 3) {
    throw DegenerateInput("kdereg::fitRigid: only " + std::to_string(positive) +
                          " pairs have positive weight, at least 3 are needed");
  }

  // One pass: Σw, Σw·p, Σw·q, Σw·p pᵀ, Σw·q qᵀ, Σw·p qᵀ about the reference pair (p0, q0).
  const Eigen::Vector3d p0 = source.col(ref);
  const Eigen::Vector3d q0 = target.col(ref);
  double sw = 0.0;
  Eigen::Vector3d sp = Eigen::Vector3d::Zero();
  Eigen::Vector3d sq = Eigen::Vector3d::Zero();
  Eigen::Matrix3d spp = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d sqq = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d spq = Eigen::Matrix3d::Zero();
  for (Eigen::Index i = 0; i < n; ++i) {
    const double w = weights(i);
    if (w == 0.0) continue;
    const Eigen::Vector3d p = source.col(i) - p0;
    const Eigen::Vector3d q = target.col(i) - q0;
    sw += w;
    sp += w * p;
    sq += w * q;
    spp.noalias() += (w * p) * p.transpose();
    sqq.noalias() += (w * q) * q.transpose();
    spq.noalias() += (w * p) * q.transpose();
  }
  if (!(sw > 0.0) || !std::isfinite(sw)) {
    throw DegenerateInput("kdereg::fitRigid: the weights sum to " + std::to_string(sw));
  }
  const Eigen::Vector3d mp = sp / sw;
  const Eigen::Vector3d mq = sq / sw;
  const Eigen::Matrix3d cov_p = spp / sw - mp * mp.transpose();
  const Eigen::Matrix3d cov_q = sqq / sw - mq * mq.transpose();
  const Eigen::Matrix3d cross = spq / sw - mp * mq.transpose();
  const Eigen::Vector3d centroid_p = p0 + mp;
  const Eigen::Vector3d centroid_q = q0 + mq;
  checkSpread(cov_p, centroid_p, degeneracy_ratio, "source");
  checkSpread(cov_q, centroid_q, degeneracy_ratio, "target");

  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cross, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& u = svd.matrixU();
  const Eigen::Matrix3d& v = svd.matrixV();
  Eigen::Vector3d d(1.0, 1.0, (v * u.transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  const Eigen::Matrix3d r = v * d.asDiagonal() * u.transpose();

  Eigen::Isometry3d result = Eigen::Isometry3d::Identity();
  result.linear() = r;
  result.translation() = centroid_q - r * centroid_p;
  return result;
}

Eigen::Isometry3d fitRigid(const Points& source, const Points& target, double degeneracy_ratio) {
  return fitRigid(source, target, Eigen::VectorXd::Ones(source.cols()), degeneracy_ratio);
}

double rotationAngle(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::Quaterniond q(Eigen::Matrix3d(a.linear() * b.linear().transpose()));
  return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w()));
}

}  // namespace kdereg

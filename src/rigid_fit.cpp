#include "kdereg/rigid_fit.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

#include "kdereg/errors.h"
#include "parallel.h"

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

namespace {

// Weighted moments about a reference pair (p0, q0), and the first invalid input seen.
struct Moments {
  double sw = 0.0;
  Eigen::Vector3d sp = Eigen::Vector3d::Zero();
  Eigen::Vector3d sq = Eigen::Vector3d::Zero();
  Eigen::Matrix3d spp = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d sqq = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d spq = Eigen::Matrix3d::Zero();
  Eigen::Index positive = 0;
  Eigen::Index bad = -1;        // first index with a bad weight or a non-finite weighted pair
  bool bad_weight = false;      // which of the two

  void add(const Moments& o) {
    sw += o.sw;
    sp += o.sp;
    sq += o.sq;
    spp += o.spp;
    sqq += o.sqq;
    spq += o.spq;
    positive += o.positive;
    if (bad < 0 && o.bad >= 0) bad = o.bad, bad_weight = o.bad_weight;
  }
};

// Pairs per block of the moment sums. Blocks are fixed by n alone and summed in order, so the
// result does not depend on how many threads computed the blocks.
constexpr Eigen::Index kBlock = 16384;

template <typename Weight>
void accumulate(const Points& source, const Points& target, const Weight& weight,
                const Eigen::Vector3d& p0, const Eigen::Vector3d& q0, Eigen::Index begin,
                Eigen::Index end, Moments& m) {
  const double* ps = source.data();
  const double* pt = target.data();
  for (Eigen::Index i = begin; i < end; ++i) {
    const double w = weight(i);
    if (!(w >= 0.0) || !std::isfinite(w)) {
      if (m.bad < 0) m.bad = i, m.bad_weight = true;
      continue;
    }
    if (w == 0.0) continue;
    const Eigen::Vector3d p = Eigen::Vector3d(ps[3 * i], ps[3 * i + 1], ps[3 * i + 2]) - p0;
    const Eigen::Vector3d q = Eigen::Vector3d(pt[3 * i], pt[3 * i + 1], pt[3 * i + 2]) - q0;
    if (!p.allFinite() || !q.allFinite()) {
      if (m.bad < 0) m.bad = i, m.bad_weight = false;
      continue;
    }
    ++m.positive;
    const Eigen::Vector3d wp = w * p;
    m.sw += w;
    m.sp += wp;
    m.sq += w * q;
    m.spp.noalias() += wp * p.transpose();
    m.sqq.noalias() += (w * q) * q.transpose();
    m.spq.noalias() += wp * q.transpose();
  }
}

// One streaming pass over the pairs (blocks in parallel from 2 blocks up), then the closed form.
template <typename Weight>
Eigen::Isometry3d fitImpl(const Points& source, const Points& target, const Weight& weight,
                          Eigen::Index n_weights, double degeneracy_ratio) {
  const Eigen::Index n = source.cols();
  if (target.cols() != n || n_weights != n) {
    std::ostringstream msg;
    msg << "kdereg::fitRigid: sizes differ: " << n << " source points, " << target.cols()
        << " target points, " << n_weights << " weights";
    throw InvalidInput(msg.str());
  }
  if (n < 3) {
    throw InvalidInput("kdereg::fitRigid: " + std::to_string(n) +
                       " pairs given, at least 3 are needed");
  }
  const auto throwBad = [&](Eigen::Index i, bool bad_weight) {
    if (bad_weight) {
      std::ostringstream msg;
      msg << "kdereg::fitRigid: weight " << i << " is " << weight(i)
          << "; weights must be finite and non-negative";
      throw InvalidInput(msg.str());
    }
    throw InvalidInput("kdereg::fitRigid: pair " + std::to_string(i) +
                       " has a non-finite coordinate");
  };
  // Reference pair: the first with positive weight (errors before it are reported first).
  Eigen::Index ref = -1;
  for (Eigen::Index i = 0; i < n && ref < 0; ++i) {
    const double w = weight(i);
    if (!(w >= 0.0) || !std::isfinite(w)) throwBad(i, true);
    if (w > 0.0) {
      if (!source.col(i).allFinite() || !target.col(i).allFinite()) throwBad(i, false);
      ref = i;
    }
  }
  if (ref < 0) throw DegenerateInput("kdereg::fitRigid: all weights are zero");

  const Eigen::Vector3d p0 = source.col(ref);
  const Eigen::Vector3d q0 = target.col(ref);
  const Eigen::Index blocks = (n - ref + kBlock - 1) / kBlock;
  Moments total;
  if (blocks <= 1) {
    accumulate(source, target, weight, p0, q0, ref, n, total);
  } else {
    std::vector<Moments> part(static_cast<std::size_t>(blocks));
KDEREG_OMP(omp parallel for schedule(static))
    for (Eigen::Index b = 0; b < blocks; ++b) {
      const Eigen::Index begin = ref + b * kBlock;
      accumulate(source, target, weight, p0, q0, begin, std::min(n, begin + kBlock),
                 part[static_cast<std::size_t>(b)]);
    }
    for (const Moments& m : part) total.add(m);
  }
  if (total.bad >= 0) throwBad(total.bad, total.bad_weight);
  if (total.positive < 3) {
    throw DegenerateInput("kdereg::fitRigid: only " + std::to_string(total.positive) +
                          " pairs have positive weight, at least 3 are needed");
  }
  const double sw = total.sw;
  if (!(sw > 0.0) || !std::isfinite(sw)) {
    throw DegenerateInput("kdereg::fitRigid: the weights sum to " + std::to_string(sw));
  }
  const Eigen::Vector3d mp = total.sp / sw;
  const Eigen::Vector3d mq = total.sq / sw;
  const Eigen::Matrix3d cov_p = total.spp / sw - mp * mp.transpose();
  const Eigen::Matrix3d cov_q = total.sqq / sw - mq * mq.transpose();
  const Eigen::Matrix3d cross = total.spq / sw - mp * mq.transpose();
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

}  // namespace

Eigen::Isometry3d fitRigid(const Points& source, const Points& target,
                           const Eigen::VectorXd& weights, double degeneracy_ratio) {
  const double* w = weights.data();
  return fitImpl(source, target, [w](Eigen::Index i) { return w[i]; }, weights.size(),
                 degeneracy_ratio);
}

Eigen::Isometry3d fitRigid(const Points& source, const Points& target, double degeneracy_ratio) {
  return fitImpl(source, target, [](Eigen::Index) { return 1.0; }, source.cols(),
                 degeneracy_ratio);
}

double rotationAngle(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::Quaterniond q(Eigen::Matrix3d(a.linear() * b.linear().transpose()));
  return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w()));
}

}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/rigid_fit.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

#include "kdereg/errors.h"
#include "parallel.h"
#include "rigid_moments.h"
#include "target_clones.h"

namespace kdereg {
namespace {

// Throws when a point set with principal spreads (standard deviations) s1 ≥ s2 does not span at
// least a plane.
void checkSpreads(double s1, double s2, const Eigen::Vector3d& centroid, double degeneracy_ratio,
                  const char* which) {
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

// Throws when a weighted point set does not span at least a plane.
// Fast path first, a sufficient condition that skips the eigen solver for clearly spread sets:
// with trace T = λ₁ + λ₂ + λ₃ and e₂ = λ₁λ₂ + λ₁λ₃ + λ₂λ₃ (the sum of the 2×2 principal
// minors), λ₃ ≤ λ₂ ≤ λ₁ ≤ T gives e₂ ≤ 3 λ₁ λ₂, so λ₂ ≥ e₂ / (3T). Hence e₂ > (3 r² + 10⁻¹³) T²
// implies λ₂ > r² λ₁ + 3·10⁻¹⁴ λ₁, and T > 3 (10⁻¹² ‖c‖)² implies λ₁ ≥ T/3 > (10⁻¹² ‖c‖)²: both
// tests below pass. The margin 10⁻¹³ T² covers the rounding of e₂ (< 10⁻¹⁴ T²) and keeps λ₂
// clear of the threshold by far more than the solver's rounding, so the decisions are the ones
// the solver would make. Anything else (near-degenerate, NaN) goes to the solver.
void checkSpread(const Eigen::Matrix3d& covariance, const Eigen::Vector3d& centroid,
                 double degeneracy_ratio, const char* which) {
  const Eigen::Matrix3d& c = covariance;
  const double trace = c(0, 0) + c(1, 1) + c(2, 2);
  const double e2 = (c(0, 0) * c(1, 1) - c(0, 1) * c(1, 0)) +
                    (c(0, 0) * c(2, 2) - c(0, 2) * c(2, 0)) +
                    (c(1, 1) * c(2, 2) - c(1, 2) * c(2, 1));
  const double coincident = 1e-12 * centroid.norm();
  if (trace > 3.0 * coincident * coincident &&
      e2 > (3.0 * degeneracy_ratio * degeneracy_ratio + 1e-13) * trace * trace) {
    return;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(covariance, Eigen::EigenvaluesOnly);
  // Eigenvalues ascending; clamp round-off negatives.
  checkSpreads(std::sqrt(std::max(eig.eigenvalues()(2), 0.0)),
               std::sqrt(std::max(eig.eigenvalues()(1), 0.0)), centroid, degeneracy_ratio, which);
}

// The same test for three points, in closed form. They are coplanar, so their covariance has
// eigenvalues λ₁ ≥ λ₂ ≥ λ₃ = 0 with λ₁ + λ₂ = Σ‖r_i‖² / 3 and λ₁ λ₂ = ‖(p₁ − p₀) × (p₂ − p₀)‖² / 27
// (Cauchy–Binet on the demeaned r_i). The cross product keeps λ₂ accurate to a few ulp of itself
// for nearly collinear points, where an eigen solver's rounding (~10⁻¹⁶ λ₁) would be larger than
// the λ₂ = 10⁻¹² λ₁ of the threshold.
void checkTriangle(const Eigen::Matrix3d& r, const Eigen::Vector3d& normal,
                   const Eigen::Vector3d& centroid, double degeneracy_ratio, const char* which) {
  const double trace = r.colwise().squaredNorm().sum() / 3.0;
  const double product = normal.squaredNorm() / 27.0;
  const double l1 = 0.5 * (trace + std::sqrt(std::max(trace * trace - 4.0 * product, 0.0)));
  const double l2 = l1 > 0.0 ? product / l1 : 0.0;
  checkSpreads(std::sqrt(l1), std::sqrt(l2), centroid, degeneracy_ratio, which);
}

}  // namespace

namespace detail {

Eigen::Isometry3d rigidFromMoments(const PairMoments& m, const Eigen::Vector3d& p0,
                                   const Eigen::Vector3d& q0, double degeneracy_ratio) {
  const double sw = m.sw;
  const Eigen::Vector3d mp = m.sp / sw;
  const Eigen::Vector3d mq = m.sq / sw;
  const Eigen::Matrix3d cov_p = m.spp / sw - mp * mp.transpose();
  const Eigen::Matrix3d cov_q = m.sqq / sw - mq * mq.transpose();
  const Eigen::Matrix3d cross = m.spq / sw - mp * mq.transpose();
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

}  // namespace detail

namespace {

// Weighted moments about a reference pair (p0, q0), and the first invalid input seen.
struct Moments : detail::PairMoments {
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

// A weight the fit accepts: finite and ≥ 0 (NaN fails).
bool validWeight(double w) { return w >= 0.0 && w <= std::numeric_limits<double>::max(); }

// The checked pass: skips and records bad weights and non-finite pairs.
template <typename Weight>
void accumulateChecked(const Points& source, const Points& target, const Weight& weight,
                       const Eigen::Vector3d& p0, const Eigen::Vector3d& q0, Eigen::Index begin,
                       Eigen::Index end, Moments& m) {
  const double* ps = source.data();
  const double* pt = target.data();
  for (Eigen::Index i = begin; i < end; ++i) {
    const double w = weight(i);
    if (!validWeight(w)) {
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

// Four doubles as one vector (GCC/Clang vector extension): each lane is an ordinary IEEE double,
// and with -ffp-contract=off (this file) a lane's a * b + c is the scalar product then sum.
// Measured per clone (ns per pair at 10⁵, on an Intel Xeon VM): scalar sums 8.5 / 8.3 /
// 10.9 (SSE2 / AVX2 / AVX-512), four lanes 16.4 / 7.9 / 8.6, eight lanes 7.9 / 13.8 / 7.4: four
// lanes for the common AVX2 and AVX-512 machines; the cost is set by the lane shuffles.
typedef double Lanes __attribute__((vector_size(32)));

// The moments of pairs [begin, end) into m (zero on entry). The fast pass checks only the weights
// and takes the coordinates unchecked; a non-finite coordinate of a pair with positive weight
// makes its sums non-finite, and then the block is summed again by the checked pass, which finds
// and reports it (as does a sum that overflowed: the checked pass then reproduces the same sums).
// The 28 sums (Σw, Σwp, Σwq, the upper triangles of Σwppᵀ and Σwqqᵀ, Σwpqᵀ) sit in 7 vectors of
// 4 lanes, one sum per lane: every sum still adds the same product, pair after pair, as the
// checked pass (with wp = w·p and wq = w·q formed first, and Σw adding w·1 = w), so the values are
// those of 28 scalar sums, while each pair costs 7 vector products and adds instead of 28 of each.
template <typename Weight>
KDEREG_TARGET_CLONES
void accumulate(const Points& source, const Points& target, const Weight& weight,
                const Eigen::Vector3d& p0, const Eigen::Vector3d& q0, Eigen::Index begin,
                Eigen::Index end, Moments& m) {
  const double* ps = source.data();
  const double* pt = target.data();
  const double p0x = p0.x(), p0y = p0.y(), p0z = p0.z();
  const double q0x = q0.x(), q0y = q0.y(), q0z = q0.z();
  // a0 = [Σw, Σwpx, Σwpy, Σwpz]   a1 = [Σwqx, Σwqy, Σwqz, Σwpx·px]
  // a2 = [Σwpx·py, Σwpx·pz, Σwpy·py, Σwpy·pz]   a3 = [Σwpz·pz, Σwqx·qx, Σwqx·qy, Σwqx·qz]
  // a4 = [Σwqy·qy, Σwqy·qz, Σwqz·qz, Σwpx·qx]   a5 = [Σwpx·qy, Σwpx·qz, Σwpy·qx, Σwpy·qy]
  // a6 = [Σwpy·qz, Σwpz·qx, Σwpz·qy, Σwpz·qz]
  Lanes a0 = {0, 0, 0, 0}, a1 = a0, a2 = a0, a3 = a0, a4 = a0, a5 = a0, a6 = a0;
  Eigen::Index positive = 0;
  bool bad_weight = false;
  for (Eigen::Index i = begin; i < end; ++i) {
    const double w = weight(i);
    if (!validWeight(w)) {
      bad_weight = true;
      break;
    }
    if (w == 0.0) continue;
    const double* a = ps + 3 * i;
    const double* b = pt + 3 * i;
    const double px = a[0] - p0x, py = a[1] - p0y, pz = a[2] - p0z;
    const double qx = b[0] - q0x, qy = b[1] - q0y, qz = b[2] - q0z;
    const double wpx = w * px, wpy = w * py, wpz = w * pz;
    const double wqx = w * qx, wqy = w * qy, wqz = w * qz;
    ++positive;
    a0 += Lanes{w, w, w, w} * Lanes{1.0, px, py, pz};
    a1 += Lanes{w, w, w, wpx} * Lanes{qx, qy, qz, px};
    a2 += Lanes{wpx, wpx, wpy, wpy} * Lanes{py, pz, py, pz};
    a3 += Lanes{wpz, wqx, wqx, wqx} * Lanes{pz, qx, qy, qz};
    a4 += Lanes{wqy, wqy, wqz, wpx} * Lanes{qy, qz, qz, qx};
    a5 += Lanes{wpx, wpx, wpy, wpy} * Lanes{qy, qz, qx, qy};
    a6 += Lanes{wpy, wpz, wpz, wpz} * Lanes{qz, qx, qy, qz};
  }
  m.sw = a0[0];
  m.sp << a0[1], a0[2], a0[3];
  m.sq << a1[0], a1[1], a1[2];
  const double pxx = a1[3], pxy = a2[0], pxz = a2[1], pyy = a2[2], pyz = a2[3], pzz = a3[0];
  const double qxx = a3[1], qxy = a3[2], qxz = a3[3], qyy = a4[0], qyz = a4[1], qzz = a4[2];
  m.spp << pxx, pxy, pxz, pxy, pyy, pyz, pxz, pyz, pzz;
  m.sqq << qxx, qxy, qxz, qxy, qyy, qyz, qxz, qyz, qzz;
  m.spq << a4[3], a5[0], a5[1], a5[2], a5[3], a6[0], a6[1], a6[2], a6[3];
  m.positive = positive;
  const bool finite = std::isfinite(m.sw) && m.sp.allFinite() && m.sq.allFinite() &&
                      m.spp.allFinite() && m.sqq.allFinite() && m.spq.allFinite();
  if (!bad_weight && finite) return;
  m = Moments();
  accumulateChecked(source, target, weight, p0, q0, begin, end, m);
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
    if (!validWeight(w)) throwBad(i, true);
    if (w > 0.0) {
      if (!source.col(i).allFinite() || !target.col(i).allFinite()) throwBad(i, false);
      ref = i;
    }
  }
  if (ref < 0) throw DegenerateInput("kdereg::fitRigid: all weights are zero");

  const Eigen::Vector3d p0 = source.col(ref);
  const Eigen::Vector3d q0 = target.col(ref);
  // Blocks of detail::kPassBlock pairs from the reference pair on, summed in block order.
  const Moments total = detail::blockSum(
      ref, n,
      [&](Eigen::Index begin, Eigen::Index end) {
        Moments m;
        accumulate(source, target, weight, p0, q0, begin, end, m);
        return m;
      },
      [](Moments& a, const Moments& b) { a.add(b); });
  if (total.bad >= 0) throwBad(total.bad, total.bad_weight);
  if (total.positive < 3) {
    throw DegenerateInput("kdereg::fitRigid: only " + std::to_string(total.positive) +
                          " pairs have positive weight, at least 3 are needed");
  }
  const double sw = total.sw;
  if (!(sw > 0.0) || !std::isfinite(sw)) {
    throw DegenerateInput("kdereg::fitRigid: the weights sum to " + std::to_string(sw));
  }
  return detail::rigidFromMoments(total, p0, q0, degeneracy_ratio);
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

Eigen::Isometry3d fitThreePairs(const Eigen::Matrix3d& source, const Eigen::Matrix3d& target,
                                double degeneracy_ratio) {
  if (!source.allFinite() || !target.allFinite()) {
    throw InvalidInput("kdereg::fitThreePairs: the pairs have NaN or infinite coordinates");
  }
  const Eigen::Vector3d cs = source.rowwise().mean();
  const Eigen::Vector3d ct = target.rowwise().mean();
  const Eigen::Matrix3d rs = source.colwise() - cs;
  const Eigen::Matrix3d rt = target.colwise() - ct;
  const Eigen::Vector3d ns = (source.col(1) - source.col(0)).cross(source.col(2) - source.col(0));
  const Eigen::Vector3d nt = (target.col(1) - target.col(0)).cross(target.col(2) - target.col(0));
  checkTriangle(rs, ns, cs, degeneracy_ratio, "source");
  checkTriangle(rt, nt, ct, degeneracy_ratio, "target");
  // Frames (u, w, n) of the two planes, u along the longest demeaned point.
  const auto frame = [](const Eigen::Matrix3d& r, const Eigen::Vector3d& normal) {
    Eigen::Index k = 0;
    r.colwise().squaredNorm().maxCoeff(&k);
    Eigen::Matrix3d f;
    f.col(2) = normal.normalized();
    f.col(0) = (r.col(k) - r.col(k).dot(f.col(2)) * f.col(2)).normalized();
    f.col(1) = f.col(2).cross(f.col(0));
    return f;
  };
  const Eigen::Matrix3d fs = frame(rs, ns);
  const Eigen::Matrix3d ft = frame(rt, nt);
  // The three pairs are coplanar in both sets, so the cross-covariance H = Σ r'_i r_iᵀ has rank 2,
  // H = σ₁ v₁u₁ᵀ + σ₂ v₂u₂ᵀ, and the least-squares rotation maps u₁ → v₁, u₂ → v₂, hence the source
  // normal u₁ × u₂ to v₁ × v₂. In those bases the triangles' signed areas have the sign of
  // det(diag(σ₁, σ₂)) ≥ 0 (Cauchy–Binet), so it maps the source normal n to the target normal n'
  // (not −n'). Among the rotations that do (R₁ taking frame to frame, then a turn θ about a = n̂'),
  // Σ r'_i · R_θ x_i = C cos θ + S sin θ (x_i = R₁ r_i) is largest at θ = atan2(S, C) (Horn 1987,
  // coplanar points).
  const Eigen::Matrix3d r1 = ft * fs.transpose();
  const Eigen::Vector3d a = ft.col(2);
  const Eigen::Matrix3d x = r1 * rs;
  double c = 0.0, sn = 0.0;
  for (int i = 0; i < 3; ++i) {
    c += rt.col(i).dot(x.col(i));
    sn += a.dot(x.col(i).cross(rt.col(i)));
  }
  const double value = std::hypot(c, sn);  // > 0: both triangles span a plane
  const double cos_t = c / value, sin_t = sn / value;
  Eigen::Matrix3d cross_a;
  cross_a << 0.0, -a.z(), a.y(), a.z(), 0.0, -a.x(), -a.y(), a.x(), 0.0;
  const Eigen::Matrix3d best =
      (cos_t * Eigen::Matrix3d::Identity() + sin_t * cross_a + (1.0 - cos_t) * a * a.transpose()) *
      r1;
  Eigen::Isometry3d result = Eigen::Isometry3d::Identity();
  result.linear() = best;
  result.translation() = ct - best * cs;
  return result;
}

double rotationAngle(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::Quaterniond q(Eigen::Matrix3d(a.linear() * b.linear().transpose()));
  return 2.0 * std::atan2(q.vec().norm(), std::abs(q.w()));
}

}  // namespace kdereg

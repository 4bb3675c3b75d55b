// SPDX-License-Identifier: BSD-3-Clause
// calibrateTargetPoses(): the pose residuals and their Gauss-Newton refinement, least squares from
// the closed-form start (handeye_target_closed_form.cpp), the density consensus over minimal
// samples of 3 poses, the density rounds over the 6-D pose residuals and the acceptance refit by
// prediction covariance.
#include "kdereg/handeye_target.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <vector>

#include "kdereg/errors.h"
#include "estimator_detail.h"
#include "handeye_target_detail.h"
#include "random.h"
#include "robust_stats.h"
#include "rotation_util.h"

namespace kdereg {
namespace {

using detail::medianOrNaN;
using detail::nearestRotation;
using detail::robotTerm;
using detail::rotationVector;
using detail::skew;

/// sqrt of the median of χ²₆: the median norm of a 6-D standard Gaussian vector.
constexpr double kChi6MedianRoot = 2.312589;
/// sqrt of the 99.9% quantile of χ²₆ (22.4577).
constexpr double kChi6Quantile999Root = 4.738956;

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Jacobian = Eigen::Matrix<double, 6, 12>;

Eigen::Matrix3d expRotation(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a == 0.0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(a, w / a).toRotationMatrix();
}

// Inverse of the left Jacobian of SO(3): log(Exp(u) · Exp(θ)) ≈ θ + J_l⁻¹(θ) u.
Eigen::Matrix3d leftJacobianInverse(const Eigen::Vector3d& theta) {
  const double a = theta.norm();
  const Eigen::Matrix3d k = skew(theta);
  const double c = a < 1e-4 ? 1.0 / 12.0 + a * a / 720.0
                            : 1.0 / (a * a) - (1.0 + std::cos(a)) / (2.0 * a * std::sin(a));
  return Eigen::Matrix3d::Identity() - 0.5 * k + c * k * k;
}

// The problem with A_k⁻¹ (= T_tool_base eye-in-hand, T_base_tool eye-to-hand) and the measured
// target poses, and the scale that turns radians into lengths.
struct Problem {
  std::vector<Eigen::Isometry3d> a_inv, c;
  double s = 1.0;   // rotation scale, length per radian
  double scale = 1.0;  // typical length of the problem, for tolerances
  std::size_t n = 0;
};

Vector6d residualOf(const Problem& p, std::size_t k, const Eigen::Isometry3d& X,
                    const Eigen::Isometry3d& Y) {
  const Eigen::Isometry3d pred = X.inverse() * p.a_inv[k] * Y;
  Vector6d e;
  e.head<3>() = p.s * rotationVector(pred.linear() * p.c[k].linear().transpose());
  e.tail<3>() = pred.translation() - p.c[k].translation();
  return e;
}

// Residual and its Jacobian for the left perturbations R_X ← Exp(α) R_X, t_X ← t_X + v,
// R_Y ← Exp(β) R_Y, t_Y ← t_Y + u, parameters ordered (α, v, β, u).
Vector6d residualAndJacobian(const Problem& p, std::size_t k, const Eigen::Isometry3d& X,
                             const Eigen::Isometry3d& Y, Jacobian& J) {
  const Eigen::Matrix3d rxt = X.linear().transpose();
  const Eigen::Matrix3d& ra = p.a_inv[k].linear();
  const Eigen::Vector3d w = ra * Y.translation() + p.a_inv[k].translation() - X.translation();
  const Eigen::Matrix3d pred_r = rxt * ra * Y.linear();
  const Eigen::Vector3d theta = rotationVector(pred_r * p.c[k].linear().transpose());
  const Eigen::Matrix3d jinv = leftJacobianInverse(theta);
  Vector6d e;
  e.head<3>() = p.s * theta;
  e.tail<3>() = rxt * w - p.c[k].translation();
  J.setZero();
  J.block<3, 3>(0, 0) = -p.s * jinv * rxt;
  J.block<3, 3>(0, 6) = p.s * jinv * rxt * ra;
  J.block<3, 3>(3, 0) = rxt * skew(w);
  J.block<3, 3>(3, 3) = -rxt;
  J.block<3, 3>(3, 9) = rxt * ra;
  return e;
}

double weightedCost(const Problem& p, const Eigen::VectorXd& w, const Eigen::Isometry3d& X,
                    const Eigen::Isometry3d& Y, const Matrix6d& M) {
  double c = 0.0;
  for (std::size_t k = 0; k < p.n; ++k) {
    if (w(static_cast<Eigen::Index>(k)) > 0.0) {
      c += w(static_cast<Eigen::Index>(k)) * (M * residualOf(p, k, X, Y)).squaredNorm();
    }
  }
  return c;
}

// Weighted Gauss-Newton on Σ w_k ‖M e_k‖² from (X, Y), with step halving when the cost grows; M
// whitens the residuals (identity: plain least squares). Returns false when the normal equations
// are singular (the weighted set is degenerate).
bool refine(const Problem& p, const Eigen::VectorXd& w, Eigen::Isometry3d& X,
            Eigen::Isometry3d& Y, int steps, const Matrix6d& M = Matrix6d::Identity()) {
  double cost = weightedCost(p, w, X, Y, M);
  Jacobian J;
  for (int it = 0; it < steps; ++it) {
    Eigen::Matrix<double, 12, 12> N = Eigen::Matrix<double, 12, 12>::Zero();
    Eigen::Matrix<double, 12, 1> g = Eigen::Matrix<double, 12, 1>::Zero();
    for (std::size_t k = 0; k < p.n; ++k) {
      const double wk = w(static_cast<Eigen::Index>(k));
      if (!(wk > 0.0)) continue;
      const Vector6d e = M * residualAndJacobian(p, k, X, Y, J);
      const Jacobian mj = M * J;
      N.noalias() += wk * mj.transpose() * mj;
      g.noalias() += wk * mj.transpose() * e;
    }
    Eigen::LDLT<Eigen::Matrix<double, 12, 12>> ldlt(N);
    const Eigen::Matrix<double, 12, 1> diag = N.diagonal();
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 1e-14 * diag.maxCoeff())) {
      return false;
    }
    Eigen::Matrix<double, 12, 1> d = ldlt.solve(-g);
    if (!d.allFinite()) return false;
    bool improved = false;
    double gain = 0.0;
    for (int halving = 0; halving < 20; ++halving) {
      Eigen::Isometry3d x2 = X, y2 = Y;
      x2.linear() = nearestRotation(expRotation(d.segment<3>(0)) * X.linear());
      x2.translation() += d.segment<3>(3);
      y2.linear() = nearestRotation(expRotation(d.segment<3>(6)) * Y.linear());
      y2.translation() += d.segment<3>(9);
      const double c2 = weightedCost(p, w, x2, y2, M);
      if (c2 <= cost) {
        gain = cost - c2;
        X = x2, Y = y2, cost = c2, improved = true;
        break;
      }
      d *= 0.5;
    }
    const double rot_step = std::max(d.segment<3>(0).norm(), d.segment<3>(6).norm());
    const double t_step = std::max(d.segment<3>(3).norm(), d.segment<3>(9).norm());
    // Gauss-Newton converges quadratically here; once a step gains less than 1e-12 of the cost
    // (or moves by round-off) the next ones cannot change the result in the digits that matter.
    if (!improved || gain <= 1e-12 * cost || (rot_step < 1e-12 && t_step < 1e-12 * p.scale)) break;
  }
  return true;
}

Problem makeProblem(const TargetPoseData& data, const TargetSolverOptions& options) {
  const std::size_t n = data.robot.size();
  if (data.target.size() != n) {
    throw InvalidInput("kdereg::calibrateTargetPoses: " + std::to_string(n) +
                       " robot poses but " + std::to_string(data.target.size()) +
                       " target poses; they are paired by index");
  }
  if (n < 3) {
    throw InvalidInput("kdereg::calibrateTargetPoses: " + std::to_string(n) +
                       " samples; at least 3 (rotated about two different axes) are needed");
  }
  if (!(options.rotation_scale >= 0.0) || !std::isfinite(options.rotation_scale)) {
    throw InvalidInput("kdereg::calibrateTargetPoses: rotation_scale must be finite and >= 0");
  }
  if (options.gauss_newton_steps < 1) {
    throw InvalidInput("kdereg::calibrateTargetPoses: gauss_newton_steps must be >= 1");
  }
  Problem p;
  p.n = n;
  std::vector<double> dist;
  for (std::size_t k = 0; k < n; ++k) {
    if (!data.robot[k].matrix().allFinite() || !data.target[k].matrix().allFinite()) {
      throw InvalidInput("kdereg::calibrateTargetPoses: sample " + std::to_string(k) +
                         " has a non-finite pose");
    }
    p.a_inv.push_back(robotTerm(data.robot[k], data.mounting).inverse());
    p.c.push_back(data.target[k]);
    dist.push_back(data.target[k].translation().norm());
  }
  const double d = medianOrNaN(dist);
  p.s = options.rotation_scale > 0.0 ? options.rotation_scale : d;
  if (!(p.s > 0.0)) p.s = 1.0;  // every target at the camera's origin: radians as they are
  p.scale = std::max(d, p.s);
  return p;
}

std::vector<Vector6d> residualsOf(const Problem& p, const Eigen::Isometry3d& X,
                                  const Eigen::Isometry3d& Y) {
  std::vector<Vector6d> e(p.n);
  for (std::size_t k = 0; k < p.n; ++k) e[k] = residualOf(p, k, X, Y);
  return e;
}

// Density weights over the 6-D residuals (paper eq. 20 with an isotropic 6-D Gaussian kernel).
Eigen::VectorXd density6(const std::vector<Vector6d>& e, double h, bool leave_one_out) {
  const std::size_t n = e.size();
  Eigen::VectorXd f = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(n));
  const double inv = 1.0 / (2.0 * h * h);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = i + 1; j < n; ++j) {
      const double k = std::exp(-(e[i] - e[j]).squaredNorm() * inv);
      f(static_cast<Eigen::Index>(i)) += k;
      f(static_cast<Eigen::Index>(j)) += k;
    }
    if (!leave_one_out) f(static_cast<Eigen::Index>(i)) += 1.0;
  }
  return f;
}

// σ̂ = median ‖e_k − med e‖ / sqrt(χ²₆ median), med the coordinate-wise median.
double robustScale6(const std::vector<Vector6d>& e) {
  Vector6d med;
  for (int c = 0; c < 6; ++c) {
    std::vector<double> v;
    for (const auto& x : e) v.push_back(x(c));
    med(c) = medianOrNaN(v);
  }
  std::vector<double> d;
  for (const auto& x : e) d.push_back((x - med).norm());
  return medianOrNaN(d) / kChi6MedianRoot;
}

struct Consensus {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity(), Y = Eigen::Isometry3d::Identity();
  std::vector<bool> inliers;
  int samples = 0;
  bool found = false;
};

// Density consensus over minimal samples of 3 poses (the pose-level counterpart of
// consensusStart()).
Consensus consensusTargetPoses(const TargetPoseData& data, const Problem& p,
                               const ConsensusParams& params, const TargetSolverOptions& options) {
  Consensus best;
  double best_score = -1.0;
  detail::Xoshiro256 rng(params.seed);
  const double floor = 1e-9 * p.scale;
  std::size_t best_m = 0;
  std::vector<double> r(p.n);
  for (int draw = 0; draw < params.max_samples; ++draw) {
    if (draw >= params.min_samples && best_m > 0) {
      const double frac = static_cast<double>(best_m) / static_cast<double>(p.n);
      const double miss = 1.0 - frac * frac * frac;
      if (miss <= 0.0) break;
      const double need = std::log(1.0 - params.confidence) / std::log(miss);
      if (static_cast<double>(draw) >= need) break;
    }
    ++best.samples;
    std::size_t i = rng.index(p.n), j = rng.index(p.n), k = rng.index(p.n);
    if (i == j || j == k || i == k) continue;
    Eigen::Isometry3d X, Y;
    try {
      const TargetPoseData three = data.subset({i, j, k});
      checkRotationSpan(three, options.min_rotation_span);
      closedFormTargetPoses(three, Eigen::VectorXd::Ones(3), X, Y);
    } catch (const DegenerateInput&) {
      continue;
    }
    for (std::size_t q = 0; q < p.n; ++q) r[q] = residualOf(p, q, X, Y).norm();
    std::vector<double> sorted = r;
    std::sort(sorted.begin(), sorted.end());
    double score = -1.0;
    for (std::size_t q = 5; q < p.n; ++q) {
      const double rad = std::max(sorted[q], floor);
      score = std::max(score, (static_cast<double>(q + 1) - 3.0) / std::pow(rad, 6));
    }
    if (!(score > best_score)) continue;
    best_score = score;
    // Refine: least squares on the samples within kChi6Quantile999Root robust standard deviations
    // (σ̂ = median ‖e‖ / sqrt(χ²₆ median), the hypothesis' own scale), which also gives the
    // accepted count of the stopping rule.
    const double radius =
        kChi6Quantile999Root * std::max(sorted[(p.n - 1) / 2] / kChi6MedianRoot, floor);
    Eigen::VectorXd w(static_cast<Eigen::Index>(p.n));
    for (std::size_t q = 0; q < p.n; ++q) w(static_cast<Eigen::Index>(q)) = r[q] <= radius ? 1.0 : 0.0;
    Eigen::Isometry3d x2 = X, y2 = Y;
    if (refine(p, w, x2, y2, options.gauss_newton_steps)) X = x2, Y = y2;
    best.X = X, best.Y = Y, best.found = true;
    const auto e = residualsOf(p, X, Y);
    best.inliers.assign(p.n, false);
    best_m = 0;
    for (std::size_t q = 0; q < p.n; ++q) {
      best.inliers[q] = e[q].norm() <= radius;
      best_m += best.inliers[q];
    }
  }
  return best;
}

Matrix6d covarianceOf(const std::vector<Vector6d>& e, const std::vector<bool>& use,
                      double shrinkage_pairs, double floor) {
  Matrix6d S = Matrix6d::Zero();
  double m = 0.0;
  for (std::size_t k = 0; k < e.size(); ++k) {
    if (!use[k]) continue;
    S += e[k] * e[k].transpose();
    m += 1.0;
  }
  S /= std::max(m - 2.0, 1.0);  // m/(m − 2) for the 12 parameters over 6-D residuals
  const double lambda = shrinkage_pairs > 0.0 ? std::min(1.0, shrinkage_pairs / std::max(m, 1.0)) : 0.0;
  // Towards the diagonal, not (tr S / 6) I: the rotation rows are radians times the rotation
  // scale, the translation rows lengths, so a trace mixes the two and would make the whitened fit
  // depend on the scale; the diagonal keeps each coordinate's own variance.
  S = (1.0 - lambda) * S + lambda * Matrix6d(S.diagonal().asDiagonal());
  S += floor * floor * Matrix6d::Identity();
  return S;
}

// The rule judges each sample by its prediction covariance S + J_k C J_kᵀ, C = (Σ w_j J_jᵀ S⁻¹ J_j)⁻¹
// the covariance of the fitted (X, Y) under the weights `w` of the fit: a sample that the fitted
// subset predicts poorly (few poses, or poses far from the ones fitted) is not rejected for the
// fit's own uncertainty. Without it a fit of few poses that extrapolates badly would reject the
// poses it does not contain and keep itself.
std::vector<bool> acceptBy(const Problem& p, const Eigen::Isometry3d& X, const Eigen::Isometry3d& Y,
                           const Eigen::VectorXd& w, const Matrix6d& S, double c) {
  const Eigen::LDLT<Matrix6d> s_ldlt(S);
  std::vector<Jacobian> J(p.n);
  std::vector<Vector6d> e(p.n);
  Eigen::Matrix<double, 12, 12> N = Eigen::Matrix<double, 12, 12>::Zero();
  for (std::size_t k = 0; k < p.n; ++k) {
    e[k] = residualAndJacobian(p, k, X, Y, J[k]);
    const double wk = w(static_cast<Eigen::Index>(k));
    if (wk > 0.0) N.noalias() += wk * J[k].transpose() * s_ldlt.solve(J[k]);
  }
  const Eigen::LDLT<Eigen::Matrix<double, 12, 12>> n_ldlt(N);
  const bool informed = n_ldlt.info() == Eigen::Success && n_ldlt.vectorD().minCoeff() > 0.0;
  std::vector<bool> a(p.n);
  for (std::size_t k = 0; k < p.n; ++k) {
    Matrix6d P = S;
    if (informed) P.noalias() += J[k] * n_ldlt.solve(Eigen::Matrix<double, 12, 6>(J[k].transpose()));
    a[k] = e[k].dot(Eigen::LDLT<Matrix6d>(P).solve(e[k])) <= c * c;
  }
  return a;
}

// M with Mᵀ M = S⁻¹ (S = L Lᵀ, M = L⁻¹): least squares of M e is the Gaussian likelihood of
// residuals with covariance S.
Matrix6d whitening(const Matrix6d& S) {
  const Eigen::LLT<Matrix6d> llt(S);
  if (llt.info() != Eigen::Success) return Matrix6d::Identity();
  return llt.matrixL().solve(Matrix6d::Identity());
}

Eigen::VectorXd indicator(const std::vector<bool>& a) {
  Eigen::VectorXd w(static_cast<Eigen::Index>(a.size()));
  for (std::size_t k = 0; k < a.size(); ++k) w(static_cast<Eigen::Index>(k)) = a[k] ? 1.0 : 0.0;
  return w;
}

std::vector<std::size_t> indicesOf(const std::vector<bool>& a) {
  std::vector<std::size_t> idx;
  for (std::size_t k = 0; k < a.size(); ++k) {
    if (a[k]) idx.push_back(k);
  }
  return idx;
}

}  // namespace

TargetPoseData TargetPoseData::subset(const std::vector<std::size_t>& samples) const {
  TargetPoseData out;
  out.mounting = mounting;
  for (std::size_t k : samples) {
    out.robot.push_back(robot.at(k));
    out.target.push_back(target.at(k));
  }
  return out;
}

Eigen::Isometry3d predictTargetPose(const Eigen::Isometry3d& X, const Eigen::Isometry3d& Y,
                                    const Eigen::Isometry3d& robot, Mounting mounting) {
  return X.inverse() * robotTerm(robot, mounting).inverse() * Y;
}

Eigen::Matrix<double, 6, 1> targetResidual(const Eigen::Isometry3d& X, const Eigen::Isometry3d& Y,
                                           const Eigen::Isometry3d& robot,
                                           const Eigen::Isometry3d& target, Mounting mounting,
                                           double rotation_scale) {
  const Eigen::Isometry3d pred = predictTargetPose(X, Y, robot, mounting);
  Vector6d e;
  e.head<3>() = rotation_scale * rotationVector(pred.linear() * target.linear().transpose());
  e.tail<3>() = pred.translation() - target.translation();
  return e;
}
TargetPoseResult calibrateTargetPoses(const TargetPoseData& data, const Params& params,
                                      const TargetSolverOptions& options) {
  detail::validateParams(params, "kdereg::calibrateTargetPoses");
  const Problem p = makeProblem(data, options);
  checkRotationSpan(data, options.min_rotation_span);
  const auto n = static_cast<Eigen::Index>(p.n);
  Eigen::Isometry3d X, Y;
  Eigen::VectorXd w = Eigen::VectorXd::Ones(n);
  closedFormTargetPoses(data, w, X, Y);
  if (!refine(p, w, X, Y, options.gauss_newton_steps)) {
    throw DegenerateInput("kdereg::calibrateTargetPoses: the least-squares problem is singular");
  }

  TargetPoseResult out;
  out.rotation_scale = p.s;
  const double floor = 1e-9 * p.scale;
  bool robust = false;
  Consensus cons;
  if (params.max_iterations == 0) {
    out.termination = Termination::LeastSquares;
    out.converged = true;
  } else if (n < params.min_pairs_for_density) {
    out.termination = Termination::TooFewPairs;
    out.converged = true;
  } else {
    robust = true;
    out.termination = Termination::MaxIterations;
    if (params.consensus.enabled) {
      cons = consensusTargetPoses(data, p, params.consensus, options);
      out.consensus_samples = cons.samples;
      if (cons.found) X = cons.X, Y = cons.Y;
    }
    for (int it = 0; it < params.max_iterations; ++it) {
      const auto e = residualsOf(p, X, Y);
      double h = params.density.bandwidth;
      if (!(h > 0.0)) {
        h = std::max(robustScale6(e), floor) * std::pow(static_cast<double>(n), -0.1) *
            params.density.bandwidth_scale;
      }
      Eigen::VectorXd f = density6(e, h, params.density.leave_one_out);
      const double fmax = f.maxCoeff();
      if (!(fmax > 0.0)) {
        out.termination = Termination::DegenerateWeights;
        break;
      }
      f /= fmax;
      Eigen::Isometry3d x2 = X, y2 = Y;
      if (!refine(p, f, x2, y2, options.gauss_newton_steps)) {
        out.termination = Termination::DegenerateWeights;
        break;
      }
      out.bandwidths.push_back(h);
      out.iterations = it + 1;
      w = f;
      const double dr = rotationAngle(x2, X);
      const double dt = (x2.translation() - X.translation()).norm();
      X = x2, Y = y2;
      out.converged = dr < params.tolerance && dt <= params.tolerance * p.scale;
      if (out.converged && params.early_stop) {
        out.termination = Termination::Converged;
        break;
      }
    }
  }

  std::vector<bool> accepted;
  if (robust && params.acceptance.enabled) {
    const double c = params.acceptance.threshold;
    auto e = residualsOf(p, X, Y);
    std::vector<bool> start(p.n);
    if (cons.found) {
      start = cons.inliers;
    } else {
      const double cut = std::exp(-0.5 * c * c) * w.maxCoeff();
      for (std::size_t k = 0; k < p.n; ++k) start[k] = w(static_cast<Eigen::Index>(k)) >= cut;
    }
    Matrix6d S = covarianceOf(e, start, params.acceptance.shrinkage_pairs, floor);
    std::vector<bool> prev;
    Eigen::VectorXd fit_weights = w;
    for (int round = 0; round < params.acceptance.max_rounds; ++round) {
      std::vector<bool> a = acceptBy(p, X, Y, fit_weights, S, c);
      if (a == prev) break;
      const auto idx = indicesOf(a);
      if (idx.size() < 3) break;
      try {
        checkRotationSpan(data.subset(idx), options.min_rotation_span);
      } catch (const DegenerateInput&) {
        break;
      }
      Eigen::Isometry3d x2 = X, y2 = Y;
      const Matrix6d whiten = whitening(S);
      if (!refine(p, indicator(a), x2, y2, options.gauss_newton_steps, whiten)) break;
      X = x2, Y = y2;
      accepted = a;
      prev = a;
      fit_weights = indicator(a);
      e = residualsOf(p, X, Y);
      S = covarianceOf(e, a, params.acceptance.shrinkage_pairs, floor);
    }
  }

  out.transform = X;
  out.target_pose = Y;
  out.rotation_residuals.resize(n);
  out.translation_residuals.resize(n);
  out.residuals.resize(n);
  double sq = 0.0;
  for (std::size_t k = 0; k < p.n; ++k) {
    const auto i = static_cast<Eigen::Index>(k);
    const Vector6d e = residualOf(p, k, X, Y);
    out.rotation_residuals(i) = e.head<3>().norm() / p.s;
    out.translation_residuals(i) = e.tail<3>().norm();
    out.residuals(i) = e.norm();
    sq += e.squaredNorm();
  }
  out.rms = std::sqrt(sq / static_cast<double>(p.n));
  out.outlier.assign(p.n, false);
  if (!accepted.empty()) {
    out.accepted_count = indicesOf(accepted).size();
    out.weights = indicator(accepted);
    for (std::size_t k = 0; k < p.n; ++k) out.outlier[k] = !accepted[k];
  } else {
    out.weights = w / w.maxCoeff();
  }
  return out;
}

}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/handeye.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "kdereg/density.h"
#include "kdereg/errors.h"
#include "estimator_detail.h"
#include "rotation_util.h"
#include "kdereg/rigid_fit.h"

namespace kdereg {
namespace {

using detail::nearestRotation;
using detail::skew;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The pose-mode problem with markers renumbered 0..M-1 and B_j = pose transform of sample j.
struct PoseProblem {
  Points c;                               // 3×n camera points
  std::vector<Eigen::Isometry3d> B;       // per sample
  std::vector<int> m;                     // per sample, 0..M-1
  std::vector<int> ids;                   // marker id of each index
  Eigen::Index n = 0;
  int M = 0;
};

PoseProblem makeProblem(const HandEyeData& data, const PoseSolverOptions& options) {
  PoseProblem p;
  p.n = data.camera.cols();
  const auto n = static_cast<std::size_t>(p.n);
  if (data.pose_index.size() != n || data.marker_id.size() != n) {
    std::ostringstream msg;
    msg << "kdereg::calibratePoses: " << n << " camera points but " << data.pose_index.size()
        << " pose indices and " << data.marker_id.size() << " marker ids";
    throw InvalidInput(msg.str());
  }
  if (n < 3) {
    throw InvalidInput("kdereg::calibratePoses: " + std::to_string(n) +
                       " marker observations; at least 3 are needed");
  }
  std::map<int, std::vector<std::size_t>> poses_of;
  for (std::size_t j = 0; j < n; ++j) {
    if (data.pose_index[j] >= data.poses.size()) {
      throw InvalidInput("kdereg::calibratePoses: observation " + std::to_string(j) +
                         " refers to pose " + std::to_string(data.pose_index[j]) + " of " +
                         std::to_string(data.poses.size()));
    }
    if (!data.camera.col(static_cast<Eigen::Index>(j)).allFinite()) {
      throw InvalidInput("kdereg::calibratePoses: observation " + std::to_string(j) +
                         " has a non-finite coordinate");
    }
    poses_of[data.marker_id[j]].push_back(data.pose_index[j]);
  }
  for (auto& [id, list] : poses_of) {
    std::sort(list.begin(), list.end());
    const auto distinct = std::unique(list.begin(), list.end()) - list.begin();
    if (distinct < options.min_poses_per_marker) {
      throw InvalidInput("kdereg::calibratePoses: marker " + std::to_string(id) + " is seen in " +
                         std::to_string(distinct) + " pose(s); at least " +
                         std::to_string(options.min_poses_per_marker) + " are needed");
    }
    p.ids.push_back(id);
  }
  p.M = static_cast<int>(p.ids.size());
  p.c = data.camera;
  p.B.reserve(n);
  p.m.reserve(n);
  for (std::size_t j = 0; j < n; ++j) {
    const Eigen::Isometry3d& a = data.poses[data.pose_index[j]];
    if (!a.matrix().allFinite()) {
      throw InvalidInput("kdereg::calibratePoses: pose " + std::to_string(data.pose_index[j]) +
                         " is not finite");
    }
    p.B.push_back(data.mounting == Mounting::EyeToHand ? a : a.inverse());
    p.m.push_back(static_cast<int>(
        std::lower_bound(p.ids.begin(), p.ids.end(), data.marker_id[j]) - p.ids.begin()));
  }
  return p;
}

struct PoseState {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  Points o;  // 3×M
};

Points poseResiduals(const PoseProblem& p, const PoseState& s) {
  Points e(3, p.n);
  for (Eigen::Index j = 0; j < p.n; ++j) {
    const auto& b = p.B[static_cast<std::size_t>(j)];
    e.col(j) = s.X * Eigen::Vector3d(p.c.col(j)) - b * Eigen::Vector3d(s.o.col(p.m[static_cast<std::size_t>(j)]));
  }
  return e;
}

// b_j = B_j o_{m(j)}: the marker positions in the frame of X's parent, the pairs' targets.
Points targetsOf(const PoseProblem& p, const PoseState& s) {
  Points b(3, p.n);
  for (Eigen::Index j = 0; j < p.n; ++j) {
    b.col(j) = p.B[static_cast<std::size_t>(j)] *
               Eigen::Vector3d(s.o.col(p.m[static_cast<std::size_t>(j)]));
  }
  return b;
}

// Given the rotation, t and the offsets solve a linear weighted least-squares problem:
//   [I  −R_Bj (block m)] [t; o] = t_Bj − R c_j.
// Throws DegenerateInput naming the worst-determined unknown when the system is ill-conditioned.
void solveTranslationAndOffsets(const PoseProblem& p, const Eigen::VectorXd& w, PoseState& s,
                                double min_conditioning) {
  const Eigen::Index dim = 3 + 3 * p.M;
  Eigen::MatrixXd N = Eigen::MatrixXd::Zero(dim, dim);
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(dim);
  for (Eigen::Index j = 0; j < p.n; ++j) {
    const auto& b = p.B[static_cast<std::size_t>(j)];
    Eigen::Matrix<double, 3, Eigen::Dynamic> G = Eigen::MatrixXd::Zero(3, dim);
    G.leftCols<3>().setIdentity();
    G.block<3, 3>(0, 3 + 3 * p.m[static_cast<std::size_t>(j)]) = -b.linear();
    const Eigen::Vector3d y = b.translation() - s.X.linear() * p.c.col(j);
    N.noalias() += w(j) * G.transpose() * G;
    rhs.noalias() += w(j) * G.transpose() * y;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(N);
  const Eigen::VectorXd& ev = eig.eigenvalues();
  if (!(ev(dim - 1) > 0.0) || std::sqrt(std::max(ev(0), 0.0) / ev(dim - 1)) < min_conditioning) {
    const Eigen::VectorXd v = eig.eigenvectors().col(0);
    int worst = -1;
    double worst_norm = v.head<3>().norm();
    for (int k = 0; k < p.M; ++k) {
      const double nk = v.segment<3>(3 + 3 * k).norm();
      if (nk > worst_norm) worst_norm = nk, worst = k;
    }
    std::ostringstream msg;
    msg << "kdereg::calibratePoses: the robot poses do not rotate enough to determine ";
    if (worst < 0) {
      msg << "the translation";
    } else {
      msg << "the offset of marker " << p.ids[static_cast<std::size_t>(worst)];
    }
    msg << " (conditioning " << std::sqrt(std::max(ev(0), 0.0) / ev(dim - 1)) << " < "
        << min_conditioning << "); add poses rotated about at least two different axes";
    throw DegenerateInput(msg.str());
  }
  const Eigen::VectorXd x = eig.eigenvectors() *
                            ((eig.eigenvectors().transpose() * rhs).array() / ev.array()).matrix();
  s.X.translation() = x.head<3>();
  s.o = Eigen::Map<const Points>(x.data() + 3, 3, p.M);
}

PoseState linearInit(const PoseProblem& p, double min_conditioning) {
  // Unknowns: vec(R) column-major (9), t (3), o (3M).  R c = Σ_k c_k R.col(k).
  const Eigen::Index dim = 12 + 3 * p.M;
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(3 * p.n, dim);
  Eigen::VectorXd y(3 * p.n);
  // Shift camera points by their mean so the linear system is well scaled in R and t.
  const Eigen::Vector3d c0 = p.c.rowwise().mean();
  for (Eigen::Index j = 0; j < p.n; ++j) {
    const auto& b = p.B[static_cast<std::size_t>(j)];
    const Eigen::Vector3d c = p.c.col(j) - c0;
    for (int k = 0; k < 3; ++k) A.block<3, 3>(3 * j, 3 * k) = c(k) * Eigen::Matrix3d::Identity();
    A.block<3, 3>(3 * j, 9).setIdentity();
    A.block<3, 3>(3 * j, 12 + 3 * p.m[static_cast<std::size_t>(j)]) = -b.linear();
    y.segment<3>(3 * j) = b.translation();
  }
  const Eigen::VectorXd x = A.completeOrthogonalDecomposition().solve(y);
  PoseState s;
  s.X.linear() = nearestRotation(Eigen::Map<const Eigen::Matrix3d>(x.data()));
  solveTranslationAndOffsets(p, Eigen::VectorXd::Ones(p.n), s, min_conditioning);
  return s;
}

void solveOffsets(const PoseProblem& p, const Eigen::VectorXd& w, PoseState& s) {
  Points sum = Points::Zero(3, p.M);
  Eigen::VectorXd wsum = Eigen::VectorXd::Zero(p.M);
  for (Eigen::Index j = 0; j < p.n; ++j) {
    const auto& b = p.B[static_cast<std::size_t>(j)];
    const int m = p.m[static_cast<std::size_t>(j)];
    sum.col(m) += w(j) * b.linear().transpose() * (s.X * Eigen::Vector3d(p.c.col(j)) - b.translation());
    wsum(m) += w(j);
  }
  for (int m = 0; m < p.M; ++m) {
    if (!(wsum(m) > 0.0)) {
      throw DegenerateInput("kdereg::calibratePoses: every observation of marker " +
                            std::to_string(p.ids[static_cast<std::size_t>(m)]) +
                            " has weight zero");
    }
    s.o.col(m) = sum.col(m) / wsum(m);
  }
}

// Weighted joint solve from `s`: alternations of offsets and rigid fit, then Gauss-Newton.
void solveWeighted(const PoseProblem& p, const Eigen::VectorXd& w, PoseState& s,
                   const Params& params, const PoseSolverOptions& options) {
  for (int it = 0; it < options.alternations; ++it) {
    solveOffsets(p, w, s);
    s.X = fitRigid(p.c, targetsOf(p, s), w, params.degeneracy_ratio);
  }
  const Eigen::Index dim = 6 + 3 * p.M;
  const double scale = 1.0 + s.X.translation().norm() + s.o.norm();
  for (int it = 0; it < options.gauss_newton_steps; ++it) {
    Eigen::MatrixXd N = Eigen::MatrixXd::Zero(dim, dim);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(dim);
    for (Eigen::Index j = 0; j < p.n; ++j) {
      const auto& b = p.B[static_cast<std::size_t>(j)];
      const int m = p.m[static_cast<std::size_t>(j)];
      const Eigen::Vector3d rc = s.X.linear() * p.c.col(j);
      const Eigen::Vector3d e = rc + s.X.translation() - b * Eigen::Vector3d(s.o.col(m));
      Eigen::Matrix<double, 3, Eigen::Dynamic> J = Eigen::MatrixXd::Zero(3, dim);
      J.leftCols<3>() = -skew(rc);
      J.block<3, 3>(0, 3).setIdentity();
      J.block<3, 3>(0, 6 + 3 * m) = -b.linear();
      N.noalias() += w(j) * J.transpose() * J;
      g.noalias() += w(j) * J.transpose() * e;
    }
    Eigen::LDLT<Eigen::MatrixXd> ldlt(N);
    if (ldlt.info() != Eigen::Success) break;
    const Eigen::VectorXd d = ldlt.solve(-g);
    if (!d.allFinite()) break;
    const Eigen::Vector3d dtheta = d.head<3>();
    if (dtheta.norm() > 0.0) {
      s.X.linear() = nearestRotation(
          Eigen::AngleAxisd(dtheta.norm(), dtheta.normalized()).toRotationMatrix() * s.X.linear());
    }
    s.X.translation() += d.segment<3>(3);
    s.o += Eigen::Map<const Points>(d.data() + 6, 3, p.M);
    if (dtheta.norm() < 1e-13 && d.tail(dim - 3).norm() < 1e-12 * scale) break;
  }
}

void finishStats(HandEyeResult& r) {
  double sq = 0.0, wsq = 0.0, ws = 0.0;
  std::size_t used = 0;
  for (Eigen::Index i = 0; i < r.residuals.size(); ++i) {
    const double x = r.residuals(i);
    if (!std::isfinite(x)) continue;
    ++used;
    sq += x * x;
    wsq += r.weights(i) * x * x;
    ws += r.weights(i);
  }
  r.rms = used ? std::sqrt(sq / static_cast<double>(used)) : kNaN;
  r.weighted_rms = ws > 0.0 ? std::sqrt(wsq / ws) : kNaN;
}

// What estimate() reports about its rounds and decisions.
void takeRounds(const Result& r, HandEyeResult& out) {
  out.iterations = r.iterations;
  out.bandwidths = r.bandwidths;
  out.converged = r.converged;
  out.termination = r.termination;
  out.accepted = r.accepted;
  out.accepted_count = r.accepted_count;
  out.final_loss = r.final_loss;
  out.final_loss_k = r.final_loss_k;
  out.consensus_samples = r.consensus_samples;
}

}  // namespace

const char* toString(Mounting mounting) {
  return mounting == Mounting::EyeToHand ? "eye-to-hand" : "eye-in-hand";
}

std::size_t HandEyeData::group(std::size_t sample) const {
  return poseMode() ? pose_index[sample] : sample;
}

HandEyeData HandEyeData::subset(const std::vector<std::size_t>& samples) const {
  HandEyeData out;
  out.mounting = mounting;
  out.poses = poses;
  out.camera.resize(3, static_cast<Eigen::Index>(samples.size()));
  if (!poseMode()) out.base.resize(3, static_cast<Eigen::Index>(samples.size()));
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const auto i = static_cast<Eigen::Index>(samples[k]);
    const auto col = static_cast<Eigen::Index>(k);
    out.camera.col(col) = camera.col(i);
    if (poseMode()) {
      out.pose_index.push_back(pose_index[samples[k]]);
      out.marker_id.push_back(marker_id[samples[k]]);
    } else {
      out.base.col(col) = base.col(i);
    }
  }
  return out;
}

HandEyeResult calibratePairs(const Points& camera, const Points& base, const Params& params) {
  const Result r = estimate(camera, base, params);
  HandEyeResult out;
  out.transform = r.T_target_source;
  out.residual_vectors = (r.T_target_source.linear() * camera).colwise() +
                         r.T_target_source.translation() - base;
  out.residuals = r.residuals;
  out.weights = r.weights;
  takeRounds(r, out);
  out.rms = r.rms;
  out.weighted_rms = r.weighted_rms;
  return out;
}

namespace {

// What both round rules share: the checks, the linear start and least squares, the cases that
// stop there, and the result. `rounds(p, s, w, spread, out)` improves the state s from least
// squares and leaves the final weights in w.
template <class Rounds>
HandEyeResult solvePoses(const HandEyeData& data, const Params& params,
                         const PoseSolverOptions& options, Rounds&& rounds) {
  detail::validateParams(params, "kdereg::calibratePoses");
  const PoseProblem p = makeProblem(data, options);
  PoseState s = linearInit(p, options.min_conditioning);
  Eigen::VectorXd w = Eigen::VectorXd::Ones(p.n);
  solveWeighted(p, w, s, params, options);

  HandEyeResult out;
  if (params.max_iterations == 0) {
    out.termination = Termination::LeastSquares;
    out.converged = true;
  } else if (p.n < params.min_pairs_for_density) {
    out.termination = Termination::TooFewPairs;
    out.converged = true;
  } else {
    const Points b = targetsOf(p, s);
    const double spread =
        std::sqrt((b.colwise() - b.rowwise().mean()).squaredNorm() / static_cast<double>(p.n));
    rounds(p, s, w, spread, out);
  }
  out.transform = s.X;
  for (int m = 0; m < p.M; ++m) out.marker_offsets[p.ids[static_cast<std::size_t>(m)]] = s.o.col(m);
  out.residual_vectors = poseResiduals(p, s);
  out.residuals = out.residual_vectors.colwise().norm().transpose();
  out.weights = w / w.maxCoeff();
  finishStats(out);
  return out;
}

// The paper's rounds (and any SampleWeighting): weights from the residual vectors
// (`weigh(e, round, spread, out)`), then the weighted joint solve, params.max_iterations times.
template <class Weigh>
HandEyeResult reweightPoses(const HandEyeData& data, const Params& params,
                            const PoseSolverOptions& options, Weigh&& weigh) {
  return solvePoses(data, params, options, [&](const PoseProblem& p, PoseState& s,
                                               Eigen::VectorXd& w, double spread,
                                               HandEyeResult& out) {
    out.termination = Termination::MaxIterations;
    for (int it = 0; it < params.max_iterations; ++it) {
      Eigen::VectorXd f = weigh(poseResiduals(p, s), it, spread, out);
      PoseState next = s;
      try {
        solveWeighted(p, f, next, params, options);
      } catch (const DegenerateInput&) {
        out.termination = Termination::DegenerateWeights;
        break;
      }
      out.iterations = it + 1;
      w = f;
      const double dr = rotationAngle(next.X, s.X);
      const double dt = (next.X.translation() - s.X.translation()).norm();
      s = next;
      out.converged = dr < params.tolerance && dt <= params.tolerance * spread;
      if (out.converged && params.early_stop) {
        out.termination = Termination::Converged;
        break;
      }
    }
  });
}

// The pipeline of estimate() in pose mode. For fixed offsets o the problem is the point-pair
// problem c_j ↔ b_j = B_j o_{m(j)} with the same residual X c_j − b_j, so each round hands those
// pairs to estimate() (consensus start, density rounds, acceptance refit, adaptive final loss) and
// takes its final weights — 0 for rejected samples — into the joint weighted solve over (X, o),
// which moves the offsets; the rounds end when the accepted set repeats and X moves less than the
// tolerance.
HandEyeResult pipelinePoses(const HandEyeData& data, const Params& params,
                            const PoseSolverOptions& options) {
  if (options.pipeline_rounds < 1) {
    throw InvalidInput("kdereg::calibratePoses: pipeline_rounds is " +
                       std::to_string(options.pipeline_rounds) + ", must be >= 1");
  }
  return solvePoses(data, params, options, [&](const PoseProblem& p, PoseState& s,
                                               Eigen::VectorXd& w, double spread,
                                               HandEyeResult& out) {
    std::vector<bool> prev;
    for (int round = 0; round < options.pipeline_rounds; ++round) {
      Result r;
      PoseState next = s;
      try {
        r = estimate(p.c, targetsOf(p, s), params);
        solveWeighted(p, r.weights, next, params, options);
      } catch (const DegenerateInput&) {
        if (round == 0) out.termination = Termination::DegenerateWeights;
        break;
      }
      const double dr = rotationAngle(next.X, s.X);
      const double dt = (next.X.translation() - s.X.translation()).norm();
      s = next;
      w = r.weights;
      out.pipeline_rounds = round + 1;
      takeRounds(r, out);
      out.converged = r.accepted == prev && dr < params.tolerance && dt <= params.tolerance * spread;
      if (out.converged) break;
      prev = r.accepted;
    }
  });
}

}  // namespace

HandEyeResult calibratePoses(const HandEyeData& data, const Params& params,
                             const PoseSolverOptions& options) {
  if (params.consensus.enabled || params.acceptance.enabled) {
    return pipelinePoses(data, params, options);
  }
  return reweightPoses(data, params, options,
                       [&](const Points& e, int it, double spread, HandEyeResult& out) {
    const Eigen::Vector3d h = selectBandwidth(e, params.density, 1e-9 * spread);
    Eigen::VectorXd f = densityWeights(e, h, params.density.leave_one_out);
    const double fmax = f.maxCoeff();
    if (!(fmax > 0.0) || !std::isfinite(fmax)) {
      std::ostringstream msg;
      msg << "kdereg::calibratePoses: all density weights are zero in round " << it + 1
          << " (bandwidth " << h.transpose() << "); use a larger bandwidth or 0 for automatic";
      throw DegenerateInput(msg.str());
    }
    out.bandwidths.push_back(h);
    return Eigen::VectorXd(f / fmax);
  });
}

HandEyeResult calibratePoses(const HandEyeData& data, const Params& params,
                             const PoseSolverOptions& options, const SampleWeighting& weighting) {
  if (!weighting) throw InvalidInput("kdereg::calibratePoses: no weighting function given");
  return reweightPoses(data, params, options,
                       [&](const Points& e, int it, double, HandEyeResult&) {
    Eigen::VectorXd f = weighting(e, it);
    if (f.size() != e.cols()) {
      throw InvalidInput("kdereg::calibratePoses: the weighting gave " + std::to_string(f.size()) +
                         " weights for " + std::to_string(e.cols()) + " samples");
    }
    if (!f.allFinite() || (f.array() < 0.0).any()) {
      throw InvalidInput("kdereg::calibratePoses: the weighting gave a negative or non-finite "
                         "weight in round " + std::to_string(it + 1));
    }
    const double fmax = f.maxCoeff();
    if (!(fmax > 0.0)) {
      throw DegenerateInput("kdereg::calibratePoses: the weighting gave every sample weight 0 in "
                            "round " + std::to_string(it + 1));
    }
    return Eigen::VectorXd(f / fmax);
  });
}

HandEyeResult calibrate(const HandEyeData& data, const Params& params,
                        const PoseSolverOptions& options) {
  if (data.poseMode()) return calibratePoses(data, params, options);
  return calibratePairs(data.camera, data.base, params);
}

}  // namespace kdereg

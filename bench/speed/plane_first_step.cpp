// SPDX-License-Identifier: BSD-3-Clause
// The first point-to-plane ICP iteration of the speed benchmark's start, taken apart (docs/ICP.md,
// "The speed benchmark's start (point-to-plane)"): BM_PointToPlaneIcpIteration/10000's clouds
// (cturtle voxel-downsampled with a 2.5 cm leaf, normals from 20 neighbours, source = target moved
// by icpMove(): 3° and 3 cm) and ICP settings (icp_setup.h).
//
//   plane_first_step [PAIRS_FILE [origin|centroid [CLOUD.pcd [LEAF]]]]
//
// Prints: the rotation error of IterativeClosestPointWithNormals with PCL's LLS and with
// TransformationEstimationPointToPlaneKDE after 1 and 10 iterations and per call over 50 (with the
// least-squares probe's step and phase), the probe's score along both paths, the two-phase
// IterativeClosestPointKDE (plane KDE, then LLS) for several budgets; then, on the first
// iteration's correspondences: kdereg::estimatePointToPlane() (Params::icp() and variants: rounds,
// bandwidth, evaluator, sample, radius), one LLS step (core and PCL), Kabsch, LLS and KDE on the true
// correspondences (point i onto point i), the signed residuals at the start, LLS, KDE and the truth,
// four objectives at those poses, the acceptance rule's refits from the truth, the rotation
// information of the accepted and rejected pairs, and where the accepted pairs lie on the cloud.
// PAIRS_FILE (optional, "" for none): the first iteration's pairs (source and target index, source
// point, target point, target normal), and PAIRS_FILE.kde the KDE estimate's decision and |r| per
// pair. "centroid": the same 3° about the cloud's centroid instead of the origin. CLOUD.pcd, LEAF:
// another cloud (NaNs removed) and voxel leaf in metres (default 0.025).
#include <pcl/common/transforms.h>
#include <pcl/filters/filter.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_types.h>
#include <pcl/registration/correspondence_estimation.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/icp_kde.h>
#include <pcl/registration/icp_normals.h>
#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>
#include <pcl/registration/transformation_estimation_point_to_plane_lls.h>
#include <pcl/search/kdtree.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <type_traits>
#include <vector>

#include "icp_setup.h"
#include "kdereg/point_to_plane.h"

namespace {

using Point = pcl::PointNormal;
using Cloud = pcl::PointCloud<Point>;

// The benchmark's target, or another .pcd file voxel-downsampled with `leaf`.
Cloud::Ptr target10k(const char* file, float leaf) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr full(new pcl::PointCloud<pcl::PointXYZ>);
  if (file == nullptr) {
    *full = kdereg_bench::turtle();
  } else {
    pcl::PointCloud<pcl::PointXYZ> raw;
    if (pcl::io::loadPCDFile<pcl::PointXYZ>(file, raw) < 0) std::exit(1);
    pcl::Indices kept;
    pcl::removeNaNFromPointCloud(raw, *full, kept);
  }
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(full);
  grid.setLeafSize(leaf, leaf, leaf);
  pcl::PointCloud<pcl::PointXYZ> down;
  grid.filter(down);
  return pcl::registration::estimateNormalsForIcp(down);
}

double rotDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle() * 180.0 / M_PI;
}

struct Pairs {
  kdereg::Points s, d, n;
  std::vector<int> si, ti;
};

Pairs pairsOf(const Cloud& src, const Cloud& tgt, const pcl::Correspondences& c) {
  Pairs p;
  std::vector<int> keep;
  for (std::size_t k = 0; k < c.size(); ++k) {
    const Point& b = tgt[c[k].index_match];
    if (std::isfinite(b.normal_x) && std::isfinite(b.normal_y) && std::isfinite(b.normal_z))
      keep.push_back(static_cast<int>(k));
  }
  const auto m = static_cast<Eigen::Index>(keep.size());
  p.s.resize(3, m), p.d.resize(3, m), p.n.resize(3, m);
  for (Eigen::Index k = 0; k < m; ++k) {
    const auto& cc = c[keep[k]];
    const Point& a = src[cc.index_query];
    const Point& b = tgt[cc.index_match];
    p.s.col(k) << a.x, a.y, a.z;
    p.d.col(k) << b.x, b.y, b.z;
    p.n.col(k) << b.normal_x, b.normal_y, b.normal_z;
    p.si.push_back(cc.index_query), p.ti.push_back(cc.index_match);
  }
  return p;
}

Eigen::VectorXd residuals(const Pairs& p, const Eigen::Isometry3d& t) {
  Eigen::VectorXd r(p.s.cols());
  for (Eigen::Index k = 0; k < p.s.cols(); ++k)
    r(k) = p.n.col(k).dot(t * Eigen::Vector3d(p.s.col(k)) - p.d.col(k));
  return r;
}

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const double x = q * static_cast<double>(v.size() - 1);
  const auto i = static_cast<std::size_t>(x);
  const double f = x - static_cast<double>(i);
  return i + 1 < v.size() ? (1 - f) * v[i] + f * v[i + 1] : v[i];
}

void describe(const char* name, const Eigen::VectorXd& r) {
  std::vector<double> v(r.data(), r.data() + r.size()), a(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) a[i] = std::abs(v[i]);
  const double med = quantile(v, 0.5);
  std::vector<double> dev(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) dev[i] = std::abs(v[i] - med);
  std::printf("%-28s n=%zu mean=%+.5f median=%+.5f madσ=%.5f rms=%.5f q01=%+.5f q10=%+.5f q25=%+.5f "
              "q75=%+.5f q90=%+.5f q99=%+.5f |r|med=%.5f\n",
              name, v.size(), r.mean(), med, 1.4826 * quantile(dev, 0.5),
              std::sqrt(r.squaredNorm() / static_cast<double>(r.size())), quantile(v, 0.01), quantile(v, 0.1),
              quantile(v, 0.25), quantile(v, 0.75), quantile(v, 0.9), quantile(v, 0.99),
              quantile(a, 0.5));
}

void histogram(const Eigen::VectorXd& r, double lo, double hi, int bins) {
  std::vector<int> c(static_cast<std::size_t>(bins), 0);
  int under = 0, over = 0;
  for (Eigen::Index k = 0; k < r.size(); ++k) {
    const double x = (r(k) - lo) / (hi - lo) * bins;
    if (x < 0) ++under;
    else if (x >= bins) ++over;
    else ++c[static_cast<std::size_t>(x)];
  }
  const int top = *std::max_element(c.begin(), c.end());
  std::printf("  below %+.3f: %d\n", lo, under);
  for (int b = 0; b < bins; ++b) {
    const int w = top > 0 ? 60 * c[static_cast<std::size_t>(b)] / top : 0;
    std::printf("  [%+.4f,%+.4f) %5d %s\n", lo + (hi - lo) * b / bins, lo + (hi - lo) * (b + 1) / bins,
                c[static_cast<std::size_t>(b)], std::string(static_cast<std::size_t>(w), '#').c_str());
  }
  std::printf("  above %+.3f: %d\n", hi, over);
}

// Objectives of a pose on the pairs (optionally a subset mask).
struct Costs {
  double ls, trunc, welsch, kde;
  int within;
};
Costs costs(const Pairs& p, const Eigen::Isometry3d& t, double sigma, double c, double h) {
  const Eigen::VectorXd r = residuals(p, t);
  Costs out{0, 0, 0, 0, 0};
  const double b2 = c * c * sigma * sigma;
  for (Eigen::Index k = 0; k < r.size(); ++k) {
    const double r2 = r(k) * r(k);
    out.ls += r2;
    out.trunc += std::min(r2, b2);
    out.within += r2 <= b2 ? 1 : 0;
    out.welsch += 1.0 - std::exp(-0.5 * r2 / (h * h));
  }
  // KDE "information potential": mean over i of the leave-one-out density at r_i (higher = the
  // residuals more concentrated; not anchored at 0).
  std::vector<double> v(r.data(), r.data() + r.size());
  std::sort(v.begin(), v.end());
  double ip = 0.0;
  std::size_t lo = 0;
  for (std::size_t i = 0; i < v.size(); ++i) {
    while (v[lo] < v[i] - 6 * h) ++lo;
    for (std::size_t j = lo; j < v.size() && v[j] <= v[i] + 6 * h; ++j) {
      if (j != i) ip += std::exp(-0.5 * std::pow((v[j] - v[i]) / h, 2));
    }
  }
  out.kde = ip / static_cast<double>(v.size());
  return out;
}

Eigen::Isometry3d iso(const Eigen::Matrix4f& m) {
  Eigen::Isometry3d t;
  t.matrix() = m.cast<double>();
  return t;
}

// One LLS step through PCL's estimator on a subset mask.
Eigen::Isometry3d pclLls(const Pairs& p, const std::vector<char>* mask) {
  Cloud a, b;
  for (Eigen::Index k = 0; k < p.s.cols(); ++k) {
    if (mask && !(*mask)[static_cast<std::size_t>(k)]) continue;
    Point x, y;
    x.getVector3fMap() = p.s.col(k).cast<float>();
    y.getVector3fMap() = p.d.col(k).cast<float>();
    y.getNormalVector3fMap() = p.n.col(k).cast<float>();
    a.push_back(x), b.push_back(y);
  }
  pcl::registration::TransformationEstimationPointToPlaneLLS<Point, Point, float> lls;
  Eigen::Matrix4f m;
  lls.estimateRigidTransformation(a, b, m);
  return iso(m);
}

// How well a subset's pairs fix the rotation at pose t: the 6x6 normal matrix A = Σ J Jᵀ with
// J = [T s × n; n], the rotation block's Schur complement S = A_rr − A_rt A_tt⁻¹ A_tr (the rotation's
// information once the translation is free) and its smallest eigenvalue λ: a residual noise σ
// gives the rotation a standard error of σ / √λ along its weakest axis. Also the RMS lever
// |T s × n| (a generic surface at range ρ: of order ρ).
void conditioning(const char* name, const Pairs& p, const Eigen::Isometry3d& t,
                  const std::vector<char>* mask) {
  Eigen::Matrix<double, 6, 6> a = Eigen::Matrix<double, 6, 6>::Zero();
  double lever = 0.0;
  int count = 0;
  for (Eigen::Index k = 0; k < p.s.cols(); ++k) {
    if (mask && !(*mask)[static_cast<std::size_t>(k)]) continue;
    const Eigen::Vector3d s = t * Eigen::Vector3d(p.s.col(k));
    Eigen::Matrix<double, 6, 1> j;
    j.head<3>() = s.cross(Eigen::Vector3d(p.n.col(k)));
    j.tail<3>() = p.n.col(k);
    a += j * j.transpose();
    lever += j.head<3>().squaredNorm();
    ++count;
  }
  const Eigen::Matrix3d schur = a.topLeftCorner<3, 3>() - a.topRightCorner<3, 3>() *
                                    a.bottomRightCorner<3, 3>().inverse() * a.bottomLeftCorner<3, 3>();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(schur);
  std::printf("%-28s %5d pairs: RMS lever |Ts×n| %.4f m; rotation information λ %.3g %.3g %.3g m²; "
              "σ_θ per 0.1 mm of residual noise along the weakest axis %.3f°\n",
              name, count, std::sqrt(lever / count), eig.eigenvalues()(0), eig.eigenvalues()(1),
              eig.eigenvalues()(2), 1e-4 / std::sqrt(std::max(eig.eigenvalues()(0), 1e-30)) * 180 / M_PI);
}

// The small-angle 6-vector (rotation vector, translation) of a - b, relative pose a * b^-1.
Eigen::Matrix<double, 6, 1> delta(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::Isometry3d d = a * b.inverse();
  const Eigen::AngleAxisd aa(d.linear());
  Eigen::Matrix<double, 6, 1> x;
  x.head<3>() = aa.angle() * aa.axis();
  x.tail<3>() = d.translation();
  return x;
}

void pose(const char* name, const Eigen::Isometry3d& t, const Eigen::Isometry3d& truth) {
  const Eigen::Matrix<double, 6, 1> e = delta(t, truth);
  std::printf("%-34s rot err %.3f°  trans err %.2f mm  err rotvec(deg) %+.3f %+.3f %+.3f  "
              "err t(mm) %+.2f %+.2f %+.2f\n",
              name, rotDeg(t.linear(), truth.linear()), 1e3 * e.tail<3>().norm(),
              e(0) * 180 / M_PI, e(1) * 180 / M_PI, e(2) * 180 / M_PI, 1e3 * e(3), 1e3 * e(4),
              1e3 * e(5));
}

// RMS distance of the moved source points from their true positions (T s_i vs truth s_i), and the
// mean distance of the pairs (T s_i vs its partner d_i).
void placement(const char* name, const Pairs& p, const Eigen::Isometry3d& t,
               const Eigen::Isometry3d& truth) {
  double reg = 0.0, pair = 0.0;
  for (Eigen::Index k = 0; k < p.s.cols(); ++k) {
    const Eigen::Vector3d s(p.s.col(k));
    reg += (t * s - truth * s).squaredNorm();
    pair += (t * s - Eigen::Vector3d(p.d.col(k))).norm();
  }
  std::printf("%-34s RMS registration error %.2f mm, mean pair distance %.2f mm\n", name,
              1e3 * std::sqrt(reg / static_cast<double>(p.s.cols())),
              1e3 * pair / static_cast<double>(p.s.cols()));
}

// Captures the correspondences of the first call of an ICP registration.
template <typename Base>
class Capture : public Base {
 public:
  mutable pcl::Correspondences first;
  mutable Cloud first_src;
  mutable int calls = 0;
  void estimateRigidTransformation(const Cloud& s, const Cloud& t, const pcl::Correspondences& c,
                                   typename Base::Matrix4& m) const override {
    if (calls++ == 0) first = c, first_src = s;
    Base::estimateRigidTransformation(s, t, c, m);
  }
  using Base::estimateRigidTransformation;
};

// Prints, per ICP call, the rotation error of the accumulated pose and the probe's step.
template <typename Base>
class Trace : public Base {
 public:
  mutable Eigen::Matrix4f pose = Eigen::Matrix4f::Identity();
  Eigen::Matrix4f truth;
  bool kde = false;
  mutable int calls = 0;
  void estimateRigidTransformation(const Cloud& s, const Cloud& t, const pcl::Correspondences& c,
                                   typename Base::Matrix4& m) const override {
    Base::estimateRigidTransformation(s, t, c, m);
    pose = m * pose;
    ++calls;
    if (calls <= 12 || calls % 10 == 0) {
      std::printf("  call %2d: %zu pairs, rotation error %.3f°", calls, c.size(),
                  kdereg_bench::rotationErrorDeg(pose, truth));
      if constexpr (std::is_same_v<Base, pcl::registration::TransformationEstimationPointToPlaneKDE<
                                             Point, Point>>) {
        const kdereg::Result r = this->getLastResult();
        std::printf(", step %s, phase %s, accepted %zu, σ %.2g", kdereg::toString(this->getLastStep()),
                    kdereg::toString(this->getProbePhase()), r.accepted_count,
                    std::sqrt(r.residual_covariance(0, 0)));
      }
      std::printf("\n");
    }
  }
  using Base::estimateRigidTransformation;
};

}  // namespace

int main(int argc, char** argv) {
  const std::string dump = argc > 1 ? argv[1] : "";
  const Cloud::Ptr tgt = target10k(argc > 3 ? argv[3] : nullptr,
                                    argc > 4 ? std::stof(argv[4]) : 0.025f);
  Cloud::Ptr src(new Cloud);
  // argv[2] == "centroid": the same 3° and 3 cm with the rotation about the cloud's centroid
  // instead of the origin (cturtle lies on a sphere about the origin, so icpMove()'s rotation
  // slides the surface along itself).
  Eigen::Affine3f move = kdereg_bench::icpMove();
  if (argc > 2 && std::strcmp(argv[2], "centroid") == 0) {
    Eigen::Vector3f c = Eigen::Vector3f::Zero();
    for (const Point& q : *tgt) c += q.getVector3fMap();
    c /= static_cast<float>(tgt->size());
    move = Eigen::Translation3f(0.03f, -0.02f, 0.01f) * Eigen::Translation3f(c) *
           Eigen::AngleAxisf(3.0f * float(M_PI) / 180.0f, Eigen::Vector3f(0.2f, 1.0f, 0.1f).normalized()) *
           Eigen::Translation3f(-c);
    std::printf("rotation about the centroid %.3f %.3f %.3f\n", c.x(), c.y(), c.z());
  }
  pcl::transformPointCloudWithNormals(*tgt, *src, move);
  const Eigen::Matrix4f truth_f = move.inverse().matrix();
  const Eigen::Isometry3d truth = iso(truth_f);
  std::printf("target %zu points\n", tgt->size());
  {
    // Algebraic sphere fit |p|² = 2 c·p + (R² − |c|²) to the target points; the radial residuals and
    // the angle between each normal and its radial direction.
    const auto m = static_cast<Eigen::Index>(tgt->size());
    Eigen::MatrixXd a(m, 4);
    Eigen::VectorXd y(m);
    for (Eigen::Index i = 0; i < m; ++i) {
      const Eigen::Vector3d q = (*tgt)[static_cast<std::size_t>(i)].getVector3fMap().cast<double>();
      a.row(i) << 2 * q.x(), 2 * q.y(), 2 * q.z(), 1.0;
      y(i) = q.squaredNorm();
    }
    const Eigen::Vector4d x = a.colPivHouseholderQr().solve(y);
    const Eigen::Vector3d c = x.head<3>();
    const double radius = std::sqrt(x(3) + c.squaredNorm());
    std::vector<double> res, ang;
    double ss = 0.0;
    for (const Point& q : *tgt) {
      const Eigen::Vector3d v = q.getVector3fMap().cast<double>();
      res.push_back((v - c).norm() - radius);
      ss += res.back() * res.back();
      const Eigen::Vector3d nn = q.getNormalVector3fMap().cast<double>();
      if (nn.allFinite()) {
        ang.push_back(std::acos(std::min(1.0, std::abs((c - v).normalized().dot(nn.normalized())))) *
                      180 / M_PI);
      }
    }
    std::printf("sphere fit: centre %.4f %.4f %.4f, radius %.4f m, radial residual RMS %.1f µm "
                "(q05 %+.1f, q95 %+.1f µm); normal vs radial direction: median %.2f°, q99 %.2f°\n",
                c.x(), c.y(), c.z(), radius, 1e6 * std::sqrt(ss / static_cast<double>(m)),
                1e6 * quantile(res, 0.05), 1e6 * quantile(res, 0.95), quantile(ang, 0.5),
                quantile(ang, 0.99));
  }

  // ICP runs (to check the figures and capture the first correspondences).
  pcl::search::KdTree<Point>::Ptr tree(new pcl::search::KdTree<Point>);
  tree->setInputCloud(tgt);
  using Lls = Capture<pcl::registration::TransformationEstimationPointToPlaneLLS<Point, Point>>;
  using Kde = Capture<pcl::registration::TransformationEstimationPointToPlaneKDE<Point, Point>>;
  // Point-to-plane ICP from the start with `estimator` (null: PCL's LLS) for `iters` iterations.
  using Icp = pcl::IterativeClosestPointWithNormals<Point, Point>;
  const auto alignWith = [&](const Icp::TransformationEstimationPtr& estimator, int iters) {
    Icp icp;
    if (estimator) icp.setTransformationEstimation(estimator);
    kdereg_bench::configureIcp(icp, tgt);
    icp.setMaximumIterations(iters);
    icp.setTransformationRotationEpsilon(2.0);
    icp.setSearchMethodTarget(tree, true);
    icp.setInputSource(src);
    Cloud out;
    icp.align(out);
    return Eigen::Matrix4f(icp.getFinalTransformation());
  };
  pcl::Correspondences corr;
  for (int iters : {1, 10}) {
    auto lls = std::make_shared<Lls>();
    auto kde = std::make_shared<Kde>();
    for (int k = 0; k < 2; ++k) {
      const Eigen::Matrix4f m = k == 0 ? alignWith(lls, iters) : alignWith(kde, iters);
      std::printf("ICP %s, %d iteration(s): rotation error %.3f°\n", k == 0 ? "LLS" : "KDE", iters,
                  kdereg_bench::rotationErrorDeg(m, truth_f));
    }
    if (iters == 1) corr = kde->first;
  }
  for (int k = 0; k < 2; ++k) {
    auto lt = std::make_shared<Trace<pcl::registration::TransformationEstimationPointToPlaneLLS<Point, Point>>>();
    auto kt = std::make_shared<Trace<pcl::registration::TransformationEstimationPointToPlaneKDE<Point, Point>>>();
    lt->truth = kt->truth = truth_f;
    std::printf("ICP %s, 50 iterations, per call:\n", k == 0 ? "LLS" : "KDE");
    if (k == 0) alignWith(lt, 50);
    else alignWith(kt, 50);
  }
  // The probe's score (IcpProbe: mean over the source points of exp(−d²/2δ²), d the distance
  // along the target normal to the nearest neighbour within 0.1 m, δ the median d at the kept pose)
  // along the ICP paths.
  {
    bool point = false;  // the distance to the nearest neighbour instead of along its normal
    auto dists = [&](const Eigen::Matrix4f& m) {
      Cloud moved;
      pcl::transformPointCloudWithNormals(*src, moved, m);
      std::vector<double> d;
      pcl::Indices idx(1);
      std::vector<float> sq(1);
      for (const Point& q : moved) {
        if (tree->nearestKSearch(q, 1, idx, sq) < 1 || sq[0] > 0.01f) continue;
        const Point& t = (*tgt)[idx[0]];
        d.push_back(point ? std::sqrt(static_cast<double>(sq[0]))
                          : std::abs(t.getNormalVector3fMap().cast<double>().dot(
                                (q.getVector3fMap() - t.getVector3fMap()).cast<double>())));
      }
      return d;
    };
    auto after = [&](bool kde, int iters) {
      return alignWith(kde ? std::make_shared<pcl::registration::TransformationEstimationPointToPlaneKDE<Point, Point>>()
                           : Icp::TransformationEstimationPtr(), iters);
    };
    const Eigen::Matrix4f kept = after(true, 1);
    for (const bool pt : {false, true}) {
    point = pt;
    std::vector<double> sorted = dists(kept);
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2),
                     sorted.end());
    const double delta = sorted[sorted.size() / 2];
    std::printf("probe score by the distance %s, δ = its median at the KDE pose after 1 iteration = "
                "%.2g m\n", pt ? "to the nearest neighbour (not the probe's)" : "along the normal (the probe's)",
                delta);
    auto score = [&](const char* name, const Eigen::Matrix4f& m) {
      const std::vector<double> d = dists(m);
      double sum = 0.0;
      for (double x : d) sum += std::exp(-x * x / (2 * delta * delta));
      std::vector<double> t = d;
      std::nth_element(t.begin(), t.begin() + t.size() / 2, t.end());
      std::printf("  %-30s rotation error %.3f°, score %.4f, median distance %.2g m, %zu matched\n",
                  name, kdereg_bench::rotationErrorDeg(m, truth_f), sum / static_cast<double>(src->size()),
                  t[t.size() / 2], d.size());
    };
    score("identity", Eigen::Matrix4f::Identity());
    score("KDE after 1 (kept)", kept);
    score("KDE after 2 (LS trial)", after(true, 2));
    for (int it : {1, 2, 3, 5, 10, 15, 20}) {
      char name[40];
      std::snprintf(name, sizeof name, "LLS after %d", it);
      score(name, after(false, it));
    }
    score("truth", truth_f);
    }
  }
  // Two-phase row (icp_plane_kde): IterativeClosestPointKDE with the plane KDE estimator in the
  // robust phase and PCL's LLS in the refinement.
  for (int iters : {1, 2, 3, 5, 10, 50}) {
    pcl::IterativeClosestPointKDE<Point, Point> icp;
    icp.setTransformationEstimation(
        std::make_shared<pcl::registration::TransformationEstimationPointToPlaneKDE<Point, Point>>());
    icp.setRefinementEstimation(
        std::make_shared<pcl::registration::TransformationEstimationPointToPlaneLLS<Point, Point>>());
    kdereg_bench::configureIcp(icp, tgt);
    icp.setMaximumIterations(iters);
    icp.setTransformationRotationEpsilon(2.0);
    icp.setSearchMethodTarget(tree, true);
    icp.setInputSource(src);
    Cloud out;
    icp.align(out);
    std::printf("two-phase (plane KDE robust, LLS refinement), budget %d: rotation error %.3f° "
                "(iterations %d)\n",
                iters, kdereg_bench::rotationErrorDeg(icp.getFinalTransformation(), truth_f),
                icp.getFinalNumIterations());
  }

  const Pairs p = pairsOf(*src, *tgt, corr);
  std::printf("first-iteration correspondences: %zu (%ld with finite target normals)\n",
              corr.size(), static_cast<long>(p.s.cols()));
  if (!dump.empty()) {
    FILE* f = std::fopen(dump.c_str(), "w");
    std::fprintf(f, "src_index tgt_index sx sy sz dx dy dz nx ny nz\n");
    for (Eigen::Index k = 0; k < p.s.cols(); ++k)
      std::fprintf(f, "%d %d %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g\n", p.si[k], p.ti[k],
                   p.s(0, k), p.s(1, k), p.s(2, k), p.d(0, k), p.d(1, k), p.d(2, k), p.n(0, k),
                   p.n(1, k), p.n(2, k));
    std::fclose(f);
  }
  // True correspondences: source point i <-> target point i.
  Pairs tp;
  {
    pcl::Correspondences c;
    for (std::size_t i = 0; i < tgt->size(); ++i) c.emplace_back(int(i), int(i), 0.0f);
    tp = pairsOf(*src, *tgt, c);
  }

  const Eigen::Isometry3d id = Eigen::Isometry3d::Identity();
  const kdereg::Params icp = kdereg::Params::icp();
  const kdereg::Result kde = kdereg::estimatePointToPlane(p.s, p.d, p.n, icp);
  const kdereg::Result ls = kdereg::estimatePointToPlane(p.s, p.d, p.n, kdereg::Params::leastSquares());
  const kdereg::Result kde_true = kdereg::estimatePointToPlane(tp.s, tp.d, tp.n, icp);
  const kdereg::Result ls_true =
      kdereg::estimatePointToPlane(tp.s, tp.d, tp.n, kdereg::Params::leastSquares());
  std::printf("\n-- estimates on the first-iteration pairs (T maps source onto target) --\n");
  pose("start (identity)", id, truth);
  pose("core least squares (one step)", ls.T_target_source, truth);
  pose("PCL LLS (one step)", pclLls(p, nullptr), truth);
  pose("core KDE Params::icp()", kde.T_target_source, truth);
  std::printf("KDE: accepted %zu of %zu, rounds %d, termination %s, σ_rule %.5f, bandwidths",
              kde.accepted_count, kde.used_pairs, kde.iterations, kdereg::toString(kde.termination),
              std::sqrt(kde.residual_covariance(0, 0)));
  for (const auto& h : kde.bandwidths) std::printf(" %.5f", h(0));
  std::printf("\n");
  pose("LLS on true pairs", ls_true.T_target_source, truth);
  pose("KDE on true pairs", kde_true.T_target_source, truth);

  std::vector<char> acc(static_cast<std::size_t>(p.s.cols()));
  for (std::size_t k = 0; k < acc.size(); ++k) acc[k] = kde.accepted[k] ? 1 : 0;
  if (!dump.empty()) {  // the KDE estimate's decision and |r| per pair, in the dump's order
    FILE* f = std::fopen((dump + ".kde").c_str(), "w");
    std::fprintf(f, "pair accepted abs_r_kde\n");
    for (std::size_t k = 0; k < acc.size(); ++k)
      std::fprintf(f, "%zu %d %.9g\n", k, acc[k], kde.residuals(static_cast<Eigen::Index>(k)));
    std::fclose(f);
  }
  pose("PCL LLS on KDE's accepted pairs", pclLls(p, &acc), truth);

  {
    // Point-to-point (Kabsch) on the same pairs: the pose the nearest-neighbour pairs themselves say.
    const kdereg::Result kab = kdereg::estimate(p.s, p.d, kdereg::Params::leastSquares());
    pose("Kabsch (point-to-point LS) on pairs", kab.T_target_source, truth);
    placement("identity", p, id, truth);
    placement("core least squares", p, ls.T_target_source, truth);
    placement("core KDE", p, kde.T_target_source, truth);
    placement("Kabsch", p, kab.T_target_source, truth);
    placement("truth", p, truth, truth);
  }
  std::printf("\n-- KDE variants on the first-iteration pairs --\n");
  {
    auto run = [&](const char* name, const kdereg::Params& q) {
      const kdereg::Result r = kdereg::estimatePointToPlane(p.s, p.d, p.n, q);
      char buf[160];
      std::snprintf(buf, sizeof buf, "%s (acc %zu, σ %.2g)", name, r.accepted_count,
                    std::sqrt(r.residual_covariance(0, 0)));
      pose(buf, r.T_target_source, truth);
    };
    for (int it : {0, 1, 2, 3, 5, 10, 30}) {
      kdereg::Params q = icp;
      q.max_iterations = it;
      q.early_stop = false;
      char name[64];
      std::snprintf(name, sizeof name, "rounds %d + rule", it);
      run(name, q);
      q.acceptance.enabled = false;
      q.sampled_rounds = false;
      std::snprintf(name, sizeof name, "rounds %d, no rule", it);
      run(name, q);
    }
    for (double bs : {1.0, 5.0, 20.0, 100.0}) {
      kdereg::Params q = icp;
      q.density.bandwidth_scale = bs;
      char name[64];
      std::snprintf(name, sizeof name, "bandwidth_scale %g", bs);
      run(name, q);
    }
    for (double hh : {2e-4, 5e-4, 1e-3, 3e-3}) {
      kdereg::Params q = icp;
      q.density.bandwidth = hh;
      char name[64];
      std::snprintf(name, sizeof name, "fixed h %g m", hh);
      run(name, q);
    }
    {
      kdereg::Params q = icp;
      q.sampled_rounds = false;
      run("rounds on all pairs", q);
      q = icp;
      q.density.evaluator = kdereg::DensityEvaluator::Exact;
      run("exact density", q);
      q = icp;
      q.acceptance.threshold = 10.0;
      run("acceptance radius 10", q);
      q = kdereg::Params{};
      q.consensus.enabled = false;
      run("Params{} without consensus", q);
    }
  }

  std::printf("\n-- signed residuals r = n·(T s − d) --\n");
  describe("at identity", residuals(p, id));
  describe("at LLS", residuals(p, ls.T_target_source));
  describe("at KDE", residuals(p, kde.T_target_source));
  describe("at truth", residuals(p, truth));
  describe("true pairs at identity", residuals(tp, id));
  std::printf("histogram at identity:\n");
  histogram(residuals(p, id), -0.06, 0.06, 24);
  std::printf("histogram at truth:\n");
  histogram(residuals(p, truth), -0.03, 0.03, 24);
  std::printf("histogram at KDE:\n");
  histogram(residuals(p, kde.T_target_source), -0.03, 0.03, 24);

  // The objectives at the truth and at the answers, with the KDE estimate's σ and last bandwidth.
  const double sigma = std::sqrt(kde.residual_covariance(0, 0));
  const double h = kde.bandwidths.back()(0);
  std::printf("\n-- objectives on the first-iteration pairs (σ=%.5f, c=3.5, h=%.5f) --\n", sigma, h);
  std::printf("%-12s %12s %14s %8s %12s %12s\n", "pose", "Σr² (LS)", "Σmin(r²,c²σ²)", "within",
              "Σ(1−e^(−r²/2h²))", "mean KDE f(r)");
  auto row = [&](const char* name, const Eigen::Isometry3d& t) {
    const Costs c = costs(p, t, sigma, 3.5, h);
    std::printf("%-12s %12.6f %14.6f %8d %12.3f %12.3f\n", name, c.ls, c.trunc, c.within, c.welsch,
                c.kde);
  };
  row("identity", id);
  row("LLS", ls.T_target_source);
  row("KDE", kde.T_target_source);
  row("truth", truth);
  // The accepted set is a fixed point of "accept under T, LS on the accepted": is the truth?
  std::printf("\n-- the acceptance fixed point from the truth --\n");
  {
    // Accept |r| <= c σ at the truth, LS on those, repeat.
    Eigen::Isometry3d t = truth;
    for (int it = 0; it < 8; ++it) {
      const Eigen::VectorXd r = residuals(p, t);
      std::vector<char> m(static_cast<std::size_t>(r.size()));
      int cnt = 0;
      for (Eigen::Index k = 0; k < r.size(); ++k) cnt += (m[k] = std::abs(r(k)) <= 3.5 * sigma);
      Eigen::Isometry3d nt = pclLls(p, &m);
      // PCL's LLS step is about the identity: compose with the current pose by moving the source.
      Pairs q = p;
      for (Eigen::Index k = 0; k < q.s.cols(); ++k) q.s.col(k) = t * Eigen::Vector3d(p.s.col(k));
      nt = pclLls(q, &m) * t;
      char name[64];
      std::snprintf(name, sizeof name, "refit %d (%d accepted)", it + 1, cnt);
      pose(name, nt, truth);
      t = nt;
    }
  }


  // Where the accepted pairs are: per dominant normal axis and per height band.
  std::printf("\n-- where are the accepted pairs --\n");
  {
    // By the source point's angle from the cap's axis (the target centroid's direction) and by
    // its pair distance at the start: the rim (source points beyond the target's edge) is where
    // the nearest neighbours are far.
    Eigen::Vector3d axis = p.d.rowwise().mean().normalized();
    const Eigen::VectorXd r0 = residuals(p, id), rk = residuals(p, kde.T_target_source);
    std::printf("polar angle band (deg): pairs, accepted, mean pair distance at start (mm), median |r| at KDE (mm)\n");
    for (int b = 0; b < 8; ++b) {
      int t = 0, c = 0;
      double dist = 0.0;
      std::vector<double> rr;
      for (Eigen::Index k = 0; k < p.s.cols(); ++k) {
        const double ang = std::acos(std::min(1.0, Eigen::Vector3d(p.s.col(k)).normalized().dot(axis))) * 180 / M_PI;
        if (int(ang / 5.0) != b && !(b == 7 && ang >= 35.0)) continue;
        ++t, c += acc[static_cast<std::size_t>(k)];
        dist += (p.s.col(k) - p.d.col(k)).norm();
        rr.push_back(std::abs(rk(k)));
      }
      if (t == 0) continue;
      std::printf("  %2d-%2d°: %5d %5d (%3.0f %%)  %.1f  %.3f\n", 5 * b, b == 7 ? 90 : 5 * b + 5, t, c,
                  100.0 * c / t, 1e3 * dist / t, 1e3 * quantile(rr, 0.5));
    }
    std::vector<double> pa, pr, ra, rr;
    for (Eigen::Index k = 0; k < p.s.cols(); ++k) {
      const double dd = (p.s.col(k) - p.d.col(k)).norm();
      (acc[static_cast<std::size_t>(k)] ? pa : pr).push_back(dd);
      (acc[static_cast<std::size_t>(k)] ? ra : rr).push_back(std::abs(rk(k)));
    }
    std::printf("pair distance at start (mm): accepted median %.1f q90 %.1f; rejected median %.1f q90 %.1f\n",
                1e3 * quantile(pa, 0.5), 1e3 * quantile(pa, 0.9), 1e3 * quantile(pr, 0.5), 1e3 * quantile(pr, 0.9));
    std::printf("|r| at KDE (mm): accepted median %.4f q90 %.4f; rejected median %.3f q10 %.3f q90 %.3f\n",
                1e3 * quantile(ra, 0.5), 1e3 * quantile(ra, 0.9), 1e3 * quantile(rr, 0.5), 1e3 * quantile(rr, 0.1), 1e3 * quantile(rr, 0.9));
    std::vector<char> rej(acc.size());
    for (std::size_t k = 0; k < acc.size(); ++k) rej[k] = !acc[k];
    std::printf("\n-- conditioning (first-iteration pairs) --\n");
    conditioning("all pairs at identity", p, id, nullptr);
    conditioning("KDE-accepted at identity", p, id, &acc);
    conditioning("KDE-rejected at identity", p, id, &rej);
    conditioning("KDE-accepted at KDE", p, kde.T_target_source, &acc);
    conditioning("true pairs at truth", tp, truth, nullptr);
    pose("PCL LLS on KDE's rejected pairs", pclLls(p, &rej), truth);
  }
  {
    int tot[3] = {0, 0, 0}, ac[3] = {0, 0, 0};
    for (Eigen::Index k = 0; k < p.s.cols(); ++k) {
      Eigen::Vector3d::Index ax;
      p.n.col(k).cwiseAbs().maxCoeff(&ax);
      ++tot[ax];
      ac[ax] += acc[static_cast<std::size_t>(k)];
    }
    for (int a = 0; a < 3; ++a)
      std::printf("normal mostly along %c: %d pairs, %d accepted (%.0f %%)\n", "xyz"[a], tot[a], ac[a],
                  100.0 * ac[a] / std::max(1, tot[a]));
    const Eigen::Vector3d lo = p.d.rowwise().minCoeff(), hi = p.d.rowwise().maxCoeff();
    std::printf("target box: [%.3f %.3f] [%.3f %.3f] [%.3f %.3f]\n", lo(0), hi(0), lo(1), hi(1),
                lo(2), hi(2));
    for (int a = 0; a < 3; ++a) {
      std::printf("band along %c:", "xyz"[a]);
      for (int b = 0; b < 8; ++b) {
        int t = 0, c = 0;
        for (Eigen::Index k = 0; k < p.s.cols(); ++k) {
          const int bb = std::min(7, int(8 * (p.d(a, k) - lo(a)) / (hi(a) - lo(a))));
          if (bb == b) ++t, c += acc[static_cast<std::size_t>(k)];
        }
        std::printf(" %d/%d", c, t);
      }
      std::printf("\n");
    }
  }
  return 0;
}

// SPDX-License-Identifier: BSD-3-Clause
// The ICP basin study's problems (problems.h): data sets, conditions, seeded starts, success.
#include "problems.h"

#include <pcl/common/common.h>
#include <pcl/common/transforms.h>
#include <pcl/io/pcd_io.h>
#include <pcl/kdtree/kdtree_flann.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <numeric>
#include <random>
#include <stdexcept>

#include "kdereg/rigid_fit.h"
#include "pcl/stanford_bunny.h"

namespace kdereg_bench {
namespace study {
namespace {

Cloud::Ptr load(const std::string& path) {
  Cloud::Ptr c(new Cloud);
  if (pcl::io::loadPCDFile(path, *c) != 0) throw std::runtime_error("cannot read " + path);
  Cloud::Ptr finite(new Cloud);
  for (const auto& p : *c) {
    if (pcl::isFinite(p)) finite->push_back(p);
  }
  return finite;
}

double diagonalOf(const Cloud& c) {
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(c, lo, hi);
  return static_cast<double>((hi - lo).head<3>().norm());
}

// Median distance from a point of `c` to its nearest other point.
double medianSpacing(const Cloud& c) {
  Cloud::Ptr copy(new Cloud(c));
  pcl::KdTreeFLANN<Point> tree;
  tree.setInputCloud(copy);
  std::vector<float> spacing;
  pcl::Indices k(2);
  std::vector<float> d2(2);
  for (const auto& p : c) {
    if (tree.nearestKSearch(p, 2, k, d2) == 2) spacing.push_back(std::sqrt(d2[1]));
  }
  if (spacing.empty()) return 0.0;
  const auto mid = spacing.begin() + static_cast<std::ptrdiff_t>(spacing.size() / 2);
  std::nth_element(spacing.begin(), mid, spacing.end());
  return static_cast<double>(*mid);
}

Cloud::Ptr subsample(const Cloud& c, int n, std::mt19937& rng) {
  std::vector<std::size_t> idx(c.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::shuffle(idx.begin(), idx.end(), rng);
  Cloud::Ptr out(new Cloud);
  for (std::size_t k = 0; k < std::min<std::size_t>(idx.size(), static_cast<std::size_t>(n)); ++k) {
    out->push_back(c[idx[k]]);
  }
  return out;
}

// Keeps the points whose projection on `axis` lies in the quantile range [lo, hi].
Cloud::Ptr cropQuantiles(const Cloud& c, const Eigen::Vector3f& axis, double lo, double hi) {
  std::vector<float> proj;
  for (const auto& p : c) proj.push_back(axis.dot(p.getVector3fMap()));
  std::vector<float> sorted = proj;
  std::sort(sorted.begin(), sorted.end());
  const auto at = [&](double q) {
    return sorted[std::min(sorted.size() - 1, static_cast<std::size_t>(q * static_cast<double>(sorted.size())))];
  };
  const float a = lo <= 0.0 ? -1e30f : at(lo), b = hi >= 1.0 ? 1e30f : at(hi);
  Cloud::Ptr out(new Cloud);
  for (std::size_t i = 0; i < c.size(); ++i) {
    if (proj[i] >= a && proj[i] <= b) out->push_back(c[i]);
  }
  return out;
}

// Adds fraction × |c| points uniform in the bounding box of c grown by 20 % on each side.
void addOutliers(Cloud& c, double fraction, std::mt19937& rng) {
  Eigen::Vector4f lo, hi;
  pcl::getMinMax3D(c, lo, hi);
  const Eigen::Vector3f span = (hi - lo).head<3>();
  const Eigen::Vector3f base = lo.head<3>() - 0.2f * span;
  std::uniform_real_distribution<float> u(0.f, 1.f);
  const auto n = static_cast<std::size_t>(std::lround(fraction * static_cast<double>(c.size())));
  for (std::size_t k = 0; k < n; ++k) {
    Point p;
    p.getVector3fMap() = base + 1.4f * Eigen::Vector3f(u(rng), u(rng), u(rng)).cwiseProduct(span);
    c.push_back(p);
  }
}

// mask[i] = the point a_i, moved by `motion`, lies within `tol` of a point of b.
Mask counterpartMask(const Cloud& a, const Cloud::Ptr& b, const Eigen::Isometry3d& motion, double tol) {
  pcl::KdTreeFLANN<Point> tree;
  tree.setInputCloud(b);
  Cloud moved;
  pcl::transformPointCloud(a, moved, motion.matrix().cast<float>());
  auto mask = std::make_shared<std::vector<char>>(a.size(), 0);
  pcl::Indices k(1);
  std::vector<float> d2(1);
  for (std::size_t i = 0; i < moved.size(); ++i) {
    (*mask)[i] = tree.nearestKSearch(moved[i], 1, k, d2) == 1 && std::sqrt(d2[0]) <= tol;
  }
  return mask;
}

}  // namespace

DataSet makeDataSet(const std::string& name, const std::string& dir) {
  DataSet d;
  d.name = name;
  if (name == "bun0_bun0") {
    d.source = d.target = load(dir + "/bun0.pcd");
  } else if (name == "bun0_bun4") {
    d.source = load(dir + "/bun0.pcd");
    d.target = load(dir + "/bun4.pcd");
    d.T_target_source = kdereg::test::stanfordBun4FromBun0();
    d.croppable = false;  // already a partial overlap
  } else if (name == "milk") {
    d.source = d.target = load(dir + "/milk_color.pcd");
    d.resample = true;
  } else if (name == "cturtle") {
    d.source = d.target = load(dir + "/cturtle_subset.pcd");
    d.resample = true;
  } else if (name == "office1") {
    d.source = d.target = load(dir + "/office1_subset.pcd");
    d.resample = true;
  } else {
    throw std::invalid_argument("unknown data set " + name);
  }
  d.diagonal = diagonalOf(*d.source);
  d.counterpart_tol = d.source == d.target ? 1e-4 * d.diagonal : 2.0 * medianSpacing(*d.target);
  return d;
}

Trial makeTrial(const DataSet& d, const std::string& condition, int bin, int bins, int start,
                int points, int scan_points, double scan_noise) {
  const std::uint32_t seed = static_cast<std::uint32_t>(
      std::hash<std::string>{}(d.name + "/" + condition) ^ (static_cast<std::size_t>(bin) * 7919u + static_cast<std::size_t>(start) * 104729u));
  std::mt19937 rng(seed);
  Trial t;
  double counterpart_tol = d.counterpart_tol;
  t.truth = d.T_target_source;
  t.diagonal = d.diagonal;
  if (condition == "twoscans") {
    // Two scans of one surface: independent random subsets, the target with its own sensor noise
    // (isotropic Gaussian, scan_noise x the median point spacing of the target subset), so no
    // source point has an exact counterpart.
    t.source = subsample(*d.source, scan_points, rng);
    t.target = subsample(*d.target, scan_points, rng);
    const double spacing = medianSpacing(*t.target);
    std::normal_distribution<float> noise(0.f, static_cast<float>(scan_noise * spacing));
    for (auto& p : *t.target) p.x += noise(rng), p.y += noise(rng), p.z += noise(rng);
    counterpart_tol = 2.0 * spacing;
    t.max_rot_deg = 2.0;
    t.max_trans = 0.02;
  } else if (d.resample) {
    // One random subset for both clouds, as PCL's tests pair a cloud with a moved copy: two
    // independent sparse subsets put the point-to-point optimum off the truth by more than the
    // success tolerance even at zero offset (measured: 0-17 % success for every estimator).
    t.source = subsample(*d.source, points, rng);
    t.target = Cloud::Ptr(new Cloud(*t.source));
  } else {
    t.source = Cloud::Ptr(new Cloud(*d.source));
    t.target = Cloud::Ptr(new Cloud(*d.target));
  }
  std::normal_distribution<double> g(0.0, 1.0);
  if (condition == "overlap60") {
    // Source keeps the lower 80 % along a random direction, target the upper 80 % (in the
    // source frame): 60 % of each cloud's extent overlaps.
    const Eigen::Vector3f axis = Eigen::Vector3f(static_cast<float>(g(rng)), static_cast<float>(g(rng)),
                                                 static_cast<float>(g(rng))).normalized();
    t.source = cropQuantiles(*t.source, axis, 0.0, 0.8);
    Cloud in_source_frame;
    pcl::transformPointCloud(*t.target, in_source_frame, t.truth.inverse().matrix().cast<float>());
    const Cloud::Ptr kept = cropQuantiles(in_source_frame, axis, 0.2, 1.0);
    pcl::transformPointCloud(*kept, *t.target, t.truth.matrix().cast<float>());
  } else if (condition == "outliers30") {
    addOutliers(*t.target, 0.3, rng);
  }
  // Offset: rotation by an angle in the bin about a random axis through the source centroid, and a
  // translation of a length in the bin in a random direction.
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double frac = (bin + u(rng)) / bins;
  const double angle = frac * 45.0 * M_PI / 180.0;
  const double shift = frac * 0.10 * t.diagonal;
  const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  const Eigen::Vector3d dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  Eigen::Vector4f c4;
  pcl::compute3DCentroid(*t.source, c4);
  const Eigen::Vector3d c = c4.head<3>().cast<double>();
  Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
  offset.linear() = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
  offset.translation() = c - offset.linear() * c + shift * dir;
  t.guess = t.truth * offset;
  t.source_inlier = counterpartMask(*t.source, t.target, t.truth, counterpart_tol);
  t.target_inlier = counterpartMask(*t.target, t.source, t.truth.inverse(), counterpart_tol);
  return t;
}

bool conditionApplies(const DataSet& d, const std::string& condition) {
  if (condition == "overlap60") return d.croppable;
  if (condition == "twoscans") return d.resample;
  return true;
}

Outcome judge(const Trial& t, const Eigen::Matrix4f& T_target_source, int iterations) {
  Eigen::Isometry3d result;
  result.matrix() = T_target_source.cast<double>();
  const double rot = kdereg::rotationAngle(result, t.truth) * 180.0 / M_PI;
  const double trans = (result.translation() - t.truth.translation()).norm() / t.diagonal;
  Outcome out;
  out.success = rot < t.max_rot_deg && trans < t.max_trans;
  out.rot_deg = rot;
  out.trans_pct = 100.0 * trans;
  out.iterations = iterations;
  return out;
}

}  // namespace study
}  // namespace kdereg_bench

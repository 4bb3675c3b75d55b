// SPDX-License-Identifier: BSD-3-Clause
// One point-to-plane ICP iteration, part of speed_bench (docs/BENCHMARKS.md, "One point-to-plane
// ICP iteration", written by bench/speed/run_speed.py).
//
// pcl::IterativeClosestPointWithNormals<PointNormal, PointNormal> with PCL's
// TransformationEstimationPointToPlaneLLS and with TransformationEstimationPointToPlaneKDE (its
// default, Params::icp()), the two runs alternated on the same clouds. Each run is one align() of
// exactly kdereg_bench::kIcpIterations iterations (icp_setup.h; the rotation criterion is off too,
// and the run is discarded unless both estimators were called that many times and PCL's criteria
// say the iteration limit stopped it), so an iteration is the correspondence search (the target's
// k-d tree is built once, outside the timing), the distance rejection (max correspondence distance
// 0.1 m), the estimate and the transform of the source with its normals.
//
// Arg: 10000 = cturtle voxel-downsampled with a 2.5 cm leaf (9,826 points), normals from
// pcl::NormalEstimation on its 20 nearest neighbours (estimateNormalsForIcp); 1000000 = the
// 1,003,188-point cloud made from cturtle (turtleMillion, as BM_IcpPairedMillion), each point with
// the normal of its cturtle point (NormalEstimation on cturtle, 20 neighbours: the jittered copies
// are too close together to fit a plane of their own). Computed once, outside the timing; source =
// target moved by icpMove() (3°, 3 cm), normals rotated with it.
//
// Counters, medians over the runs: `lls_iter_ms` / `kde_iter_ms` = run time / iterations;
// `kde_x_lls` = median of the paired ratios of the run times; `lls_est_ms` / `kde_est_ms` = the
// estimator's time per call (a forwarding wrapper times every call); `lls_est_share` /
// `kde_est_share` = the estimator's part of the run time; `iterations`; `pairs` = correspondences
// in the first iteration (the same for both); `lls_err_deg` / `kde_err_deg` = rotation error of
// the final transform.
#include <benchmark/benchmark.h>
#include <pcl/common/transforms.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/icp_normals.h>
#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>
#include <pcl/registration/transformation_estimation_point_to_plane_lls.h>
#include <pcl/search/kdtree.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "icp_setup.h"

namespace {

using Point = pcl::PointNormal;
using Cloud = pcl::PointCloud<Point>;
using Icp = pcl::IterativeClosestPointWithNormals<Point, Point>;
using Lls = kdereg_bench::Counting<
    pcl::registration::TransformationEstimationPointToPlaneLLS<Point, Point>, Point>;
using Kde = kdereg_bench::Counting<
    pcl::registration::TransformationEstimationPointToPlaneKDE<Point, Point>, Point>;

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// The target cloud of one size, with its normals.
Cloud::Ptr targetWithNormals(long size) {
  if (size == 10000) {
    pcl::PointCloud<pcl::PointXYZ>::Ptr full(
        new pcl::PointCloud<pcl::PointXYZ>(kdereg_bench::turtle()));
    pcl::VoxelGrid<pcl::PointXYZ> grid;
    grid.setInputCloud(full);
    grid.setLeafSize(0.025f, 0.025f, 0.025f);
    pcl::PointCloud<pcl::PointXYZ> down;
    grid.filter(down);
    return pcl::registration::estimateNormalsForIcp(down);
  }
  const Cloud::Ptr base = pcl::registration::estimateNormalsForIcp(kdereg_bench::turtle());
  const pcl::PointCloud<pcl::PointXYZ>& million = kdereg_bench::turtleMillion();
  Cloud::Ptr out(new Cloud);
  out->resize(million.size());
  for (std::size_t i = 0; i < million.size(); ++i) {  // turtleMillion: 6 points per cturtle point
    Point& p = (*out)[i];
    p = (*base)[i / 6];
    p.getVector3fMap() = million[i].getVector3fMap();
  }
  return out;
}

void BM_PointToPlaneIcpIteration(benchmark::State& state) {
  const Cloud::Ptr tgt = targetWithNormals(state.range(0));
  Cloud::Ptr src(new Cloud);
  const Eigen::Affine3f move = kdereg_bench::icpMove();
  pcl::transformPointCloudWithNormals(*tgt, *src, move);
  const Eigen::Matrix4f truth = move.inverse().matrix();
  pcl::search::KdTree<Point>::Ptr tree(new pcl::search::KdTree<Point>);
  tree->setInputCloud(tgt);

  auto lls = std::make_shared<Lls>();
  auto kde = std::make_shared<Kde>();
  Icp icp[2];
  icp[0].setTransformationEstimation(lls);
  icp[1].setTransformationEstimation(kde);
  for (Icp& i : icp) {
    kdereg_bench::configureIcp(i, tgt);
    i.setTransformationRotationEpsilon(2.0);  // the cosine of a rotation never reaches 2
    i.setSearchMethodTarget(tree, true);      // no rebuild of the tree at align()
    i.setInputSource(src);
  }
  auto calls = [&](int k) { return k == 0 ? lls->calls : kde->calls; };
  auto seconds = [&](int k) { return k == 0 ? lls->seconds : kde->seconds; };

  Cloud out;
  std::vector<double> iter_ms[2], est_ms[2], share[2], ratio;
  double err[2] = {0.0, 0.0};
  std::size_t pairs = 0;
  for (auto _ : state) {
    double run_s[2];
    for (int k = 0; k < 2; ++k) {
      lls->reset(), kde->reset();
      const auto t0 = std::chrono::steady_clock::now();
      icp[k].align(out);
      run_s[k] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      benchmark::DoNotOptimize(out.data());
      if (calls(k) != kdereg_bench::kIcpIterations ||
          icp[k].getConvergeCriteria()->getConvergenceState() !=
              pcl::registration::DefaultConvergenceCriteria<float>::CONVERGENCE_CRITERIA_ITERATIONS) {
        state.SkipWithError("ICP did not run the fixed number of iterations");
        return;
      }
      iter_ms[k].push_back(1e3 * run_s[k] / calls(k));
      est_ms[k].push_back(1e3 * seconds(k) / calls(k));
      share[k].push_back(seconds(k) / run_s[k]);
      err[k] = kdereg_bench::rotationErrorDeg(icp[k].getFinalTransformation(), truth);
      if (k == 1) pairs = kde->pairs;
    }
    ratio.push_back(run_s[1] / run_s[0]);
  }
  const char* names[2] = {"lls", "kde"};
  for (int k = 0; k < 2; ++k) {
    const std::string n = names[k];
    state.counters[n + "_iter_ms"] = median(iter_ms[k]);
    state.counters[n + "_est_ms"] = median(est_ms[k]);
    state.counters[n + "_est_share"] = median(share[k]);
    state.counters[n + "_err_deg"] = err[k];
  }
  state.counters["kde_x_lls"] = median(ratio);
  state.counters["iterations"] = kdereg_bench::kIcpIterations;
  state.counters["pairs"] = static_cast<double>(pairs);
  state.counters["points"] = static_cast<double>(tgt->size());
}
BENCHMARK(BM_PointToPlaneIcpIteration)->Arg(10000)->Unit(benchmark::kMillisecond)->UseRealTime()
    ->Iterations(21);
BENCHMARK(BM_PointToPlaneIcpIteration)->Arg(1000000)->Unit(benchmark::kMillisecond)->UseRealTime()
    ->Iterations(3);

}  // namespace

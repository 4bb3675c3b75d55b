// SPDX-License-Identifier: BSD-3-Clause
// speed_bench: the speed suite (docs/BENCHMARKS.md, written by bench/speed/run_speed.py).
//
// Pairs: n source points (pcl::PointXYZ, float) uniform in a 2 m cube, targets = T · source +
// N(0, 5 mm) per axis, 10% of the targets replaced by gross errors uniform in the targets' cube.
// Every estimator gets the same two clouds through estimateRigidTransformation(src, tgt, T).
//
// Counters: `peak_B_per_pair` is the peak of heap bytes allocated during one call above what was
// allocated before it, divided by n (malloc is wrapped in this binary, see below; threads
// included). `err_deg` is the rotation error of that call against the truth.
#include <chrono>
#include <benchmark/benchmark.h>
#include <malloc.h>
#include <sys/resource.h>
#include <pcl/common/transforms.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/icp_kde.h>
#include <pcl/registration/transformation_estimation_kde.h>
#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>
#include <pcl/registration/transformation_estimation_point_to_plane_lls.h>
#include <pcl/registration/transformation_estimation_svd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "kdereg/estimator.h"
#include "kdereg/fast_density.h"
#include "floor_estimator.h"
#include "icp_setup.h"

// ------------------------------------------------------------------ heap accounting
// glibc only: every allocation of the process goes through these wrappers, which keep the bytes
// in use (malloc_usable_size) and their running peak.
extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void __libc_free(void*);
void* __libc_memalign(size_t, size_t);
}

namespace {
std::atomic<long long> g_in_use{0};
std::atomic<long long> g_peak{0};
inline void noteAlloc(void* p) {
  if (!p) return;
  const long long now = g_in_use += static_cast<long long>(malloc_usable_size(p));
  long long peak = g_peak.load(std::memory_order_relaxed);
  while (now > peak && !g_peak.compare_exchange_weak(peak, now)) {
  }
}
inline void noteFree(void* p) {
  if (p) g_in_use -= static_cast<long long>(malloc_usable_size(p));
}
}  // namespace

extern "C" {
void* malloc(size_t n) {
  void* p = __libc_malloc(n);
  noteAlloc(p);
  return p;
}
void* calloc(size_t a, size_t b) {
  void* p = __libc_calloc(a, b);
  noteAlloc(p);
  return p;
}
void* realloc(void* old, size_t n) {
  noteFree(old);
  void* p = __libc_realloc(old, n);
  if (p) {
    noteAlloc(p);
  } else if (old && n) {
    noteAlloc(old);  // a failed realloc keeps the old block
  }
  return p;
}
void free(void* p) {
  noteFree(p);
  __libc_free(p);
}
void* memalign(size_t a, size_t n) {
  void* p = __libc_memalign(a, n);
  noteAlloc(p);
  return p;
}
void* aligned_alloc(size_t a, size_t n) { return memalign(a, n); }
int posix_memalign(void** out, size_t a, size_t n) {
  *out = memalign(a, n);
  return *out ? 0 : 12;
}
}

namespace {

using Point = pcl::PointXYZ;
using Cloud = pcl::PointCloud<Point>;
using SVD = pcl::registration::TransformationEstimationSVD<Point, Point, float>;
using KDE = pcl::registration::TransformationEstimationKDE<Point, Point, float>;
using kdereg_bench::rotationErrorDeg;

struct Data {
  Cloud source, target;
  Eigen::Matrix4f truth;
};

const Data& pairs(long n) {
  static std::map<long, std::unique_ptr<Data>> cache;
  auto& slot = cache[n];
  if (slot) return *slot;
  slot = std::make_unique<Data>();
  Data& d = *slot;
  std::mt19937 rng(static_cast<std::uint32_t>(n));
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::normal_distribution<float> g(0.0f, 0.005f);
  std::uniform_real_distribution<float> coin(0.0f, 1.0f);
  const Eigen::Affine3f t = Eigen::Translation3f(0.3f, -0.2f, 0.5f) *
                            Eigen::AngleAxisf(0.4f, Eigen::Vector3f(1, 2, 3).normalized());
  d.truth = t.matrix();
  d.source.resize(static_cast<std::size_t>(n));
  d.target.resize(static_cast<std::size_t>(n));
  for (long i = 0; i < n; ++i) {
    const Eigen::Vector3f s(u(rng), u(rng), u(rng));
    Eigen::Vector3f q = t * s + Eigen::Vector3f(g(rng), g(rng), g(rng));
    if (coin(rng) < 0.1f) q = t * Eigen::Vector3f(u(rng), u(rng), u(rng));
    d.source[static_cast<std::size_t>(i)].getVector3fMap() = s;
    d.target[static_cast<std::size_t>(i)].getVector3fMap() = q;
  }
  return d;
}

// Minor page faults of the process so far (every thread): a fault is the first touch of a fresh
// 4 KiB page (or 2 MiB with transparent huge pages); on the development VM each costs ≈ 14 µs.
long minorFaults() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_minflt;
}

template <typename Estimator>
void runEstimator(benchmark::State& state, const Estimator& est) {
  const long n = state.range(0);
  const Data& d = pairs(n);
  Eigen::Matrix4f t;
  // One call outside the timing for the memory peak and the error.
  const long long before = g_in_use.load();
  g_peak = before;
  est.estimateRigidTransformation(d.source, d.target, t);
  const long long peak = g_peak.load() - before;
  const long faults_before = minorFaults();
  for (auto _ : state) {
    est.estimateRigidTransformation(d.source, d.target, t);
    benchmark::DoNotOptimize(t.data());
  }
  state.counters["faults_per_call"] = static_cast<double>(minorFaults() - faults_before) /
                                      static_cast<double>(state.iterations());
  state.counters["peak_B_per_pair"] = static_cast<double>(peak) / static_cast<double>(n);
  state.counters["err_deg"] = rotationErrorDeg(t, d.truth);
  state.SetItemsProcessed(state.iterations() * n);
}

kdereg::Params rounds3(kdereg::DensityEvaluator ev) {
  kdereg::Params p;  // 3 density rounds with fast weights, no consensus start, no refit
  p.consensus.enabled = false;
  p.acceptance.enabled = false;
  p.density.evaluator = ev;
  return p;
}

void BM_PclSVD(benchmark::State& state) { runEstimator(state, SVD()); }
void BM_KdeLeastSquares(benchmark::State& state) {
  runEstimator(state, KDE(kdereg::Params::leastSquares()));
}
void BM_KdeRounds3(benchmark::State& state) {
  runEstimator(state, KDE(rounds3(kdereg::DensityEvaluator::Auto)));
}
void BM_KdeRounds3Exact(benchmark::State& state) {
  runEstimator(state, KDE(rounds3(kdereg::DensityEvaluator::Exact)));
}
void BM_KdeDefault(benchmark::State& state) { runEstimator(state, KDE(kdereg::Params())); }
// The plugin's default (TransformationEstimationKDE()): Params::icp().
void BM_KdeIcpPreset(benchmark::State& state) { runEstimator(state, KDE(kdereg::Params::icp())); }
// Reference, not an estimator: the least work of "3 rounds with fast weights" (floor_estimator.h).
struct Floor {
  void estimateRigidTransformation(const Cloud& s, const Cloud& t, Eigen::Matrix4f& out) const {
    out = floor_ref::estimate(s, t, 3);
  }
};
void BM_FloorRounds3(benchmark::State& state) { runEstimator(state, Floor()); }

void sizes(benchmark::internal::Benchmark* b, long max_n) {
  for (long n : {100L, 1000L, 10000L, 100000L, 1000000L}) {
    if (n <= max_n) b->Arg(n);
  }
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}

BENCHMARK(BM_PclSVD)->Apply([](auto* b) { sizes(b, 1000000); });
BENCHMARK(BM_KdeLeastSquares)->Apply([](auto* b) { sizes(b, 1000000); });
BENCHMARK(BM_KdeRounds3)->Apply([](auto* b) { sizes(b, 1000000); });
BENCHMARK(BM_KdeRounds3Exact)->Apply([](auto* b) { sizes(b, 10000); });
BENCHMARK(BM_KdeDefault)->Apply([](auto* b) { sizes(b, 1000000); });
BENCHMARK(BM_KdeIcpPreset)->Apply([](auto* b) { sizes(b, 1000000); });
BENCHMARK(BM_FloorRounds3)->Apply([](auto* b) { sizes(b, 1000000); });

// ------------------------------------------------------------------ interleaved estimators
// The table of docs/BENCHMARKS.md: in every iteration each estimator is called once on the same
// pairs, in turn, so the ratios compare calls made under the same machine conditions; the counters
// are each estimator's median time over the iterations (ms) and its ratio to PCL's SVD.
// Estimators: PCL's SVD, the floor (a reference, floor_estimator.h), the plugin with
// max_iterations = 0, the plugin's default (Params::icp()), and the plugin with Params{}.
void BM_Interleaved(benchmark::State& state) {
  const long n = state.range(0);
  const Data& d = pairs(n);
  const SVD svd;
  const KDE ls(kdereg::Params::leastSquares()), icp, defaults(kdereg::Params{});
  const Floor floor_ref;
  const char* names[] = {"svd", "floor", "ls", "icp", "params"};
  std::vector<double> ms[5];
  Eigen::Matrix4f t;
  double err[5] = {0, 0, 0, 0, 0};
  long long peak[5] = {0, 0, 0, 0, 0};
  // One call each outside the timing: memory peak and error.
  for (int k = 0; k < 5; ++k) {
    const long long before = g_in_use.load();
    g_peak = before;
    if (k == 0) svd.estimateRigidTransformation(d.source, d.target, t);
    if (k == 1) floor_ref.estimateRigidTransformation(d.source, d.target, t);
    if (k == 2) ls.estimateRigidTransformation(d.source, d.target, t);
    if (k == 3) icp.estimateRigidTransformation(d.source, d.target, t);
    if (k == 4) defaults.estimateRigidTransformation(d.source, d.target, t);
    peak[k] = g_peak.load() - before;
    err[k] = rotationErrorDeg(t, d.truth);
  }
  for (auto _ : state) {
    for (int k = 0; k < 5; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      if (k == 0) svd.estimateRigidTransformation(d.source, d.target, t);
      if (k == 1) floor_ref.estimateRigidTransformation(d.source, d.target, t);
      if (k == 2) ls.estimateRigidTransformation(d.source, d.target, t);
      if (k == 3) icp.estimateRigidTransformation(d.source, d.target, t);
      if (k == 4) defaults.estimateRigidTransformation(d.source, d.target, t);
      benchmark::DoNotOptimize(t.data());
      ms[k].push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  double med[5];
  for (int k = 0; k < 5; ++k) {
    std::vector<double> v = ms[k];
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    med[k] = v[v.size() / 2];
  }
  for (int k = 0; k < 5; ++k) {
    state.counters[std::string(names[k]) + "_ms"] = med[k];
    state.counters[std::string(names[k]) + "_x_svd"] = med[k] / med[0];
    state.counters[std::string(names[k]) + "_B_per_pair"] =
        static_cast<double>(peak[k]) / static_cast<double>(n);
    state.counters[std::string(names[k]) + "_err_deg"] = err[k];
  }
  state.counters["icp_x_floor"] = med[3] / med[1];
}
BENCHMARK(BM_Interleaved)
    ->Arg(150)->Arg(10000)->Arg(100000)->Arg(1000000)
    ->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(5.0);

// ------------------------------------------------------------------ point-to-plane, interleaved
// One point-to-plane estimate: PCL's TransformationEstimationPointToPlaneLLS against
// TransformationEstimationPointToPlaneKDE (Params::icp()), called in turn on the same n pairs per
// iteration (as BM_Interleaved); counters: medians (ms) and kde_x_lls. Pairs: targets uniform in a
// 2 m cube with random unit normals, sources the truth's preimage of a point up to 5 cm along the
// target's plane, N(0, 5 mm) along the normal, 10 % gross errors of 5-50 cm along it.
void BM_PointToPlaneInterleaved(benchmark::State& state) {
  using NormalCloud = pcl::PointCloud<pcl::PointNormal>;
  const long n = state.range(0);
  NormalCloud src(static_cast<std::uint32_t>(n), 1), tgt(static_cast<std::uint32_t>(n), 1);
  std::mt19937 rng(7);
  std::normal_distribution<float> g(0.f, 1.f);
  std::uniform_real_distribution<float> u(-1.f, 1.f), gross(0.05f, 0.5f), pick(0.f, 1.f);
  const Eigen::Affine3f truth(Eigen::AngleAxisf(0.03f, Eigen::Vector3f(1, 2, 3).normalized()));
  for (long i = 0; i < n; ++i) {
    auto& d = tgt[static_cast<std::size_t>(i)];
    d.getVector3fMap() = Eigen::Vector3f(u(rng), u(rng), u(rng));
    d.getNormalVector3fMap() = Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized();
    const Eigen::Vector3f along = d.getNormalVector3fMap().unitOrthogonal();
    const float off = 0.005f * g(rng) + (pick(rng) < 0.1f ? gross(rng) : 0.f);
    src[static_cast<std::size_t>(i)].getVector3fMap() =
        truth.inverse() * (d.getVector3fMap() + 0.05f * u(rng) * along +
                           off * d.getNormalVector3fMap());
  }
  const pcl::registration::TransformationEstimationPointToPlaneLLS<pcl::PointNormal,
                                                                   pcl::PointNormal> lls;
  const pcl::registration::TransformationEstimationPointToPlaneKDE<pcl::PointNormal,
                                                                   pcl::PointNormal> kde;
  std::vector<double> ms[2];
  Eigen::Matrix4f t;
  for (auto _ : state) {
    for (int k = 0; k < 2; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      if (k == 0) lls.estimateRigidTransformation(src, tgt, t);
      if (k == 1) kde.estimateRigidTransformation(src, tgt, t);
      benchmark::DoNotOptimize(t.data());
      ms[k].push_back(
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  double med[2];
  for (int k = 0; k < 2; ++k) {
    std::nth_element(ms[k].begin(), ms[k].begin() + static_cast<std::ptrdiff_t>(ms[k].size() / 2),
                     ms[k].end());
    med[k] = ms[k][ms[k].size() / 2];
  }
  state.counters["lls_ms"] = med[0];
  state.counters["kde_ms"] = med[1];
  state.counters["kde_x_lls"] = med[1] / med[0];
}
BENCHMARK(BM_PointToPlaneInterleaved)
    ->Arg(10000)->Arg(1000000)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(3.0);

// ------------------------------------------------------------------ hand-eye scale (core API)
void BM_HandEye150(benchmark::State& state) {
  const Data& d = pairs(150);
  kdereg::Points s(3, 150), q(3, 150);
  for (int i = 0; i < 150; ++i) {
    s.col(i) = d.source[static_cast<std::size_t>(i)].getVector3fMap().cast<double>();
    q.col(i) = d.target[static_cast<std::size_t>(i)].getVector3fMap().cast<double>();
  }
  kdereg::Params p;
  switch (state.range(0)) {
    case 0: break;                                   // defaults
    case 1: p = kdereg::Params::paper(); break;      // the paper's variant
    default: p = rounds3(kdereg::DensityEvaluator::Auto); break;
  }
  for (auto _ : state) {
    kdereg::Result r = kdereg::estimate(s, q, p);
    benchmark::DoNotOptimize(r.T_target_source.data());
  }
}
BENCHMARK(BM_HandEye150)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond);

// ------------------------------------------------------------------ density evaluators alone
kdereg::Points residualsOf(long n) {
  const Data& d = pairs(n);
  kdereg::Points e(3, n);
  for (long i = 0; i < n; ++i) {
    const auto k = static_cast<std::size_t>(i);
    e.col(i) = (d.truth.topLeftCorner<3, 3>() * d.source[k].getVector3fMap() +
                d.truth.topRightCorner<3, 1>() - d.target[k].getVector3fMap())
                   .cast<double>();
  }
  return e;
}
void BM_DensityExact(benchmark::State& state) {
  const kdereg::Points e = residualsOf(state.range(0));
  const Eigen::Vector3d h = kdereg::selectBandwidth(e, kdereg::DensityParams{});
  for (auto _ : state) benchmark::DoNotOptimize(kdereg::densityWeightsExact(e, h, true).data());
}
void BM_DensityBinned(benchmark::State& state) {
  const kdereg::Points e = residualsOf(state.range(0));
  const Eigen::Vector3d h = kdereg::selectBandwidth(e, kdereg::DensityParams{});
  kdereg::BinnedDensityStats stats;
  kdereg::densityWeightsBinned(e, h, true, kdereg::BinnedDensityOptions{}, &stats);
  for (auto _ : state) benchmark::DoNotOptimize(kdereg::densityWeightsBinned(e, h, true).data());
  state.counters["grid_nodes"] =
      static_cast<double>(stats.grid_nodes[0] * stats.grid_nodes[1] * stats.grid_nodes[2]);
  state.counters["exact_path"] = static_cast<double>(stats.exact);
}
void densitySizes(benchmark::internal::Benchmark* b, long max_n) {
  for (long n : {250L, 500L, 1000L, 2000L, 4000L, 8000L, 16000L, 100000L, 1000000L}) {
    if (n <= max_n) b->Arg(n);
  }
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}
BENCHMARK(BM_DensityExact)->Apply([](auto* b) { densitySizes(b, 16000); });
BENCHMARK(BM_DensityBinned)->Apply([](auto* b) { densitySizes(b, 1000000); });

// ------------------------------------------------------------------ ICP end to end on cturtle
// Target: PCL's cturtle.pcd (x y z of 167,198 points); source: the same cloud moved by 3° and
// 3 cm. Forced to exactly kdereg_bench::kIcpIterations iterations (icp_setup.h, no epsilon stop),
// same settings for both estimators; `iterations` counts the estimator calls.

using kdereg_bench::configureIcp;
using kdereg_bench::Counting;
using kdereg_bench::turtle;
using kdereg_bench::turtleMillion;
const Eigen::Affine3f kIcpMove = kdereg_bench::icpMove();

template <typename Estimator>
void runIcp(benchmark::State& state, std::shared_ptr<Counting<Estimator>> est) {
  const Cloud& target = turtle();
  Cloud::Ptr src(new Cloud), tgt(new Cloud(target));
  const Eigen::Affine3f move = kIcpMove;
  pcl::transformPointCloud(target, *src, move);
  pcl::IterativeClosestPoint<Point, Point> icp;
  icp.setTransformationEstimation(est);
  configureIcp(icp, tgt);
  Cloud out;
  for (auto _ : state) {
    est->calls = 0;
    icp.setInputSource(src);
    icp.align(out);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["iterations"] = est->calls;
  state.counters["pairs"] = static_cast<double>(src->size());
  const Eigen::Matrix4f truth = move.inverse().matrix();
  state.counters["err_deg"] = rotationErrorDeg(icp.getFinalTransformation(), truth);
}
void BM_IcpSVD(benchmark::State& state) { runIcp(state, std::make_shared<Counting<SVD>>()); }
void BM_IcpKde(benchmark::State& state) {
  runIcp(state, std::make_shared<Counting<KDE>>(rounds3(kdereg::DensityEvaluator::Auto)));
}
void BM_IcpKdeDefault(benchmark::State& state) {
  runIcp(state, std::make_shared<Counting<KDE>>(kdereg::Params()));
}
void BM_IcpKdePlugin(benchmark::State& state) {
  runIcp(state, std::make_shared<Counting<KDE>>(kdereg::Params::icp()));
}
// The same ICP with PCL's SVD and with a KDE preset, run back to back in every iteration: the
// counter `ratio` is KDE time / SVD time of adjacent runs, so slow drifts of this VM's speed
// (the same binary measured 6.1–7.1 s for SVD and 7.1–9.0 s for the plugin in one session) cancel
// out of it. Arg: 0 = 3 rounds, 1 = Params::icp() (the plugin's default), 2 = Params{}.
void BM_IcpPaired(benchmark::State& state) {
  const Cloud& target = turtle();
  Cloud::Ptr src(new Cloud), tgt(new Cloud(target));
  pcl::transformPointCloud(target, *src, kIcpMove);
  const kdereg::Params params = state.range(0) == 0   ? rounds3(kdereg::DensityEvaluator::Auto)
                                : state.range(0) == 1 ? kdereg::Params::icp()
                                                      : kdereg::Params();
  pcl::IterativeClosestPoint<Point, Point> icp[2];
  icp[0].setTransformationEstimation(std::make_shared<SVD>());
  icp[1].setTransformationEstimation(std::make_shared<KDE>(params));
  for (auto& i : icp) {
    configureIcp(i, tgt);
    i.setInputSource(src);
  }
  Cloud out;
  std::vector<double> ratios;
  for (auto _ : state) {
    double seconds[2];
    for (int k = 0; k < 2; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      icp[k].align(out);
      seconds[k] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      benchmark::DoNotOptimize(out.data());
    }
    ratios.push_back(seconds[1] / seconds[0]);
  }
  std::nth_element(ratios.begin(), ratios.begin() + static_cast<std::ptrdiff_t>(ratios.size() / 2),
                   ratios.end());
  state.counters["ratio"] = ratios[ratios.size() / 2];  // median of the paired runs
}
BENCHMARK(BM_IcpPaired)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(5);

// ICP on the cloud of 1,003,188 points made from cturtle (turtleMillion, icp_setup.h). Same move
// and settings as on cturtle; SVD and the plugin's default alternate, and `ratio` is the KDE run's
// time over the SVD run's; `svd_iterations` / `kde_iterations` count the estimator calls.
void BM_IcpPairedMillion(benchmark::State& state) {
  const Cloud& target = turtleMillion();
  Cloud::Ptr src(new Cloud), tgt(new Cloud(target));
  pcl::transformPointCloud(target, *src, kIcpMove);
  auto svd = std::make_shared<Counting<SVD>>();
  auto kde = std::make_shared<Counting<KDE>>(kdereg::Params::icp());
  pcl::IterativeClosestPoint<Point, Point> icp[2];
  icp[0].setTransformationEstimation(svd);
  icp[1].setTransformationEstimation(kde);
  for (auto& i : icp) {
    configureIcp(i, tgt);
    i.setInputSource(src);
  }
  Cloud out;
  std::vector<double> ratio;
  for (auto _ : state) {
    double seconds[2];
    for (int k = 0; k < 2; ++k) {
      (k == 0 ? svd->calls : kde->calls) = 0;
      const auto t0 = std::chrono::steady_clock::now();
      icp[k].align(out);
      seconds[k] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      benchmark::DoNotOptimize(out.data());
    }
    ratio.push_back(seconds[1] / seconds[0]);
  }
  std::nth_element(ratio.begin(), ratio.begin() + static_cast<std::ptrdiff_t>(ratio.size() / 2),
                   ratio.end());
  state.counters["ratio"] = ratio[ratio.size() / 2];
  state.counters["svd_iterations"] = svd->calls;
  state.counters["kde_iterations"] = kde->calls;
  state.counters["pairs"] = static_cast<double>(src->size());
}
BENCHMARK(BM_IcpPairedMillion)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

// pcl::IterativeClosestPointKDE (robust phase, least-squares refinement, score) against
// pcl::IterativeClosestPoint with PCL's SVD, alternating as above: `ratio` is its time over the SVD
// run's, `iterations` both phases together, `robust` / `refinement` each phase's.
// On cturtle; one pair per run, as each ICP runs to convergence (about half a minute on 2 cores).
void BM_IcpPairedTwoPhase(benchmark::State& state) {
  const Cloud& target = turtle();
  Cloud::Ptr src(new Cloud), tgt(new Cloud(target));
  pcl::transformPointCloud(target, *src, kIcpMove);
  auto svd = std::make_shared<Counting<SVD>>();
  pcl::IterativeClosestPoint<Point, Point> plain;
  plain.setTransformationEstimation(svd);
  pcl::IterativeClosestPointKDE<Point, Point> two_phase;
  // Both run to convergence (transformation epsilon 1e-8, at most 50 iterations), not a fixed
  // count, so the refinement gets the iterations the robust phase leaves.
  for (pcl::IterativeClosestPoint<Point, Point>* icp : {&plain, static_cast<pcl::IterativeClosestPoint<Point, Point>*>(&two_phase)}) {
    configureIcp(*icp, tgt);
    icp->setMaximumIterations(50);
    icp->setTransformationEpsilon(1e-8);
  }
  plain.setInputSource(src);
  two_phase.setInputSource(src);
  Cloud out;
  std::vector<double> ratio;
  for (auto _ : state) {
    svd->calls = 0;
    auto t0 = std::chrono::steady_clock::now();
    plain.align(out);
    const double svd_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(out.data());
    t0 = std::chrono::steady_clock::now();
    two_phase.align(out);
    ratio.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() /
                    svd_seconds);
    benchmark::DoNotOptimize(out.data());
  }
  std::nth_element(ratio.begin(), ratio.begin() + static_cast<std::ptrdiff_t>(ratio.size() / 2),
                   ratio.end());
  state.counters["ratio"] = ratio[ratio.size() / 2];
  state.counters["svd_iterations"] = svd->calls;
  state.counters["iterations"] = two_phase.getFinalNumIterations();
  state.counters["robust"] = two_phase.getRobustIterations();
  state.counters["refinement"] = two_phase.getRefinementIterations();
  state.counters["refined_kept"] = two_phase.getChosenPhase() ==
                                   pcl::IterativeClosestPointKDE<Point, Point>::Phase::Refined;
  state.counters["err_deg"] = rotationErrorDeg(two_phase.getFinalTransformation(),
                                               kIcpMove.inverse().matrix());
  state.counters["svd_err_deg"] = rotationErrorDeg(plain.getFinalTransformation(),
                                                   kIcpMove.inverse().matrix());
  state.counters["robust_score"] = two_phase.getRobustScore();
  state.counters["refined_score"] = two_phase.getRefinedScore();
}
BENCHMARK(BM_IcpPairedTwoPhase)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

BENCHMARK(BM_IcpSVD)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_IcpKdePlugin)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_IcpKde)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
BENCHMARK(BM_IcpKdeDefault)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();

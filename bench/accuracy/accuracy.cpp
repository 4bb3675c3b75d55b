// SPDX-License-Identifier: BSD-3-Clause
// The accuracy study of docs/ACCURACY.md: the seed paper's simulated eye-to-hand experiment
// (Table 2, Fig. 3) and a sweep over outlier fraction × outlier kind × n, with isotropic and with
// depth-camera inlier noise, against the robust estimators users would pick instead. Every random draw comes from std::mt19937 seeded by the cell
// and seed number, so a run is reproducible; the thread count only changes the wall time.
//
//   accuracy [--out DIR] [--seeds N] [--seeds-1000 N] [--paper-seeds N] [--threads T] [--quick]
//
// Writes DIR/sweep.csv, DIR/paper_table2.csv, DIR/paper_fig3.csv, DIR/timing.csv and
// DIR/tables.md (every table of the sweep plus the target checks); plot with
// bench/accuracy/plot_accuracy.py.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <map>
#include <mutex>
#include <random>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "kdereg/errors.h"
#include "kdereg/estimator.h"
#include "kdereg/robust_start.h"
#include "methods.h"
#include "real_data.h"

namespace {

using kdereg::Points;
using Iso = Eigen::Isometry3d;
constexpr double kPi = 3.14159265358979323846;
constexpr double kChi3Q99Root = 3.3682;  // sqrt of the 99% quantile of χ²₃: GNC's noise bound / σ
// Depth-camera noise of the sweep: σ along the camera's viewing axis 3× the lateral σ, with the
// isotropic cells' total variance 3σ²: lateral σ·sqrt(3/11), depth 3σ·sqrt(3/11).
const double kDepthLateral = std::sqrt(3.0 / 11.0);
constexpr double kDepthRatio = 3.0;
// The 99% quantile of the depth noise's residual norm / σ (the generalised χ² of variances
// 3/11 · (1, 1, 9); 10⁸ simulated draws, ±0.001): GNC's noise bound there.
constexpr double kDepthQ99Root = 4.107;

// ---------------------------------------------------------------- data
struct Trial {
  Points source, target;          // calibration pairs (target may hold outliers)
  Points test_source, test_target;  // held-out pairs
  Iso truth = Iso::Identity();
  double noise_bound = 0.0;       // GNC's privileged c̄
  double ransac_threshold = 0.0;  // from the data scale
  Eigen::VectorXd inlier;         // 1 for the pairs that are not replaced outliers (the oracle's)
};

double spreadOf(const Points& d) {
  return std::sqrt((d.colwise() - d.rowwise().mean()).squaredNorm() / static_cast<double>(d.cols()));
}

Iso randomRotation(std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  Iso t = Iso::Identity();
  t.linear() = q.normalized().toRotationMatrix();
  return t;
}

Eigen::Vector3d randomDirection(std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  return Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
}

// The noise and outliers of a cell. The *Depth kinds are Gaussian, Gross and Uniform with the
// depth camera's inlier noise; appended so that the other kinds' seeds are unchanged.
enum class Kind { Gaussian, Gross, Uniform, Clustered, StudentT3, Depth, GrossDepth, UniformDepth };
const char* name(Kind k) {
  switch (k) {
    case Kind::Gaussian: return "gaussian";
    case Kind::Gross: return "gross";
    case Kind::Uniform: return "uniform";
    case Kind::Clustered: return "clustered";
    case Kind::StudentT3: return "student_t3";
    case Kind::Depth: return "depth";
    case Kind::GrossDepth: return "gross_depth";
    case Kind::UniformDepth: return "uniform_depth";
  }
  return "?";
}
bool depthNoise(Kind k) { return k == Kind::Depth || k == Kind::GrossDepth || k == Kind::UniformDepth; }
// The outliers of a kind: Gaussian for none.
Kind outliersOf(Kind k) {
  switch (k) {
    case Kind::Depth: return Kind::Gaussian;
    case Kind::GrossDepth: return Kind::Gross;
    case Kind::UniformDepth: return Kind::Uniform;
    default: return k;
  }
}

struct Cell {
  int n = 0;
  Kind kind = Kind::Gaussian;
  double fraction = 0.0;
};

// Sweep data: source points uniform in a cube of half-size 100 (mm), a random rigid transform
// (rotation uniform on SO(3), translation up to 500), target noise σ = 1 per axis; 40 noise-free
// test pairs from the same cube. Outliers replace a random `fraction` of the targets.
// Depth-camera noise (the *Depth kinds): the source frame is the camera's, its z axis the viewing
// axis; the noise is drawn along the camera axes (σ_z = 3 σ_x = 3 σ_y, total variance 3σ²) and
// rotated into the target frame by the true rotation, which gives the residuals d − T s the same
// law as that noise on the source points.
Trial makeSweepTrial(const Cell& cell, std::uint32_t seed) {
  constexpr double kSigma = 1.0, kHalf = 100.0;
  std::seed_seq seq{static_cast<std::uint32_t>(cell.n), static_cast<std::uint32_t>(cell.kind),
                    static_cast<std::uint32_t>(std::lround(cell.fraction * 1000)), seed};
  std::mt19937 rng(seq);
  std::uniform_real_distribution<double> cube(-kHalf, kHalf), shift(-500.0, 500.0),
      mag(10.0 * kSigma, 50.0 * kSigma);
  std::normal_distribution<double> g(0.0, kSigma);
  std::student_t_distribution<double> t3(3.0);
  Trial tr;
  tr.truth = randomRotation(rng);
  tr.truth.translation() = Eigen::Vector3d(shift(rng), shift(rng), shift(rng));
  const int n = cell.n;
  tr.source.resize(3, n);
  for (int i = 0; i < n; ++i) tr.source.col(i) = Eigen::Vector3d(cube(rng), cube(rng), cube(rng));
  const Points clean = tr.truth * tr.source;
  tr.target = clean;
  const Eigen::Vector3d depth_sigma(kDepthLateral, kDepthLateral, kDepthRatio * kDepthLateral);
  for (int i = 0; i < n; ++i) {
    if (depthNoise(cell.kind)) {
      Eigen::Vector3d e_camera;
      for (int k = 0; k < 3; ++k) e_camera(k) = depth_sigma(k) * g(rng);
      tr.target.col(i) += tr.truth.linear() * e_camera;
      continue;
    }
    for (int k = 0; k < 3; ++k) tr.target(k, i) += cell.kind == Kind::StudentT3 ? kSigma * t3(rng) : g(rng);
  }
  std::vector<int> idx(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) idx[static_cast<std::size_t>(i)] = i;
  std::shuffle(idx.begin(), idx.end(), rng);
  const int m = static_cast<int>(std::lround(cell.fraction * n));
  const Eigen::Vector3d lo = clean.rowwise().minCoeff(), hi = clean.rowwise().maxCoeff();
  const Eigen::Vector3d cluster_offset = mag(rng) * randomDirection(rng);
  const Kind outliers = outliersOf(cell.kind);
  tr.inlier = Eigen::VectorXd::Ones(n);
  for (int j = 0; j < m; ++j) {
    const int i = idx[static_cast<std::size_t>(j)];
    if (outliers != Kind::StudentT3 && outliers != Kind::Gaussian) tr.inlier(i) = 0.0;
    switch (outliers) {
      case Kind::Gross: tr.target.col(i) += mag(rng) * randomDirection(rng); break;
      case Kind::Clustered: tr.target.col(i) += cluster_offset; break;
      case Kind::Uniform:
        for (int k = 0; k < 3; ++k) {
          tr.target(k, i) = std::uniform_real_distribution<double>(lo(k), hi(k))(rng);
        }
        break;
      default: break;
    }
  }
  tr.test_source.resize(3, 40);
  for (int i = 0; i < 40; ++i) tr.test_source.col(i) = Eigen::Vector3d(cube(rng), cube(rng), cube(rng));
  tr.test_target = tr.truth * tr.test_source;
  tr.noise_bound = (depthNoise(cell.kind) ? kDepthQ99Root : kChi3Q99Root) * kSigma;
  tr.ransac_threshold = 0.03 * spreadOf(tr.target);
  return tr;
}

// The seed paper's protocol, simulated: a fixed camera 1.4 m above the robot's workspace
// (T_base_camera known), the marker moved to 150 positions uniform in x ∈ [300, 700],
// y ∈ [−200, 200], z ∈ [100, 400] mm. Camera measurements have lateral σ 0.5 mm and depth σ 1.5 mm
// (camera axes), the robot's positions σ 0.2 mm. 110 pairs calibrate; 10% of them (11) are
// marker mis-detections with camera offsets of 10–50 σ_depth = 15–75 mm in random directions. The other 40 pairs
// form 4 test sets of 10 without gross errors. Source = camera, target = base.
Trial makePaperTrial(std::uint32_t seed) {
  constexpr double kLateral = 0.5, kDepth = 1.5, kRobot = 0.2;
  std::seed_seq seq{20170u, seed};
  std::mt19937 rng(seq);
  Iso t_base_camera = Iso::Identity();
  t_base_camera.linear() = (Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitX()) *
                            Eigen::AngleAxisd(0.15, Eigen::Vector3d::UnitY()) *
                            Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()))
                               .toRotationMatrix();
  t_base_camera.translation() = Eigen::Vector3d(520.0, -30.0, 1400.0);
  const Iso t_camera_base = t_base_camera.inverse();
  std::uniform_real_distribution<double> ux(300, 700), uy(-200, 200), uz(100, 400), mag(15, 75);
  std::normal_distribution<double> lat(0, kLateral), dep(0, kDepth), rob(0, kRobot);
  Points cam(3, 150), base(3, 150);
  for (int i = 0; i < 150; ++i) {
    const Eigen::Vector3d b(ux(rng), uy(rng), uz(rng));
    cam.col(i) = t_camera_base * b + Eigen::Vector3d(lat(rng), lat(rng), dep(rng));
    base.col(i) = b + Eigen::Vector3d(rob(rng), rob(rng), rob(rng));
  }
  for (int i = 0; i < 11; ++i) cam.col(i) += mag(rng) * randomDirection(rng);  // pairs are i.i.d.
  Trial tr;
  tr.truth = t_base_camera;
  tr.source = cam.leftCols(110);
  tr.target = base.leftCols(110);
  tr.inlier = Eigen::VectorXd::Ones(110);
  tr.inlier.head(11).setZero();
  tr.test_source = cam.rightCols(40);
  tr.test_target = base.rightCols(40);
  // Max inlier residual ≈ 3.37 × the largest per-axis σ (depth + robot noise).
  tr.noise_bound = kChi3Q99Root * std::sqrt(kDepth * kDepth + kRobot * kRobot);
  tr.ransac_threshold = 0.03 * spreadOf(tr.target);
  return tr;
}

// ---------------------------------------------------------------- methods
kdereg::Params oldDefault() {  // density rounds alone: LOO, isotropic, 3 rounds, LSE start
  kdereg::Params p;
  p.consensus.enabled = false;
  p.acceptance.enabled = false;
  return p;
}

struct Method {
  std::string name;
  bool ours = false;  // a kdereg variant (not a competitor in the target checks)
  std::function<Iso(const Trial&)> run;
  bool oracle = false;  // given which pairs are outliers: a bound, not a competitor
};

Iso runParams(const Trial& t, const kdereg::Params& p) {
  return kdereg::estimate(t.source, t.target, p).T_target_source;
}

Iso consensusRefit(const Points& s, const Points& d) {
  const double floor = 1e-9 * spreadOf(d);
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(s.cols());
  const kdereg::ConsensusResult c = kdereg::consensusStart(s, d, ones, kdereg::ConsensusParams{}, floor);
  Eigen::VectorXd w(s.cols());
  for (Eigen::Index i = 0; i < s.cols(); ++i) w(i) = c.accepted_pairs[static_cast<std::size_t>(i)] ? 1.0 : 0.0;
  if (c.accepted < 3) w = ones;
  return kdereg::refitAccepted(s, d, c.T_target_source, w, ones, kdereg::AcceptanceParams{}, floor)
      .T_target_source;
}

std::vector<Method> methods() {
  using namespace kdereg;
  std::vector<Method> m;
  m.push_back({"lse", false, [](const Trial& t) { return runParams(t, Params::leastSquares()); }});
  // Least squares on the true inliers only: what any estimator could reach at best.
  m.push_back({"oracle", false,
               [](const Trial& t) { return kdereg::fitRigid(t.source, t.target, t.inlier); }, true});
  m.push_back({"horn", false, [](const Trial& t) { return bench::hornQuaternion(t.source, t.target); }});
  m.push_back({"pcl_ransac", false, [](const Trial& t) {
                 return bench::pclRansac(t.source, t.target, t.ransac_threshold);
               }});
  m.push_back({"huber", false, [](const Trial& t) {
                 return bench::irls(t.source, t.target, bench::MKernel::Huber);
               }});
  m.push_back({"tukey", false, [](const Trial& t) {
                 return bench::irls(t.source, t.target, bench::MKernel::Tukey);
               }});
  m.push_back({"gnc_tls*", false, [](const Trial& t) {
                 return bench::gncTls(t.source, t.target, t.noise_bound);
               }});
  m.push_back({"welsch_pcl", false, [](const Trial& t) { return bench::welschPcl(t.source, t.target); }});
  m.push_back({"kde_paper", false, [](const Trial& t) { return runParams(t, Params::paper()); }});
  m.push_back({"kde_loo", true, [](const Trial& t) { return runParams(t, oldDefault()); }});
  m.push_back({"kde_loo_axis", true, [](const Trial& t) {
                 Params p = oldDefault();
                 p.density.rule = BandwidthRule::RobustScottPerAxis;
                 return runParams(t, p);
               }});
  m.push_back({"kde_paper_axis", true, [](const Trial& t) {
                 Params p = Params::paper();
                 p.density.rule = BandwidthRule::RobustScottPerAxis;
                 return runParams(t, p);
               }});
  m.push_back({"kde_loo_refit", true, [](const Trial& t) {
                 Params p;
                 p.consensus.enabled = false;
                 return runParams(t, p);
               }});
  m.push_back({"consensus_refit", true, [](const Trial& t) { return consensusRefit(t.source, t.target); }});
  m.push_back({"consensus_kde", true, [](const Trial& t) {
                 Params p;
                 p.acceptance.enabled = false;
                 return runParams(t, p);
               }});
  m.push_back({"default_4.03", true, [](const Trial& t) {  // radius 4.03 (χ²₃ 99.9 %), no small-sample correction
                 Params p;
                 p.acceptance.threshold = kChi3Quantile999Root;
                 p.acceptance.shrinkage_pairs = 0.0;
                 return runParams(t, p);
               }});
  m.push_back({"default_ls", true, [](const Trial& t) {  // the default without the adaptive loss
                 Params p;
                 p.acceptance.adaptive_loss = false;
                 return runParams(t, p);
               }});
  m.push_back({"high_breakdown", true, [](const Trial& t) { return runParams(t, Params::highBreakdown()); }});
  m.push_back({"icp_preset", true, [](const Trial& t) { return runParams(t, Params::icp()); }});
  m.push_back({"default", true, [](const Trial& t) { return runParams(t, Params{}); }});
  return m;
}

struct Errors {
  double rot_deg = 0, trans = 0, test = 0;
};
Errors errorsOf(const Iso& est, const Trial& t) {
  Errors e;
  e.rot_deg = kdereg::rotationAngle(est, t.truth) * 180.0 / kPi;
  e.trans = (est.translation() - t.truth.translation()).norm();
  const Points pred = est * t.test_source;
  e.test = (pred - t.test_target).colwise().norm().mean();
  return e;
}

// ---------------------------------------------------------------- statistics
double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}
double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? std::nan("") : s / static_cast<double>(v.size());
}

// Runs fn(task) for task in [0, count) on `threads` threads.
void parallelFor(int count, int threads, const std::function<void(int)>& fn) {
  std::atomic<int> next{0};
  std::vector<std::thread> pool;
  for (int w = 0; w < threads; ++w) {
    pool.emplace_back([&] {
      for (int i = next++; i < count; i = next++) fn(i);
    });
  }
  for (auto& th : pool) th.join();
}

struct Options {
  std::string out = "docs/accuracy";
  int seeds = 50, seeds_1000 = 50, paper_seeds = 200, threads = 2;
  bool quick = false;
  std::string real_data = KDEREG_ACCURACY_DATA_DIR "/handeye/jin2023_eye_to_base_rvc_single";
  int real_repeats = 20;
};

std::string fmt(double v, int prec = 3) {
  std::ostringstream o;
  if (std::isnan(v)) return "—";
  const double a = std::abs(v);
  if (a != 0.0 && (a < 1e-3 || a >= 1e4)) o << std::scientific << std::setprecision(2) << v;
  else o << std::setprecision(prec) << v;
  return o.str();
}

// Summary of one cell: per method and metric, the values over seeds.
struct CellResult {
  Cell cell;
  int seeds = 0;
  std::vector<std::vector<Errors>> per_method;  // [method][seed]
};

std::vector<double> metricOf(const std::vector<Errors>& e, int metric) {
  std::vector<double> v;
  for (const auto& x : e) v.push_back(metric == 0 ? x.rot_deg : metric == 1 ? x.trans : x.test);
  return v;
}
const char* metricName(int m) { return m == 0 ? "rotation_deg" : m == 1 ? "translation_mm" : "test_mm"; }

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* what) -> std::string {
      if (i + 1 >= argc) {
        std::cerr << "accuracy: " << what << " needs a value\n";
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--out") opt.out = value("--out");
    else if (a == "--seeds") opt.seeds = std::stoi(value("--seeds"));
    else if (a == "--seeds-1000") opt.seeds_1000 = std::stoi(value("--seeds-1000"));
    else if (a == "--paper-seeds") opt.paper_seeds = std::stoi(value("--paper-seeds"));
    else if (a == "--threads") opt.threads = std::stoi(value("--threads"));
    else if (a == "--quick") opt.quick = true;
    else if (a == "--real-data") opt.real_data = value("--real-data");
    else if (a == "--real-repeats") opt.real_repeats = std::stoi(value("--real-repeats"));
    else if (a == "--help" || a == "-h") {
      std::cout << "accuracy [--out DIR (docs/accuracy)] [--seeds N (50)] [--seeds-1000 N (50)]\n"
                   "         [--paper-seeds N (200)] [--threads T (2)] [--quick (5 seeds, n<=150)]\n"
                   "         [--real-data DIR (data/handeye/jin2023_eye_to_base_rvc_single)]\n"
                   "         [--real-repeats N (20; 0 skips the real dataset)]\n";
      return 0;
    } else {
      std::cerr << "accuracy: unknown option " << a << " (see --help)\n";
      return 2;
    }
  }
  if (opt.quick) opt.seeds = 5, opt.seeds_1000 = 0, opt.paper_seeds = 20, opt.real_repeats = 2;
  // The output directory is created (or refused) before minutes of work, not after.
  std::error_code ec;
  std::filesystem::create_directories(opt.out, ec);
  if (ec || !std::ofstream(opt.out + "/.write_test")) {
    std::cerr << "accuracy: cannot write to " << opt.out << (ec ? ": " + ec.message() : "") << "\n";
    return 1;
  }
  std::filesystem::remove(opt.out + "/.write_test");
  const auto t_start = std::chrono::steady_clock::now();
  const std::vector<Method> ms = methods();
  const std::size_t nm = ms.size();

  // ------------------------------------------------ oracle: kdereg LSE = PCL's SVD
  {
    const Trial t = makeSweepTrial({150, Kind::Gross, 0.2}, 1);
    const Points s = t.source.cast<float>().cast<double>(), d = t.target.cast<float>().cast<double>();
    const Iso a = kdereg::estimate(s, d, kdereg::Params::leastSquares()).T_target_source;
    const Iso b = kdereg::bench::pclSvd(s, d);
    std::cerr << "oracle: kdereg max_iterations=0 vs pcl::TransformationEstimationSVD: rotation "
              << kdereg::rotationAngle(a, b) << " rad, translation "
              << (a.translation() - b.translation()).norm() << "\n";
  }

  std::map<std::string, double> time_ms;  // method → total ms
  std::map<std::string, long> calls;
  std::mutex time_mutex;
  auto runAll = [&](const Trial& t, std::vector<Errors>& out, int n) {
    out.resize(nm);
    std::vector<double> dt(nm);
    for (std::size_t k = 0; k < nm; ++k) {
      const auto t0 = std::chrono::steady_clock::now();
      Iso est = Iso::Identity();
      try {
        est = ms[k].run(t);
      } catch (const std::exception& ex) {
        std::cerr << "  " << ms[k].name << " failed: " << ex.what() << "\n";
        est.linear() = -est.linear();  // worst-case marker: 180° error
        est.linear().col(2) *= -1.0;
      }
      dt[k] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      out[k] = errorsOf(est, t);
    }
    std::lock_guard<std::mutex> lock(time_mutex);
    for (std::size_t k = 0; k < nm; ++k) {
      time_ms[ms[k].name + "@" + std::to_string(n)] += dt[k];
      calls[ms[k].name + "@" + std::to_string(n)] += 1;
    }
  };

  // ------------------------------------------------ paper replica
  std::vector<std::vector<Errors>> paper(static_cast<std::size_t>(opt.paper_seeds));
  constexpr int kMaxIt = 10;
  // fig3[variant][iterations][seed] = mean test error
  const char* fig_variants[] = {"lse", "kde_paper", "kde_loo", "default"};
  std::vector<std::vector<std::vector<double>>> fig3(
      4, std::vector<std::vector<double>>(kMaxIt + 1, std::vector<double>(static_cast<std::size_t>(opt.paper_seeds))));
  parallelFor(opt.paper_seeds, opt.threads, [&](int seed) {
    const Trial t = makePaperTrial(static_cast<std::uint32_t>(seed));
    runAll(t, paper[static_cast<std::size_t>(seed)], 110);
    for (int it = 0; it <= kMaxIt; ++it) {
      kdereg::Params pp = kdereg::Params::paper(), pl = oldDefault(), pd;
      pp.max_iterations = pl.max_iterations = pd.max_iterations = it;
      pl.early_stop = pd.early_stop = false;
      const Iso lse = runParams(t, kdereg::Params::leastSquares());
      const Iso d = it == 0 ? consensusRefit(t.source, t.target) : runParams(t, pd);
      const Iso e[4] = {lse, runParams(t, pp), runParams(t, pl), d};
      for (int v = 0; v < 4; ++v) {
        fig3[static_cast<std::size_t>(v)][static_cast<std::size_t>(it)][static_cast<std::size_t>(seed)] =
            errorsOf(e[v], t).test;
      }
    }
  });

  // ------------------------------------------------ sweep
  std::vector<Cell> cells;
  const int ns[] = {20, 50, 150, 1000};
  const double fractions[] = {0.1, 0.2, 0.3, 0.5, 0.7, 0.8, 0.9};
  for (int n : ns) {
    if (opt.quick && n > 150) continue;
    cells.push_back({n, Kind::Gaussian, 0.0});
    for (Kind k : {Kind::Gross, Kind::Uniform, Kind::Clustered}) {
      for (double f : fractions) cells.push_back({n, k, f});
    }
    cells.push_back({n, Kind::StudentT3, 0.0});
    cells.push_back({n, Kind::Depth, 0.0});
    for (Kind k : {Kind::GrossDepth, Kind::UniformDepth}) {
      for (double f : fractions) cells.push_back({n, k, f});
    }
  }
  std::vector<CellResult> results(cells.size());
  std::vector<std::pair<int, int>> tasks;  // (cell, seed)
  for (std::size_t c = 0; c < cells.size(); ++c) {
    const int seeds = cells[c].n >= 1000 ? opt.seeds_1000 : opt.seeds;
    results[c].cell = cells[c];
    results[c].seeds = seeds;
    results[c].per_method.assign(nm, std::vector<Errors>(static_cast<std::size_t>(seeds)));
    for (int s = 0; s < seeds; ++s) tasks.emplace_back(static_cast<int>(c), s);
  }
  // Large cells first so the threads finish together.
  std::stable_sort(tasks.begin(), tasks.end(), [&](const auto& a, const auto& b) {
    return cells[static_cast<std::size_t>(a.first)].n > cells[static_cast<std::size_t>(b.first)].n;
  });
  std::atomic<int> done{0};
  parallelFor(static_cast<int>(tasks.size()), opt.threads, [&](int i) {
    const auto [c, s] = tasks[static_cast<std::size_t>(i)];
    const Trial t = makeSweepTrial(cells[static_cast<std::size_t>(c)], static_cast<std::uint32_t>(s));
    std::vector<Errors> e;
    runAll(t, e, cells[static_cast<std::size_t>(c)].n);
    for (std::size_t k = 0; k < nm; ++k) {
      results[static_cast<std::size_t>(c)].per_method[k][static_cast<std::size_t>(s)] = e[k];
    }
    const int d = ++done;
    if (d % 500 == 0) std::cerr << "  sweep " << d << " / " << tasks.size() << "\n";
  });
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();

  // ------------------------------------------------ outputs
  const std::string dir = opt.out;
  std::ofstream sweep_csv(dir + "/sweep.csv");
  if (!sweep_csv) {
    std::cerr << "accuracy: cannot write " << dir << "/sweep.csv (does the directory exist?)\n";
    return 1;
  }
  sweep_csv << "n,kind,fraction,seeds,method,metric,median,p90,mean\n";
  for (const auto& r : results) {
    for (std::size_t k = 0; k < nm; ++k) {
      for (int m = 0; m < 3; ++m) {
        const auto v = metricOf(r.per_method[k], m);
        sweep_csv << r.cell.n << "," << name(r.cell.kind) << "," << r.cell.fraction << "," << r.seeds
                  << "," << ms[k].name << "," << metricName(m) << "," << quantile(v, 0.5) << ","
                  << quantile(v, 0.9) << "," << mean(v) << "\n";
      }
    }
  }
  std::ofstream t2(dir + "/paper_table2.csv");
  t2 << "method,mean_test_error_mm,median_test_error_mm,ratio_to_lse,rotation_deg_median,translation_mm_median\n";
  std::vector<double> paper_mean(nm);
  for (std::size_t k = 0; k < nm; ++k) {
    std::vector<Errors> e;
    for (const auto& seed : paper) e.push_back(seed[k]);
    paper_mean[k] = mean(metricOf(e, 2));
  }
  for (std::size_t k = 0; k < nm; ++k) {
    std::vector<Errors> e;
    for (const auto& seed : paper) e.push_back(seed[k]);
    t2 << ms[k].name << "," << paper_mean[k] << "," << quantile(metricOf(e, 2), 0.5) << ","
       << paper_mean[k] / paper_mean[0] << "," << quantile(metricOf(e, 0), 0.5) << ","
       << quantile(metricOf(e, 1), 0.5) << "\n";
  }
  std::ofstream f3(dir + "/paper_fig3.csv");
  f3 << "iterations";
  for (const char* v : fig_variants) f3 << "," << v;
  f3 << "\n";
  for (int it = 0; it <= kMaxIt; ++it) {
    f3 << it;
    for (int v = 0; v < 4; ++v) f3 << "," << mean(fig3[static_cast<std::size_t>(v)][static_cast<std::size_t>(it)]);
    f3 << "\n";
  }
  std::ofstream tm(dir + "/timing.csv");
  tm << "method,n,calls,mean_ms\n";
  for (const auto& [key, total] : time_ms) {
    const auto at = key.rfind('@');
    tm << key.substr(0, at) << "," << key.substr(at + 1) << "," << calls[key] << ","
       << total / static_cast<double>(calls[key]) << "\n";
  }

  // tables.md: per n and metric, median and p90 tables; then the target checks.
  std::ofstream md(dir + "/tables.md");
  md << "# Accuracy sweep: all tables\n\nGenerated by `bench/accuracy` (see docs/ACCURACY.md for the"
        " protocol). Seeds per cell: "
     << opt.seeds << " (n = 1000: " << opt.seeds_1000 << "); paper replica: " << opt.paper_seeds
     << " seeds. Wall time " << fmt(wall_s, 4) << " s on " << opt.threads
     << " threads. `gnc_tls*` is given the true noise bound.\n\n";
  md << "## Paper replica (Table 2 shape)\n\n| method | mean test error (mm) | × LSE |\n|---|---|---|\n";
  for (std::size_t k = 0; k < nm; ++k) {
    md << "| " << ms[k].name << " | " << fmt(paper_mean[k]) << " | " << fmt(paper_mean[k] / paper_mean[0]) << " |\n";
  }
  for (int n : ns) {
    for (int m = 0; m < 3; ++m) {
      for (int stat = 0; stat < 2; ++stat) {
        bool any = false;
        for (const auto& r : results) any = any || (r.cell.n == n && r.seeds > 0);
        if (!any) continue;
        md << "\n## n = " << n << ", " << metricName(m) << ", " << (stat == 0 ? "median" : "90th percentile")
           << "\n\n| kind | outliers |";
        for (const auto& x : ms) md << " " << x.name << " |";
        md << "\n|---|---|";
        for (std::size_t k = 0; k < nm; ++k) md << "---|";
        md << "\n";
        for (const auto& r : results) {
          if (r.cell.n != n || r.seeds == 0) continue;
          md << "| " << name(r.cell.kind) << " | " << std::lround(100 * r.cell.fraction) << "% |";
          for (std::size_t k = 0; k < nm; ++k) {
            md << " " << fmt(quantile(metricOf(r.per_method[k], m), stat == 0 ? 0.5 : 0.9)) << " |";
          }
          md << "\n";
        }
      }
    }
  }

  // Target checks.
  const auto indexOf = [&](const std::string& want) {
    for (std::size_t k = 0; k < nm; ++k) {
      if (ms[k].name == want) return k;
    }
    throw std::logic_error("no method " + want);
  };
  const std::size_t idef = indexOf("default"), ihigh = indexOf("high_breakdown"),
                    ilse = indexOf("lse"), ihorn = indexOf("horn"), iorc = indexOf("oracle");
  std::ostringstream checks;
  checks << "\n## Target checks (default = `" << ms[idef].name << "`)\n\n";
  checks << "Paper replica: default mean test error " << fmt(paper_mean[idef]) << " mm = "
         << fmt(paper_mean[idef] / paper_mean[ilse]) << " × LSE, "
         << fmt(paper_mean[idef] / paper_mean[ihorn]) << " × Horn (target ≤ 0.76): "
         << (paper_mean[idef] <= 0.76 * paper_mean[ilse] ? "met" : "NOT met") << "\n\n";
  checks << "| target | n | kind | outliers | metric | default | reference | ratio | met |\n|---|---|---|---|---|---|---|---|---|\n";
  // Counted apart: [0] the isotropic-noise cells, [1] the depth camera's.
  int met_of[2] = {0, 0}, total_of[2] = {0, 0};
  for (const auto& r : results) {
    if (r.seeds == 0) continue;
    int& met = met_of[depthNoise(r.cell.kind) ? 1 : 0];
    int& total = total_of[depthNoise(r.cell.kind) ? 1 : 0];
    const Kind outliers = outliersOf(r.cell.kind);
    const bool zero = outliers == Kind::Gaussian;
    const bool le50 = (outliers == Kind::Gross || outliers == Kind::Uniform ||
                       outliers == Kind::StudentT3) && r.cell.fraction <= 0.5;
    for (int m = 0; m < 3; ++m) {
      const double ours = quantile(metricOf(r.per_method[idef], m), 0.5);
      if (zero) {
        const double ref = quantile(metricOf(r.per_method[ilse], m), 0.5);
        const bool ok = ours <= 1.05 * ref;
        met += ok, ++total;
        checks << "| ≤ 1.05 × LSE | " << r.cell.n << " | " << name(r.cell.kind) << " | 0% | " << metricName(m)
               << " | " << fmt(ours) << " | " << fmt(ref) << " | " << fmt(ours / ref) << " | " << (ok ? "yes" : "**no**") << " |\n";
      }
      if (zero || le50) {
        double best = 1e300;
        std::string who;
        for (std::size_t k = 0; k < nm; ++k) {
          if (ms[k].ours || ms[k].oracle) continue;
          const double v = quantile(metricOf(r.per_method[k], m), 0.5);
          if (v < best) best = v, who = ms[k].name;
        }
        const bool ok = ours <= 1.1 * best;
        met += ok, ++total;
        checks << "| ≤ 1.1 × best competitor | " << r.cell.n << " | " << name(r.cell.kind) << " | "
               << std::lround(100 * r.cell.fraction) << "% | " << metricName(m) << " | " << fmt(ours)
               << " | " << fmt(best) << " (" << who << ") | " << fmt(ours / best) << " | " << (ok ? "yes" : "**no**") << " |\n";
      }
    }
    if (outliers == Kind::Uniform && r.cell.fraction >= 0.7) {
      double base = 0;  // the 0% cell of the same noise
      for (const auto& z : results) {
        if (z.cell.n == r.cell.n && outliersOf(z.cell.kind) == Kind::Gaussian &&
            depthNoise(z.cell.kind) == depthNoise(r.cell.kind)) {
          base = quantile(metricOf(z.per_method[idef], 0), 0.5);
        }
      }
      const double ours = quantile(metricOf(r.per_method[ihigh], 0), 0.5);
      const double floor = quantile(metricOf(r.per_method[iorc], 0), 0.5);
      const bool ok = ours <= 2.0 * base;
      met += ok, ++total;
      // The oracle (least squares on the true inliers) bounds what is reachable: with m of n pairs
      // inliers its error grows ~ sqrt(n / m) over the 0% value.
      checks << "| high_breakdown ≤ 2 × default's 0% (oracle: " << fmt(floor / base) << "×) | " << r.cell.n
             << " | " << name(r.cell.kind) << " | " << std::lround(100 * r.cell.fraction) << "% | rotation_deg | " << fmt(ours)
             << " | " << fmt(base) << " | " << fmt(ours / base) << " | " << (ok ? "yes" : "**no**") << " |\n";
    }
  }
  checks << "\n" << met_of[0] << " of " << total_of[0] << " cell checks met (isotropic noise).\n\n"
         << met_of[1] << " of " << total_of[1] << " cell checks met (depth-camera noise).\n";
  md << checks.str();
  std::cout << checks.str();
  if (opt.real_repeats > 0) {
    const auto t_real = std::chrono::steady_clock::now();
    try {
      kdereg::bench::realDataStudy(opt.real_data, opt.real_repeats, dir + "/real_cv.csv", md);
    } catch (const kdereg::Error& e) {
      std::cerr << "accuracy: real dataset: " << e.what() << "\n";
      return 1;
    }
    std::cerr << "real dataset: "
              << std::chrono::duration<double>(std::chrono::steady_clock::now() - t_real).count()
              << " s\n";
  }
  std::cerr << "wall time " << wall_s << " s\n";
  return 0;
}

// SPDX-License-Identifier: BSD-3-Clause
// icp_basin: success rate of ICP vs the initial offset, per estimator.
//
// For each data set, condition (clean / +30 % outliers / 60 % overlap / two scans), with and
// without PCL's rejectors (median distance ×4 + sample consensus, as in PCL's
// IterativeClosestPointWithRejectors test), offset bin (rotation and translation grow together)
// and seeded random start, ICP is started from the ground truth perturbed by the offset
// (problems.h). A run succeeds when the final pose is within 1° and 1 % of the bounding-box
// diagonal of the ground truth (2° / 2 % for two scans). Every row sees the same starts, so the
// rows are compared start by start (paired; report.py). Point-to-point rows: point_to_point.h;
// point-to-plane rows: point_to_plane.h; --export writes the problems for a peer outside PCL
// (problem_export.h, open3d_peer.py).
// Output: CSV on stdout, one row per start: success, final rotation / translation error, ICP
// iterations. Progress on stderr. See docs/ICP.md.
#include <pcl/console/print.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "point_to_plane.h"
#include "point_to_point.h"
#include "problem_export.h"
#include "problems.h"
#include "study_options.h"

namespace {

using namespace kdereg_bench::study;

void usage() {
  std::fprintf(stderr,
               "usage: icp_basin [options] > results.csv\n"
               "  --data DIR          folder with bun0.pcd bun4.pcd milk_color.pcd cturtle_subset.pcd\n"
               "                      office1_subset.pcd\n"
               "                      (default: the repository's data/pcl)\n"
               "  --starts N          random starts per offset bin (default 20)\n"
               "  --bins K            offset bins over 0-45 deg / 0-10 %% diagonal (default 3)\n"
               "  --points N          random subset of milk/cturtle/office1 used as source and target\n"
               "                      (default 200)\n"
               "  --threads T         worker threads (default 2)\n"
               "  --icp-iterations N  ICP's maximum iterations (default 50, as PCL's tests)\n"
               "  --max-corr F        ICP's max correspondence distance, x the diagonal (0.62)\n"
               "  --epsilon E         ICP's transformation epsilon (default 1e-8)\n"
               "  --datasets a,b      of bun0_bun0,bun0_bun4,milk,cturtle,office1 (default all)\n"
               "  --conditions a,b    of clean,outliers30,overlap60,twoscans (default all);\n"
               "                      twoscans (milk/cturtle/office1 only): source and target\n"
               "                      independent subsets, the target with Gaussian noise\n"
               "  --scan-points N     points per cloud in twoscans (default 1000)\n"
               "  --scan-noise F      twoscans target noise sigma, x the cloud's median point\n"
               "                      spacing at N points (default 0.5)\n"
               "  --rejectors 0,1     without (0) / with (1) PCL's rejectors (default both)\n"
               "  --diagnose FILE     write (Markdown) per KDE cell the share of the ICP calls'\n"
               "                      correspondences between true counterparts (inliers) and\n"
               "                      of the others (outliers) that keep weight > 0.5\n"
               "  --trace FILE        write (CSV) per call of a KDE row's estimator: the error\n"
               "                      before the call, its step and least squares' step on\n"
               "                      the same correspondences, the accepted share and where\n"
               "                      the weight mass sits\n"
               "  --estimators a,b    svd, welsch, kde[:key=value:...]; kde alone is the plugin's\n"
               "                      default Params::icp(); keys paper, peraxis, handeye (Params{}),\n"
               "                      norefit (no acceptance refit), iters=N, loo=0|1, cap=C,\n"
               "                      rounds=N (acceptance rounds), thr=C (acceptance radius),\n"
               "                      hscale=K (bandwidth factor), exact (exact density),\n"
               "                      allpairs (density rounds over all pairs, not the\n"
               "                      sample),\n"
               "                      mult=P (prior weight\n"
               "                      1/m^P, m = correspondences sharing the target point),\n"
               "                      anneal=S (bandwidth factor S times the preset's on ICP's\n"
               "                      first call, times decay=G (default 0.7) per call, down\n"
               "                      to 1; with narrow=F only after a call whose increment\n"
               "                      moved the points by less than F x the bandwidth, RMS;\n"
               "                      athr=1 scales the acceptance radius by the same factor);\n"
               "                      noprobe (no least-squares probe inside ICP),\n"
               "                      probe=R, drop=F, settled=0|1 (kdereg::ProbeParams'\n"
               "                      trigger_ratio, score_drop, settled_trigger),\n"
               "                      aa=M (Anderson acceleration of depth M, study\n"
               "                      prototype; aaguard=0 without its energy check);\n"
               "                      icp_kde[:kde options]: pcl::IterativeClosestPointKDE\n"
               "                      (ICP with kde[:options], then least squares from its\n"
               "                      result, the pose with the higher alignment score kept);\n"
               "                      oracle: least squares on the correspondences between\n"
               "                      points with a true counterpart (ground-truth outlier\n"
               "                      mask; a reference, not an estimator);\n"
               "                      point-to-plane (pcl::IterativeClosestPointWithNormals,\n"
               "                      normals by pcl::NormalEstimation per cloud): lls\n"
               "                      (TransformationEstimationPointToPlaneLLS), symmetric\n"
               "                      (setUseSymmetricObjective(true)), plane_kde\n"
               "                      (TransformationEstimationPointToPlaneKDE, kdereg::\n"
               "                      Params::icp(); otherwise configured as lls)\n"
               "                      (default svd,welsch,kde,kde:norefit); any row with the\n"
               "                      suffix :it=N runs with an ICP budget of N iterations\n"
               "  --normals-k K       neighbours of the point-to-plane rows' normals (default 20)\n"
               "  --export DIR        write the problems (clouds with normals, truth, starts, ICP\n"
               "                      settings; format in bench/icp_basin/problem_export.h) of\n"
               "                      the selected data sets, conditions, bins and starts to DIR\n"
               "                      and run no rows\n");
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        usage();
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--help" || a == "-h") {
      usage();
      return 0;
    } else if (a == "--data") {
      o.data_dir = next();
    } else if (a == "--starts") {
      o.starts = std::atoi(next().c_str());
    } else if (a == "--bins") {
      o.bins = std::atoi(next().c_str());
    } else if (a == "--points") {
      o.points = std::atoi(next().c_str());
    } else if (a == "--icp-iterations") {
      o.icp_iterations = std::atoi(next().c_str());
    } else if (a == "--threads") {
      o.threads = std::max(1, std::atoi(next().c_str()));
    } else if (a == "--datasets") {
      o.datasets = split(next());
    } else if (a == "--conditions") {
      o.conditions = split(next());
    } else if (a == "--estimators") {
      o.estimators = split(next());
    } else if (a == "--diagnose") {
      o.diagnose = next();
    } else if (a == "--trace") {
      o.trace = next();
    } else if (a == "--max-corr") {
      o.max_corr = std::atof(next().c_str());
    } else if (a == "--epsilon") {
      o.epsilon = std::atof(next().c_str());
    } else if (a == "--scan-points") {
      o.scan_points = std::atoi(next().c_str());
    } else if (a == "--scan-noise") {
      o.scan_noise = std::atof(next().c_str());
    } else if (a == "--normals-k") {
      o.normals_k = std::atoi(next().c_str());
    } else if (a == "--export") {
      o.export_dir = next();
    } else if (a == "--rejectors") {
      o.rejectors.clear();
      for (const auto& r : split(next())) o.rejectors.push_back(std::atoi(r.c_str()));
    } else {
      std::fprintf(stderr, "icp_basin: unknown option %s\n", a.c_str());
      usage();
      return 2;
    }
  }
  if (o.starts < 1 || o.bins < 1 || o.points < 10 || o.icp_iterations < 1 || o.scan_points < 10 ||
      !(o.scan_noise >= 0.0) || !(o.max_corr > 0.0) || !(o.epsilon >= 0.0) || o.normals_k < 3) {
    std::fprintf(stderr,
                 "icp_basin: --starts, --bins, --icp-iterations must be >= 1, --points and\n"
                 "--scan-points >= 10, --normals-k >= 3, --scan-noise and --epsilon >= 0,\n"
                 "--max-corr > 0\n");
    return 2;
  }
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);
  try {
    for (const auto& e : o.estimators) {
      if (!isPointToPlaneRow(e)) checkPointToPointRow(e);
    }
    std::vector<DataSet> sets;
    for (const auto& name : o.datasets) sets.push_back(makeDataSet(name, o.data_dir));
    if (!o.export_dir.empty()) {
      const std::size_t n = exportProblems(sets, o);
      std::fprintf(stderr, "icp_basin: wrote %zu problems to %s\n", n, o.export_dir.c_str());
      return 0;
    }

    // Work items: one (set, condition, rejectors, estimator, bin) cell each, all starts inside.
    struct Cell {
      std::size_t set;
      std::string condition, estimator;
      int rejectors, bin;
      std::vector<Outcome> outcomes;
      std::array<long, 4> counts{};  // --diagnose: inlier pairs, kept, outlier pairs, kept
      std::string trace;             // --trace: CSV lines of this cell's calls
    };
    std::vector<Cell> cells;
    for (std::size_t s = 0; s < sets.size(); ++s)
      for (const auto& c : o.conditions) {
        if (!conditionApplies(sets[s], c)) continue;
        for (int r : o.rejectors)
          for (const auto& e : o.estimators)
            for (int b = 0; b < o.bins; ++b) cells.push_back({s, c, e, r, b, {}, {}, {}});
      }
    const auto t0 = std::chrono::steady_clock::now();
    std::atomic<std::size_t> next_cell{0};
    std::mutex print_mutex;
    std::size_t done = 0;
    const auto work = [&]() {
      for (std::size_t k = next_cell++; k < cells.size(); k = next_cell++) {
        Cell& cell = cells[k];
        for (int start = 0; start < o.starts; ++start) {
          const Trial t = makeTrial(sets[cell.set], cell.condition, cell.bin, o.bins, start, o.points,
                                    o.scan_points, o.scan_noise);
          const std::string prefix = sets[cell.set].name + "," + cell.condition + "," +
                                     std::to_string(cell.rejectors) + "," + cell.estimator + "," +
                                     std::to_string(cell.bin) + "," + std::to_string(start);
          cell.outcomes.push_back(
              isPointToPlaneRow(cell.estimator)
                  ? runPointToPlane(t, cell.estimator, cell.rejectors != 0, o)
                  : runPointToPoint(t, cell.estimator, cell.rejectors != 0, o,
                                    !o.diagnose.empty() ? &cell.counts : nullptr,
                                    !o.trace.empty() ? &cell.trace : nullptr, prefix));
        }
        const std::lock_guard<std::mutex> lock(print_mutex);
        ++done;
        if (done % 20 == 0 || done == cells.size()) {
          const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          std::fprintf(stderr, "icp_basin: %zu / %zu cells, %.0f s\n", done, cells.size(), sec);
        }
      }
    };
    std::vector<std::thread> pool;
    for (int i = 0; i < o.threads; ++i) pool.emplace_back(work);
    for (auto& th : pool) th.join();

    // Bin k spans [45 k / bins, 45 (k + 1) / bins) degrees and [10 k / bins, 10 (k + 1) / bins) %
    // of the diagonal; report.py recomputes the labels from the number of bins.
    std::printf("dataset,condition,rejectors,estimator,bins,bin,start,success,rot_err_deg,"
                "trans_err_pct,iterations\n");
    for (const auto& c : cells) {
      for (std::size_t s = 0; s < c.outcomes.size(); ++s) {
        const Outcome& r = c.outcomes[s];
        std::printf("%s,%s,%d,%s,%d,%d,%zu,%d,%.4g,%.4g,%d\n", sets[c.set].name.c_str(),
                    c.condition.c_str(), c.rejectors, c.estimator.c_str(), o.bins, c.bin, s,
                    r.success ? 1 : 0, r.rot_deg, r.trans_pct, r.iterations);
      }
    }
    if (!o.trace.empty()) {
      FILE* out = std::fopen(o.trace.c_str(), "w");
      if (!out) throw std::runtime_error("cannot write " + o.trace);
      std::fprintf(out, "dataset,condition,rejectors,estimator,bin,start,call,pairs,rot_err_deg,"
                        "trans_err_pct,ls_step_deg,kde_step_deg,ls_step_rms_pct,kde_step_rms_pct,"
                        "kde_on_ls,ls_on_truth,kde_on_truth,accepted_share,top10_weight_share\n");
      for (const auto& c : cells) std::fputs(c.trace.c_str(), out);
      if (std::fclose(out) != 0) throw std::runtime_error("cannot write " + o.trace);
    }
    if (!o.diagnose.empty()) {
      FILE* out = std::fopen(o.diagnose.c_str(), "w");
      if (!out) throw std::runtime_error("cannot write " + o.diagnose);
      std::fprintf(out, "| data | condition | rejectors | estimator | bin | inlier pairs kept %% | "
                           "outlier pairs kept %% | outlier share %% |\n|---|---|---|---|---|---|---|---|\n");
      for (const auto& c : cells) {
        const auto& n = c.counts;
        if (n[0] + n[2] == 0) continue;
        const auto pct = [](long a, long b) { return b ? 100.0 * static_cast<double>(a) / static_cast<double>(b) : 0.0; };
        std::fprintf(out, "| %s | %s | %s | %s | %d | %.1f | %.1f | %.1f |\n", sets[c.set].name.c_str(),
                     c.condition.c_str(), c.rejectors ? "yes" : "no", c.estimator.c_str(), c.bin,
                     pct(n[1], n[0]), pct(n[3], n[2]), pct(n[2], n[0] + n[2]));
      }
      if (std::fclose(out) != 0) throw std::runtime_error("cannot write " + o.diagnose);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "icp_basin: %s\n", e.what());
    return 1;
  }
  return 0;
}

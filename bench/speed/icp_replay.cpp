// SPDX-License-Identifier: BSD-3-Clause
// icp_replay: where the estimator's time goes inside ICP, per call.
//
// Runs pcl::IterativeClosestPoint on cturtle.pcd (the speed suite's ICP set-up, icp_setup.h) with
// TransformationEstimationKDE, records the correspondences of every estimator call, then times
// kdereg::estimate on each recorded set (best of --reps) and prints one line per call: how the
// cost of the calls of one registration is spread (it once showed one call in ten costing 6× the
// others, a dense residual cluster on the exact path of the 3×N binned evaluator).
//
// Usage: icp_replay [--preset icp|default|rounds3] [--reps N] [--cloud FILE]
#include <pcl/common/transforms.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_kde.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "icp_setup.h"
#include "kdereg/estimator.h"

namespace {
using Point = pcl::PointXYZ;
using Cloud = pcl::PointCloud<Point>;
using KDE = pcl::registration::TransformationEstimationKDE<Point, Point>;
using Pairs = std::pair<kdereg::Points, kdereg::Points>;

// Forwards to the plugin and keeps a copy of every call's pairs.
class Recording : public KDE {
 public:
  Recording(const kdereg::Params& p, std::vector<Pairs>* sets) : KDE(p), sets_(sets) {}
  void estimateRigidTransformation(const Cloud& src, const Cloud& tgt,
                                   const pcl::Correspondences& c, Matrix4& t) const override {
    kdereg::Points s(3, static_cast<Eigen::Index>(c.size())), d(3, s.cols());
    for (std::size_t i = 0; i < c.size(); ++i) {
      const auto k = static_cast<Eigen::Index>(i);
      s.col(k) = src[static_cast<std::size_t>(c[i].index_query)].getVector3fMap().cast<double>();
      d.col(k) = tgt[static_cast<std::size_t>(c[i].index_match)].getVector3fMap().cast<double>();
    }
    sets_->emplace_back(std::move(s), std::move(d));
    KDE::estimateRigidTransformation(src, tgt, c, t);
  }

 private:
  std::vector<Pairs>* sets_;
};

[[noreturn]] void usage(const char* why) {
  std::fprintf(stderr, "icp_replay: %s\nusage: icp_replay [--preset icp|default|rounds3] [--reps N] "
               "[--cloud FILE]\n", why);
  std::exit(2);
}
}  // namespace

int main(int argc, char** argv) {
  std::string preset = "icp", cloud_file = KDEREG_SPEED_DATA_DIR "/cturtle.pcd";
  int reps = 3;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a != "--preset" && a != "--reps" && a != "--cloud") usage(("unknown option " + a).c_str());
    if (i + 1 >= argc) usage(("missing value after " + a).c_str());
    if (a == "--preset") {
      preset = argv[++i];
    } else if (a == "--reps") {
      reps = std::atoi(argv[++i]);
      if (reps < 1) usage("--reps must be >= 1");
    } else {
      cloud_file = argv[++i];
    }
  }
  kdereg::Params params;
  if (preset == "icp") {
    params = kdereg::Params::icp();
  } else if (preset == "rounds3") {
    params.consensus.enabled = false;
    params.acceptance.enabled = false;
  } else if (preset != "default") {
    usage(("unknown preset " + preset).c_str());
  }
  Cloud target;
  if (pcl::io::loadPCDFile<Point>(cloud_file, target) < 0 || target.empty()) {
    usage(("cannot read " + cloud_file).c_str());
  }
  Cloud::Ptr src(new Cloud), tgt(new Cloud(target));
  pcl::transformPointCloud(target, *src, kdereg_bench::icpMove());
  std::vector<Pairs> sets;
  pcl::IterativeClosestPoint<Point, Point> icp;
  icp.setTransformationEstimation(std::make_shared<Recording>(params, &sets));
  kdereg_bench::configureIcp(icp, tgt);
  icp.setInputSource(src);
  Cloud out;
  icp.align(out);
  double total = 0.0;
  std::printf("call  pairs    best of %d (ms)\n", reps);
  for (std::size_t k = 0; k < sets.size(); ++k) {
    double best = 1e300;
    for (int r = 0; r < reps; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      const kdereg::Result res = kdereg::estimate(sets[k].first, sets[k].second, params);
      best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      if (res.used_pairs == 0) return 1;  // keeps the call observable
    }
    total += best;
    std::printf("%4zu  %7ld  %8.1f\n", k, static_cast<long>(sets[k].first.cols()), best * 1e3);
  }
  std::printf("total %.1f ms over %zu calls (preset %s)\n", total * 1e3, sets.size(), preset.c_str());
  return 0;
}

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/// \file study_options.h
/// \brief The ICP basin study's options, the row names' budget suffix, and the ICP settings every
/// row runs with (budget, transformation epsilon, max correspondence distance, PCL's rejectors).

#include <pcl/memory.h>
#include <pcl/registration/correspondence_rejection_median_distance.h>
#include <pcl/registration/correspondence_rejection_sample_consensus.h>

#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace kdereg_bench {
namespace study {

struct Options {
  std::string data_dir = KDEREG_ICP_BASIN_DATA_DIR;
  int starts = 20;         // random starts per bin
  int bins = 3;            // offset bins over 0–45° and 0–10 % of the diagonal
  int points = 200;        // subsample size of the milk / cturtle clouds
  int threads = 2;
  int icp_iterations = 50;  // PCL's ICP tests use 50
  std::vector<std::string> datasets = {"bun0_bun0", "bun0_bun4", "milk", "cturtle", "office1"};
  std::vector<std::string> conditions = {"clean", "outliers30", "overlap60", "twoscans"};
  std::vector<std::string> estimators = {"svd", "welsch", "kde", "kde:norefit"};
  std::vector<int> rejectors = {0, 1};
  std::string diagnose;  // file for the per-cell share of true inlier / outlier pairs KDE keeps
  std::string trace;     // file for the per-call step of the KDE rows against least squares
  std::string export_dir;     // --export: write the problems here instead of running rows
  int scan_points = 1000;     // points per cloud in the two-scans condition
  double max_corr = 0.62;     // ICP's max correspondence distance, x the diagonal
  double epsilon = 1e-8;      // ICP's transformation epsilon
  double scan_noise = 0.5;    // the two-scans target's noise, x its median point spacing
  int normals_k = 20;         // neighbours of pcl::NormalEstimation for the point-to-plane rows
};

inline std::vector<std::string> split(const std::string& s, char sep = ',') {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, sep)) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

/// A row "SPEC:it=N" is SPEC run with an ICP budget of N iterations (the budget sweep); returns
/// SPEC and sets `budget` (left as it is without the suffix).
inline std::string withoutBudget(const std::string& row, int& budget) {
  const std::size_t at = row.find(":it=");
  if (at == std::string::npos) return row;
  budget = std::atoi(row.c_str() + at + 4);
  if (budget < 1) throw std::invalid_argument("bad ICP budget in " + row);
  return row.substr(0, at);
}

/// The study's ICP settings on `icp` (any pcl::IterativeClosestPoint over PointT): the budget,
/// the transformation epsilon, the max correspondence distance (max_corr x the diagonal) and, with
/// `rejectors`, PCL's median-distance (x4) and sample-consensus rejectors, as PCL's
/// IterativeClosestPointWithRejectors test sets them.
template <typename PointT, typename Icp>
void configureIcp(Icp& icp, int budget, double diagonal, bool rejectors, const Options& o) {
  icp.setMaximumIterations(budget);
  icp.setTransformationEpsilon(o.epsilon);
  // PCL's rejector test uses 0.15 on bun0 (diagonal 0.24); the same fraction elsewhere.
  icp.setMaxCorrespondenceDistance(o.max_corr * diagonal);
  if (rejectors) {
    auto med = pcl::make_shared<pcl::registration::CorrespondenceRejectorMedianDistance>();
    med->setMedianFactor(4.0);
    icp.addCorrespondenceRejector(med);
    auto sac = pcl::make_shared<pcl::registration::CorrespondenceRejectorSampleConsensus<PointT>>();
    sac->setInlierThreshold(0.05 / 0.2407 * diagonal);  // PCL's default 0.05 on bun0, scaled
    icp.addCorrespondenceRejector(sac);
  }
}

}  // namespace study
}  // namespace kdereg_bench

// SPDX-License-Identifier: BSD-3-Clause
// CorrespondenceRejectorKDE: the rejection, the blob setters, and the point-type setters
// instantiated for PCL's common point types.
#include <pcl/console/print.h>
#include <pcl/conversions.h>
#include <pcl/registration/impl/correspondence_rejection_kde.hpp>

#include <algorithm>
#include <cstdint>
#include <sstream>
#include <type_traits>
#include <utility>

#include "kdereg/errors.h"

#define KDEREG_INSTANTIATE(T)                                                    \
  template void pcl::registration::CorrespondenceRejectorKDE::setInputSource<T>( \
      const pcl::PointCloud<T>::ConstPtr&);                                      \
  template void pcl::registration::CorrespondenceRejectorKDE::setInputTarget<T>( \
      const pcl::PointCloud<T>::ConstPtr&);
KDEREG_PCL_POINT_TYPES(KDEREG_INSTANTIATE)
#undef KDEREG_INSTANTIATE

namespace pcl {
namespace registration {
namespace {

static_assert(std::is_same<pcl::index_t, std::int32_t>::value,
              "CorrespondenceRejectorKDE reads PCL's indices in place as 32-bit integers");

constexpr const char* kWhere = "[pcl::registration::CorrespondenceRejectorKDE::";

void checkParams(const kdereg::Params& params) {
  if (!params.acceptance.enabled || params.max_iterations < 1) {
    std::ostringstream msg;
    msg << kWhere << "setParams] the rejector keeps the pairs the acceptance rule accepts, so it "
        << "needs acceptance.enabled (is " << (params.acceptance.enabled ? "true" : "false")
        << ") and max_iterations >= 1 (is " << params.max_iterations << ")";
    throw kdereg::InvalidInput(msg.str());
  }
}

// The x y z of a blob as a PointXYZ cloud. \throws kdereg::InvalidInput without x, y or z
pcl::PointCloud<pcl::PointXYZ>::ConstPtr xyzOf(const pcl::PCLPointCloud2::ConstPtr& blob,
                                               const char* setter) {
  if (!blob) throw kdereg::InvalidInput(std::string(kWhere) + setter + "] null cloud");
  std::string names;
  int found = 0;
  for (const auto& f : blob->fields) {
    names += (names.empty() ? "" : " ") + f.name;
    found += f.name == "x" || f.name == "y" || f.name == "z";
  }
  if (found != 3) {
    throw kdereg::InvalidInput(std::string(kWhere) + setter + "] the cloud has no x y z fields " +
                               "(it has: " + (names.empty() ? "none" : names) + ")");
  }
  auto cloud = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  pcl::fromPCLPointCloud2(*blob, *cloud);
  return cloud;
}

}  // namespace

CorrespondenceRejectorKDE::CorrespondenceRejectorKDE() {
  rejection_name_ = "CorrespondenceRejectorKDE";
}

CorrespondenceRejectorKDE::CorrespondenceRejectorKDE(const kdereg::Params& params)
    : CorrespondenceRejectorKDE() {
  setParams(params);
}

void CorrespondenceRejectorKDE::setParams(const kdereg::Params& params) {
  checkParams(params);
  params_ = params;
}

void CorrespondenceRejectorKDE::setSourcePoints(pcl::PCLPointCloud2::ConstPtr cloud2) {
  setInputSource<pcl::PointXYZ>(xyzOf(cloud2, "setSourcePoints"));
}

void CorrespondenceRejectorKDE::setTargetPoints(pcl::PCLPointCloud2::ConstPtr cloud2) {
  setInputTarget<pcl::PointXYZ>(xyzOf(cloud2, "setTargetPoints"));
}

Eigen::Vector3d CorrespondenceRejectorKDE::getLastBandwidth() const {
  return last_.bandwidths.empty() ? Eigen::Vector3d::Zero() : last_.bandwidths.back();
}

void CorrespondenceRejectorKDE::passThrough(const pcl::Correspondences& original,
                                            pcl::Correspondences& remaining, std::string message) {
  if (&remaining != &original) remaining = original;
  last_ = kdereg::Result{};
  applied_ = false;
  message_ = std::move(message);
}

void CorrespondenceRejectorKDE::getRemainingCorrespondences(const pcl::Correspondences& original,
                                                            pcl::Correspondences& remaining) {
  const std::string where = std::string(kWhere) + "getRemainingCorrespondences] ";
  for (const auto* p : {&source_, &target_}) {
    if (!p->cloud) {
      const bool src = p == &source_;
      throw kdereg::InvalidInput(where + "no " + (src ? "source" : "target") + " points: call " +
                                 (src ? "setInputSource<PointT>(cloud) or setSourcePoints(blob)"
                                      : "setInputTarget<PointT>(cloud) or setTargetPoints(blob)") +
                                 " first (pcl::IterativeClosestPoint sets both itself)");
    }
  }
  std::vector<float> src_copy, tgt_copy;
  const float* src = nullptr;
  const float* tgt = nullptr;
  std::ptrdiff_t src_stride = 4, tgt_stride = 4;
  std::size_t src_size = 0, tgt_size = 0;
  source_.layout(source_.cloud.get(), src_copy, src, src_stride, src_size);
  target_.layout(target_.cloud.get(), tgt_copy, tgt, tgt_stride, tgt_size);
  const std::string error = detail_kde::correspondencesError(original, src_size, tgt_size);
  if (!error.empty()) throw kdereg::InvalidInput(where + error);
  const std::size_t minimum = static_cast<std::size_t>(std::max(3, params_.min_pairs_for_density));
  if (original.size() < minimum) {
    std::ostringstream msg;
    msg << original.size() << " correspondences, fewer than min_pairs_for_density (" << minimum
        << "): passed through unchanged";
    passThrough(original, remaining, msg.str());
    return;
  }

  // The pairs read in place, as TransformationEstimationKDE's correspondence overload reads them.
  static_assert(sizeof(pcl::Correspondence) % sizeof(std::int32_t) == 0,
                "pcl::Correspondence must be a whole number of 4-byte words");
  const auto words =
      static_cast<std::ptrdiff_t>(sizeof(pcl::Correspondence) / sizeof(std::int32_t));
  kdereg::PairView view;
  view.type = kdereg::PairView::Type::Float;
  view.size = original.size();
  view.source = src;
  view.target = tgt;
  view.source_stride = src_stride;
  view.target_stride = tgt_stride;
  view.source_points = src_size;
  view.target_points = tgt_size;
  view.source_index = &original[0].index_query;
  view.target_index = &original[0].index_match;
  view.source_index_stride = words;
  view.target_index_stride = words;
  try {
    kdereg::estimate(view, params_, last_);
  } catch (const kdereg::Error& e) {
    PCL_WARN("%s%s; the %zu correspondences pass through unchanged\n", where.c_str(), e.what(),
             original.size());
    passThrough(original, remaining,
                std::string("the estimate failed: ") + e.what() + ": passed through unchanged");
    return;
  }
  if (last_.accepted.size() != original.size()) {
    passThrough(original, remaining,
                std::string("the estimate made no acceptance decision (termination ") +
                    kdereg::toString(last_.termination) + "): passed through unchanged");
    return;
  }
  pcl::Correspondences kept;
  kept.reserve(last_.accepted_count);
  for (std::size_t i = 0; i < original.size(); ++i) {
    if (last_.accepted[i]) kept.push_back(original[i]);
  }
  remaining.swap(kept);
  applied_ = true;
  message_.clear();
}

}  // namespace registration
}  // namespace pcl

// SPDX-License-Identifier: BSD-3-Clause
// The ICP basin study's point-to-plane rows (point_to_plane.h).
#include "point_to_plane.h"

#include <pcl/registration/correspondence_rejection_kde.h>
#include <pcl/registration/icp_kde.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/icp_normals.h>
#include <pcl/registration/transformation_estimation_point_to_plane_kde.h>
#include <pcl/registration/transformation_estimation_point_to_plane_lls.h>

#include <stdexcept>

namespace kdereg_bench {
namespace study {
namespace {

// PCL's point-to-plane ICP with its iteration count readable.
class CountingIcpWithNormals : public pcl::IterativeClosestPointWithNormals<NormalPoint, NormalPoint> {
 public:
  int iterations() const { return nr_iterations_; }
};

// A row's suffix ":reject=kde": CorrespondenceRejectorKDE after the other rejectors.
const std::string kRejectKde = ":reject=kde";

// The metric of `spec` (a row without its budget suffix); sets `reject_kde` if it ends in
// kRejectKde.
std::string metricOf(const std::string& spec, bool& reject_kde) {
  const std::size_t n = kRejectKde.size();
  reject_kde = spec.size() > n && spec.compare(spec.size() - n, n, kRejectKde) == 0;
  return reject_kde ? spec.substr(0, spec.size() - n) : spec;
}

// The study's ICP configuration (and the KDE rejector last with reject_kde), the trial's clouds
// with their normals, align() from the trial's guess; `iterations()` reads the ICP's count.
template <typename Icp, typename Iterations>
Outcome align(Icp& icp, const Trial& t, int budget, bool rejectors, bool reject_kde,
              const Options& o, const Iterations& iterations) {
  configureIcp<NormalPoint>(icp, budget, t.diagonal, rejectors, o);
  if (reject_kde) {
    icp.addCorrespondenceRejector(pcl::make_shared<pcl::registration::CorrespondenceRejectorKDE>());
  }
  icp.setInputSource(withNormals(*t.source, o.normals_k));
  icp.setInputTarget(withNormals(*t.target, o.normals_k));
  NormalCloud aligned;
  icp.align(aligned, t.guess.matrix().cast<float>());
  return judge(t, icp.getFinalTransformation(), iterations());
}

}  // namespace

NormalCloud::Ptr withNormals(const Cloud& c, int k) {
  return pcl::registration::estimateNormalsForIcp(c, {k, 0.0});
}

bool isPointToPlaneRow(const std::string& row) {
  int budget = 0;
  bool reject_kde = false;
  const std::string metric = metricOf(withoutBudget(row, budget), reject_kde);
  return metric == "lls" || metric == "symmetric" || metric == "plane_kde" ||
         metric == "icp_plane_kde";
}

Outcome runPointToPlane(const Trial& t, const std::string& row, bool rejectors, const Options& o) {
  int budget = o.icp_iterations;
  bool reject_kde = false;
  const std::string metric = metricOf(withoutBudget(row, budget), reject_kde);
  if (!isPointToPlaneRow(metric)) throw std::invalid_argument("unknown point-to-plane row " + row);
  using PlaneKde =
      pcl::registration::TransformationEstimationPointToPlaneKDE<NormalPoint, NormalPoint>;
  if (metric == "icp_plane_kde") {
    pcl::IterativeClosestPointKDE<NormalPoint, NormalPoint> icp;
    icp.setTransformationEstimation(pcl::make_shared<PlaneKde>());
    icp.setRefinementEstimation(
        pcl::make_shared<pcl::registration::TransformationEstimationPointToPlaneLLS<NormalPoint,
                                                                                    NormalPoint>>());
    return align(icp, t, budget, rejectors, reject_kde, o, [&] { return icp.getFinalNumIterations(); });
  }
  CountingIcpWithNormals icp;  // TransformationEstimationPointToPlaneLLS unless set below
  if (metric == "symmetric") icp.setUseSymmetricObjective(true);
  if (metric == "plane_kde") {
    // kdereg::Params::icp(), the estimator's default.
    icp.setTransformationEstimation(pcl::make_shared<PlaneKde>());
  }
  return align(icp, t, budget, rejectors, reject_kde, o, [&] { return icp.iterations(); });
}

}  // namespace study
}  // namespace kdereg_bench

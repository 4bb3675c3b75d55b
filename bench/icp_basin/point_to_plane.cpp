// SPDX-License-Identifier: BSD-3-Clause
// The ICP basin study's point-to-plane rows (point_to_plane.h).
#include "point_to_plane.h"

#include <pcl/registration/icp.h>
#include <pcl/registration/icp_normals.h>

#include <stdexcept>

namespace kdereg_bench {
namespace study {
namespace {

// PCL's point-to-plane ICP with its iteration count readable.
class CountingIcpWithNormals : public pcl::IterativeClosestPointWithNormals<NormalPoint, NormalPoint> {
 public:
  int iterations() const { return nr_iterations_; }
};

}  // namespace

NormalCloud::Ptr withNormals(const Cloud& c, int k) {
  return pcl::registration::estimateNormalsForIcp(c, {k, 0.0});
}

bool isPointToPlaneRow(const std::string& row) {
  int budget = 0;
  const std::string metric = withoutBudget(row, budget);
  return metric == "lls" || metric == "symmetric";
}

Outcome runPointToPlane(const Trial& t, const std::string& row, bool rejectors, const Options& o) {
  int budget = o.icp_iterations;
  const std::string metric = withoutBudget(row, budget);
  if (metric != "lls" && metric != "symmetric") throw std::invalid_argument("unknown point-to-plane row " + row);
  CountingIcpWithNormals icp;  // TransformationEstimationPointToPlaneLLS unless symmetric
  if (metric == "symmetric") icp.setUseSymmetricObjective(true);
  configureIcp<NormalPoint>(icp, budget, t.diagonal, rejectors, o);
  icp.setInputSource(withNormals(*t.source, o.normals_k));
  icp.setInputTarget(withNormals(*t.target, o.normals_k));
  NormalCloud aligned;
  icp.align(aligned, t.guess.matrix().cast<float>());
  return judge(t, icp.getFinalTransformation(), icp.iterations());
}

}  // namespace study
}  // namespace kdereg_bench

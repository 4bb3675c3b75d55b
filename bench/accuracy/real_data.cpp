// SPDX-License-Identifier: BSD-3-Clause
#include "real_data.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <iomanip>
#include <sstream>
#include <vector>

#include "kdereg/errors.h"
#include "kdereg/handeye.h"
#include "kdereg/pose.h"
#include "kdereg/table_reader.h"
#include "methods.h"

namespace kdereg::bench {
namespace {

HandEyeData load(const std::string& poses_path, const std::string& markers_path) {
  TableOptions pose_table;
  pose_table.columns = 6;
  pose_table.require_finite = true;
  const Table pt = readTableFile(poses_path, pose_table);
  HandEyeData data;
  data.mounting = Mounting::EyeToHand;
  for (std::size_t i = 0; i < pt.rows.size(); ++i) {
    data.poses.push_back(poseFromValues(pt.rows[i], PoseFormat::XyzRpy, EulerOrder::ZYX,
                                        poses_path + ":" + std::to_string(pt.lines[i])));
  }
  TableOptions marker_table;
  marker_table.columns = 5;
  marker_table.require_finite = true;
  const Table mt = readTableFile(markers_path, marker_table);
  data.camera.resize(3, static_cast<Eigen::Index>(mt.rows.size()));
  for (std::size_t j = 0; j < mt.rows.size(); ++j) {
    const auto& r = mt.rows[j];
    if (r[0] < 0 || r[0] >= static_cast<double>(data.poses.size()) || std::floor(r[0]) != r[0]) {
      throw InvalidInput(markers_path + ":" + std::to_string(mt.lines[j]) + ": bad pose index");
    }
    data.pose_index.push_back(static_cast<std::size_t>(r[0]));
    data.marker_id.push_back(static_cast<int>(r[1]));
    data.camera.col(static_cast<Eigen::Index>(j)) = Eigen::Vector3d(r[2], r[3], r[4]);
  }
  return data;
}

// IRLS rounds as in bench::irls(): at most 50, stop when the transform moves < 1e-10.
Params irlsParams() {
  Params p = Params::leastSquares();
  p.max_iterations = 50;
  p.tolerance = 1e-10;
  return p;
}

// GNC-TLS in pose mode (methods.h gncTls, the same schedule), with the noise bound taken from the
// least-squares residuals of round 0: c̄ = sqrt(χ²₃ 0.99) · 1.4826 · MAD of the residual
// coordinates — the real data has no known bound, unlike the simulated sweep.
HandEyeResult gncPoses(const HandEyeData& train) {
  Params p = Params::leastSquares();
  p.max_iterations = 1000;
  p.tolerance = 1e-12;  // stops once the weights are binary and repeat (no motion)
  double c2 = 0.0, mu = 0.0;
  bool binary = false;
  Eigen::VectorXd last;
  return calibratePoses(train, p, {}, [&](const Points& e, int round) -> Eigen::VectorXd {
    const Eigen::VectorXd r2 = e.colwise().squaredNorm().transpose();
    if (round == 0) {
      const double sigma = residualScale(e);
      c2 = 11.3448667301444 * sigma * sigma;  // χ²₃ 0.99 quantile
      const double denom = 2.0 * r2.maxCoeff() - c2;
      if (!(denom > 0.0)) binary = true;  // all within the bound: least squares is TLS
      mu = binary ? 1.0 : c2 / denom;
    }
    if (binary) return last.size() ? last : Eigen::VectorXd::Ones(e.cols());
    const Eigen::VectorXd w = tlsWeights(r2, mu, c2);
    binary = (w.array() * (1.0 - w.array())).sum() < 1e-6 && round > 0;
    mu *= 1.4;
    last = w;
    return w;
  });
}

struct Method {
  std::string name;
  Calibrator calibrate;
};

std::vector<Method> methods() {
  std::vector<Method> m;
  m.push_back({"lse", [](const HandEyeData& d) { return calibratePoses(d, Params::leastSquares()); }});
  m.push_back({"default", [](const HandEyeData& d) { return calibratePoses(d, Params{}); }});
  m.push_back({"kde_paper", [](const HandEyeData& d) { return calibratePoses(d, Params::paper()); }});
  m.push_back({"huber", [](const HandEyeData& d) {
                 return calibratePoses(d, irlsParams(), {}, [](const Points& e, int) {
                   return mEstimatorWeights(e, MKernel::Huber, 1e-9);
                 });
               }});
  m.push_back({"tukey", [](const HandEyeData& d) {
                 return calibratePoses(d, irlsParams(), {}, [](const Points& e, int) {
                   return mEstimatorWeights(e, MKernel::Tukey, 1e-9);
                 });
               }});
  m.push_back({"welsch_pcl", [](const HandEyeData& d) {
                 return calibratePoses(d, irlsParams(), {},
                                       [](const Points& e, int) { return welschWeights(e); });
               }});
  m.push_back({"gnc_tls(est)", gncPoses});
  return m;
}

std::string fmt(double v, int digits = 4) {
  std::ostringstream s;
  s << std::setprecision(digits) << v;
  return s.str();
}

}  // namespace

void realDataStudy(const std::string& dir, int repeats, const std::string& csv_path,
                   std::ostream& md) {
  const std::vector<Method> ms = methods();
  std::ofstream csv(csv_path);
  csv << "markers,method,repeats,folds,cv_mean_mm,cv_mean_sd_mm,cv_mean_squared_mm2,failed_folds\n";
  md << "\n## Real eye-to-base dataset (Jin et al. 2023, data/handeye), pose mode\n\n"
     << "5-fold cross-validated reconstruction error ‖X·c − B·o‖ of the held-out poses (folds of "
        "whole poses), mean over "
     << repeats << " shuffles of the folds (seeds 1.." << repeats
     << "; ± the standard deviation over the shuffles). Every method solves the same pose-mode "
        "problem (X and the marker offsets), reweighting by its own rule; PCL's RANSAC has no "
        "pose-mode form (the offsets are unknown) and is left out; `gnc_tls(est)` takes its bound "
        "from the least-squares residuals (3.37 robust σ), as the real data has no known one.\n";
  for (const char* markers : {"MARKERS.txt", "MARKERS_corner0.txt"}) {
    const HandEyeData data = load(dir + "/POSES.txt", dir + "/" + markers);
    md << "\n### " << markers << " (" << data.size() << " observations, " << data.poses.size()
       << " poses)\n\n| method | CV mean error (mm) | × lse | CV mean squared (mm²) | failed folds |\n"
          "|---|---|---|---|---|\n";
    double lse_mean = 0.0;
    for (const Method& m : ms) {
      std::vector<double> means;
      double squared = 0.0;
      int failed = 0;
      for (int r = 1; r <= repeats; ++r) {
        const CrossValidation cv = crossValidate(data, 5, static_cast<std::uint32_t>(r), m.calibrate);
        means.push_back(cv.errors.mean);
        squared += cv.errors.mean_squared / repeats;
        failed += cv.failed_folds;
      }
      double mean = 0.0;
      for (double v : means) mean += v / static_cast<double>(means.size());
      double var = 0.0;
      for (double v : means) {
        var += (v - mean) * (v - mean) / std::max(1.0, static_cast<double>(means.size()) - 1.0);
      }
      if (m.name == "lse") lse_mean = mean;
      csv << markers << "," << m.name << "," << repeats << ",5," << mean << "," << std::sqrt(var)
          << "," << squared << "," << failed << "\n";
      md << "| " << m.name << " | " << fmt(mean) << " ± " << fmt(std::sqrt(var), 2) << " | "
         << fmt(mean / lse_mean) << " | " << fmt(squared) << " | " << failed << " |\n";
    }
  }
}

}  // namespace kdereg::bench

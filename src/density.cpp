// SPDX-License-Identifier: BSD-3-Clause
#include "kdereg/density.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <vector>

#include "kdereg/errors.h"
#include "kdereg/fast_density.h"
#include "bandwidth.h"
#include "robust_stats.h"
#include "sampling.h"

namespace kdereg {
namespace {

constexpr double kMeanAdToSigma = 1.2533141373155;  // sqrt(π/2)
constexpr double kChi3MedianRoot = 1.5381722544550;  // sqrt of the median of χ²₃
constexpr double kChi3Mean = 1.5957691216057;        // E‖z‖ for z ~ N(0, I₃) = 2 sqrt(2/π)

using detail::kMadToSigma;

// The bandwidth rules' median: the mean of the two middle values for an even count.
double median(std::vector<double>& v) { return detail::median(v, "kdereg::selectBandwidth"); }

// Robust scale of one axis: 1.4826·MAD, else 1.2533·mean |e − median|, floored.
double robustScale(const Points& e, int axis, double floor, std::vector<double>& buffer) {
  const Eigen::Index n = e.cols();
  buffer.resize(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) buffer[static_cast<std::size_t>(i)] = e(axis, i);
  const double med = median(buffer);
  double mean_abs = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double d = std::abs(e(axis, i) - med);
    buffer[static_cast<std::size_t>(i)] = d;
    mean_abs += d;
  }
  mean_abs /= static_cast<double>(n);
  double sigma = kMadToSigma * median(buffer);
  if (!(sigma > 0.0)) sigma = kMeanAdToSigma * mean_abs;
  return std::max(sigma, floor);
}

// Spatial (geometric) median, the minimiser of F(m) = Σ ‖e_i − m‖, started at the coordinate-wise
// median. Each pass over the residuals gives F(m), Weiszfeld's step T(m) = Σ (e_i / d_i) / Σ (1 /
// d_i) and Newton's step m − H⁻¹ g with g = Σ (m − e_i) / d_i, H = Σ (I − u_i u_iᵀ) / d_i (u_i the
// unit vector from m to e_i): Newton's step is taken, and when the next pass finds that it did not
// lower F, Weiszfeld's step from the previous point instead (it always lowers F, Kuhn 1973).
// Vardi & Zhang's rule stops at an estimate that sits on samples; after an uphill Newton step
// (a kink of F near m) the sample nearest to m is tested by the same rule, since Newton's model
// cannot reach a minimiser on a sample, where F is not smooth. Newton converges quadratically
// near the minimiser: 4–6 passes where Weiszfeld alone needed 12–21 (n = 20 to 30000 Gaussian
// residuals with 10% far outliers). Rotation equivariant at convergence.
Eigen::Vector3d spatialMedian(const Points& e, std::vector<double>& buffer) {
  const Eigen::Index n = e.cols();
  Eigen::Vector3d m;
  buffer.resize(static_cast<std::size_t>(n));
  for (int k = 0; k < 3; ++k) {
    for (Eigen::Index i = 0; i < n; ++i) buffer[static_cast<std::size_t>(i)] = e(k, i);
    m(k) = median(buffer);
  }
  const double scale = (e.colwise() - m).cwiseAbs().maxCoeff();
  if (!(scale > 0.0)) return m;
  bool have_previous = false;
  double previous_f = 0.0;
  Eigen::Vector3d previous_weiszfeld = m;
  for (int it = 0; it < 100; ++it) {
    Eigen::Vector3d num = Eigen::Vector3d::Zero();
    Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();  // Σ v vᵀ / d³, v = e_i − m
    double den = 0.0, f = 0.0, nearest_dist = HUGE_VAL;
    Eigen::Index nearest = 0;
    int at_m = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Vector3d v = e.col(i) - m;
      const double dist = v.norm();
      if (dist < nearest_dist) {
        nearest_dist = dist;
        nearest = i;
      }
      if (dist <= 1e-12 * scale) {
        ++at_m;
        continue;
      }
      const double inv = 1.0 / dist;
      num += e.col(i) * inv;
      den += inv;
      f += dist;
      outer.noalias() += (v * (inv * inv * inv)) * v.transpose();
    }
    if (!(den > 0.0)) break;
    if (have_previous && f > previous_f) {
      // The Newton step went uphill: F has a kink near, the minimiser may sit on a sample. The
      // sample nearest to m is the minimiser if the pull of the others does not exceed the
      // number of samples there (Vardi & Zhang's condition, tested at the sample itself).
      const Eigen::Vector3d x = e.col(nearest);
      Eigen::Vector3d pull = Eigen::Vector3d::Zero();
      int at_x = 0;
      for (Eigen::Index i = 0; i < n; ++i) {
        const Eigen::Vector3d v = e.col(i) - x;
        const double dist = v.norm();
        if (dist <= 1e-12 * scale) {
          ++at_x;
        } else {
          pull += v / dist;
        }
      }
      if (pull.norm() <= at_x) {
        m = x;
        break;
      }
      // Otherwise Weiszfeld's step from the previous point.
      const double step = (previous_weiszfeld - m).norm();
      m = previous_weiszfeld;
      have_previous = false;
      if (step <= 1e-10 * scale) break;
      continue;
    }
    // Samples at m: m is the median if the pull of the others does not exceed their count.
    if (at_m > 0 && (num - den * m).norm() <= at_m) break;
    const Eigen::Vector3d weiszfeld = num / den;
    Eigen::Vector3d next = weiszfeld;
    const Eigen::Matrix3d hessian = den * Eigen::Matrix3d::Identity() - outer;
    const Eigen::LLT<Eigen::Matrix3d> llt(hessian);
    if (llt.info() == Eigen::Success) {
      const Eigen::Vector3d newton = m - llt.solve(den * m - num);
      if (newton.allFinite()) next = newton;
    }
    previous_f = f;
    previous_weiszfeld = weiszfeld;
    have_previous = true;
    const double step = (next - m).norm();
    m = next;
    if (step <= 1e-10 * scale) break;
  }
  return m;
}

// Rotation-invariant robust scale: median ‖e_i − m‖ / sqrt(χ²₃ median), else the mean, floored.
// The centre m is the spatial median of every centre_step-th residual (all with 1): an error of
// δ in m changes the median distance by O(δ²/σ) only, so a subsample fixes it well enough.
double isotropicScale(const Points& e, double floor, std::vector<double>& buffer,
                      Eigen::Index centre_step) {
  Eigen::Vector3d m;
  if (centre_step > 1) {
    Points centre(3, (e.cols() + centre_step - 1) / centre_step);
    for (Eigen::Index j = 0; j < centre.cols(); ++j) centre.col(j) = e.col(j * centre_step);
    m = spatialMedian(centre, buffer);
  } else {
    m = spatialMedian(e, buffer);
  }
  const Eigen::Index n = e.cols();
  buffer.resize(static_cast<std::size_t>(n));
  double mean = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double d = (e.col(i) - m).norm();
    buffer[static_cast<std::size_t>(i)] = d;
    mean += d;
  }
  mean /= static_cast<double>(n);
  double sigma = median(buffer) / kChi3MedianRoot;
  if (!(sigma > 0.0)) sigma = mean / kChi3Mean;
  return std::max(sigma, floor);
}

}  // namespace

namespace {

void checkBandwidthParams(const DensityParams& params) {
  if (!std::isfinite(params.bandwidth) || params.bandwidth < 0.0) {
    std::ostringstream msg;
    msg << "kdereg: bandwidth " << params.bandwidth << " is invalid; use a positive value, or 0"
        << " to choose it from the data";
    throw InvalidInput(msg.str());
  }
  if (params.bandwidth > 0.0) return;
  if (!(params.bandwidth_scale > 0.0) || !std::isfinite(params.bandwidth_scale)) {
    std::ostringstream msg;
    msg << "kdereg: bandwidth_scale " << params.bandwidth_scale << " must be finite and > 0";
    throw InvalidInput(msg.str());
  }
}

// The rule's scale on the residuals e (all of them or a subsample) times Scott's factor for n;
// the isotropic rule's centre from every centre_step-th of them.
Eigen::Vector3d ruleBandwidth(const Points& e, Eigen::Index n, const DensityParams& params,
                              double scale_floor, Eigen::Index centre_step = 1) {
  std::vector<double> buffer;
  const double scott = params.bandwidth_scale * std::pow(static_cast<double>(n), -1.0 / 7.0);
  if (params.rule == BandwidthRule::RobustScottIsotropic) {
    return Eigen::Vector3d::Constant(isotropicScale(e, scale_floor, buffer, centre_step) * scott);
  }
  Eigen::Vector3d sigma;
  for (int k = 0; k < 3; ++k) sigma(k) = robustScale(e, k, scale_floor, buffer);
  return sigma * scott;
}

}  // namespace

Eigen::Vector3d selectBandwidth(const Points& residuals, const DensityParams& params,
                                double scale_floor) {
  checkBandwidthParams(params);
  if (params.bandwidth > 0.0) return Eigen::Vector3d::Constant(params.bandwidth);
  const Eigen::Index n = residuals.cols();
  if (n < 1) throw InvalidInput("kdereg: no residuals to choose a bandwidth from");
  // From 2·kBandwidthSample residuals on, the scale comes from one residual per window of
  // stride = n / kBandwidthSample (sampling.h): a deterministic subsample of 16384 to 32767.
  Points sample;
  if (n >= 2 * kBandwidthSample) {
    const Eigen::Index stride = n / kBandwidthSample;
    sample.resize(3, (n + stride - 1) / stride);
    for (Eigen::Index j = 0; j < sample.cols(); ++j) {
      sample.col(j) = residuals.col(detail::jitteredIndex(j, stride, n));
    }
  }
  return ruleBandwidth(sample.cols() > 0 ? sample : residuals, n, params, scale_floor);
}

namespace detail {

Eigen::Vector3d bandwidthOfSample(const Points& sample, Eigen::Index n,
                                  const DensityParams& params, double scale_floor) {
  checkBandwidthParams(params);
  if (params.bandwidth > 0.0) return Eigen::Vector3d::Constant(params.bandwidth);
  if (sample.cols() < 1 || n < 1) {
    throw InvalidInput("kdereg: no residuals to choose a bandwidth from");
  }
  // The isotropic rule's centre from 1024 to 2047 of the sampled residuals.
  const Eigen::Index centre_step = std::max<Eigen::Index>(1, sample.cols() / 1024);
  return ruleBandwidth(sample, n, params, scale_floor, centre_step);
}

ScalarBandwidth bandwidthOfScalars(std::vector<double>& sample, Eigen::Index n,
                                   const DensityParams& params, double scale_floor) {
  checkBandwidthParams(params);
  if (sample.empty() || n < 1) throw InvalidInput("kdereg: no residuals to choose a bandwidth from");
  ScalarBandwidth out;
  out.median = kdereg::median(sample);
  double mean_abs = 0.0;
  for (double& x : sample) {
    x = std::abs(x - out.median);
    mean_abs += x;
  }
  mean_abs /= static_cast<double>(sample.size());
  double sigma = kMadToSigma * kdereg::median(sample);
  if (!(sigma > 0.0)) sigma = kMeanAdToSigma * mean_abs;
  out.sigma = std::max(sigma, scale_floor);
  out.h = params.bandwidth > 0.0 ? params.bandwidth
                                 : params.bandwidth_scale * out.sigma *
                                       std::pow(static_cast<double>(n), -1.0 / 5.0);
  return out;
}

}  // namespace detail

Eigen::VectorXd densityWeights(const Points& residuals, const Eigen::Vector3d& h,
                               bool leave_one_out) {
  if (!(h.array() > 0.0).all() || !h.allFinite()) {
    std::ostringstream msg;
    msg << "kdereg::densityWeights: bandwidth (" << h.transpose() << ") must be positive";
    throw InvalidInput(msg.str());
  }
  const Eigen::Index n = residuals.cols();
  if (n < (leave_one_out ? 2 : 1)) {
    throw InvalidInput("kdereg::densityWeights: " + std::to_string(n) + " residuals are too few");
  }
  // The same sum as the exact evaluator (one kernel loop for the whole core).
  return densityWeightsExact(residuals, h, leave_one_out);
}

}  // namespace kdereg

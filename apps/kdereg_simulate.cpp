// SPDX-License-Identifier: BSD-3-Clause
// kdereg_simulate: a synthetic eye-to-hand point-pair dataset with known ground truth, like the
// experiment of Zhang, Qu, Xu, Zou (2017): a fixed camera measures a marker that the robot carries
// to random points of its workspace; 150 pairs = 110 for calibration + 4 test sets of 10.
//
//   kdereg_simulate --out-dir DIR [--seed S] [--outlier-fraction 0.1] [--outlier-kind offsets] ...
//
// Writes DIR/calib.txt, DIR/test1.txt .. DIR/testK.txt (rows: camera x y z, base x y z) and
// DIR/truth.txt (T_base_camera, 4x4). Depth noise (along the camera's z) is larger than lateral.

#include <sys/stat.h>

#include <Eigen/Geometry>
#include <cmath>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "cli.h"
#include "kdereg/errors.h"
#include "output_file.h"

namespace kdereg::apps {
namespace {

struct Options {
  std::string out_dir;
  std::uint32_t seed = 1;
  int calib = 110, test_sets = 4, test_size = 10;
  double size = 400.0, distance = 1000.0;
  double lateral = 0.2, depth = 0.6;
  double fraction = 0.1, magnitude = 20.0;
  std::string kind = "offsets";
  bool test_outliers = false;
};

// Camera 'distance' from the workspace centre (600, 0, 300) mm, looking at it from the side and
// above, with a seeded random roll about its axis.
Eigen::Isometry3d groundTruth(std::mt19937& rng, const Options& o) {
  const Eigen::Vector3d centre(600, 0, 300);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d dir = Eigen::Vector3d(-0.2 * u(rng), -1.0, 0.6 + 0.1 * u(rng)).normalized();
  const Eigen::Vector3d position = centre + o.distance * dir;
  const Eigen::Vector3d z = (centre - position).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const double roll = 0.3 * u(rng);
  x = Eigen::AngleAxisd(roll, z) * x;
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear().col(0) = x;
  t.linear().col(1) = z.cross(x);
  t.linear().col(2) = z;
  t.translation() = position;
  return t;
}

struct PairSet {
  std::vector<Eigen::Vector3d> camera, base;
};

PairSet samplePairs(std::mt19937& rng, const Options& o, const Eigen::Isometry3d& T_base_camera,
                    int n) {
  std::uniform_real_distribution<double> u(-0.5 * o.size, 0.5 * o.size);
  std::normal_distribution<double> lat(0.0, o.lateral), dep(0.0, o.depth);
  PairSet s;
  const Eigen::Isometry3d T_camera_base = T_base_camera.inverse();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d b = Eigen::Vector3d(600, 0, 300) + Eigen::Vector3d(u(rng), u(rng), u(rng));
    const Eigen::Vector3d c = T_camera_base * b + Eigen::Vector3d(lat(rng), lat(rng), dep(rng));
    s.base.push_back(b);
    s.camera.push_back(c);
  }
  return s;
}

// Replaces a fraction of the camera measurements by gross errors of the chosen kind.
int addGrossErrors(std::mt19937& rng, const Options& o, const Eigen::Isometry3d& T_base_camera,
                   PairSet& s) {
  std::vector<std::size_t> idx(s.camera.size());
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  std::shuffle(idx.begin(), idx.end(), rng);
  idx.resize(static_cast<std::size_t>(std::lround(o.fraction * static_cast<double>(idx.size()))));
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u(-0.5 * o.size, 0.5 * o.size);
  const Eigen::Vector3d common = o.magnitude * Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  for (std::size_t i : idx) {
    if (o.kind == "offsets") {
      s.camera[i] += o.magnitude * Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    } else if (o.kind == "uniform") {
      s.camera[i] = T_base_camera.inverse() *
                    (Eigen::Vector3d(600, 0, 300) + Eigen::Vector3d(u(rng), u(rng), u(rng)));
    } else {
      s.camera[i] += common + 0.1 * o.magnitude * Eigen::Vector3d(g(rng), g(rng), g(rng));
    }
  }
  return static_cast<int>(idx.size());
}

std::string pairsText(const PairSet& s, const std::string& what) {
  std::ostringstream out;
  out.precision(10);
  out << "# kdereg_simulate: " << what << "\n# cam_x cam_y cam_z base_x base_y base_z (mm)\n";
  for (std::size_t i = 0; i < s.camera.size(); ++i) {
    out << s.camera[i].x() << " " << s.camera[i].y() << " " << s.camera[i].z() << " "
        << s.base[i].x() << " " << s.base[i].y() << " " << s.base[i].z() << "\n";
  }
  return out.str();
}

int run(int argc, char** argv) {
  Options o;
  po::options_description desc("Options");
  desc.add_options()
      ("help,h", "show this help")
      ("out-dir", po::value(&o.out_dir)->required(), "directory to write into (created if missing)")
      ("seed", po::value(&o.seed)->default_value(o.seed), "seed of std::mt19937")
      ("calib", po::value(&o.calib)->default_value(o.calib), "calibration pairs")
      ("test-sets", po::value(&o.test_sets)->default_value(o.test_sets), "held-out test sets")
      ("test-size", po::value(&o.test_size)->default_value(o.test_size), "pairs per test set")
      ("workspace", po::value(&o.size)->default_value(o.size), "edge of the cubic workspace (mm)")
      ("distance", po::value(&o.distance)->default_value(o.distance), "camera to workspace centre (mm)")
      ("lateral-noise", po::value(&o.lateral)->default_value(o.lateral), "camera x, y noise sigma (mm)")
      ("depth-noise", po::value(&o.depth)->default_value(o.depth), "camera z (depth) noise sigma (mm)")
      ("outlier-fraction", po::value(&o.fraction)->default_value(o.fraction),
       "fraction of calibration pairs with a gross error")
      ("outlier-kind", po::value(&o.kind)->default_value(o.kind),
       "offsets (random direction, --outlier-magnitude), uniform (anywhere in the workspace), "
       "clustered (one common offset)")
      ("outlier-magnitude", po::value(&o.magnitude)->default_value(o.magnitude), "gross error size (mm)")
      ("test-outliers", po::bool_switch(&o.test_outliers), "put gross errors into the test sets too");
  po::variables_map vm;
  if (!parseCommandLine(argc, argv,
                        "kdereg_simulate: synthetic eye-to-hand point pairs with known T_base_camera\n"
                        "Usage: kdereg_simulate --out-dir DIR [options]",
                        desc, po::options_description(), po::positional_options_description(), vm)) {
    return 0;
  }
  if (o.calib < 3 || o.test_sets < 0 || o.test_size < 1) throw UsageError("--calib >= 3, --test-size >= 1");
  if (!(o.fraction >= 0.0 && o.fraction < 1.0)) throw UsageError("--outlier-fraction must be in [0, 1)");
  if (!(o.lateral >= 0.0 && o.depth >= 0.0 && o.size > 0.0 && o.distance > 0.0 && o.magnitude >= 0.0)) {
    throw UsageError("noise, workspace, distance and magnitude must be positive");
  }
  if (o.kind != "offsets" && o.kind != "uniform" && o.kind != "clustered") {
    throw UsageError("--outlier-kind must be offsets, uniform or clustered, not '" + o.kind + "'");
  }
  ::mkdir(o.out_dir.c_str(), 0755);
  const std::string dir = o.out_dir + "/";
  checkWritable(dir + "truth.txt");

  std::mt19937 rng(o.seed);
  const Eigen::Isometry3d truth = groundTruth(rng, o);
  PairSet calib = samplePairs(rng, o, truth, o.calib);
  const int bad = addGrossErrors(rng, o, truth, calib);
  std::ostringstream what;
  what << "seed " << o.seed << ", lateral noise " << o.lateral << " mm, depth noise " << o.depth
       << " mm, " << bad << " gross errors (" << o.kind << ", " << o.magnitude << " mm)";
  std::vector<std::pair<std::string, std::string>> files;
  files.emplace_back(dir + "calib.txt", pairsText(calib, "calibration set, " + what.str()));
  for (int k = 1; k <= o.test_sets; ++k) {
    PairSet t = samplePairs(rng, o, truth, o.test_size);
    if (o.test_outliers) addGrossErrors(rng, o, truth, t);
    files.emplace_back(dir + "test" + std::to_string(k) + ".txt",
                       pairsText(t, "test set " + std::to_string(k) + ", seed " + std::to_string(o.seed)));
  }
  files.emplace_back(dir + "truth.txt", "# ground truth T_base_camera (p_base = R p_camera + t), mm\n" +
                                            formatMatrix(truth.matrix()));
  for (const auto& [path, content] : files) writeFileAtomically(path, content);
  std::cout << formatMatrix(truth.matrix());
  std::cerr << "kdereg_simulate: wrote " << files.size() << " files to " << o.out_dir << " ("
            << what.str() << ")\n";
  return 0;
}

}  // namespace
}  // namespace kdereg::apps

int main(int argc, char** argv) {
  return kdereg::apps::runTool("kdereg_simulate", [&] { return kdereg::apps::run(argc, argv); });
}

// SPDX-License-Identifier: BSD-3-Clause
// `icp_basin --export DIR` (problem_export.h).
#include "problem_export.h"

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>

#include "point_to_plane.h"

namespace kdereg_bench {
namespace study {
namespace {

// Writes `bytes` to `path` through `path.tmp` and a rename, so no partial file is left behind.
void writeFile(const std::filesystem::path& path, const std::string& bytes) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) throw std::runtime_error("cannot write " + tmp.string());
  const bool written = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  if (std::fclose(f) != 0 || !written) throw std::runtime_error("cannot write " + tmp.string());
  std::filesystem::rename(tmp, path);
}

// The cloud as a NumPy .npy file (format 1.0): little-endian float32, shape (n, 6).
std::string npyOf(const NormalCloud& c) {
  std::string header = "{'descr': '<f4', 'fortran_order': False, 'shape': (" +
                       std::to_string(c.size()) + ", 6), }";
  // Magic (6) + version (2) + length (2) + header + '\n', padded with spaces to a multiple of 64.
  const std::size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header.push_back('\n');
  std::string out("\x93NUMPY\x01\x00", 8);
  out.push_back(static_cast<char>(header.size() & 0xff));
  out.push_back(static_cast<char>(header.size() >> 8));
  out += header;
  for (const auto& p : c) {
    const float row[6] = {p.x, p.y, p.z, p.normal_x, p.normal_y, p.normal_z};
    out.append(reinterpret_cast<const char*>(row), sizeof(row));  // x86-64: little-endian
  }
  return out;
}

std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.17g", v);
  return buf;
}

std::string matrixJson(const Eigen::Isometry3d& T) {
  std::string s = "[";
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) s += (r || c ? ", " : "") + number(T.matrix()(r, c));
  return s + "]";
}

}  // namespace

std::size_t exportProblems(const std::vector<DataSet>& sets, const Options& o) {
  const std::filesystem::path dir(o.export_dir);
  std::filesystem::create_directories(dir);
  std::size_t count = 0;
  for (const DataSet& d : sets) {
    for (const std::string& condition : o.conditions) {
      if (!conditionApplies(d, condition)) continue;
      const std::string cell = d.name + "." + condition;
      std::filesystem::create_directories(dir / cell);
      std::string json = "{\"format\": \"icp_basin problems 1\", \"dataset\": \"" + d.name +
                         "\", \"condition\": \"" + condition + "\", \"bins\": " +
                         std::to_string(o.bins) + ", \"starts\": " + std::to_string(o.starts) +
                         ",\n \"normals\": {\"estimator\": \"pcl::NormalEstimation\", \"k\": " +
                         std::to_string(o.normals_k) + "},\n \"icp\": {\"max_iterations\": " +
                         std::to_string(o.icp_iterations) + ", \"transformation_epsilon\": " +
                         number(o.epsilon) + ", \"max_correspondence_factor\": " +
                         number(o.max_corr) + ", \"rejectors\": [";
      for (std::size_t r = 0; r < o.rejectors.size(); ++r) {
        json += (r ? ", " : "") + std::to_string(o.rejectors[r]);
      }
      json += "]},\n \"problems\": [";
      for (int bin = 0; bin < o.bins; ++bin) {
        for (int start = 0; start < o.starts; ++start) {
          const Trial t = makeTrial(d, condition, bin, o.bins, start, o.points, o.scan_points,
                                    o.scan_noise);
          const std::string stem = "b" + std::to_string(bin) + "_s" + std::to_string(start);
          const std::string source = cell + "/" + stem + "_source.npy";
          const std::string target = cell + "/" + stem + "_target.npy";
          writeFile(dir / source, npyOf(*withNormals(*t.source, o.normals_k)));
          writeFile(dir / target, npyOf(*withNormals(*t.target, o.normals_k)));
          json += std::string(bin || start ? "," : "") + "\n  {\"bin\": " +
                  std::to_string(bin) + ", \"start\": " + std::to_string(start) +
                  ", \"source\": \"" + source + "\", \"target\": \"" + target +
                  "\", \"diagonal\": " + number(t.diagonal) +
                  ", \"max_correspondence_distance\": " + number(o.max_corr * t.diagonal) +
                  ", \"max_rot_deg\": " + number(t.max_rot_deg) +
                  ", \"max_trans\": " + number(t.max_trans) +
                  ",\n   \"T_target_source\": " + matrixJson(t.truth) +
                  ",\n   \"guess\": " + matrixJson(t.guess) + "}";
          ++count;
        }
      }
      json += "\n]}\n";
      writeFile(dir / (cell + ".json"), json);
    }
  }
  return count;
}

}  // namespace study
}  // namespace kdereg_bench

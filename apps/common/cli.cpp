// SPDX-License-Identifier: BSD-3-Clause
#include "cli.h"

#include <sys/stat.h>

#include <Eigen/LU>

#include <cstdarg>
#include <cstdio>
#include <iostream>
#include <new>
#include <sstream>
#include <vector>

#include "kdereg/errors.h"
#include "kdereg/table_reader.h"
#include "kdereg/version.h"
#include "output_file.h"

namespace kdereg::apps {

int runTool(const char* tool, const std::function<int()>& body) {
  try {
    return body();
  } catch (const UsageError& e) {
    std::cerr << tool << ": usage error: " << e.what() << " (see " << tool << " --help)\n";
    return 2;
  } catch (const po::error& e) {
    std::cerr << tool << ": usage error: " << e.what() << " (see " << tool << " --help)\n";
    return 2;
  } catch (const std::bad_alloc&) {
    std::cerr << tool << ": error: out of memory: the input is too large for the memory this process"
              << " may use (memory per pair: docs/RELIABILITY.md); no output was written\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << tool << ": error: " << e.what() << "\n";
    return 1;
  }
}

const char* version() { return KDEREG_VERSION; }

void declareVersion(po::options_description& desc) {
  desc.add_options()("version", "print the tool's name and kdereg's version, then exit");
}

bool printVersionIfAsked(const po::variables_map& vm, const char* argv0) {
  if (vm.count("version") == 0) return false;
  const std::string path = argv0 != nullptr ? argv0 : "kdereg";
  std::cout << path.substr(path.find_last_of('/') + 1) << " " << version() << "\n";
  return true;
}

void stampReport(nlohmann::json& doc, const char* tool) {
  doc["tool"] = tool;
  doc["kdereg_version"] = version();
}

bool parseCommandLine(int argc, char** argv, const std::string& usage,
                      const po::options_description& options,
                      const po::options_description& hidden,
                      const po::positional_options_description& positional,
                      po::variables_map& vm) {
  po::options_description general("General");
  declareVersion(general);
  po::options_description shown;
  shown.add(options).add(general);
  po::options_description all;
  all.add(shown).add(hidden);
  po::store(po::command_line_parser(argc, argv).options(all).positional(positional).run(), vm);
  if (vm.count("help") != 0) {
    std::cout << usage << "\n" << shown << "\n";
    return false;
  }
  if (printVersionIfAsked(vm, argc > 0 ? argv[0] : nullptr)) return false;
  for (unsigned i = 0; i < positional.max_total_count() && i < 16; ++i) {
    const std::string& name = positional.name_for_position(i);
    if (vm.count(name) == 0) throw UsageError("missing argument " + name);
  }
  po::notify(vm);
  return true;
}

void Progress::operator()(const char* format, ...) const {
  if (!verbose_) return;
  std::va_list args;
  va_start(args, format);
  std::fprintf(stderr, "%s: ", tool_);
  std::vfprintf(stderr, format, args);
  std::fputc('\n', stderr);
  va_end(args);
}

std::string formatMatrix(const Eigen::Matrix4d& m) {
  std::string out;
  char buf[64];
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      std::snprintf(buf, sizeof buf, c == 0 ? "%.10g" : " %.10g", m(r, c));
      out += buf;
    }
    out += '\n';
  }
  return out;
}

Eigen::Matrix4d parseRigidMatrix(const std::string& value_or_path) {
  struct stat st {};
  const bool is_file = ::stat(value_or_path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
  TableOptions options;
  options.allow_header = false;
  options.require_finite = true;
  Table table;
  std::string name;
  if (is_file) {
    name = value_or_path;
    table = readTableFile(value_or_path, options);
  } else {
    name = "'" + value_or_path + "'";
    std::istringstream in(value_or_path);
    try {
      table = readTable(in, name, options);
    } catch (const InvalidInput&) {
      throw InvalidInput(name + " is neither a file nor 16 numbers");
    }
  }
  std::vector<double> v;
  for (const auto& row : table.rows) v.insert(v.end(), row.begin(), row.end());
  if (v.size() != 16 || !(table.rows.size() == 1 || table.rows.size() == 4)) {
    throw InvalidInput(name + ": expected 16 numbers (4 rows of 4, or one row of 16), found " +
                       std::to_string(v.size()) + " in " + std::to_string(table.rows.size()) +
                       " rows");
  }
  Eigen::Matrix4d m;
  for (int i = 0; i < 16; ++i) m(i / 4, i % 4) = v[static_cast<std::size_t>(i)];
  const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
  const double ortho = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  const bool bottom = m.row(3).isApprox(Eigen::RowVector4d(0, 0, 0, 1), 0.0) ||
                      (m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() < 1e-12;
  if (!bottom || ortho > 1e-4 || r.determinant() < 0.0) {
    std::ostringstream msg;
    msg << name << ": not a rigid transform (bottom row must be 0 0 0 1, the rotation "
        << "orthonormal with determinant +1; |RᵀR − I| = " << ortho << ")";
    throw InvalidInput(msg.str());
  }
  return m;
}

nlohmann::json matrixJson(const Eigen::Matrix4d& m) {
  nlohmann::json rows = nlohmann::json::array();
  for (int r = 0; r < 4; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2), m(r, 3)});
  return rows;
}

nlohmann::json vectorJson(const Eigen::VectorXd& v) {
  nlohmann::json a = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v(i));
  return a;
}

void writeJsonFile(const std::string& path, const nlohmann::json& doc) {
  writeFileAtomically(path, doc.dump(2) + "\n");
}

}  // namespace kdereg::apps

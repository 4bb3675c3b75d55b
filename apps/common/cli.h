// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Command-line plumbing shared by the tools: option parsing with --help, the exit-code contract,
// 4×4 matrices as text, JSON output and timing.

#include <Eigen/Core>
#include <boost/program_options.hpp>
#include <chrono>
#include <functional>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

namespace kdereg::apps {

namespace po = boost::program_options;

/// A wrong command line (unknown option, bad value); the tool exits with code 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Runs `body` and turns its outcome into the exit code every tool shares: 0 on success, 1 on a bad
/// input or computation error, 2 on a usage error. Errors are one line "TOOL: error: MESSAGE" on
/// stderr.
int runTool(const char* tool, const std::function<int()>& body);

/// kdereg's version ("MAJOR.MINOR.PATCH", from the CMake project version).
const char* version();

/// Declares --version, for a tool that parses its own command line (parseCommandLine adds it).
void declareVersion(po::options_description& desc);

/// If --version was given: prints "NAME VERSION" on stdout (NAME: argv0's file name) and returns
/// true.
bool printVersionIfAsked(const po::variables_map& vm, const char* argv0);

/// Parses argv against `options` plus positionals and --version. Prints "usage" and the options
/// with their defaults for --help, the version for --version, and returns false for either.
/// Throws UsageError on any parse error or a missing positional.
bool parseCommandLine(int argc, char** argv, const std::string& usage,
                      const po::options_description& options,
                      const po::options_description& hidden,
                      const po::positional_options_description& positional,
                      po::variables_map& vm);

/// Four lines of four numbers (row-major, 10 significant digits), each ending in '\n'.
std::string formatMatrix(const Eigen::Matrix4d& m);

/// A rigid 4×4 from 16 numbers (row-major, separated by blanks or commas) or from a file holding
/// them (4 rows of 4 or one row of 16; `#` comments). The bottom row must be 0 0 0 1 and the
/// rotation block orthonormal with determinant +1 (within 1e-4).
/// \throws kdereg::InvalidInput naming the value or file:line
Eigen::Matrix4d parseRigidMatrix(const std::string& value_or_path);

/// The matrix as 4 JSON arrays of 4 numbers (rows).
nlohmann::json matrixJson(const Eigen::Matrix4d& m);
/// The vector as a JSON array.
nlohmann::json vectorJson(const Eigen::VectorXd& v);

/// Sets the members every JSON report starts from: "tool" and "kdereg_version".
void stampReport(nlohmann::json& doc, const char* tool);

/// Writes `doc` (indented) to `path` atomically.
void writeJsonFile(const std::string& path, const nlohmann::json& doc);

/// printf-style progress lines "TOOL: ..." on stderr, printed only when verbose.
class Progress {
 public:
  Progress(const char* tool, bool verbose) : tool_(tool), verbose_(verbose) {}
  bool verbose() const { return verbose_; }
  void operator()(const char* format, ...) const __attribute__((format(printf, 2, 3)));

 private:
  const char* tool_;
  bool verbose_;
};

/// Wall-clock milliseconds since construction or the last reset().
class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  void reset() { start_ = std::chrono::steady_clock::now(); }
  double ms() const {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
        .count();
  }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace kdereg::apps

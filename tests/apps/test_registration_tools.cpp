// SPDX-License-Identifier: BSD-3-Clause
// What kdereg_icp and kdereg_estimate share: no output lost or left half-written on a full disk,
// a read-only filesystem, a kill or no memory; --help with the defaults; every class of bad input
// rejected (exit code, the one stderr line, no output file left); --preset and --version.
#include <pcl/io/pcd_io.h>

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <thread>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "apps/registration_tool_helpers.h"
#include "apps/tool_runner.h"
#include "kdereg/version.h"
#include "test_utils.h"

namespace kdereg {
namespace {

using test::ToolRun;
using namespace test::registration;

// --------------------------------------------------------------------------- faults
// A failed or killed run leaves an existing output file as it was and no temporary behind.
const std::string kCturtle = kData + "cturtle.pcd";

// A tmpfs of `size` mounted on a fresh directory; `ok()` is false where mounting is not permitted
// (not root, or no CAP_SYS_ADMIN in the container), and the test is then skipped.
class SmallFilesystem {
 public:
  SmallFilesystem(const std::string& dir, const std::string& size) : dir_(dir) {
    std::filesystem::create_directories(dir_);
    ok_ = std::system(("mount -t tmpfs -o size=" + size + " tmpfs '" + dir_ + "' 2>/dev/null").c_str()) == 0;
  }
  ~SmallFilesystem() {
    if (ok_) std::system(("umount '" + dir_ + "' 2>/dev/null").c_str());
  }
  bool ok() const { return ok_; }
  bool makeReadOnly() const {
    return std::system(("mount -o remount,ro '" + dir_ + "' 2>/dev/null").c_str()) == 0;
  }
  std::size_t entries() const {
    std::size_t n = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir_)) n += e.path().empty() ? 0 : 1;
    return n;
  }

 private:
  std::string dir_;
  bool ok_ = false;
};

TEST_F(RegistrationTools, DiskFullLeavesTheExistingOutputUntouched) {
  SmallFilesystem fs(path("small"), "64k");
  if (!fs.ok()) GTEST_SKIP() << "cannot mount a tmpfs here (needs root)";
  const std::string out = path("small") + "/moved.pcd";
  std::ofstream(out) << "previous result\n";
  // cturtle moved is ~2.7 MB of binary .pcd: it cannot fit in 64 KiB.
  const ToolRun r = run(kEstimate, kCturtle + " " + kCturtle + " --estimator svd --output " + out);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("moved.pcd"), std::string::npos) << r.err;
  EXPECT_EQ(r.errLines(), 1u) << r.err;
  EXPECT_EQ(test::readWholeFile(out), "previous result\n");
  EXPECT_EQ(fs.entries(), 1u) << "a temporary was left behind";
}

TEST_F(RegistrationTools, ReadOnlyFilesystemLeavesTheExistingOutputUntouched) {
  SmallFilesystem fs(path("ro"), "1m");
  if (!fs.ok()) GTEST_SKIP() << "cannot mount a tmpfs here (needs root)";
  const std::string out = path("ro") + "/m.txt";
  std::ofstream(out) << "previous result\n";
  ASSERT_TRUE(fs.makeReadOnly());
  const ToolRun r = run(kIcp, kBun0 + " " + kBun4 + " --matrix " + out);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.err.find("m.txt"), std::string::npos) << r.err;
  EXPECT_EQ(test::readWholeFile(out), "previous result\n");
  EXPECT_EQ(fs.entries(), 1u);
}

TEST_F(RegistrationTools, KilledMidRunLeavesTheExistingOutputUntouched) {
  // A long KDE ICP on the full cturtle scan from a 10° offset, killed after 0.5 s.
  const std::string out = path("m.txt");
  std::ofstream(out) << "previous result\n";
  write("guess.txt", "0.9848 -0.1736 0 0\n0.1736 0.9848 0 0\n0 0 1 0\n0 0 0 1\n");
  std::vector<std::string> args = {kIcp, kCturtle, kCturtle, "--initial-guess", path("guess.txt"),
                                   "--max-iterations", "200", "--transformation-epsilon", "0",
                                   "--matrix", out, "--json", path("r.json")};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  ASSERT_EQ(::posix_spawn(&pid, kIcp.c_str(), nullptr, nullptr, argv.data(), environ), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(status)) << "the run ended before it was killed; the test needs a longer one";
  EXPECT_EQ(test::readWholeFile(out), "previous result\n");
  EXPECT_FALSE(std::filesystem::exists(path("r.json")));
  EXPECT_EQ(fileCount(), 2u);  // m.txt and guess.txt: no temporaries
}

// Out of memory is a clear error, not an abort: 2e6 pairs with the address space capped at 300 MB
// (measured: it then fails while loading the clouds; 400 MB suffice since the estimator no longer
// copies the pairs, and at 340 MB libgomp cannot create its threads). Not under the sanitizers,
// which need terabytes of address space for their shadow memory.
TEST_F(RegistrationTools, OutOfMemoryIsAClearErrorAndWritesNothing) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "address-space limits do not work under the sanitizers";
#endif
  Cloud big;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  for (int i = 0; i < 2000000; ++i) big.push_back(pcl::PointXYZ(u(rng), u(rng), u(rng)));
  ASSERT_EQ(pcl::io::savePCDFileBinary(path("big.pcd"), big), 0);
  const std::string out = path("m.txt");
  std::ofstream(out) << "previous result\n";
  const std::string cmd = "ulimit -v 300000; '" + kEstimate + "' " + path("big.pcd") + " " +
                          path("big.pcd") + " --matrix " + out + " >'" + path(".stdout") + "' 2>'" +
                          path(".stderr") + "'";
  const int status = std::system(("bash -c \"" + cmd + "\"").c_str());
  const std::string err = test::readWholeFile(path(".stderr"));
  ASSERT_TRUE(WIFEXITED(status)) << "killed by a signal\n" << err;
  EXPECT_EQ(WEXITSTATUS(status), 1) << err;
  EXPECT_NE(err.find("out of memory"), std::string::npos) << err;
  EXPECT_EQ(test::readWholeFile(out), "previous result\n");
}

TEST_F(RegistrationTools, HelpListsTheOptionsWithTheirDefaults) {
  const ToolRun icp = run(kIcp, "--help");
  ASSERT_EQ(icp.code, 0);
  for (const char* o : {"--estimator arg (=kde)", "--max-iterations arg (=50)",
                        "--max-correspondence-distance arg (=0)", "--transformation-epsilon arg (=1e-08)",
                        "--euclidean-fitness-epsilon arg (=0)", "--initial-guess", "--voxel-leaf arg (=0)",
                        "--reject", "--output", "--matrix", "--json", "--weights-pcd",
                        "--kde-iterations arg (=3)", "--bandwidth arg (=0)", "--leave-one-out arg (=on)",
                        // kdereg::Params::icp()
                        "--bandwidth-scale arg (=2)", "--consensus arg (=off)", "--acceptance arg (=on)",
                        "--acceptance-threshold arg (=3.5)", "--density-evaluator arg (=auto)",
                        "--weight-cap arg (=0)", "--preset arg (=icp)", "--version"}) {
    EXPECT_NE(icp.out.find(o), std::string::npos) << o;
  }
  const ToolRun est = run(kEstimate, "--help");
  ASSERT_EQ(est.code, 0);
  // kdereg::Params{}
  for (const char* o : {"--correspondences", "--estimator arg (=kde)", "--json", "--weights-pcd",
                        "--bandwidth-scale arg (=1)", "--consensus arg (=on)",
                        "--acceptance-threshold arg (=6)", "--preset arg (=default)"}) {
    EXPECT_NE(est.out.find(o), std::string::npos) << o;
  }
}

// --------------------------------------------------------------------------- bad input

struct BadInput {
  const char* name;
  const char* tool;  // "icp" or "estimate"
  std::string args;  // {dir} is the scratch directory, {data} the bundled data
  const char* message;
  int code = 1;  // 2 for a usage error
};

void PrintTo(const BadInput& c, std::ostream* os) { *os << c.name; }

std::string expand(std::string s, const std::string& dir) {
  for (const auto& [key, value] : {std::pair<std::string, std::string>{"{dir}", dir},
                                   std::pair<std::string, std::string>{"{data}", kData}}) {
    for (std::size_t at = s.find(key); at != std::string::npos; at = s.find(key)) {
      s.replace(at, key.size(), value);
    }
  }
  return s;
}

class BadInputs : public test::ToolTest, public ::testing::WithParamInterface<BadInput> {
 protected:
  void SetUp() override {
    test::ToolTest::SetUp();
    write("garbage.pcd", "this is not\na point cloud\n");
    write("noxyz.pcd", "VERSION 0.7\nFIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                       "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n1 2 3\n4 5 6\n7 8 9\n");
    write("allnan.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                        "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\nnan nan nan\nnan 1 2\n3 nan 4\n");
    write("fewer.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                       "WIDTH 5\nHEIGHT 1\nPOINTS 5\nDATA ascii\n0 0 0\n1 0 0\nnan 0 0\n0 1 0\n"
                       "0 0 nan\n");
    // Found by fuzz_pcd: PCL reads a 2-byte F field, then writes it back as SIZE 0.
    write("half_float.pcd", "VERSION 0.7\nFIELDS x y z w\nSIZE 4 4 4 2\nTYPE F F F F\nCOUNT 1 1 1 1\n"
                            "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n0 0 0 1\n1 0 0 1\n0 1 0 1\n");
    write("ascii_short.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                             "WIDTH 5\nHEIGHT 1\nPOINTS 5\nDATA ascii\n0 0 0\n1 0 0\n");
    // A binary cloud cut short in its data.
    pcl::PointCloud<pcl::PointXYZ> bun4;
    pcl::io::loadPCDFile(kData + "bun4.pcd", bun4);
    pcl::io::savePCDFileBinary(path("bin.pcd"), bun4);
    const std::string bin = test::readWholeFile(path("bin.pcd"));
    write("truncated.pcd", bin.substr(0, bin.size() / 2));
    // Found by fuzz_pcd: a few hundred bytes announcing 1.3 GB made PCL allocate it.
    pcl::io::savePCDFileBinaryCompressed(path("packed.pcd"), bun4);
    std::string packed = test::readWholeFile(path("packed.pcd"));
    const std::size_t sizes_at = packed.find("DATA binary_compressed\n") + 23;
    const std::uint32_t huge = 0x50000000u;
    std::memcpy(&packed[sizes_at + 4], &huge, sizeof huge);
    write("packed_huge.pcd", packed);
    write("packed_short.pcd", packed.substr(0, sizes_at + 300));
    std::filesystem::remove(path("packed.pcd"));
    write("ascii_huge.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                            "WIDTH 100000000000\nHEIGHT 1\nPOINTS 100000000000\nDATA ascii\n0 0 0\n");
    // Found by fuzz_pcd: binary data whose first line PCL's header parser takes for a header line.
    write("data_like_header.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
                                  "COUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n"
                                  "WIDTH 9\n" + std::string(4, '\0'));
    // Found by fuzz_pcd: PCL's header parser stops at a blank line, reports success with no
    // fields, and PCDReader::read then crashes (SEGV).
    write("blank_line.pcd", "VERSION 0.7\r\n\r\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                            "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
    // Found by fuzz_pcd: a second FIELDS/SIZE block; PCL's reader resets the types to float32 at
    // the second FIELDS, so the cloud it reads differs from both blocks (and from its copy).
    write("repeated_fields.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 8 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                                 "WIDTH 1\nHEIGHT 1\nFIELDS x y z\nSIZE 8 8 4\nPOINTS 1\n"
                                 "DATA ascii\n1 2 3\n");
    write("type_before_size.pcd", "VERSION 0.7\nFIELDS x y z\nTYPE F F F\nSIZE 4 4 4\nCOUNT 1 1 1\n"
                                  "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n");
    // Found by fuzz_pcd: PCL splits TYPE at spaces only, so a form feed made a type '\f'.
    write("form_feed.pcd", "VERSION 0.7\nFIELDS x y z w\nSIZE 4 4 4 4\nTYPE F F F\fU\n"
                           "COUNT 1 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3 4\n");
    write("out_of_range.txt", "0 0\n1 1\n397 2\n");
    write("two_pairs.txt", "0 0\n1 1\n");
    write("nan_pairs.txt", "0 0\n1 1\n2 2\n4 4\n");
    write("fractional.txt", "0 0\n1.5 1\n2 2\n");
    write("existing.json", "old content\n");
  }
};

TEST_P(BadInputs, OneStderrLineNonZeroExitAndNoOutputFile) {
  const BadInput& c = GetParam();
  const std::size_t files_before = fileCount();
  const std::string exe = std::string(c.tool) == "icp" ? kIcp : kEstimate;
  const ToolRun r = run(exe, expand(c.args, dir_.string()) + " --output " + path("new.pcd") +
                                 " --json " + path("existing.json"));
  EXPECT_EQ(r.code, c.code) << r.err;
  EXPECT_EQ(r.errLines(), 1u) << r.err;
  EXPECT_NE(r.err.find(c.message), std::string::npos) << "stderr: " << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_EQ(fileCount(), files_before) << "an output or temporary file was left";
  EXPECT_EQ(test::readWholeFile(path("existing.json")), "old content\n");
}

const BadInput kBadInputs[] = {
    {"IcpMissingSource", "icp", "{dir}/missing.pcd {data}bun4.pcd", "missing.pcd: cannot open"},
    {"IcpMissingTarget", "icp", "{data}bun0.pcd {dir}/missing.pcd", "missing.pcd: cannot open"},
    {"IcpGarbage", "icp", "{dir}/garbage.pcd {data}bun4.pcd", "garbage.pcd:1: not a valid PCD header"},
    {"IcpTruncatedBinary", "icp", "{data}bun0.pcd {dir}/truncated.pcd", "truncated.pcd: corrupt PCD data"},
    {"IcpTruncatedAscii", "icp", "{dir}/ascii_short.pcd {data}bun4.pcd", "ascii_short.pcd: corrupt PCD data"},
    {"IcpHalfFloatField", "icp", "{dir}/half_float.pcd {data}bun4.pcd",
     "half_float.pcd:9: not a valid PCD header: field w has TYPE F with SIZE 2"},
    {"IcpCompressedSizeLie", "icp", "{dir}/packed_huge.pcd {data}bun4.pcd",
     "packed_huge.pcd: corrupt PCD data: the compressed block unpacks to 1342177280 bytes"},
    {"IcpCompressedShort", "icp", "{dir}/packed_short.pcd {data}bun4.pcd",
     "packed_short.pcd: corrupt PCD data: the compressed block announces"},
    {"IcpAsciiPointsLie", "icp", "{dir}/ascii_huge.pcd {data}bun4.pcd",
     "ascii_huge.pcd: corrupt PCD data: 100000000000 points of 3 values need at least"},
    {"IcpDataLikeHeader", "icp", "{dir}/data_like_header.pcd {data}bun4.pcd",
     "data_like_header.pcd: corrupt PCD data: the data after DATA begins like a WIDTH header line"},
    {"IcpBlankHeaderLine", "icp", "{dir}/blank_line.pcd {data}bun4.pcd",
     "blank_line.pcd:2: not a valid PCD header: a blank line before DATA"},
    {"IcpRepeatedHeaderLine", "icp", "{dir}/repeated_fields.pcd {data}bun4.pcd",
     "repeated_fields.pcd:8: not a valid PCD header: FIELDS out of order"},
    {"IcpHeaderLineOutOfOrder", "icp", "{dir}/type_before_size.pcd {data}bun4.pcd",
     "type_before_size.pcd:4: not a valid PCD header: SIZE out of order"},
    {"IcpControlCharacterInHeader", "icp", "{dir}/form_feed.pcd {data}bun4.pcd",
     "form_feed.pcd:4: not a valid PCD header: control character 12 in a header line"},
    {"IcpNoXyz", "icp", "{dir}/noxyz.pcd {data}bun4.pcd", "noxyz.pcd: no x y z fields (the file has: a b c)"},
    {"IcpEmptyAfterNaN", "icp", "{data}bun0.pcd {dir}/allnan.pcd", "allnan.pcd: no finite points"},
    {"IcpNoCorrespondences", "icp", "{data}bun0.pcd {data}bun4.pcd --max-correspondence-distance 1e-9",
     "fewer than 3 usable correspondences"},
    {"IcpUnwritableOutput", "icp", "{data}bun0.pcd {data}bun4.pcd --matrix {dir}/no/such/dir/m.txt",
     "cannot write to directory"},
    {"IcpBadOption", "icp", "{data}bun0.pcd {data}bun4.pcd --reject median:x", "median:x", 2},
    {"IcpTwoPhaseWithSvd", "icp", "{data}bun0.pcd {data}bun4.pcd --two-phase --estimator svd",
     "--two-phase needs a KDE estimator", 2},
    {"IcpBadBandwidthScale", "icp", "{data}bun0.pcd {data}bun4.pcd --bandwidth-scale 0",
     "--bandwidth-scale must be > 0", 2},
    {"IcpBadEvaluator", "icp", "{data}bun0.pcd {data}bun4.pcd --density-evaluator fast",
     "--density-evaluator must be auto, exact or binned", 2},
    {"IcpBadAcceptance", "icp", "{data}bun0.pcd {data}bun4.pcd --acceptance maybe", "acceptance", 2},
    {"EstimateBadThreshold", "estimate", "{data}bun0.pcd {data}bun0.pcd --acceptance-threshold -1",
     "--acceptance-threshold must be > 0", 2},
    {"EstimateMissing", "estimate", "{dir}/missing.pcd {data}bun0.pcd", "missing.pcd: cannot open"},
    {"EstimateGarbage", "estimate", "{data}bun0.pcd {dir}/garbage.pcd", "not a valid PCD header"},
    {"EstimateNoXyz", "estimate", "{dir}/noxyz.pcd {dir}/noxyz.pcd", "no x y z fields"},
    {"EstimateEmptyAfterNaN", "estimate", "{dir}/allnan.pcd {dir}/allnan.pcd", "no finite points"},
    {"EstimateIndexOutOfRange", "estimate", "{data}bun0.pcd {data}bun0.pcd -c {dir}/out_of_range.txt",
     "out_of_range.txt:3: source index 397 is outside"},
    {"EstimateFractionalIndex", "estimate", "{data}bun0.pcd {data}bun0.pcd -c {dir}/fractional.txt",
     "fractional.txt:2: source index 1.5 is not a non-negative integer"},
    {"EstimateMissingPairFile", "estimate", "{data}bun0.pcd {data}bun0.pcd -c {dir}/none.txt", "none.txt"},
    {"EstimateTwoPairs", "estimate", "{data}bun0.pcd {data}bun0.pcd -c {dir}/two_pairs.txt",
     "only 2 usable pairs (2 given"},
    {"EstimateNaNPairs", "estimate", "{dir}/fewer.pcd {dir}/fewer.pcd -c {dir}/nan_pairs.txt",
     "only 2 usable pairs (4 given, 2 with a NaN or infinite point)"},
    {"EstimateSizeMismatch", "estimate", "{data}bun0.pcd {data}bun4.pcd", "must have equal sizes"},
    {"EstimateUnwritableOutput", "estimate", "{data}bun0.pcd {data}bun0.pcd --weights-pcd {dir}/no/w.pcd",
     "cannot write to directory"},
};

INSTANTIATE_TEST_SUITE_P(Tools, BadInputs, ::testing::ValuesIn(kBadInputs),
                         [](const ::testing::TestParamInfo<BadInput>& info) {
                           return std::string(info.param.name);
                         });

// --------------------------------------------------------------------------- --preset, --version

TEST_F(RegistrationTools, PresetContradictingTheSvdEstimatorIsAUsageError) {
  const ToolRun est = run(kEstimate, kBun0 + " " + kBun0 + " --estimator svd --preset paper");
  EXPECT_EQ(est.code, 2);
  EXPECT_NE(est.err.find("--estimator svd"), std::string::npos) << est.err;
  const ToolRun icp = run(kIcp, kBun0 + " " + kBun4 + " --estimator svd --preset icp");
  EXPECT_EQ(icp.code, 2);
  const ToolRun bad = run(kEstimate, kBun0 + " " + kBun0 + " --preset robust");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("default, paper, least-squares, high-breakdown or icp"), std::string::npos)
      << bad.err;
  EXPECT_EQ(bad.errLines(), 1u);
}

// A preset sets every KDE option; an option given explicitly overrides the preset's value.
TEST_F(RegistrationTools, PresetSetsTheKdeOptionsAndExplicitOptionsOverrideIt) {
  const ToolRun paper = run(kEstimate, kBun0 + " " + kBun0 + " --preset paper --kde-iterations 5" +
                                           " --json " + path("paper.json"));
  ASSERT_EQ(paper.code, 0) << paper.err;
  const nlohmann::json e = loadJson(path("paper.json")).at("estimator");
  EXPECT_EQ(e.at("preset"), "paper");
  EXPECT_EQ(e.at("kde_iterations"), 5);          // given
  EXPECT_EQ(e.at("leave_one_out"), false);       // Params::paper()
  EXPECT_EQ(e.at("consensus"), false);
  EXPECT_EQ(e.at("acceptance"), false);
  const ToolRun icp = run(kIcp, kBun0 + " " + kBun4 + " --max-correspondence-distance 0.05" +
                                    " --preset default --json " + path("icp.json"));
  ASSERT_EQ(icp.code, 0) << icp.err;
  const nlohmann::json i = loadJson(path("icp.json")).at("estimator");
  EXPECT_EQ(i.at("preset"), "default");
  EXPECT_EQ(i.at("consensus"), true);             // Params{}, not the tool's Params::icp()
  EXPECT_EQ(i.at("bandwidth_scale"), 1.0);
  EXPECT_EQ(i.at("acceptance_threshold"), 6.0);
}

TEST_F(RegistrationTools, VersionIsPrintedAndInEveryJsonReport) {
  for (const std::string& exe : {kIcp, kEstimate}) {
    const ToolRun v = run(exe, "--version");
    EXPECT_EQ(v.code, 0) << v.err;
    const std::string name = exe.substr(exe.find_last_of('/') + 1);
    EXPECT_EQ(v.out, name + " " + KDEREG_VERSION + "\n");
    EXPECT_NE(run(exe, "--help").out.find("--version"), std::string::npos);
  }
  ASSERT_EQ(run(kIcp, kBun0 + " " + kBun4 + " --json " + path("icp.json")).code, 0);
  ASSERT_EQ(run(kEstimate, kBun0 + " " + kBun0 + " --json " + path("est.json")).code, 0);
  for (const char* f : {"icp.json", "est.json"}) {
    EXPECT_EQ(loadJson(path(f)).at("kdereg_version"), KDEREG_VERSION) << f;
  }
}

}  // namespace
}  // namespace kdereg

// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: arbitrary bytes as a .pcd file, read the way every tool reads one
// (apps/common/cloud_io: our header check, then PCL's PCDReader). Each input must either throw
// kdereg::InvalidInput or give a cloud whose invariants hold: at least one point and one finite
// point, a coordinate per point, enough data bytes for every point. An accepted cloud is then
// written back the way kdereg_icp writes its output (saveTransformedCloud, identity transform) and
// read again: the same size, organization, fields and exactly the same coordinates.
//
// PCL itself is not instrumented (Debian's build): its code gets no coverage feedback and ASan
// sees its heap accesses only through the intercepted libc calls.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "cloud_io.h"
#include "kdereg/errors.h"

namespace {

std::string scratchDir() {
  const char* shm = "/dev/shm";
  return access(shm, W_OK) == 0 ? shm : "/tmp";
}

const std::string& inputPath() {
  static const std::string p = scratchDir() + "/kdereg_fuzz_pcd." + std::to_string(getpid()) + ".pcd";
  return p;
}

const std::string& outputPath() {
  static const std::string p = scratchDir() + "/kdereg_fuzz_pcd." + std::to_string(getpid()) + ".out.pcd";
  return p;
}

void writeInput(const uint8_t* data, size_t size) {
  std::FILE* f = std::fopen(inputPath().c_str(), "wb");
  if (f == nullptr) std::abort();
  if (size > 0 && std::fwrite(data, 1, size, f) != size) std::abort();
  if (std::fclose(f) != 0) std::abort();
}

void check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz_pcd: invariant violated: %s\n", what);
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  writeInput(data, size);
  kdereg::apps::LoadedCloud cloud;
  try {
    cloud = kdereg::apps::loadCloud(inputPath());
  } catch (const kdereg::InvalidInput&) {
    return 0;
  }
  const std::size_t n = static_cast<std::size_t>(cloud.blob.width) * cloud.blob.height;
  check(n > 0, "an accepted cloud has points");
  check(cloud.size() == n, "one coordinate column per point");
  check(cloud.finite > 0 && cloud.finite <= n, "finite count in 1..n");
  check(cloud.blob.data.size() >= n * cloud.blob.point_step, "data bytes for every point");
  std::size_t finite = 0;
  for (std::size_t i = 0; i < n; ++i) finite += cloud.isFinite(i) ? 1 : 0;
  check(finite == cloud.finite, "finite count matches the coordinates");
  check(kdereg::apps::finitePoints(cloud)->size() == cloud.finite, "finitePoints size");

  // Round trip through the tools' writer.
  try {
    kdereg::apps::saveTransformedCloud(outputPath(), cloud, Eigen::Isometry3d::Identity());
  } catch (const kdereg::InvalidInput&) {
    // A blob PCL cannot describe as a header (reported as an error, never a broken file).
    check(access(outputPath().c_str(), F_OK) != 0, "no output file after a write error");
    return 0;
  }
  const kdereg::apps::LoadedCloud back = kdereg::apps::loadCloud(outputPath());
  check(back.blob.width == cloud.blob.width && back.blob.height == cloud.blob.height,
        "round trip keeps width and height");
  check(back.blob.fields.size() == cloud.blob.fields.size(), "round trip keeps the fields");
  check(back.finite == cloud.finite, "round trip keeps the finite count");
  for (std::size_t i = 0; i < n; ++i) {
    if (!cloud.isFinite(i)) continue;
    const auto a = cloud.points.col(static_cast<Eigen::Index>(i));
    const auto b = back.points.col(static_cast<Eigen::Index>(i));
    check(a == b, "round trip keeps the coordinates exactly");
  }
  std::remove(outputPath().c_str());
  return 0;
}

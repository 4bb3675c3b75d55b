// SPDX-License-Identifier: BSD-3-Clause
#include "cloud_io.h"

#include <pcl/PCLPointField.h>
#include <pcl/common/io.h>
#include <pcl/io/pcd_io.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>

#include "kdereg/errors.h"
#include "output_file.h"

namespace kdereg::apps {
namespace {

// Byte offset and type of one scalar field, or a null field when absent.
struct Field {
  const pcl::PCLPointField* field = nullptr;
  bool isDouble() const { return field->datatype == pcl::PCLPointField::FLOAT64; }
};

std::string fieldNames(const pcl::PCLPointCloud2& blob) {
  std::string names;
  for (const auto& f : blob.fields) {
    if (f.name == "_") continue;
    names += (names.empty() ? "" : " ") + f.name;
  }
  return names.empty() ? "none" : names;
}

Field findField(const pcl::PCLPointCloud2& blob, const std::string& name) {
  const int i = pcl::getFieldIndex(blob, name);
  return i < 0 ? Field{} : Field{&blob.fields[static_cast<std::size_t>(i)]};
}

bool isFloatingScalar(const pcl::PCLPointField& f) {
  return (f.datatype == pcl::PCLPointField::FLOAT32 || f.datatype == pcl::PCLPointField::FLOAT64) &&
         f.count <= 1;
}

double readScalar(const std::uint8_t* point, const Field& f) {
  if (f.isDouble()) {
    double v;
    std::memcpy(&v, point + f.field->offset, sizeof v);
    return v;
  }
  float v;
  std::memcpy(&v, point + f.field->offset, sizeof v);
  return static_cast<double>(v);
}

void writeScalar(std::uint8_t* point, const Field& f, double value) {
  if (f.isDouble()) {
    std::memcpy(point + f.field->offset, &value, sizeof value);
  } else {
    const auto v = static_cast<float>(value);
    std::memcpy(point + f.field->offset, &v, sizeof v);
  }
}

// The x y z (or normal_x ...) fields of a blob, all present and floating point, or none.
bool vectorFields(const pcl::PCLPointCloud2& blob, const char* const names[3], Field out[3]) {
  for (int k = 0; k < 3; ++k) {
    out[k] = findField(blob, names[k]);
    if (out[k].field == nullptr || !isFloatingScalar(*out[k].field)) return false;
  }
  return true;
}

// PCL's header parser does not stop at DATA: it reads on while a line starts with a keyword
// (pcl::PCDReader::readHeader matches by prefix and skips empty and comment lines), so data bytes
// that begin like a header line silently change the header it reads (found by fuzz_pcd). Returns
// the keyword PCL would take the first data line for, or "" when PCL stops at it. `next` yields
// the data bytes one at a time and -1 at the end; only a line's first token is kept, so a long
// binary "line" costs no memory.
template <class Next>
std::string headerKeywordInData(Next next) {
  static const char* const kKeywords[] = {"FIELDS", "COLUMNS", "SIZE",   "TYPE",  "COUNT",
                                          "WIDTH",  "HEIGHT",  "VIEWPOINT", "POINTS", "DATA"};
  const auto space = [](int c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; };
  for (;;) {
    int c = next();
    if (c < 0) return "";
    if (c == '\n') continue;  // an empty line
    while (space(c)) c = next();
    if (c < 0 || c == '\n') return "";  // a blank line ends PCL's header
    std::string token;
    while (c >= 0 && c != '\n' && !space(c) && token.size() < 9) {
      token += static_cast<char>(c);
      c = next();
    }
    for (const char* k : kKeywords) {
      if (token.compare(0, std::strlen(k), k) == 0) return k;
    }
    if (token[0] != '#' && token.compare(0, 7, "VERSION") != 0) return "";
    while (c >= 0 && c != '\n') c = next();  // a comment or VERSION line: PCL reads on
  }
}

// The place of a header keyword in the PCD format's fixed order, or -1 for a line that is no
// keyword (refused later).
int keywordRank(const std::string& key) {
  static const char* const kOrder[] = {"VERSION", "FIELDS", "SIZE",      "TYPE",   "COUNT",
                                       "WIDTH",   "HEIGHT", "VIEWPOINT", "POINTS", "DATA"};
  for (int i = 0; i < 10; ++i) {
    if (key == kOrder[i]) return i;
  }
  return -1;
}

// PCL's reader trusts the header (it crashes on some garbage files), so the header is checked
// first: the keywords in order up to DATA, matching field counts, and for binary data the size.
void checkPcdHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InvalidInput(path + ": cannot open: " + std::strerror(errno));
  const auto fail = [&](int line, const std::string& what) {
    throw InvalidInput(path + ":" + std::to_string(line) + ": not a valid PCD header: " + what);
  };
  const auto positive = [](const std::string& t, long long& v) {
    if (t.empty() || t.find_first_not_of("0123456789") != std::string::npos || t.size() > 12) {
      return false;
    }
    v = std::stoll(t);
    return true;
  };
  std::vector<std::string> fields, sizes, types, counts;
  long long width = -1, height = 1, points = -1;
  int last_rank = -1;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (number > 1000) break;
    if (line.empty()) continue;  // PCL skips empty lines ...
    if (line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string key;
    if (!(words >> key)) {
      // ... but ends the header at a blank one ("\r", spaces), then crashed on what it had read
      // (a SEGV in PCDReader::read, found by fuzz_pcd).
      fail(number, "a blank line before DATA (PCL's reader would end the header there)");
    }
    if (key[0] == '#') continue;
    // PCL splits FIELDS and TYPE at spaces, tabs and CRs only, the numbers at any white space, so
    // a form feed or vertical tab inside a line ("TYPE F F F\fU") makes PCL read another header
    // than the one checked here (found by fuzz_pcd: a type '\f' that PCL wrote back as SIZE 0).
    const auto control = std::find_if(line.begin(), line.end(), [](char c) {
      const auto u = static_cast<unsigned char>(c);
      return (u < 0x20 && c != '\t' && c != '\r') || u == 0x7f;
    });
    if (control != line.end()) {
      fail(number, "control character " + std::to_string(static_cast<unsigned char>(*control)) +
                       " in a header line (only spaces and tabs may separate the values)");
    }
    std::vector<std::string> values;
    for (std::string w; words >> w;) values.push_back(w);
    // The PCD format fixes the order of the header lines, each at most once. PCL's reader does not
    // check it, and a repeated or misplaced line makes it describe the data differently from what
    // the lines say one by one (a second FIELDS resets every type to float32; TYPE before SIZE has
    // no size to go by): found by fuzz_pcd, a cloud whose written-back copy re-read with other
    // fields. So a line must come after every line of a lower rank and only once.
    const auto rank = keywordRank(key);
    if (rank >= 0) {
      if (rank <= last_rank) {
        fail(number, key.substr(0, 40) + " " + (rank == last_rank ? "repeated" : "out of order") +
                         " (the header lines are VERSION, FIELDS, SIZE, TYPE, COUNT, WIDTH, HEIGHT, "
                         "VIEWPOINT, POINTS, DATA, each once and in this order)");
      }
      last_rank = rank;
    }
    if (key == "VERSION" || key == "VIEWPOINT") continue;
    if (key == "FIELDS") {
      fields = values;
    } else if (key == "SIZE") {
      sizes = values;
      for (const auto& v : values) {
        if (v != "1" && v != "2" && v != "4" && v != "8") fail(number, "SIZE " + v + " is not 1, 2, 4 or 8");
      }
    } else if (key == "TYPE") {
      types = values;
      for (const auto& v : values) {
        if (v != "F" && v != "I" && v != "U" && v != "B") {
          fail(number, "TYPE " + v + " is not F, I, U or B");
        }
      }
    } else if (key == "COUNT") {
      counts = values;
      long long c = 0;
      for (const auto& v : values) {
        if (!positive(v, c) || c < 1) fail(number, "COUNT " + v + " is not a positive integer");
      }
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      long long v = 0;
      if (values.size() != 1 || !positive(values[0], v)) {
        fail(number, key + " needs one non-negative integer");
      }
      (key == "WIDTH" ? width : key == "HEIGHT" ? height : points) = v;
    } else if (key == "DATA") {
      const std::string kind = values.empty() ? "" : values[0];
      if (kind != "ascii" && kind != "binary" && kind != "binary_compressed") {
        fail(number, "DATA must be ascii, binary or binary_compressed");
      }
      if (fields.empty()) fail(number, "no FIELDS line before DATA");
      if (sizes.size() != fields.size() || types.size() != fields.size() ||
          (!counts.empty() && counts.size() != fields.size())) {
        fail(number, "FIELDS, SIZE, TYPE and COUNT list different numbers of entries");
      }
      // Only the pairs PCL has a type for (pcl::getFieldType); PCL reads any other pair, but writes
      // it back as SIZE 0, so a tool would produce a file nothing can read (found by fuzz_pcd).
      for (std::size_t i = 0; i < fields.size(); ++i) {
        const std::string& t = types[i];
        const std::string& z = sizes[i];
        const bool known = t == "F" ? (z == "4" || z == "8") : t == "B" ? z == "1" : true;
        if (!known) {
          fail(number, "field " + fields[i].substr(0, 40) + " has TYPE " + t + " with SIZE " + z +
                           " (F needs SIZE 4 or 8, B needs SIZE 1)");
        }
      }
      if (width < 0 || points < 0) fail(number, "WIDTH or POINTS is missing");
      if (width * height != points) {
        fail(number, "WIDTH x HEIGHT = " + std::to_string(width * height) + " but POINTS = " +
                         std::to_string(points));
      }
      // PCL sizes its buffers from the header before it reads a byte of data, so a short file
      // announcing many points would make it allocate gigabytes (found by fuzz_pcd): the data
      // present must be able to hold the points announced.
      long long point_size = 0, value_count = 0;
      for (std::size_t i = 0; i < fields.size(); ++i) {
        const long long count = counts.empty() ? 1 : std::stoll(counts[i]);
        point_size += std::stoll(sizes[i]) * count;
        value_count += count;
      }
      const auto corrupt = [&](const std::string& what) {
        throw InvalidInput(path + ": corrupt PCD data: " + what);
      };
      const std::streamoff data_start = in.tellg();
      const std::string keyword = headerKeywordInData([&] { return in.get(); });
      if (!keyword.empty()) {
        corrupt("the data after DATA begins like a " + keyword +
                " header line, which PCL's reader would take as part of the header");
      }
      in.clear();
      in.seekg(0, std::ios::end);
      const long long have = static_cast<long long>(in.tellg() - data_start);
      const long double need_exact = static_cast<long double>(point_size) * points;
      if (need_exact > 4e18L) {
        corrupt(std::to_string(points) + " points of " + std::to_string(point_size) +
                " bytes are more than any file can hold");
      }
      const auto need = static_cast<long long>(need_exact);  // values <= point_size: no overflow below
      if (kind == "binary" && have < need) {
        corrupt("binary data of " + std::to_string(points) + " points needs " +
                std::to_string(need) + " bytes, the file has " + std::to_string(have));
      }
      if (kind == "ascii" && points > 0 && have < 2 * value_count * points - 1) {
        corrupt(std::to_string(points) + " points of " + std::to_string(value_count) +
                " values need at least " + std::to_string(2 * value_count * points - 1) +
                " bytes of text, the file has " + std::to_string(have));
      }
      if (kind == "binary_compressed") {
        // uint32 compressed size, uint32 uncompressed size, then the LZF stream, whose output is
        // at most 88 times its size.
        std::uint32_t sizes_le[2] = {0, 0};
        in.clear();
        in.seekg(data_start);
        if (have < 8 || !in.read(reinterpret_cast<char*>(sizes_le), sizeof sizes_le)) {
          corrupt("binary_compressed data without its 8-byte size header");
        }
        const long long compressed = sizes_le[0], uncompressed = sizes_le[1];
        if (compressed + 8 > have) {
          corrupt("the compressed block announces " + std::to_string(compressed) +
                  " bytes, the file has " + std::to_string(have - 8));
        }
        if (uncompressed != need) {
          corrupt("the compressed block unpacks to " + std::to_string(uncompressed) +
                  " bytes, " + std::to_string(points) + " points need " + std::to_string(need));
        }
        if (uncompressed > 88 * compressed) {
          corrupt(std::to_string(compressed) + " compressed bytes cannot hold " +
                  std::to_string(uncompressed) + " (LZF expands at most 88 times)");
        }
      }
      return;
    } else {
      fail(number, "unexpected '" + key.substr(0, 40) + "' (expected VERSION, FIELDS, SIZE, TYPE, "
                   "COUNT, WIDTH, HEIGHT, VIEWPOINT, POINTS or DATA)");
    }
  }
  throw InvalidInput(path + ": not a valid PCD header: no DATA line");
}

constexpr const char* kXyz[3] = {"x", "y", "z"};
constexpr const char* kNormal[3] = {"normal_x", "normal_y", "normal_z"};

}  // namespace

LoadedCloud loadCloud(const std::string& path) {
  checkPcdHeader(path);
  LoadedCloud cloud;
  cloud.path = path;
  pcl::PCDReader reader;
  int version = 0, data_type = 0;
  unsigned int data_idx = 0;
  if (reader.readHeader(path, cloud.blob, cloud.origin, cloud.orientation, version, data_type,
                        data_idx) < 0) {
    throw InvalidInput(path + ": not a PCD file (the header is missing or malformed)");
  }
  const std::size_t announced = static_cast<std::size_t>(cloud.blob.width) * cloud.blob.height;
  if (reader.read(path, cloud.blob, cloud.origin, cloud.orientation, version) < 0) {
    std::ostringstream msg;
    msg << path << ": corrupt PCD data: the header announces " << announced
        << " points that could not be read";
    throw InvalidInput(msg.str());
  }
  const std::size_t n = static_cast<std::size_t>(cloud.blob.width) * cloud.blob.height;
  if (cloud.blob.data.size() < n * cloud.blob.point_step) {
    std::ostringstream msg;
    msg << path << ": corrupt PCD data: " << cloud.blob.data.size() << " bytes for " << n
        << " points of " << cloud.blob.point_step << " bytes";
    throw InvalidInput(msg.str());
  }

  Field xyz[3];
  for (int k = 0; k < 3; ++k) {
    xyz[k] = findField(cloud.blob, kXyz[k]);
    if (xyz[k].field == nullptr) {
      throw InvalidInput(path + ": no x y z fields (the file has: " + fieldNames(cloud.blob) + ")");
    }
    if (!isFloatingScalar(*xyz[k].field)) {
      throw InvalidInput(path + ": field " + kXyz[k] +
                         " is not a single float or double (TYPE F, SIZE 4 or 8, COUNT 1)");
    }
  }

  cloud.points.resize(3, static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint8_t* p = cloud.blob.data.data() + i * cloud.blob.point_step;
    bool finite = true;
    for (int k = 0; k < 3; ++k) {
      const double v = readScalar(p, xyz[k]);
      cloud.points(k, static_cast<Eigen::Index>(i)) = v;
      finite = finite && std::isfinite(v);
    }
    if (finite) ++cloud.finite;
  }
  if (n == 0) throw InvalidInput(path + ": the cloud has no points");
  if (cloud.finite == 0) {
    throw InvalidInput(path + ": no finite points (all " + std::to_string(n) +
                       " have a NaN or infinite coordinate)");
  }
  return cloud;
}

nlohmann::json cloudJson(const LoadedCloud& cloud) {
  return {{"path", cloud.path},
          {"points", cloud.size()},
          {"nonfinite", cloud.nonfinite()},
          {"fields", fieldNames(cloud.blob)},
          {"width", cloud.blob.width},
          {"height", cloud.blob.height}};
}

std::string nonFiniteNote(const LoadedCloud& cloud) {
  if (cloud.nonfinite() == 0) return {};
  return cloud.path + ": dropped " + std::to_string(cloud.nonfinite()) + " of " +
         std::to_string(cloud.size()) + " points with a NaN or infinite coordinate";
}

bool fileNormals(const LoadedCloud& cloud, Points& normals) {
  Field normal[3];
  if (!vectorFields(cloud.blob, kNormal, normal)) return false;
  normals.resize(3, static_cast<Eigen::Index>(cloud.size()));
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const std::uint8_t* p = cloud.blob.data.data() + i * cloud.blob.point_step;
    for (int k = 0; k < 3; ++k) normals(k, static_cast<Eigen::Index>(i)) = readScalar(p, normal[k]);
  }
  return true;
}

pcl::PointCloud<pcl::PointXYZ>::Ptr finitePoints(const LoadedCloud& cloud,
                                                 std::vector<std::size_t>* indices) {
  auto out = pcl::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  out->reserve(cloud.finite);
  if (indices != nullptr) {
    indices->clear();
    indices->reserve(cloud.finite);
  }
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (!cloud.isFinite(i)) continue;
    const auto p = cloud.points.col(static_cast<Eigen::Index>(i)).cast<float>();
    out->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
    if (indices != nullptr) indices->push_back(i);
  }
  return out;
}

void writeBinaryPcd(const std::string& path, const pcl::PCLPointCloud2& blob,
                    const Eigen::Vector4f& origin, const Eigen::Quaternionf& orientation) {
  pcl::PCDWriter writer;
  const std::string header = writer.generateHeaderBinary(blob, origin, orientation);
  if (header.empty()) throw InvalidInput(path + ": cannot describe the cloud's fields as PCD");
  const std::uint8_t* at = blob.data.data();
  const std::uint8_t* end = at + blob.data.size();
  const std::string keyword = headerKeywordInData([&] { return at < end ? int{*at++} : -1; });
  if (!keyword.empty()) {
    throw InvalidInput(path + ": cannot be written as binary PCD: the first point's bytes begin "
                       "like a " + keyword + " header line, which PCL's reader would misread");
  }
  OutputFile out(path, /*binary=*/true);
  out.stream() << header << "DATA binary\n";
  out.stream().write(reinterpret_cast<const char*>(blob.data.data()),
                     static_cast<std::streamsize>(blob.data.size()));
  out.commit();
}

void saveTransformedCloud(const std::string& path, const LoadedCloud& cloud,
                          const Eigen::Isometry3d& T_target_source) {
  pcl::PCLPointCloud2 blob = cloud.blob;
  Field xyz[3], normal[3];
  vectorFields(blob, kXyz, xyz);
  const bool has_normals = vectorFields(blob, kNormal, normal);
  const std::size_t n = static_cast<std::size_t>(blob.width) * blob.height;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint8_t* p = blob.data.data() + i * blob.point_step;
    if (cloud.isFinite(i)) {
      const Eigen::Vector3d q = T_target_source * cloud.points.col(static_cast<Eigen::Index>(i));
      for (int k = 0; k < 3; ++k) writeScalar(p, xyz[k], q(k));
    }
    if (has_normals) {
      Eigen::Vector3d m;
      for (int k = 0; k < 3; ++k) m(k) = readScalar(p, normal[k]);
      if (m.allFinite()) {
        m = T_target_source.linear() * m;
        for (int k = 0; k < 3; ++k) writeScalar(p, normal[k], m(k));
      }
    }
  }
  const Eigen::Isometry3f T = T_target_source.cast<float>();
  Eigen::Vector4f origin = cloud.origin;
  origin.head<3>() = T * cloud.origin.head<3>();
  const Eigen::Quaternionf orientation(T.linear() * cloud.orientation.toRotationMatrix());
  writeBinaryPcd(path, blob, origin, orientation);
}

void saveIntensityCloud(const std::string& path, const pcl::PointCloud<pcl::PointXYZ>& points,
                        const Eigen::Isometry3d& T_target_source,
                        const std::vector<float>& intensity) {
  if (points.size() != intensity.size()) {
    throw InvalidInput(path + ": " + std::to_string(points.size()) + " points but " +
                       std::to_string(intensity.size()) + " intensities");
  }
  // Packed x y z intensity floats (pcl::PointXYZI's memory layout has padding PCL would write).
  pcl::PCLPointCloud2 blob;
  const char* names[4] = {"x", "y", "z", "intensity"};
  for (std::uint32_t k = 0; k < 4; ++k) {
    pcl::PCLPointField f;
    f.name = names[k];
    f.offset = 4 * k;
    f.datatype = pcl::PCLPointField::FLOAT32;
    f.count = 1;
    blob.fields.push_back(f);
  }
  blob.point_step = 16;
  blob.width = static_cast<std::uint32_t>(points.size());
  blob.height = 1;
  blob.row_step = blob.point_step * blob.width;
  blob.is_dense = false;
  blob.data.resize(static_cast<std::size_t>(blob.row_step));
  const Eigen::Isometry3f T = T_target_source.cast<float>();
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f p = T * points[i].getVector3fMap();
    const float v[4] = {p.x(), p.y(), p.z(), intensity[i]};
    std::memcpy(blob.data.data() + 16 * i, v, sizeof v);
  }
  writeBinaryPcd(path, blob);
}

}  // namespace kdereg::apps

// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// .pcd input and output of the command-line tools, for any point type that has x y z.
//
// A cloud is read as pcl::PCLPointCloud2 so every field of the file survives a round trip; the
// x y z coordinates are extracted once into double precision, non-finite points included, so a tool
// can pair points by their index in the file.

#include <pcl/PCLPointCloud2.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "kdereg/rigid_fit.h"

namespace kdereg::apps {

/// A .pcd file as read, with its coordinates extracted.
struct LoadedCloud {
  std::string path;
  pcl::PCLPointCloud2 blob;  ///< every point and field of the file, in file order
  Eigen::Vector4f origin = Eigen::Vector4f::Zero();              ///< VIEWPOINT translation
  Eigen::Quaternionf orientation = Eigen::Quaternionf::Identity();  ///< VIEWPOINT rotation
  Points points;             ///< 3×N x y z of every point in file order, NaN/inf kept
  std::size_t finite = 0;    ///< points whose x, y and z are all finite

  std::size_t size() const { return static_cast<std::size_t>(points.cols()); }
  std::size_t nonfinite() const { return size() - finite; }
  bool isFinite(std::size_t i) const {
    return points.col(static_cast<Eigen::Index>(i)).allFinite();
  }
};

/// {"path", "points", "nonfinite", "fields", "width", "height"} of a loaded cloud.
nlohmann::json cloudJson(const LoadedCloud& cloud);

/// "PATH: dropped N of M points with a NaN or infinite coordinate", or "" when all are finite.
std::string nonFiniteNote(const LoadedCloud& cloud);

/// Reads a .pcd file of any point type with float or double x y z fields.
/// \throws kdereg::InvalidInput "PATH: ..." when the file is missing or unreadable, is not a valid
///         PCD file, has no x y z fields (or non-floating-point ones), or has no finite point
LoadedCloud loadCloud(const std::string& path);

/// The normal_x normal_y normal_z of every point of `cloud` in file order (3×N, as stored: NaN
/// kept, not normalised), if the file has all three as floating-point fields; false otherwise.
bool fileNormals(const LoadedCloud& cloud, Points& normals);

/// The finite points of `cloud` as a pcl::PointXYZ cloud (unorganized); `indices`, if given,
/// receives the file index of each point.
pcl::PointCloud<pcl::PointXYZ>::Ptr finitePoints(const LoadedCloud& cloud,
                                                 std::vector<std::size_t>* indices = nullptr);

/// Writes `cloud` moved by T_target_source as a binary .pcd with the fields, organization and order
/// of the input: x y z are transformed, normal_x normal_y normal_z (if present) rotated, every other
/// field copied; non-finite points stay as they were; the VIEWPOINT is moved along. Atomic.
/// \throws kdereg::InvalidInput if the file cannot be written
void saveTransformedCloud(const std::string& path, const LoadedCloud& cloud,
                          const Eigen::Isometry3d& T_target_source);

/// Writes points moved by T_target_source with one value each as the `intensity` of a binary
/// pcl::PointXYZI .pcd (for pcl_viewer's colour handler). Atomic.
/// \throws kdereg::InvalidInput if sizes differ or the file cannot be written
void saveIntensityCloud(const std::string& path, const pcl::PointCloud<pcl::PointXYZ>& points,
                        const Eigen::Isometry3d& T_target_source,
                        const std::vector<float>& intensity);

/// Writes a PCLPointCloud2 as binary .pcd through an atomic OutputFile.
/// \throws kdereg::InvalidInput if the file cannot be written
void writeBinaryPcd(const std::string& path, const pcl::PCLPointCloud2& blob,
                    const Eigen::Vector4f& origin = Eigen::Vector4f::Zero(),
                    const Eigen::Quaternionf& orientation = Eigen::Quaternionf::Identity());

}  // namespace kdereg::apps

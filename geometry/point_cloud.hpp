// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// A 3D point cloud: positions in metres (float storage; compute in double) and optional intensity.
/// Positions are in the frame the cloud was captured or transformed into; scans are in the sensor
/// frame with z up (gravity along -z unless stated otherwise).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <limits>
#include <vector>

namespace slidemap {

struct PointCloud {
  std::vector<Eigen::Vector3f> points;  ///< metres
  std::vector<float> intensity;         ///< empty, or one value per point (sensor units)
  /// Where the sensor was, in the points' frame (m): the origin of every ray. The scan frame's origin
  /// unless the file says otherwise (PCD VIEWPOINT). Kept by the filters that derive a cloud.
  Eigen::Vector3f sensor_origin = Eigen::Vector3f::Zero();

  std::size_t size() const noexcept { return points.size(); }
  bool empty() const noexcept { return points.empty(); }
  bool has_intensity() const noexcept { return !intensity.empty(); }
  void reserve(std::size_t n, bool with_intensity);
  /// Throws slidemap::Error when intensity is present but its size differs from the point count.
  void check_consistent() const;
};

/// Axis-aligned bounds of a cloud, in double. Empty cloud: min = +inf, max = -inf.
struct BoundingBox {
  Eigen::Vector3d min = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d max = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  bool empty() const { return (min.array() > max.array()).any(); }
  Eigen::Vector3d extent() const { return empty() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(max - min); }
};

BoundingBox bounding_box(const PointCloud& cloud);
/// Mean of the positions, accumulated in double. Zero for an empty cloud.
Eigen::Vector3d centroid(const PointCloud& cloud);
/// Sample covariance (divided by n) about the centroid, in double. Zero for fewer than 2 points.
Eigen::Matrix3d covariance(const PointCloud& cloud, const Eigen::Vector3d& mean);

/// Keeps the points whose index is listed (in that order), with their intensity.
PointCloud select(const PointCloud& cloud, const std::vector<std::size_t>& indices);
/// Appends `other` to `cloud`. Intensity is kept only if both have it (otherwise dropped from both).
void append(PointCloud& cloud, const PointCloud& other);

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#include "geometry/point_cloud.hpp"

#include <string>

#include "geometry/error.hpp"

namespace slidemap {

void PointCloud::reserve(std::size_t n, bool with_intensity) {
  points.reserve(n);
  if (with_intensity) intensity.reserve(n);
}

void PointCloud::check_consistent() const {
  if (!intensity.empty() && intensity.size() != points.size())
    throw Error("point cloud", "intensity has " + std::to_string(intensity.size()) + " values for " +
                                   std::to_string(points.size()) + " points");
}

BoundingBox bounding_box(const PointCloud& cloud) {
  BoundingBox box;
  for (const auto& p : cloud.points) {
    const Eigen::Vector3d q = p.cast<double>();
    box.min = box.min.cwiseMin(q);
    box.max = box.max.cwiseMax(q);
  }
  return box;
}

Eigen::Vector3d centroid(const PointCloud& cloud) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const auto& p : cloud.points) sum += p.cast<double>();
  return cloud.empty() ? sum : Eigen::Vector3d(sum / static_cast<double>(cloud.size()));
}

Eigen::Matrix3d covariance(const PointCloud& cloud, const Eigen::Vector3d& mean) {
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  if (cloud.size() < 2) return C;
  for (const auto& p : cloud.points) {
    const Eigen::Vector3d d = p.cast<double>() - mean;
    C.noalias() += d * d.transpose();
  }
  return C / static_cast<double>(cloud.size());
}

PointCloud select(const PointCloud& cloud, const std::vector<std::size_t>& indices) {
  PointCloud out;
  out.sensor_origin = cloud.sensor_origin;
  out.reserve(indices.size(), cloud.has_intensity());
  for (std::size_t i : indices) {
    out.points.push_back(cloud.points.at(i));
    if (cloud.has_intensity()) out.intensity.push_back(cloud.intensity[i]);
  }
  return out;
}

void append(PointCloud& cloud, const PointCloud& other) {
  const bool keep_intensity = (cloud.has_intensity() || cloud.empty()) && other.has_intensity();
  if (!keep_intensity) cloud.intensity.clear();
  cloud.points.insert(cloud.points.end(), other.points.begin(), other.points.end());
  if (keep_intensity) cloud.intensity.insert(cloud.intensity.end(), other.intensity.begin(), other.intensity.end());
}

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The scale of a scan, measured from the data so that detectors need no tuned constants: point
/// spacing, principal axes and the tunnel's radius.
#include <Eigen/Core>
#include <optional>

#include "geometry/point_cloud.hpp"

namespace slidemap {

struct SceneScale {
  double spacing_m = 0.0;       ///< median nearest-neighbour distance
  double radius_m = 0.0;        ///< median distance of points from the centre of slabs cut along the major axis
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();  ///< columns: major, second, third eigenvector
  Eigen::Vector3d eigenvalues = Eigen::Vector3d::Zero();  ///< descending (m^2)
  double major_min_m = 0.0, major_max_m = 0.0;  ///< extent of the points along the major axis
};

/// Needs at least 10 points (callers check). Deterministic. Without `measure_spacing`, spacing_m is
/// left 0 (the nearest-neighbour search is about half of the estimate's time) unless the radius falls
/// back on it; every other field is the same.
SceneScale estimate_scene_scale(const PointCloud& cloud, bool measure_spacing = true);

/// Downsampled copy with roughly uniform density: voxel centroids with `voxel_m`, or, when unset,
/// max(1.5 spacing, radius / 30). Returns the voxel size used.
PointCloud working_cloud(const PointCloud& cloud, const SceneScale& scale, std::optional<double> voxel_m,
                         double* used_voxel_m = nullptr);

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Free-space (visibility) verification of an alignment. A scan is not only surface: every ray from
/// its sensor to a point says the space in front of that point is empty. An alignment that puts points
/// of one scan into space the other scan saw through contradicts the data, however well those points
/// lie on some wall. A slid alignment in a tunnel keeps the new scan's points on the walls, but the
/// new scan's far wall, face or junction then lands in the base's open tunnel ahead; a reversed one
/// puts the new scan's view ahead into what the base saw as open behind it.
///
/// Each scan keeps a spherical range image about its sensor (the nearest range per pixel); a point of
/// the other scan moved into that frame violates it when it lies clearly in front of the nearest
/// surface the image saw around its ray. Linear in the points: one projection per point.
#include <Eigen/Geometry>
#include <cstddef>
#include <vector>

#include "geometry/point_cloud.hpp"

namespace slidemap {

struct RangeImageConfig {
  /// Pixel size (rad); 0 = derived from the scan: pixels hold about `points_per_pixel` points on
  /// average over the part of the sphere the scan covers (measured on a 2-degree image first).
  double resolution_rad = 0.0;
  double points_per_pixel = 4.0;
  double min_resolution_rad = 0.0017;  ///< 0.1 degree: finer than any scanner's beam spacing here
  double max_resolution_rad = 0.035;   ///< 2 degrees
};

/// A spherical range image about the sensor origin (azimuth x elevation, equal angles): per pixel the
/// nearest range seen in it and in its 8 neighbours (wrapping in azimuth), so a ray between two
/// samples is judged by the nearest surface around it (conservative at depth edges and grazing walls).
class RangeImage {
 public:
  RangeImage() = default;
  RangeImage(const PointCloud& cloud, const RangeImageConfig& config = {});
  /// The nearest range around the ray to `p` (p in the scan's frame), +inf when nothing was seen there.
  float nearest_range(const Eigen::Vector3d& p) const;
  const Eigen::Vector3d& origin() const { return origin_; }
  double resolution_rad() const { return resolution_; }
  std::size_t occupied_pixels() const { return occupied_; }
  bool empty() const { return occupied_ == 0; }

 private:
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  double resolution_ = 0.0;
  int width_ = 0, height_ = 0;
  std::size_t occupied_ = 0;
  std::vector<float> nearest_;  ///< 3x3-dilated minimum range, row-major (elevation rows)
};

struct FreeSpaceConfig {
  /// A point violates the other scan's free space when its range is below that scan's nearest range
  /// around its ray (the 3x3 pixel minimum, which already covers the sampling between rays) by more than
  /// this (m). 0 = derived by the caller: 3 x the verification scale c, the distance at which the
  /// surface fit counts a point as a miss.
  double margin_m = 0.0;
};

/// Violations of one scan's free space by the other's points.
struct FreeSpaceCount {
  std::size_t tested = 0;      ///< points that landed on a pixel the image saw something in
  std::size_t violations = 0;  ///< of those, points clearly in front of the seen surface
  double fraction() const { return tested ? double(violations) / double(tested) : 0.0; }
};

/// `points` (in their own scan's frame) moved by `T_image_points` into `image`'s scan frame, each
/// tested against the image.
FreeSpaceCount free_space_violations(const RangeImage& image, const std::vector<Eigen::Vector3f>& points,
                                     const Eigen::Isometry3d& T_image_points, double margin_m);

/// Both ways: the new scan's sample against the base's image (moved by T_base_new) and the base's
/// sample against the new scan's image (moved by its inverse). `violation` is the mean of the two
/// fractions, in [0, 1]: 0 when neither scan puts a point into space the other saw through.
struct FreeSpaceScore {
  FreeSpaceCount new_in_base, base_in_new;
  double violation = 0.0;
};
FreeSpaceScore free_space_score(const RangeImage& base_image, const std::vector<Eigen::Vector3f>& base_sample,
                                const RangeImage& new_image, const std::vector<Eigen::Vector3f>& new_sample,
                                const Eigen::Isometry3d& T_base_new, double margin_m);

}  // namespace slidemap

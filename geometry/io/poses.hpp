// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Pose files. KITTI: one pose per line, the 3x4 upper part of T_world_scan, row-major, 12 numbers.
/// TUM: `timestamp tx ty tz qx qy qz qw` per line ('#' comments allowed), T_world_scan.
#include <Eigen/Geometry>
#include <string>
#include <string_view>
#include <vector>

namespace slidemap::io {

struct StampedPose {
  double timestamp = 0.0;  ///< seconds (for slidemap outputs: the scan index)
  Eigen::Isometry3d T_world_scan = Eigen::Isometry3d::Identity();
};

std::vector<Eigen::Isometry3d> read_kitti_poses(const std::string& path);
void write_kitti_poses(const std::string& path, const std::vector<Eigen::Isometry3d>& T_world_scan);

std::vector<StampedPose> read_tum_poses(const std::string& path);
void write_tum_poses(const std::string& path, const std::vector<StampedPose>& poses);

/// Reads either format, deciding by content (12 numbers per line: KITTI; 8: TUM).
std::vector<Eigen::Isometry3d> read_poses(const std::string& path);
/// read_poses on bytes already in memory; `name` is the subject of errors.
std::vector<Eigen::Isometry3d> parse_poses(std::string_view bytes, const std::string& name);

/// A single 4x4 row-major matrix (16 numbers, whitespace/comma separated, '#' comments), e.g. --init.
Eigen::Isometry3d read_matrix4(const std::string& path);
Eigen::Isometry3d parse_matrix4(std::string_view bytes, const std::string& name);

}  // namespace slidemap::io

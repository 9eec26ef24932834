// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The 3DTK / Osnabrück Robotic 3D Scan Repository layout: a folder of `scanNNN.3d` (one point per
/// line, `x y z [reflectance]`, centimetres, left-handed with x right, y up, z forward; the first line
/// may be a `W x H` resolution header) and `scanNNN.pose` (line 1: position x y z in cm; line 2:
/// Euler angles theta_x theta_y theta_z in degrees, R = Rx Ry Rz as 3DTK's EulerToMatrix4).
///
/// Everything returned here is converted to slidemap's right-handed, z-up frame in metres:
///   x = z_3dtk / 100,  y = -x_3dtk / 100,  z = y_3dtk / 100      (p = M p_3dtk / 100)
/// and poses become T = [M R M^T, M t / 100]. See docs/formats.md.
#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/io/cloud_io.hpp"

namespace slidemap::io {

/// The change of axes M (det = -1) from 3DTK's left-handed axes to slidemap's right-handed ones.
Eigen::Matrix3d threedtk_axes();
/// A 3DTK point (cm) in slidemap's frame (m).
Eigen::Vector3d point_from_3dtk(const Eigen::Vector3d& p_cm);
/// A 3DTK pose (position in cm, Euler angles in degrees) as T_world_scan in slidemap's frame.
Eigen::Isometry3d pose_from_3dtk(const Eigen::Vector3d& position_cm, const Eigen::Vector3d& theta_deg);

/// Reads a `.3d` scan, converted (fields: x y z [reflectance → intensity]).
LoadedCloud read_3dtk_scan(const std::string& path);
LoadedCloud parse_3dtk_scan(std::string_view bytes, const std::string& name);

/// Reads a `.pose` file as T_world_scan in slidemap's frame.
Eigen::Isometry3d read_3dtk_pose(const std::string& path);
Eigen::Isometry3d parse_3dtk_pose(std::string_view bytes, const std::string& name);

struct ThreeDtkScan {
  int index = 0;                         ///< NNN of scanNNN
  std::string scan_path;                 ///< scanNNN.3d
  std::optional<std::string> pose_path;  ///< scanNNN.pose when present
};

/// NNN of a file name `scanNNN.3d` (1 to 9 digits); nullopt for any other name.
std::optional<int> threedtk_scan_number(std::string_view file_name);

/// The scans of a 3DTK folder, sorted by index. Throws when the folder is missing or has no scans.
std::vector<ThreeDtkScan> list_3dtk_folder(const std::string& folder);

}  // namespace slidemap::io

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// A robot's scan sequence through a world: it drives along the world's drive path, stops every
/// `spacing_m`, and scans; the pose at each stop carries the imperfections of a real run (heading
/// error, lateral offset, along-track jitter, roll and pitch from the floor). Poses are T_world_sensor.
#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <vector>

#include "geometry/point_cloud.hpp"
#include "simulation/scanner.hpp"
#include "simulation/world.hpp"

namespace slidemap::sim {

struct PathConfig {
  int scans = 23;                     ///< stops (the thesis's tunnel run has 23)
  double spacing_m = 2.5;             ///< distance driven between stops
  double start_m = 3.0;               ///< arc length of the first stop along the drive path
  bool up_and_back = true;            ///< drive up, turn, come back
  /// Up and back: the first stop back is this far (m) back from the last stop up (the robot turns
  /// while driving); negative = half a spacing.
  double turn_offset_m = -1.0;
  double heading_sigma_deg = 3.0;     ///< heading error std (clamped to 2.5 sigma)
  double lateral_sigma_m = 0.05;      ///< sideways offset std (clamped to the world's free width)
  double along_sigma_m = 0.15;        ///< along-track stop jitter std
  double tilt_sigma_deg = 1.5;        ///< roll and pitch std on top of the floor's slope (clamped to 2.5 sigma)
  double sensor_height_m = 0.45;      ///< sensor origin above the drive surface
};

struct SequenceConfig {
  std::uint64_t seed = 1;
  PathConfig path;
  ScannerConfig scanner;
  double voxel_size_m = 0.01;         ///< 1 cm centre-point voxels (thesis Sec. IV.1.1.1)
  bool raw = false;                   ///< keep the raw points instead of voxelising
};

/// The stops: T_world_sensor per scan. Throws slidemap::Error when the run does not fit the world.
std::vector<Eigen::Isometry3d> plan_scan_poses(const World& world, const PathConfig& path, std::uint64_t seed);

struct SequenceScan {
  std::size_t index = 0;
  Eigen::Isometry3d T_world_sensor = Eigen::Isometry3d::Identity();
  PointCloud cloud;                   ///< sensor frame (voxelised unless raw)
  ScanStats stats;
  double seconds = 0.0;               ///< wall time to simulate it
};

struct SequenceResult {
  std::vector<Eigen::Isometry3d> T_world_sensor;
  std::size_t total_rays = 0, total_points = 0;
  double seconds = 0.0;
  double ray_cast_build_seconds = 0.0;
};

using ScanFunction = std::function<Scan(const Eigen::Isometry3d& T_world_sensor, std::size_t scan_index)>;
/// The sequence loop over any scan source (mesh ray casting, survey maps): plans the poses on
/// `world`'s drive path, calls `scan` per stop, voxelises, and hands each scan to `on_scan`.
SequenceResult run_sequence(const World& world, const SequenceConfig& config, const ScanFunction& scan,
                            const std::function<void(SequenceScan&&)>& on_scan);

/// Simulates every scan in order, handing each to `on_scan` as soon as it is done (so callers can
/// write it and let it go). Deterministic in the config.
SequenceResult simulate_sequence(const World& world, const SequenceConfig& config,
                                 const std::function<void(SequenceScan&&)>& on_scan);

}  // namespace slidemap::sim

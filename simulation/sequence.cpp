// SPDX-License-Identifier: GPL-3.0-or-later
#include "simulation/sequence.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include "geometry/error.hpp"
#include "geometry/transform.hpp"
#include "geometry/voxel_grid.hpp"
#include "simulation/random.hpp"
#include "simulation/ray_caster.hpp"

namespace slidemap::sim {

namespace {
constexpr double kDeg = 3.14159265358979323846 / 180.0;
double clamped_normal(std::mt19937_64& rng, double sigma) {
  std::normal_distribution<double> N(0.0, 1.0);
  return sigma * std::clamp(N(rng), -2.5, 2.5);
}
}  // namespace

std::vector<Eigen::Isometry3d> plan_scan_poses(const World& world, const PathConfig& pc, std::uint64_t seed) {
  if (pc.scans < 1) throw Error("scans", "need at least one scan");
  if (!(pc.spacing_m > 0.0 && pc.spacing_m <= 50.0)) throw Error("spacing", "must be in (0, 50] m");
  if (world.drive_path.size() < 2) throw Error("world", "has no drive path");
  const double L = world.length_m;
  const int n_up = pc.up_and_back ? (pc.scans + 1) / 2 : pc.scans;
  const double reach = pc.start_m + (n_up - 1) * pc.spacing_m;
  if (pc.start_m < 0.5 || reach > L - 1.0)
    throw Error("scans", "a run of " + std::to_string(pc.scans) + " scans every " + std::to_string(pc.spacing_m) +
                             " m does not fit a " + std::to_string(L) + " m world (fewer scans or less spacing)");
  std::vector<Eigen::Isometry3d> poses;
  for (int i = 0; i < pc.scans; ++i) {
    std::mt19937_64 rng(derive_seed(seed, 0x9A7, static_cast<std::uint64_t>(i)));
    const bool back = i >= n_up;
    const double turn_offset = pc.turn_offset_m < 0.0 ? 0.5 * pc.spacing_m : pc.turn_offset_m;
    double s = back ? reach - turn_offset - (i - n_up) * pc.spacing_m : pc.start_m + i * pc.spacing_m;
    s = std::clamp(s + clamped_normal(rng, pc.along_sigma_m), 0.5, L - 0.5);
    Eigen::Vector3d t = polyline_tangent(world.drive_path, s);
    if (back) t = -t;
    const Eigen::Vector3d left = Eigen::Vector3d::UnitZ().cross(t).normalized();
    const double lateral = std::clamp(clamped_normal(rng, pc.lateral_sigma_m), -world.max_lateral_offset_m,
                                      world.max_lateral_offset_m);
    const double yaw = std::atan2(t.y(), t.x()) + clamped_normal(rng, pc.heading_sigma_deg * kDeg);
    // R = Rz(yaw) Ry(pitch) Rx(roll): uphill (t.z > 0) is a negative pitch about +y.
    const double pitch = -std::asin(std::clamp(t.z(), -1.0, 1.0)) + clamped_normal(rng, pc.tilt_sigma_deg * kDeg);
    const double roll = clamped_normal(rng, pc.tilt_sigma_deg * kDeg);
    const Eigen::Vector3d ground = polyline_point(world.drive_path, s) + lateral * left;
    Eigen::Isometry3d T = make_isometry(roll, pitch, yaw, ground);
    T.translation() = ground + T.linear() * Eigen::Vector3d(0.0, 0.0, pc.sensor_height_m);
    poses.push_back(T);
  }
  return poses;
}

SequenceResult run_sequence(const World& world, const SequenceConfig& cfg, const ScanFunction& scan_fn,
                            const std::function<void(SequenceScan&&)>& on_scan) {
  validate(cfg.scanner);
  if (!cfg.raw && !(cfg.voxel_size_m > 0.0)) throw Error("voxel_size_m", "must be > 0 (or keep raw points)");
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  SequenceResult res;
  res.T_world_sensor = plan_scan_poses(world, cfg.path, cfg.seed);
  for (std::size_t i = 0; i < res.T_world_sensor.size(); ++i) {
    const auto ts = clock::now();
    SequenceScan out;
    out.index = i;
    out.T_world_sensor = res.T_world_sensor[i];
    Scan scan = scan_fn(out.T_world_sensor, i);
    out.stats = scan.stats;
    out.cloud = cfg.raw || scan.cloud.empty() ? std::move(scan.cloud)
                                              : voxel_downsample(scan.cloud, {cfg.voxel_size_m, VoxelMode::Center});
    out.seconds = std::chrono::duration<double>(clock::now() - ts).count();
    res.total_rays += out.stats.rays;
    res.total_points += out.cloud.size();
    if (on_scan) on_scan(std::move(out));
  }
  res.seconds = std::chrono::duration<double>(clock::now() - t0).count();
  return res;
}

SequenceResult simulate_sequence(const World& world, const SequenceConfig& cfg,
                                 const std::function<void(SequenceScan&&)>& on_scan) {
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  validate(cfg.scanner);
  plan_scan_poses(world, cfg.path, cfg.seed);  // fail on a bad path before building the tree
  const RayCaster caster(world.mesh);
  const double build = std::chrono::duration<double>(clock::now() - t0).count();
  SequenceResult res = run_sequence(world, cfg, [&](const Eigen::Isometry3d& T, std::size_t i) {
    return simulate_scan(caster, world.mesh, T, cfg.scanner, cfg.seed, i);
  }, on_scan);
  res.ray_cast_build_seconds = build;
  res.seconds += build;
  return res;
}

}  // namespace slidemap::sim

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// An experiment's dataset: a scan sequence with ground-truth poses and, when known, the true
/// centerlines. Either a folder as `slidemap simulate WORLD --out DIR` writes it (scans/, poses_kitti.txt
/// or poses_tum.txt, optional centerline.csv) or a built-in world simulated in memory with the same
/// defaults as `slidemap simulate WORLD`.
#include <Eigen/Geometry>
#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "geometry/point_cloud.hpp"
#include "simulation/world.hpp"

namespace slidemap::experiments {

struct DatasetOptions {
  std::uint64_t seed = 1;       ///< built-in worlds: layout, path and noise seed
  std::optional<int> scans;     ///< built-in worlds: stops simulated (default 23, as `slidemap simulate`)
};

struct Dataset {
  std::string name;             ///< the world name, or the folder's name
  std::string spec;             ///< what --dataset said (a world name or a folder)
  bool builtin = false;
  std::vector<PointCloud> scans;                ///< sensor frames
  std::vector<Eigen::Isometry3d> T_world_scan;  ///< ground truth, one per scan
  std::vector<sim::Centerline> centerlines;     ///< empty when unknown
  nlohmann::json description;                   ///< for params.json
};

/// tunnel, hall, mine.
bool is_builtin_world(const std::string& spec);

/// Loads a folder or simulates a built-in world. Throws slidemap::Error naming the folder or file for
/// a missing folder, no scans, missing or unreadable poses, a pose count that differs from the scan
/// count, or a malformed centerline.csv.
Dataset load_dataset(const std::string& spec, const DatasetOptions& options);

/// Loaded datasets shared by the experiments of one process (the thesis run simulates each world once).
class DatasetCache {
 public:
  const Dataset& get(const std::string& spec, const DatasetOptions& options);

 private:
  std::map<std::string, std::unique_ptr<Dataset>> loaded_;
};

/// Parses centerline.csv text (columns branch_id,x,y,z). Throws slidemap::Error(subject, ...).
std::vector<sim::Centerline> parse_centerlines(const std::string& text, const std::string& subject);

}  // namespace slidemap::experiments

// SPDX-License-Identifier: GPL-3.0-or-later
#include "experiments/dataset.hpp"

#include <algorithm>
#include <filesystem>
#include <iostream>

#include "experiments/table.hpp"
#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/poses.hpp"
#include "geometry/io/reader_util.hpp"
#include "simulation/hall_world.hpp"
#include "simulation/mine_world.hpp"
#include "simulation/sequence.hpp"
#include "simulation/tunnel_world.hpp"

namespace slidemap::experiments {
namespace {
namespace fs = std::filesystem;

bool is_cloud_file(const fs::path& p) {
  const std::string e = p.extension().string();
  return e == ".pcd" || e == ".ply" || e == ".xyz" || e == ".3d";
}

Dataset simulate(const std::string& world_name, const DatasetOptions& options) {
  Dataset d;
  d.name = d.spec = world_name;
  d.builtin = true;
  sim::World world;
  if (world_name == "tunnel") {
    sim::TunnelConfig c;
    c.seed = options.seed;
    world = sim::make_tunnel_world(c);
  } else if (world_name == "hall") {
    sim::HallConfig c;
    c.seed = options.seed;
    world = sim::make_hall_world(c);
  } else {
    sim::MineConfig c;
    c.seed = options.seed;
    world = sim::make_mine_world(c);
  }
  // The defaults of `slidemap simulate WORLD`, so numbers compare with docs/registration.md.
  sim::SequenceConfig sc;
  sc.seed = options.seed;
  sc.path.up_and_back = world_name == "tunnel";
  if (options.scans) sc.path.scans = *options.scans;
  sc.scanner.type = world_name == "hall" ? sim::ScannerType::Omni : sim::ScannerType::Nod;
  std::vector<PointCloud> clouds(static_cast<std::size_t>(sc.path.scans));
  std::cerr << "slidemap experiment: simulating " << world_name << " (" << sc.path.scans << " scans, seed " << options.seed
            << ")\n";
  const sim::SequenceResult res = sim::simulate_sequence(world, sc, [&](sim::SequenceScan&& s) {
    if (s.index < clouds.size()) clouds[s.index] = std::move(s.cloud);
  });
  d.scans = std::move(clouds);
  d.T_world_scan = res.T_world_sensor;
  d.centerlines = world.centerlines;
  d.description = {{"world", world_name},           {"builtin", true},
                   {"seed", options.seed},          {"scans", sc.path.scans},
                   {"spacing_m", sc.path.spacing_m}, {"up_and_back", sc.path.up_and_back},
                   {"scanner", sim::scanner_name(sc.scanner.type)}, {"voxel_size_m", sc.voxel_size_m}};
  return d;
}

Dataset read_folder(const std::string& dir) {
  if (!fs::is_directory(dir)) throw Error(dir, "not a folder, nor a built-in world (tunnel, hall, mine)");
  Dataset d;
  d.spec = dir;
  d.name = fs::path(dir).lexically_normal().filename().string();
  if (d.name.empty() || d.name == ".") d.name = fs::path(dir).lexically_normal().parent_path().filename().string();
  const fs::path scan_dir = fs::is_directory(fs::path(dir) / "scans") ? fs::path(dir) / "scans" : fs::path(dir);
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(scan_dir))
    if (e.is_regular_file() && is_cloud_file(e.path())) files.push_back(e.path().string());
  std::sort(files.begin(), files.end());
  if (files.size() < 2) throw Error(scan_dir.string(), "needs at least 2 scan files (.pcd, .ply, .xyz, .3d), found " + std::to_string(files.size()));
  std::string poses;
  for (const char* name : {"poses_kitti.txt", "poses_tum.txt", "poses.txt"})
    if (fs::is_regular_file(fs::path(dir) / name)) {
      poses = (fs::path(dir) / name).string();
      break;
    }
  if (poses.empty()) throw Error(dir, "no ground-truth poses (poses_kitti.txt, poses_tum.txt or poses.txt)");
  d.T_world_scan = io::read_poses(poses);
  if (d.T_world_scan.size() != files.size())
    throw Error(poses, std::to_string(d.T_world_scan.size()) + " poses for " + std::to_string(files.size()) + " scans in " +
                           scan_dir.string());
  for (const auto& f : files) d.scans.push_back(io::read_cloud(f).cloud);
  const fs::path cl = fs::path(dir) / "centerline.csv";
  if (fs::is_regular_file(cl)) d.centerlines = parse_centerlines(io::detail::read_file_bytes(cl.string()), cl.string());
  d.description = {{"folder", dir}, {"builtin", false}, {"scans", files.size()}, {"poses", poses},
                   {"centerlines", d.centerlines.size()}};
  return d;
}

}  // namespace

bool is_builtin_world(const std::string& spec) { return spec == "tunnel" || spec == "hall" || spec == "mine"; }

Dataset load_dataset(const std::string& spec, const DatasetOptions& options) {
  return is_builtin_world(spec) ? simulate(spec, options) : read_folder(spec);
}

const Dataset& DatasetCache::get(const std::string& spec, const DatasetOptions& options) {
  const std::string key = spec + "#" + std::to_string(options.seed) + "#" + std::to_string(options.scans.value_or(0));
  auto& slot = loaded_[key];
  if (!slot) slot = std::make_unique<Dataset>(load_dataset(spec, options));
  return *slot;
}

std::vector<sim::Centerline> parse_centerlines(const std::string& text, const std::string& subject) {
  const CsvTable t = parse_csv(text, subject);
  const std::size_t b = t.column("branch_id", subject), x = t.column("x", subject), y = t.column("y", subject),
                    z = t.column("z", subject);
  std::map<int, sim::Centerline> lines;
  for (std::size_t r = 0; r < t.rows.size(); ++r) {
    const auto& row = t.rows[r];
    double v[4];
    const std::size_t cols[4] = {b, x, y, z};
    for (int i = 0; i < 4; ++i)
      if (!io::detail::parse_double(row[cols[i]], v[i]) || !std::isfinite(v[i]))
        throw Error(subject, "line " + std::to_string(r + 2) + ": '" + row[cols[i]] + "' is not a finite number");
    auto& l = lines[static_cast<int>(v[0])];
    l.branch_id = static_cast<int>(v[0]);
    l.points.emplace_back(v[1], v[2], v[3]);
  }
  std::vector<sim::Centerline> out;
  for (auto& [id, l] : lines) out.push_back(std::move(l));
  return out;
}

}  // namespace slidemap::experiments

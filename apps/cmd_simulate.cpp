// SPDX-License-Identifier: GPL-3.0-or-later
// `slidemap simulate WORLD --out DIR ...`: builds a world, drives a robot through it and writes the scan
// sequence with its ground truth. The simulation library is pure; every file is written here, through
// geometry/io (atomic writes).
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "apps/command.hpp"
#include "apps/option_checks.hpp"
#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/poses.hpp"
#include "simulation/hall_world.hpp"
#include "simulation/mine_world.hpp"
#include "simulation/sequence.hpp"
#include "simulation/survey_world.hpp"
#include "simulation/tunnel_world.hpp"
#include "slidemap_version.hpp"

namespace slidemap::app {

namespace {
namespace fs = std::filesystem;
using nlohmann::json;

// Binary little-endian PLY with a grey face colour from the albedo, so viewers show the clutter.
void write_world_ply(const std::string& path, const sim::TriangleMesh& mesh) {
  io::write_atomically(path, [&](std::ostream& out) {
    out << "ply\nformat binary_little_endian 1.0\ncomment slidemap simulated world\n"
        << "element vertex " << mesh.vertices.size() << "\nproperty float x\nproperty float y\nproperty float z\n"
        << "element face " << mesh.faces.size() << "\nproperty list uchar int vertex_indices\n"
        << "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar surface\nend_header\n";
    for (const auto& v : mesh.vertices) out.write(reinterpret_cast<const char*>(v.data()), 3 * sizeof(float));
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
      const unsigned char n = 3;
      out.write(reinterpret_cast<const char*>(&n), 1);
      for (auto i : mesh.faces[f]) {
        const std::int32_t j = static_cast<std::int32_t>(i);
        out.write(reinterpret_cast<const char*>(&j), 4);
      }
      const auto g = static_cast<unsigned char>(std::lround(255.0f * mesh.albedo[f]));
      const unsigned char rgbs[4] = {g, g, g, static_cast<unsigned char>(mesh.surface[f])};
      out.write(reinterpret_cast<const char*>(rgbs), 4);
    }
  });
}

std::string centerline_csv(const std::vector<sim::Centerline>& lines) {
  std::ostringstream s;
  s.precision(6);
  s << std::fixed << "branch_id,x,y,z\n";
  for (const auto& l : lines)
    for (const auto& p : l.points) s << l.branch_id << ',' << p.x() << ',' << p.y() << ',' << p.z() << '\n';
  return s.str();
}

json pose_json(const Eigen::Isometry3d& T) {
  json m = json::array();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m.push_back(T.matrix()(r, c));
  return m;
}

class Progress {
 public:
  explicit Progress(std::size_t n) : n_(n), tty_(isatty(fileno(stderr)) != 0) {}
  void scan(const sim::SequenceScan& s) {
    if (tty_) {
      const int width = 30, done = static_cast<int>(width * (s.index + 1) / n_);
      std::cerr << "\rsimulate [" << std::string(done, '#') << std::string(width - done, ' ') << "] " << s.index + 1 << '/' << n_
                << "  " << s.cloud.size() << " points " << std::flush;
      if (s.index + 1 == n_) std::cerr << '\n';
    } else {
      std::cerr << "slidemap simulate: scan " << s.index + 1 << '/' << n_ << ": " << s.stats.rays << " rays, "
                << s.stats.returns << " returns, " << s.cloud.size() << " points, " << s.stats.slipped_passes
                << " slipped passes, " << std::fixed << std::setprecision(2) << s.seconds << " s\n"
                << std::defaultfloat;
    }
  }

 private:
  std::size_t n_;
  bool tty_;
};
}  // namespace

Command add_simulate_command(CLI::App& root) {
  struct Options {
    std::string world, out, survey;
    std::uint64_t seed = 1;
    std::optional<int> scans;
    double spacing = sim::PathConfig{}.spacing_m;
    std::optional<double> turn_offset;
    std::optional<sim::ScannerType> scanner;
    std::optional<sim::Finish> finish;
    std::optional<double> noise, slip;
    std::vector<double> waypoints;
    bool raw = false, forward = false, fiducials = false;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* app = root.add_subcommand("simulate", "Simulate a scan sequence with ground truth (tunnel, hall, mine or survey world)");
  app->add_option("WORLD", opt->world, "tunnel, hall, mine, or survey (needs --survey FILE)")
      ->required()
      ->check(CLI::IsMember({"tunnel", "hall", "mine", "survey"}));
  app->add_option("--out", opt->out, "Output folder (created; existing files are replaced)")->required();
  app->add_option("--seed", opt->seed, "Seed for layout, texture, path and noise")->default_val(1);
  app->add_option("--scans", opt->scans, "Number of scans (default 23)")->check(CLI::Range(1, 10000));
  app->add_option("--spacing", opt->spacing, "Distance between stops (m)")->check(finite_in(0.05, 50.0))->default_val(opt->spacing);
  app->add_option("--turn-offset", opt->turn_offset,
                  "Up and back: distance (m) from the last stop up to the first stop back (the robot turns while driving; "
                  "default half a spacing)")
      ->check(finite_in(0.0, 1000.0));
  const std::map<std::string, sim::ScannerType> scanners{{"nod", sim::ScannerType::Nod}, {"omni", sim::ScannerType::Omni}};
  app->add_option("--scanner", opt->scanner, "nod (default; omni for hall and survey) or omni")
      ->transform(CLI::CheckedTransformer(scanners, CLI::ignore_case))
      ->option_text("nod|omni");
  const std::map<std::string, sim::Finish> finishes{{"rough", sim::Finish::Rough}, {"semi", sim::Finish::Semi}, {"finished", sim::Finish::Finished}};
  app->add_option("--finish", opt->finish, "Tunnel wall finish: rough (default), semi or finished")
      ->transform(CLI::CheckedTransformer(finishes, CLI::ignore_case))
      ->option_text("rough|semi|finished");
  app->add_option("--noise", opt->noise, "Range noise std at zero range (m); grows 1 mm per m")->check(finite_in(0.0, 0.5));
  app->add_option("--slip", opt->slip, "Nodder encoder slip probability per pass (default 0.2)")->check(finite_in(0.0, 1.0));
  app->add_flag("--raw", opt->raw, "Keep raw points (default: 1 cm centre-point voxels)");
  app->add_flag("--forward", opt->forward, "Drive one way only (the tunnel default is up and back)");
  app->add_flag("--fiducials", opt->fiducials, "Reflective marks on the tunnel's support posts");
  app->add_option("--survey", opt->survey, "Survey point cloud for the survey world (e.g. the SubT map, unzipped)");
  app->add_option("--waypoints", opt->waypoints, "Survey drive path as x1,y1,x2,y2,... in the map frame (default: the map's principal axis)")
      ->delimiter(',')
      ->check(finite_in(-1e9, 1e9));

  return {app, [opt] {
            const std::string& wname = opt->world;
            if (opt->finish && wname != "tunnel") throw Error("--finish", "applies to the tunnel world only");
            if (!opt->survey.empty() && wname != "survey") throw Error("--survey", "applies to the survey world only");
            if (wname == "survey" && opt->survey.empty()) throw Error("survey", "needs --survey FILE (a point cloud map)");
            if (!opt->waypoints.empty() && wname != "survey") throw Error("--waypoints", "applies to the survey world only");
            if (opt->waypoints.size() % 2 != 0 || opt->waypoints.size() == 2)
              throw Error("--waypoints", "needs an even count of numbers, at least two x,y pairs");
            if (fs::exists(opt->out) && !fs::is_directory(opt->out)) throw Error(opt->out, "exists and is not a folder");

            sim::SequenceConfig sc;
            sc.seed = opt->seed;
            sc.path.spacing_m = opt->spacing;
            if (opt->turn_offset) sc.path.turn_offset_m = *opt->turn_offset;
            sc.path.up_and_back = wname == "tunnel" && !opt->forward;
            if (opt->scans) sc.path.scans = *opt->scans;
            sc.scanner.type = opt->scanner.value_or(wname == "hall" || wname == "survey" ? sim::ScannerType::Omni : sim::ScannerType::Nod);
            if (opt->noise) sc.scanner.noise.range_sigma_m = *opt->noise;
            if (opt->slip) sc.scanner.slip_probability = *opt->slip;
            sc.raw = opt->raw;

            json meta;
            meta["slidemap_version"] = SLIDEMAP_VERSION;
            meta["world"] = wname;
            meta["seed"] = opt->seed;
            sim::World world;
            std::optional<sim::SurveyWorld> survey;
            if (wname == "tunnel") {
              sim::TunnelConfig c;
              c.seed = opt->seed;
              c.finish = opt->finish.value_or(c.finish);
              c.fiducials = opt->fiducials;
              world = sim::make_tunnel_world(c);
              meta["world_config"] = {{"finish", sim::finish_name(c.finish)}, {"length_m", c.length_m}, {"width_m", c.width_m},
                                      {"height_m", c.height_m}, {"width_variation_m", c.width_variation_m},
                                      {"texture_amplitude_m", sim::finish_amplitude_m(c.finish)},
                                      {"texture_scale_m", sim::finish_scale_m(c.finish)}, {"curvature_deg", c.curvature_deg},
                                      {"grade", c.grade}, {"branch_at_m", c.branch_at_m}, {"branch_angle_deg", c.branch_angle_deg},
                                      {"branch_length_m", c.branch_length_m}, {"branch_width_m", c.branch_width_m},
                                      {"branch_height_m", c.branch_height_m}, {"cable", c.cable}, {"duct", c.duct},
                                      {"support_spacing_m", c.support_spacing_m},
                                      {"floor", c.floor == sim::FloorCover::Boards ? "boards" : c.floor == sim::FloorCover::Rail ? "rail" : "none"},
                                      {"fiducials", c.fiducials}, {"mesh_step_m", c.mesh_step_m}};
            } else if (wname == "hall") {
              sim::HallConfig c;
              c.seed = opt->seed;
              world = sim::make_hall_world(c);
              meta["world_config"] = {{"length_m", c.length_m}, {"width_m", c.width_m}, {"height_m", c.height_m},
                                      {"door_spacing_m", c.door_spacing_m}, {"door_width_m", c.door_width_m},
                                      {"door_height_m", c.door_height_m}, {"door_depth_m", c.door_depth_m},
                                      {"crossings", c.crossings}, {"crossing_width_m", c.crossing_width_m},
                                      {"crossing_arm_m", c.crossing_arm_m}, {"room", c.room}, {"room_depth_m", c.room_depth_m},
                                      {"room_length_m", c.room_length_m}, {"mesh_step_m", c.mesh_step_m}};
            } else if (wname == "mine") {
              sim::MineConfig c;
              c.seed = opt->seed;
              world = sim::make_mine_world(c);
              meta["world_config"] = {{"length_m", c.length_m}, {"width_m", c.width_m}, {"wall_height_m", c.wall_height_m},
                                      {"height_m", c.height_m}, {"roughness_m", c.roughness_m},
                                      {"roughness_scale_m", c.roughness_scale_m}, {"curvature_deg", c.curvature_deg},
                                      {"grade", c.grade}, {"fork_at_m", c.fork_at_m}, {"fork_angle_deg", c.fork_angle_deg},
                                      {"fork_length_m", c.fork_length_m}, {"fork_width_m", c.fork_width_m}, {"duct", c.duct},
                                      {"cable", c.cable}, {"rubble", c.rubble}, {"mesh_step_m", c.mesh_step_m}};
            } else {
              io::LoadedCloud map = io::read_cloud(opt->survey);
              sim::SurveyConfig c;
              for (std::size_t i = 0; i + 1 < opt->waypoints.size(); i += 2) c.waypoints.emplace_back(opt->waypoints[i], opt->waypoints[i + 1]);
              survey.emplace(std::move(map.cloud), c);
              meta["world_config"] = {{"survey_file", opt->survey}, {"map_points", survey->map().size()},
                                      {"point_spacing_m", c.point_spacing_m}, {"splat_factor", c.splat_factor},
                                      {"depth_tolerance_m", c.depth_tolerance_m}, {"resample_per_point", c.resample_per_point},
                                      {"image_resolution_deg", c.image_resolution_deg}, {"waypoints", opt->waypoints}};
            }

            fs::create_directories(fs::path(opt->out) / "scans");
            // Scans of an earlier, longer run in the same folder would pass for part of this one.
            for (const auto& e : fs::directory_iterator(fs::path(opt->out) / "scans")) {
              const std::string f = e.path().filename().string();
              if (e.is_regular_file() && f.rfind("scan_", 0) == 0 && e.path().extension() == ".pcd") fs::remove(e.path());
            }
            const std::size_t n = static_cast<std::size_t>(sc.path.scans);
            Progress progress(n);
            std::vector<io::StampedPose> stamped;
            json scans = json::array();
            auto on_scan = [&](sim::SequenceScan&& s) {
              char name[32];
              std::snprintf(name, sizeof name, "scan_%03zu.pcd", s.index);
              io::write_cloud((fs::path(opt->out) / "scans" / name).string(), s.cloud);
              scans.push_back({{"file", std::string("scans/") + name}, {"points", s.cloud.size()}, {"rays", s.stats.rays},
                               {"returns", s.stats.returns}, {"no_hit", s.stats.no_hit}, {"dropouts", s.stats.dropouts},
                               {"slipped_passes", s.stats.slipped_passes}, {"max_slip_deg", s.stats.max_slip_deg},
                               {"T_world_sensor", pose_json(s.T_world_sensor)}});
              progress.scan(s);
            };
            sim::SequenceResult res = survey ? sim::simulate_survey_sequence(*survey, sc, on_scan)
                                             : sim::simulate_sequence(world, sc, on_scan);
            for (std::size_t i = 0; i < res.T_world_sensor.size(); ++i) stamped.push_back({double(i), res.T_world_sensor[i]});
            io::write_kitti_poses((fs::path(opt->out) / "poses_kitti.txt").string(), res.T_world_sensor);
            io::write_tum_poses((fs::path(opt->out) / "poses_tum.txt").string(), stamped);
            if (survey) io::write_cloud((fs::path(opt->out) / "world.ply").string(), survey->map());
            else write_world_ply((fs::path(opt->out) / "world.ply").string(), world.mesh);
            io::write_text_atomically((fs::path(opt->out) / "centerline.csv").string(),
                                      centerline_csv(survey ? std::vector<sim::Centerline>{} : world.centerlines));

            const sim::ScannerConfig& s = sc.scanner;
            const sim::PathConfig& p = sc.path;
            meta["frames"] = "poses are T_world_sensor (p_world = T * p_sensor); sensor x forward, y left, z up; metres";
            meta["scanner"] = {{"type", sim::scanner_name(s.type)}, {"fan_deg", s.fan_deg}, {"beam_step_deg", s.beam_step_deg},
                               {"max_range_m", s.max_range_m}, {"min_range_m", s.min_range_m}, {"tilt_min_deg", s.tilt_min_deg},
                               {"tilt_max_deg", s.tilt_max_deg}, {"lines_per_pass", s.lines_per_pass}, {"passes", s.passes},
                               {"mirror_offset_m", s.mirror_offset_m}, {"slip_probability", s.slip_probability},
                               {"slip_min_deg", s.slip_min_deg}, {"slip_max_deg", s.slip_max_deg}, {"omni_lines", s.omni_lines},
                               {"rays_per_scan", sim::rays_per_scan(s)}};
            meta["noise"] = {{"range_sigma_m", s.noise.range_sigma_m}, {"range_sigma_per_m", s.noise.range_sigma_per_m},
                             {"range_resolution_m", s.noise.range_resolution_m}, {"grazing_start_deg", s.noise.grazing_start_deg},
                             {"grazing_full_deg", s.noise.grazing_full_deg}, {"intensity_noise", s.noise.intensity_noise}};
            meta["path"] = {{"scans", p.scans}, {"spacing_m", p.spacing_m}, {"start_m", p.start_m}, {"up_and_back", p.up_and_back}, {"turn_offset_m", p.turn_offset_m},
                            {"heading_sigma_deg", p.heading_sigma_deg}, {"lateral_sigma_m", p.lateral_sigma_m},
                            {"along_sigma_m", p.along_sigma_m}, {"tilt_sigma_deg", p.tilt_sigma_deg},
                            {"sensor_height_m", p.sensor_height_m}};
            meta["voxel_size_m"] = sc.raw ? json(nullptr) : json(sc.voxel_size_m);
            meta["voxel_mode"] = sc.raw ? json(nullptr) : json("center");
            meta["raw"] = sc.raw;
            meta["mesh"] = {{"vertices", world.mesh.vertices.size()}, {"triangles", world.mesh.faces.size()}};
            meta["scans"] = scans;
            meta["total_rays"] = res.total_rays;
            meta["total_points"] = res.total_points;
            io::write_text_atomically((fs::path(opt->out) / "meta.json").string(), meta.dump(2) + "\n");
            std::cerr << "slidemap simulate: " << wname << ", " << n << " scans, " << res.total_points << " points -> " << opt->out
                      << " (" << std::fixed << std::setprecision(1) << res.seconds << " s)\n";
            return kExitOk;
          }};
}

}  // namespace slidemap::app

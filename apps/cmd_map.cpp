// SPDX-License-Identifier: GPL-3.0-or-later
// `slidemap map INPUT... --out DIR` (or `--list`): registers a whole scan sequence, chains (and optionally closes
// loops in) the trajectory, and writes poses, the merged map, its images and a report. Checkpoints
// after every registration; --resume continues an interrupted run.
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>

#include "apps/command.hpp"
#include "apps/option_checks.hpp"
#include "apps/map_run.hpp"
#include "apps/pair_config.hpp"
#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/map_writer.hpp"
#include "geometry/io/png.hpp"
#include "geometry/io/poses.hpp"
#include "geometry/io/scan_listing.hpp"
#include "geometry/transform.hpp"
#include "mapping/map_render.hpp"
#include "slidemap_version.hpp"

namespace slidemap::app {
namespace {
namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

json matrix_json(const Eigen::Isometry3d& T) {
  json m = json::array();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m.push_back(T.matrix()(r, c));
  return m;
}

Eigen::Isometry3d matrix_from_json(const json& j, const std::string& subject) {
  if (!j.is_array() || j.size() != 16) throw Error(subject, "a transform must be 16 numbers");
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = j.at(std::size_t(4 * r + c)).get<double>();
  return isometry_from_matrix(M, subject.c_str(), 1e-6);
}

json edge_json(const EdgeRecord& e) {
  return {{"base", e.base},           {"scan", e.scan},
          {"loop", e.loop},           {"method", e.method},
          {"status", e.status},       {"message", e.message},
          {"registered", e.registered}, {"used", e.used},
          {"confidence", e.confidence}, {"quality", e.quality},
          {"icp_rmse_m", e.icp_rmse_m}, {"degenerate_along_axis", e.degenerate_along_axis},
          {"weak_direction", e.weak_direction}, {"time_ms", {{"axis", e.axis_ms}, {"total", e.total_ms}}},
          {"T_base_scan", matrix_json(e.T_base_scan)}};
}

EdgeRecord edge_from_json(const json& j, const std::string& subject) {
  EdgeRecord e;
  e.base = j.at("base").get<std::size_t>();
  e.scan = j.at("scan").get<std::size_t>();
  e.loop = j.at("loop").get<bool>();
  e.method = j.at("method").get<std::string>();
  e.status = j.at("status").get<std::string>();
  e.message = j.at("message").get<std::string>();
  e.registered = j.at("registered").get<bool>();
  e.confidence = j.at("confidence").get<double>();
  e.quality = j.at("quality").get<double>();
  e.icp_rmse_m = j.at("icp_rmse_m").get<double>();
  e.degenerate_along_axis = j.at("degenerate_along_axis").get<bool>();
  e.weak_direction = j.at("weak_direction").get<std::string>();
  e.axis_ms = j.at("time_ms").at("axis").get<double>();
  e.total_ms = j.at("time_ms").at("total").get<double>();
  e.T_base_scan = matrix_from_json(j.at("T_base_scan"), subject);
  return e;
}

// The files `slidemap map` writes that a folder listing could take for scans (the others are
// excluded by name or content anyway): never inputs when they are in the --out folder.
const std::vector<std::string> kMapOutputClouds = {"map.ply", "map.pcd"};

PairMethod parse_method(const std::string& m) {
  if (m == "icp") return PairMethod::Icp;
  if (m == "slide") return PairMethod::Slide;
  if (m == "fusion") return PairMethod::Fusion;
  if (m == "fusion-ndt") return PairMethod::FusionNdt;
  throw Error("--method", "unknown method " + m);
}

class Progress {
 public:
  explicit Progress(std::string label) : label_(std::move(label)), tty_(isatty(fileno(stderr)) != 0) {}
  void operator()(const MapProgress& p) {
    if (p.stage == "graph") {
      if (p.done == 0) std::cerr << (tty_ && open_ ? "\n" : "") << "slidemap " << label_ << ": optimising the pose graph\n";
      open_ = false;
      return;
    }
    if (p.stage != stage_) {
      if (tty_ && open_) std::cerr << "\n";
      stage_ = p.stage;
      start_ = std::chrono::steady_clock::now();
      new_done_ = 0;
    }
    if (!p.reused) ++new_done_;
    const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const double rate = el > 0 ? new_done_ / el : 0.0;
    const double eta = rate > 0 ? double(p.total - p.done) / rate : 0.0;
    const EdgeRecord& e = *p.edge;
    std::ostringstream s;
    s << std::fixed << std::setprecision(2);
    if (tty_) {
      const int width = 28, filled = int(width * p.done / std::max<std::size_t>(p.total, 1));
      s << "\r" << label_ << " " << p.stage << " [" << std::string(filled, '#') << std::string(width - filled, ' ') << "] " << p.done
        << '/' << p.total << "  " << rate << "/s  ETA " << std::setprecision(0) << eta << " s   ";
      std::cerr << s.str() << std::flush;
      open_ = p.done < p.total;
      if (!open_) std::cerr << "\n";
    } else {
      s << "slidemap " << label_ << ": " << (p.stage == "loops" ? "loop " : "pair ") << p.done << '/' << p.total << " (" << e.base
        << " -> " << e.scan << ") " << e.method << " " << e.status << ", quality " << e.quality << ", "
        << (p.reused ? std::string("from checkpoint") : std::to_string(int(e.total_ms)) + " ms");
      std::cerr << s.str() << "\n";
    }
  }

 private:
  std::string label_, stage_;
  bool tty_, open_ = false;
  std::chrono::steady_clock::time_point start_;
  std::size_t new_done_ = 0;
};

// Says which files of the input folder are not mapped, and why (all of them in report.json).
void print_ignored(const std::string& label, const std::vector<io::IgnoredFile>& ignored) {
  constexpr std::size_t kShown = 20;
  for (std::size_t i = 0; i < ignored.size() && i < kShown; ++i)
    std::cerr << "slidemap " << label << ": ignored " << ignored[i].path << ": " << ignored[i].reason << "\n";
  if (ignored.size() > kShown) std::cerr << "slidemap " << label << ": ... and " << ignored.size() - kShown << " more ignored files\n";
}

}  // namespace

ScanInputs resolve_scan_inputs(const std::vector<std::string>& inputs, const std::string& glob, const std::string& out) {
  if (inputs.empty()) throw Error("map", "no input given");
  ScanInputs r;
  if (inputs.size() == 1 && fs::is_directory(inputs[0])) {
    io::ScanListingConfig listing;
    listing.glob = glob;
    listing.output_folder = out;
    listing.output_names = kMapOutputClouds;
    io::ScanListing l = io::list_scan_folder(inputs[0], listing);
    r.files = std::move(l.scans);
    r.ignored = std::move(l.ignored);
    if (r.files.empty()) {
      std::string why = glob.empty() ? "no point cloud files in this folder" : "no point cloud files in this folder match --glob '" + glob + "'";
      if (!r.ignored.empty()) why += " (" + std::to_string(r.ignored.size()) + " file" + (r.ignored.size() == 1 ? "" : "s") + " ignored, e.g. " +
                                     fs::path(r.ignored[0].path).filename().string() + ": " + r.ignored[0].reason + ")";
      throw Error(inputs[0], why);
    }
    return r;
  }
  if (!glob.empty()) throw Error("--glob", "selects files of a folder: give one folder as INPUT");
  for (const auto& f : inputs) {
    if (fs::is_directory(f)) throw Error(f, "is a folder: give one folder, or a list of files");
    if (io::is_scan_list_path(f)) {
      for (auto& s : io::read_scan_list(f)) r.files.push_back(std::move(s));
      continue;
    }
    if (!fs::exists(f)) throw Error(f, "no such file");
    io::format_from_path(f);  // throws for an unknown extension
    r.files.push_back(f);
  }
  std::error_code ec;
  if (!out.empty() && fs::is_directory(out, ec))
    for (const auto& f : r.files) {
      const fs::path p(f);
      if (fs::equivalent(p.parent_path().empty() ? fs::path(".") : p.parent_path(), out, ec) &&
          std::find(kMapOutputClouds.begin(), kMapOutputClouds.end(), p.filename().string()) != kMapOutputClouds.end())
        throw Error(f, "is an output of slidemap map in the --out folder: outputs are never read as input");
    }
  return r;
}

MapRunSummary run_map(const MapRunOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  MapConfig config;
  config.method = parse_method(o.method);
  if (!o.config.empty()) apply_pair_config_file(config.pair, o.config);
  apply_pair_settings(config.pair, o.settings);
  if (o.last_k < 1) throw Error("--last", "must be at least 1");
  config.last_k = o.last_k;
  config.loop_closure = o.loop_closure;
  if (o.icp_init != "identity" && o.icp_init != "velocity") throw Error("--icp-init", "expected identity or velocity");
  config.icp_init = o.icp_init == "velocity" ? IcpInit::ConstantVelocity : IcpInit::Identity;
  if (!(o.map_voxel_m > 0.0)) throw Error("--map-voxel", "must be positive");

  MapRunSummary summary;
  ScanInputs inputs = resolve_scan_inputs(o.inputs, o.glob, o.out);
  summary.files = std::move(inputs.files);
  summary.ignored = std::move(inputs.ignored);
  const std::size_t n = summary.files.size();
  print_ignored(o.label, summary.ignored);
  if (fs::exists(o.out) && !fs::is_directory(o.out)) throw Error(o.out, "exists and is not a folder");
  fs::create_directories(o.out);
  const fs::path out(o.out);

  json run_id = {{"inputs", summary.files}, {"method", o.method}, {"last_k", o.last_k}, {"loop_closure", o.loop_closure},
                 {"icp_init", o.icp_init}, {"config", pair_config_to_json(config.pair)}};
  const std::string checkpoint_path = (out / "checkpoint.json").string();
  std::vector<EdgeRecord> finished;
  if (o.resume && fs::exists(checkpoint_path)) {
    json cp;
    try {
      std::ifstream in(checkpoint_path);
      cp = json::parse(in);
    } catch (const std::exception& e) {
      throw Error(checkpoint_path, std::string("unreadable checkpoint: ") + e.what());
    }
    if (!cp.contains("run") || cp["run"] != run_id)
      throw Error(checkpoint_path, "was written by a run with other inputs or settings; drop --resume to start over");
    for (const auto& e : cp.at("edges")) finished.push_back(edge_from_json(e, checkpoint_path));
    summary.reused = finished.size();
    std::cerr << "slidemap " << o.label << ": resuming, " << finished.size() << " registrations from the checkpoint\n";
  } else if (o.resume) {
    std::cerr << "slidemap " << o.label << ": no checkpoint in " << o.out << ", starting from the beginning\n";
  }

  auto load = [&](std::size_t i) { return io::read_cloud(summary.files.at(i)).cloud; };
  Progress progress(o.label);
  MapCallbacks callbacks;
  callbacks.progress = [&](const MapProgress& p) { progress(p); };
  callbacks.checkpoint = [&](const std::vector<EdgeRecord>& edges) {
    json cp = {{"slidemap_checkpoint", 1}, {"run", run_id}, {"edges", json::array()}};
    for (const auto& e : edges) cp["edges"].push_back(edge_json(e));
    io::write_text_atomically(checkpoint_path, cp.dump() + "\n");
  };
  std::cerr << "slidemap " << o.label << ": " << n << " scans, method " << o.method << ", last " << o.last_k
            << (o.loop_closure ? ", loop closure" : "") << "\n";
  summary.result = build_map(n, load, config, finished, callbacks);
  const MapResult& r = summary.result;

  // Outputs (each atomic).
  std::vector<io::StampedPose> stamped;
  for (std::size_t i = 0; i < n; ++i) stamped.push_back({double(i), r.T_world[i]});
  io::write_kitti_poses((out / "poses_kitti.txt").string(), r.T_world);
  io::write_tum_poses((out / "poses_tum.txt").string(), stamped);
  if (r.graph) io::write_kitti_poses((out / "poses_odometry_kitti.txt").string(), r.T_world_odometry);
  std::cerr << "slidemap " << o.label << ": merging the map\n";
  const io::MapCloud map = merge_scans(n, load, r.T_world, o.map_voxel_m);
  io::write_map_cloud((out / "map.ply").string(), map);
  io::write_map_cloud((out / "map.pcd").string(), map);
  io::write_png((out / "map_top.png").string(), render_map(map.cloud, r.T_world, MapView::Top));
  io::write_png((out / "map_side.png").string(), render_map(map.cloud, r.T_world, MapView::Side));

  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  json report;
  report["slidemap_version"] = SLIDEMAP_VERSION;
  report["scans"] = n;
  report["files"] = summary.files;
  json ignored = json::array();
  for (const auto& f : summary.ignored) ignored.push_back({{"path", f.path}, {"reason", f.reason}});
  report["ignored_inputs"] = ignored;
  report["method"] = o.method;
  report["last_k"] = o.last_k;
  report["loop_closure"] = o.loop_closure;
  report["icp_init"] = o.icp_init;
  report["map_voxel_m"] = o.map_voxel_m;
  report["map_points"] = map.cloud.size();
  report["scan_status"] = r.scan_status;
  std::size_t fallback = 0, weak = 0;
  for (const auto& s : r.scan_status) fallback += s == "fallback", weak += s == "weak";
  report["fallback_scans"] = fallback;
  report["weak_scans"] = weak;
  json pairs = json::array(), loops = json::array();
  for (const auto& e : r.edges) (e.loop ? loops : pairs).push_back(edge_json(e));
  report["pairs"] = pairs;
  if (o.loop_closure) {
    report["loops"] = loops;
    report["loop_candidates"] = r.loop_candidates;
    report["loops_accepted"] = r.loops_accepted;
    if (r.graph) {
      double max_shift = 0;
      for (std::size_t i = 0; i < n; ++i)
        max_shift = std::max(max_shift, (r.T_world[i].translation() - r.T_world_odometry[i].translation()).norm());
      report["pose_graph"] = {{"initial_cost", r.graph->initial_cost}, {"final_cost", r.graph->final_cost},
                              {"iterations", r.graph->iterations}, {"converged", r.graph->converged},
                              {"message", r.graph->message}, {"linear_solver", r.graph->linear_solver},
                              {"time_s", r.graph->seconds},
                              {"max_pose_shift_m", max_shift},
                              {"drift_closure_m", (r.T_world_odometry.back().translation() - r.T_world.back().translation()).norm()}};
    }
  }
  report["registrations_reused"] = summary.reused;
  report["time_s"] = {{"mapping", r.seconds}, {"total", summary.seconds}};
  report["config"] = run_id["config"];
  io::write_text_atomically((out / "report.json").string(), report.dump(2) + "\n");
  std::cerr << "slidemap " << o.label << ": " << n << " scans, " << fallback << " fallback, " << weak << " weak";
  if (o.loop_closure) std::cerr << ", " << r.loops_accepted << "/" << r.loop_candidates << " loop closures";
  std::cerr << ", " << map.cloud.size() << " map points -> " << o.out << " (" << std::fixed << std::setprecision(1)
            << summary.seconds << " s)\n"
            << std::defaultfloat;
  return summary;
}

Command add_map_command(CLI::App& root) {
  auto opt = std::make_shared<MapRunOptions>();
  CLI::App* app = root.add_subcommand("map", "Map a scan sequence: poses, merged map, top/side images, report");
  app->add_option("INPUT", opt->inputs,
                  "A folder (its point cloud files, sorted naturally; poses, matrices and notes are ignored, see docs/formats.md), "
                  "a 3DTK folder, files in order, or a list file (.lst/.list: one path a line, relative to the list)")
      ->required();
  CLI::Option_group* output = app->add_option_group("output", "--out, --list or both");
  output->add_option("--out", opt->out, "Output folder");
  output->add_flag("--list", opt->list_only,
                   "Print the scans that would be mapped, in order (stdout), and the ignored files (stderr), then exit");
  output->require_option(1, 2);
  app->add_option("--glob", opt->glob, "With a folder: map only the files whose names match PATTERN (* ? [...])");
  app->add_option("--method", opt->method, "icp | slide | fusion | fusion-ndt")
      ->check(CLI::IsMember({"icp", "slide", "fusion", "fusion-ndt"}))
      ->capture_default_str();
  app->add_option("--config", opt->config, "JSON file of registration settings (as `slidemap register --json` echoes)");
  app->add_option("--set", opt->settings, "One registration setting key=value (repeatable)");
  app->add_option("--last", opt->last_k, "Register each scan to the last K scans and keep the most trustworthy")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app->add_flag("--loop-closure", opt->loop_closure, "Detect revisits, verify them by fusion, optimise a robust pose graph");
  app->add_flag("--resume", opt->resume, "Continue from DIR/checkpoint.json without redoing finished registrations");
  app->add_option("--icp-init", opt->icp_init, "ICP start: identity (the thesis's baseline) or velocity (constant velocity)")
      ->check(CLI::IsMember({"identity", "velocity"}))
      ->capture_default_str();
  app->add_option("--map-voxel", opt->map_voxel_m, "Voxel size of the merged map (m)")->check(cell_length_m())->capture_default_str();
  return {app, [opt] {
            if (opt->list_only) {
              const ScanInputs in = resolve_scan_inputs(opt->inputs, opt->glob, opt->out);
              print_ignored(opt->label, in.ignored);
              for (const auto& f : in.files) std::cout << f << "\n";
              return kExitOk;
            }
            run_map(*opt);
            return kExitOk;
          }};
}

}  // namespace slidemap::app

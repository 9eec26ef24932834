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
#include "geometry/io/threedtk.hpp"
#include "geometry/io/utf8.hpp"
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

json hypotheses_json(const std::vector<WeightedHypothesis>& hs) {
  json a = json::array();
  for (const auto& h : hs) a.push_back({{"source", h.source}, {"weight", h.weight}, {"T_base_scan", matrix_json(h.T_base_scan)}});
  return a;
}

json edge_json(const EdgeRecord& e) {
  return {{"base", e.base},           {"scan", e.scan},
          {"loop", e.loop},           {"method", e.method},
          {"status", e.status},       {"message", io::valid_utf8(e.message)},
          {"registered", e.registered}, {"used", e.used},
          {"confidence", e.confidence}, {"quality", e.quality},
          {"icp_rmse_m", e.icp_rmse_m}, {"degenerate_along_axis", e.degenerate_along_axis},
          {"weak_direction", e.weak_direction}, {"time_ms", {{"axis", e.axis_ms}, {"total", e.total_ms}}},
          {"T_base_scan", matrix_json(e.T_base_scan)}, {"hypotheses", hypotheses_json(e.hypotheses)},
          {"hypothesis_used", e.hypothesis_used}, {"decision", io::valid_utf8(e.decision)}};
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
  for (const auto& h : j.at("hypotheses")) {
    const double w = h.at("weight").get<double>();
    if (!(w > 0.0) || !(w <= 1.0)) throw Error(subject, "a hypothesis weight must be in (0, 1]");
    e.hypotheses.push_back({matrix_from_json(h.at("T_base_scan"), subject), w, h.at("source").get<std::string>()});
  }
  return e;
}

// FNV-1a, 64 bit: the checkpoint's checksum (it detects edits and corruption, not tampering).
std::string checksum(const std::string& text) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) h = (h ^ c) * 1099511628211ull;
  std::ostringstream s;
  s << std::hex << std::setw(16) << std::setfill('0') << h;
  return s.str();
}

// What identifies the inputs of a run: each scan's path, size and modification time.
json inputs_json(const std::vector<std::string>& files) {
  json a = json::array();
  for (const auto& f : files) {
    std::error_code ec;
    const auto size = fs::file_size(f, ec);
    const auto mtime = fs::last_write_time(f, ec).time_since_epoch().count();
    a.push_back({{"path", io::valid_utf8(f)}, {"size", ec ? 0 : size}, {"mtime", ec ? 0 : mtime}});
  }
  return a;
}

// The name of the first field of `a` that differs from `b` (both objects), for the refusal message.
std::string first_difference(const json& a, const json& b) {
  for (auto it = b.begin(); it != b.end(); ++it)
    if (!a.contains(it.key()) || a[it.key()] != it.value()) return it.key();
  for (auto it = a.begin(); it != a.end(); ++it)
    if (!b.contains(it.key())) return it.key();
  return "";
}

// The registrations of a checkpoint written by a run with `run_id` over `n` scans; throws
// slidemap::Error naming the file and the problem when it is unreadable, edited, or from another run.
std::vector<EdgeRecord> read_checkpoint(const std::string& path, const json& run_id, std::size_t n) {
  json cp;
  try {
    std::ifstream in(path);
    cp = json::parse(in);
  } catch (const std::exception& e) {
    throw Error(path, std::string("unreadable checkpoint: ") + e.what());
  }
  if (!cp.is_object() || cp.value("slidemap_checkpoint", 0) != 2 || !cp.contains("run") || !cp.contains("edges") ||
      !cp.contains("checksum") || !cp["edges"].is_array())
    throw Error(path, "is not a slidemap map checkpoint (version 2); drop --resume to start over");
  if (cp["checksum"] != checksum(cp["run"].dump() + cp["edges"].dump()))
    throw Error(path, "was edited or is corrupt (its checksum does not match); drop --resume to start over");
  if (cp["run"] != run_id) {
    const std::string field = cp["run"].is_object() ? first_difference(cp["run"], run_id) : "run";
    throw Error(path, "was written by a run with other " + (field.empty() ? std::string("settings") : field) +
                          (field == "inputs" ? " (a scan was added, removed, moved or modified)" : "") + "; drop --resume to start over");
  }
  std::vector<EdgeRecord> edges;
  try {
    for (const auto& j : cp["edges"]) {
      EdgeRecord e = edge_from_json(j, path);
      if (!(e.base < e.scan && e.scan < n)) throw Error(path, "an edge joins scans out of the sequence");
      edges.push_back(std::move(e));
    }
  } catch (const json::exception& e) {
    throw Error(path, std::string("a malformed edge: ") + e.what());
  }
  return edges;
}

// Every file `slidemap map` writes into its --out folder; manifest.json is written last.
const std::vector<std::string> kMapOutputs = {"poses_kitti.txt", "poses_tum.txt", "poses_odometry_kitti.txt", "map.ply", "map.pcd",
                                              "map_top.png",     "map_side.png",  "report.json",              "manifest.json"};

// Before a run writes into `out`: the outputs of an earlier run there are removed (they belong to
// other results; the checkpoint stays for --resume), and so are the temporaries of a write that was
// killed (".NAME.XXXXXX", geometry/io/atomic_file.hpp).
void clear_previous_outputs(const fs::path& out) {
  std::error_code ec;
  for (const auto& name : kMapOutputs) fs::remove(out / name, ec);
  for (const auto& entry : fs::directory_iterator(out, ec)) {
    const std::string f = entry.path().filename().string();
    for (const auto& name : kMapOutputs)
      if (f.size() == name.size() + 8 && f[0] == '.' && f.compare(1, name.size(), name) == 0 && f[name.size() + 1] == '.')
        fs::remove(entry.path(), ec);
    if (f.size() == std::string("checkpoint.json").size() + 8 && f.compare(0, 17, ".checkpoint.json.") == 0) fs::remove(entry.path(), ec);
  }
}

// The manifest names every output with its size and checksum; it is written last, so a folder
// without one holds an interrupted run's outputs, and one whose files do not match was changed.
void write_manifest(const fs::path& out) {
  json files = json::array();
  for (const auto& name : kMapOutputs) {
    if (name == "manifest.json" || !fs::exists(out / name)) continue;
    std::ifstream in(out / name, std::ios::binary);
    std::ostringstream data;
    data << in.rdbuf();
    files.push_back({{"file", name}, {"bytes", data.str().size()}, {"fnv1a64", checksum(data.str())}});
  }
  io::write_text_atomically((out / "manifest.json").string(),
                            json({{"slidemap_version", SLIDEMAP_VERSION}, {"complete", true}, {"outputs", files}}).dump(2) + "\n");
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

// Says what the map left out and why: scans it could not use or place, registrations it rejected.
void print_decisions(const std::string& label, const MapResult& r, const std::vector<std::string>& files) {
  constexpr std::size_t kShown = 20;
  std::size_t shown = 0;
  for (std::size_t i = 0; i < r.scan_status.size(); ++i)
    if (!r.scan_reason[i].empty() && shown++ < kShown)
      std::cerr << "slidemap " << label << ": scan " << i << " (" << io::valid_utf8(files[i]) << ") " << r.scan_status[i] << ": " << r.scan_reason[i] << "\n";
  for (const auto& e : r.edges)
    if (!e.hypotheses.empty() && !e.used && shown++ < kShown)
      std::cerr << "slidemap " << label << ": " << (e.loop ? "loop " : "pair ") << e.base << " -> " << e.scan << " (" << e.status
                << ") not used: " << e.decision << "\n";
  if (shown > kShown) std::cerr << "slidemap " << label << ": ... " << shown - kShown << " more in report.json\n";
}

// The ground truth of a run: --gt, else the 3DTK .pose file beside every scan (none when a scan has
// none).
std::optional<std::vector<Eigen::Isometry3d>> ground_truth(const MapRunOptions& o, const std::vector<std::string>& files) {
  if (!o.gt.empty()) return io::read_poses(o.gt);
  std::vector<Eigen::Isometry3d> poses;
  for (const auto& f : files) {
    const fs::path p(f);
    if (p.extension() != ".3d") return std::nullopt;
    const fs::path pose = fs::path(p).replace_extension(".pose");
    std::error_code ec;
    if (!fs::is_regular_file(pose, ec)) return std::nullopt;
    poses.push_back(io::read_3dtk_pose(pose.string()));
  }
  if (poses.empty()) return std::nullopt;
  return poses;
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
  config.predict_prior = o.predict;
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
  clear_previous_outputs(out);

  json run_id = {{"inputs", inputs_json(summary.files)}, {"method", o.method}, {"last_k", o.last_k}, {"loop_closure", o.loop_closure},
                 {"icp_init", o.icp_init}, {"predict", o.predict}, {"config", pair_config_to_json(config.pair)}};
  const std::string checkpoint_path = (out / "checkpoint.json").string();
  std::vector<EdgeRecord> finished;
  if (o.resume && fs::exists(checkpoint_path)) {
    finished = read_checkpoint(checkpoint_path, run_id, n);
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
    json cp = {{"slidemap_checkpoint", 2}, {"run", run_id}, {"edges", json::array()}};
    for (const auto& e : edges) cp["edges"].push_back(edge_json(e));
    cp["checksum"] = checksum(cp["run"].dump() + cp["edges"].dump());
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
  MapMarks marks;
  for (const auto& e : r.edges)
    if (!e.hypotheses.empty() && !e.used) marks.rejected_pairs.emplace_back(e.base, e.scan);
  for (std::size_t i = 0; i < n; ++i)
    if (r.scan_status[i] == "failed" || r.scan_status[i] == "unplaced") marks.gap_scans.push_back(i);
  io::write_png((out / "map_top.png").string(), render_map(map.cloud, r.T_world, MapView::Top, {}, marks));
  io::write_png((out / "map_side.png").string(), render_map(map.cloud, r.T_world, MapView::Side, {}, marks));

  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  json report;
  report["slidemap_version"] = SLIDEMAP_VERSION;
  report["scans"] = n;
  json files = json::array();
  for (const auto& f : summary.files) files.push_back(io::valid_utf8(f));
  report["files"] = files;
  json ignored = json::array();
  for (const auto& f : summary.ignored) ignored.push_back({{"path", io::valid_utf8(f.path)}, {"reason", io::valid_utf8(f.reason)}});
  report["ignored_inputs"] = ignored;
  report["method"] = o.method;
  report["last_k"] = o.last_k;
  report["loop_closure"] = o.loop_closure;
  report["icp_init"] = o.icp_init;
  report["map_voxel_m"] = o.map_voxel_m;
  report["map_points"] = map.cloud.size();
  report["scan_status"] = r.scan_status;
  json reasons = json::object();
  for (std::size_t i = 0; i < n; ++i)
    if (!r.scan_reason[i].empty()) reasons[std::to_string(i)] = {{"file", io::valid_utf8(summary.files[i])}, {"status", r.scan_status[i]}, {"reason", io::valid_utf8(r.scan_reason[i])}};
  report["scan_problems"] = reasons;
  std::size_t unplaced = 0, failed = 0, weak = 0, rejected = 0;
  for (const auto& s : r.scan_status) unplaced += s == "unplaced", failed += s == "failed", weak += s == "weak";
  for (const auto& e : r.edges) rejected += !e.loop && !e.hypotheses.empty() && !e.used;
  report["gaps"] = r.gaps;
  report["unplaced_scans"] = unplaced;
  report["failed_scans"] = failed;
  report["weak_scans"] = weak;
  report["rejected_pairs"] = rejected;
  report["allow_gaps"] = o.allow_gaps;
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
  if (const auto gt = ground_truth(o, summary.files)) {
    if (gt->size() != n)
      throw Error(o.gt.empty() ? "3DTK .pose files" : o.gt, "has " + std::to_string(gt->size()) + " poses for " + std::to_string(n) + " scans");
    summary.evaluation = evaluate_json(r.T_world, *gt, {});
    report["evaluation"] = *summary.evaluation;
    report["evaluation"]["ground_truth"] = o.gt.empty() ? std::string("3DTK .pose files") : io::valid_utf8(o.gt);
  }
  report["registrations_reused"] = summary.reused;
  report["time_s"] = {{"mapping", r.seconds}, {"total", summary.seconds}};
  report["config"] = run_id["config"];
  io::write_text_atomically((out / "report.json").string(), report.dump(2) + "\n");
  write_manifest(out);
  print_decisions(o.label, r, summary.files);
  std::cerr << "slidemap " << o.label << ": " << n << " scans, " << weak << " weak, " << unplaced << " unplaced, " << failed
            << " failed, " << rejected << " registrations rejected";
  if (o.loop_closure) std::cerr << ", " << r.loops_accepted << "/" << r.loop_candidates << " loop closures";
  if (summary.evaluation)
    std::cerr << ", ATE " << std::fixed << std::setprecision(3) << (*summary.evaluation)["ate_m"]["rmse"].get<double>() << " m against the ground truth"
              << std::defaultfloat;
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
  app->add_option("--last", opt->last_k, "Register each scan to the last K scans; the map keeps the links that agree with each other")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  app->add_flag("--loop-closure", opt->loop_closure, "Detect revisits, verify them by fusion, optimise a robust pose graph");
  app->add_flag("!--no-predict", opt->predict,
                "Fusion does not verify the pose the placement so far predicts (the previous motion repeated) as a hypothesis");
  app->add_option("--gt", opt->gt, "Ground-truth poses (KITTI or TUM): ATE and RPE in report.json and the summary "
                                   "(3DTK scans with .pose files are evaluated against those without it)");
  app->add_flag("--allow-gaps", opt->allow_gaps,
                "Exit 0 even when some scans could not be used or placed (they are listed in report.json)");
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
            const MapRunSummary m = run_map(*opt);
            if (m.result.gaps > 0 && !opt->allow_gaps) {
              std::cerr << "slidemap: error: " << opt->out << ": " << m.result.gaps << " of " << m.files.size()
                        << " scans could not be placed (see report.json \"scan_problems\"); the outputs are written, "
                           "--allow-gaps accepts a map with gaps\n";
              return kExitBadInput;
            }
            return kExitOk;
          }};
}

}  // namespace slidemap::app

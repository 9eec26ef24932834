// SPDX-License-Identifier: GPL-3.0-or-later
// slidemap-bench-length: registration time against the length of tunnel a scan sees, and the time per
// stage of one pair (issues 5, 6, 9).
//
//   slidemap-bench-length simulate --out DIR [--ranges 5,10,20,40] [--world-length 200] [--seed 1]
//       One long simulated tunnel; the same two stops (2.5 m apart, in the middle) scanned with the
//       scanner's maximum range set to each R, so a scan sees up to 2R of tunnel. Writes
//       DIR/range-R/{scans/scan_000.pcd, scans/scan_001.pcd, poses_kitti.txt, info.json}
//       (info.json: points, tunnel seen along the true centreline).
//   slidemap-bench-length run --pair DIR [--index I] --method slide|fusion [--threads N[,M]] [--repeats K]
//       register_pair on DIR's pair I (scans I, I+1) (any folder bench_data's load_dataset reads), median of K
//       runs, one JSON line on stdout: end-to-end wall and CPU time, the stages, the point error and
//       the peak RSS of this process (so run one process per size and method). With a list of thread
//       counts, the runs alternate between them and each gets its own line (the RSS is then shared).
//
// Stages: axis (both scans; with AxisResult's own split: prepare = scale estimate and downsampling,
// detect, assess), partition (the oriented box search over both scans' image boxes:
// BoxSearch build + one query per image, re-timed here on the very boxes register_slide cut, since
// make_slide_images reports partition and histograms together), images (the rest of image
// building: histograms, blur levels, axis extension), compare (both axis orientations: the slide
// total minus images, transform and verify, because SlideRegistrationResult::compare_ms holds the chosen
// orientation's comparison only), transform (SVD per hypothesis), verify (the slide hypotheses scored
// by a full-resolution point-to-plane fit, when there are several), refine (fusion: downsampling,
// overlap per hypothesis, ICP, verification), other (register_pair's remainder).
#include <sys/resource.h>
#include <tbb/global_control.h>
#include <tbb/info.h>
#include <tbb/parallel_for.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <cmath>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench/bench_data.hpp"
#include "geometry/box_search.hpp"
#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/poses.hpp"
#include "geometry/knn_search.hpp"
#include "geometry/voxel_grid.hpp"
#include "registration/register_pair.hpp"
#include "simulation/sequence.hpp"
#include "simulation/tunnel_world.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;
using namespace slidemap;
using namespace slidemap::bench;

namespace {

double ms_between(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

double peak_rss_mb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / 1024.0;
}

std::vector<double> parse_list(const std::string& s) {
  std::vector<double> v;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) v.push_back(std::stod(item));
  return v;
}

/// Tunnel seen by a scan: the 1st to 99th percentile of its points' arc length along the true main
/// centreline (points beside the main passage, in the side branch, count at their nearest centreline
/// point). World-frame points: T_world_sensor * p.
json seen_length(const sim::World& world, const PointCloud& cloud, const Eigen::Isometry3d& T_world_sensor) {
  const auto& line = world.centerlines.at(0).points;
  std::vector<Eigen::Vector3f> pts;
  std::vector<double> s_of(line.size(), 0.0);
  for (std::size_t i = 0; i < line.size(); ++i) {
    pts.push_back(line[i].cast<float>());
    if (i > 0) s_of[i] = s_of[i - 1] + (line[i] - line[i - 1]).norm();
  }
  const KnnIndex index(pts);
  std::vector<double> s;
  s.reserve(cloud.size());
  for (const auto& p : cloud.points) s.push_back(s_of[index.nearest(T_world_sensor * p.cast<double>()).index]);
  std::sort(s.begin(), s.end());
  const auto q = [&](double f) { return s[static_cast<std::size_t>(f * double(s.size() - 1))]; };
  const double sensor_s = s_of[index.nearest(T_world_sensor.translation()).index];
  return {{"seen_m", q(0.99) - q(0.01)}, {"s_lo_m", q(0.01)}, {"s_hi_m", q(0.99)}, {"sensor_s_m", sensor_s}};
}

int cmd_simulate(const std::string& out, const std::string& ranges, double world_length, unsigned seed, double width,
                 double height) {
  sim::TunnelConfig tc;
  tc.seed = seed;
  tc.length_m = world_length;
  if (width > 0) tc.width_m = width;
  if (height > 0) tc.height_m = height;
  const sim::World world = sim::make_tunnel_world(tc);
  sim::SequenceConfig sc;
  sc.seed = seed;
  sc.path.scans = 2;
  sc.path.up_and_back = false;
  sc.path.start_m = 0.5 * world.length_m - 0.5 * sc.path.spacing_m;
  for (double r : parse_list(ranges)) {
    sc.scanner.max_range_m = r;
    char name[32];
    std::snprintf(name, sizeof name, "range-%g", r);
    const fs::path dir = fs::path(out) / name;
    fs::create_directories(dir / "scans");
    json info = {{"max_range_m", r}, {"world_length_m", world.length_m}, {"width_m", tc.width_m}, {"height_m", tc.height_m},
                 {"seed", seed}, {"scans", json::array()}};
    const sim::SequenceResult res = sim::simulate_sequence(world, sc, [&](sim::SequenceScan&& s) {
      char scan_name[32];
      std::snprintf(scan_name, sizeof scan_name, "scan_%03zu.pcd", s.index);
      io::write_cloud((dir / "scans" / scan_name).string(), s.cloud);
      json si = seen_length(world, s.cloud, s.T_world_sensor);
      si["points"] = s.cloud.size();
      si["rays"] = s.stats.rays;
      si["returns"] = s.stats.returns;
      si["simulate_s"] = s.seconds;
      info["scans"].push_back(si);
    });
    io::write_kitti_poses((dir / "poses_kitti.txt").string(), res.T_world_sensor);
    std::ofstream(dir / "info.json") << info.dump(2) << "\n";
    std::cout << json{{"pair", dir.string()}, {"info", info}}.dump() << std::endl;
  }
  return 0;
}

/// Scans that see `L` m of tunnel: a forward drive (stops every 2.5 m) simulated once; the base "scan"
/// of length L merges the stops 0..n-1 in stop 0's frame, the new one the stops 1..n in stop 1's frame,
/// with n such that the merge spans about L (a forward-looking scan sees ~6.5 m ahead of its stop), then
/// one centre-point voxel grid of `voxel_m` over the merge. (A longer maximum range does not make a
/// single nod scan see farther here: the walls of a 1.2 m bore are at grazing incidence beyond ~7 m.)
int cmd_submaps(const std::string& out, const std::string& lengths, double voxel_m, unsigned seed) {
  const std::vector<double> Ls = parse_list(lengths);
  const double L_max = *std::max_element(Ls.begin(), Ls.end());
  const double spacing = 2.5, ahead = 6.5;
  const auto stops_for = [&](double L) { return std::max(2, static_cast<int>(std::lround((L - ahead) / spacing)) + 1); };
  const int n_max = stops_for(L_max);
  sim::TunnelConfig tc;
  tc.seed = seed;
  tc.length_m = 3.0 + spacing * (n_max + 1) + ahead + 10.0;
  const sim::World world = sim::make_tunnel_world(tc);
  sim::SequenceConfig sc;
  sc.seed = seed;
  sc.path.scans = n_max + 1;
  sc.path.spacing_m = spacing;
  sc.path.up_and_back = false;
  std::vector<PointCloud> clouds;
  const sim::SequenceResult res = sim::simulate_sequence(world, sc, [&](sim::SequenceScan&& s) { clouds.push_back(std::move(s.cloud)); });
  const auto& T = res.T_world_sensor;
  const auto merge = [&](int first, int n) {
    PointCloud m;
    const Eigen::Isometry3d T_first_world = T[static_cast<std::size_t>(first)].inverse();
    for (int k = first; k < first + n; ++k) {
      const Eigen::Isometry3f T_first_k = (T_first_world * T[static_cast<std::size_t>(k)]).cast<float>();
      for (const auto& p : clouds[static_cast<std::size_t>(k)].points) m.points.push_back(T_first_k * p);
    }
    return voxel_downsample(m, {voxel_m, VoxelMode::Center});
  };
  for (double L : Ls) {
    const int n = stops_for(L);
    char name[32];
    std::snprintf(name, sizeof name, "length-%g", L);
    const fs::path dir = fs::path(out) / name;
    fs::create_directories(dir / "scans");
    json info = {{"length_m", L}, {"stops_merged", n}, {"voxel_m", voxel_m}, {"world_length_m", world.length_m},
                 {"seed", seed}, {"scans", json::array()}};
    for (int first : {0, 1}) {
      const PointCloud m = merge(first, n);
      char scan_name[32];
      std::snprintf(scan_name, sizeof scan_name, "scan_%03d.pcd", first);
      io::write_cloud((dir / "scans" / scan_name).string(), m);
      json si = seen_length(world, m, T[static_cast<std::size_t>(first)]);
      si["points"] = m.size();
      info["scans"].push_back(si);
    }
    io::write_kitti_poses((dir / "poses_kitti.txt").string(), {T[0], T[1]});
    std::ofstream(dir / "info.json") << info.dump(2) << "\n";
    std::cout << json{{"pair", dir.string()}, {"info", info}}.dump() << std::endl;
  }
  return 0;
}

/// The boxes make_slide_images cuts along `axis` (the same placement: symmetric about the middle).
std::vector<OrientedBox> image_boxes(const NaturalAxis& axis, double spacing, double length, double max_radius) {
  std::vector<OrientedBox> boxes;
  const double L = axis.length();
  const auto count = static_cast<std::size_t>(std::floor(L / spacing)) + 1;
  const double s0 = 0.5 * (L - static_cast<double>(count - 1) * spacing);
  for (std::size_t k = 0; k < count; ++k) {
    const AxisFrame f = axis.frame_at(std::min(L, s0 + static_cast<double>(k) * spacing));
    OrientedBox box;
    box.center = f.origin;
    box.rotation.col(0) = f.tangent.cross(f.gravity_ref);
    box.rotation.col(1) = f.gravity_ref;
    box.rotation.col(2) = f.tangent;
    box.half_extent_m = Eigen::Vector3d(max_radius, max_radius, 0.5 * length);
    boxes.push_back(box);
  }
  return boxes;
}

/// Partition as make_slide_images does it: one BoxSearch over the cloud, the box queries in parallel.
double partition_ms(const PointCloud& cloud, const std::vector<OrientedBox>& boxes, std::size_t& members, double& build_ms) {
  const auto t0 = std::chrono::steady_clock::now();
  const BoxSearch search(cloud.points);
  build_ms += ms_between(t0, std::chrono::steady_clock::now());
  std::vector<std::size_t> found(boxes.size(), 0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, boxes.size(), 1), [&](const auto& range) {
    for (std::size_t k = range.begin(); k != range.end(); ++k) found[k] = search.query(boxes[k]).size();
  });
  const double ms = ms_between(t0, std::chrono::steady_clock::now());
  for (std::size_t n : found) members += n;
  return ms;
}

double median_of(std::vector<double> v) { return median(std::move(v)); }

double cpu_ms() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return 1e3 * (static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec)) +
         1e-3 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

struct RunSeries {
  std::map<std::string, std::vector<double>> ms;
  PairResult last;
  std::size_t members = 0, images = 0;
};

/// One register_pair run with its stage times appended to `series`.
void run_once(const PointCloud& base, const PointCloud& cloud_new, PairMethod method, const PairConfig& pc, RunSeries& series) {
  auto& t = series.ms;
  const double c0 = cpu_ms();
  const auto t0 = std::chrono::steady_clock::now();
  PairResult r = register_pair(base, cloud_new, method, pc);
  const double total = ms_between(t0, std::chrono::steady_clock::now());
  t["cpu"].push_back(cpu_ms() - c0);
  t["total"].push_back(total);
  t["axis"].push_back(r.axis_ms);
  t["axis_prepare"].push_back(r.base_axis.timings.prepare_ms + r.new_axis.timings.prepare_ms);
  t["axis_detect"].push_back(r.base_axis.timings.detect_ms + r.new_axis.timings.detect_ms);
  t["axis_assess"].push_back(r.base_axis.timings.assess_ms + r.new_axis.timings.assess_ms);
  double staged = r.axis_ms;
  if (r.slide && r.slide->images_ms > 0) {
    const SlideRegistrationResult& s = *r.slide;
    const auto& ic = pc.fusion.slide.images;
    const double len = ic.box_length_m > 0 ? ic.box_length_m : 2.0 * ic.box_spacing_m;
    series.members = 0;
    const auto bb = image_boxes(s.base_axis_used, ic.box_spacing_m, len, s.max_radius_m);
    const auto nb = image_boxes(s.new_axis_used, ic.box_spacing_m, len, s.max_radius_m);
    series.images = bb.size() + nb.size();
    double build = 0.0;
    const double part = partition_ms(base, bb, series.members, build) + partition_ms(cloud_new, nb, series.members, build);
    t["partition"].push_back(part);
    t["partition_build"].push_back(build);
    t["slide_images"].push_back(s.images_ms);  // partition + histograms, as measured inside
    t["images"].push_back(std::max(0.0, s.images_ms - part));
    t["compare"].push_back(std::max(0.0, s.total_ms - s.images_ms - s.extract_ms - s.verify_ms));
    t["compare_chosen"].push_back(s.compare_ms);
    t["transform"].push_back(s.extract_ms);
    t["verify"].push_back(s.verify_ms);
    staged += s.total_ms;
  }
  if (method == PairMethod::Fusion || method == PairMethod::FusionNdt) {
    // register_pair does not pass FusionResult::refine_ms on: the fusion's remainder after the
    // slide registration is the refinement (downsampling, overlap, ICP, verification).
    const double refine = std::max(0.0, r.total_ms - staged);
    t["refine"].push_back(refine);
    staged += refine;
  }
  t["other"].push_back(std::max(0.0, total - staged));
  series.last = std::move(r);
}

int cmd_run(const std::string& pair_dir, int index, const std::string& method_name, const std::string& threads_list,
            int repeats) {
  const PairMethod method = method_name == "slide" ? PairMethod::Slide
                            : method_name == "fusion" ? PairMethod::Fusion
                            : method_name == "fusion-ndt" ? PairMethod::FusionNdt
                                                         : PairMethod::Icp;
  if (method == PairMethod::Icp && method_name != "icp") throw Error(method_name, "method must be icp, slide, fusion or fusion-ndt");
  std::vector<int> threads;
  for (double v : parse_list(threads_list)) threads.push_back(v > 0 ? static_cast<int>(v) : tbb::info::default_concurrency());
  if (threads.empty()) threads.push_back(tbb::info::default_concurrency());
  const BenchDataset ds = load_dataset(pair_dir, index + 1, "/tmp", 1);
  if (static_cast<int>(ds.pairs.size()) <= index) throw Error(pair_dir, "no scan pair " + std::to_string(index));
  const BenchPair& p = ds.pairs[static_cast<std::size_t>(index)];
  const PointCloud base = io::read_cloud(p.base_path).cloud;
  const PointCloud cloud_new = io::read_cloud(p.new_path).cloud;
  const PairConfig pc;

  // Thread counts interleaved run by run, so a change of the machine's load hits them alike.
  std::map<int, RunSeries> series;
  for (int k = 0; k < std::max(1, repeats); ++k)
    for (int th : threads) {
      const tbb::global_control tc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(th));
      run_once(base, cloud_new, method, pc, series[th]);
    }
  for (int th : threads) {
    RunSeries& sr = series[th];
    const PairResult& last = sr.last;
    json out = {{"pair", pair_dir},
                {"pair_label", p.label},
                {"method", method_name},
                {"threads", th},
                {"threads_interleaved", threads},
                {"repeats", std::max(1, repeats)},
                {"points_base", base.size()},
                {"points_new", cloud_new.size()},
                {"status", last.status},
                {"registered", last.registered},
                {"hypotheses", last.hypotheses_tried},
                {"icp_iterations", last.refine ? last.refine->iterations : 0},
                {"images", sr.images},
                {"box_members", sr.members},
                {"error_m", point_error_m(cloud_new, last.T_base_new, p.T_base_new_true)},
                {"peak_rss_mb", peak_rss_mb()}};
    if (last.base_axis.axis.size() >= 2) out["base_axis_length_m"] = last.base_axis.axis.length();
    if (last.slide) out["base_axis_used_length_m"] = last.slide->base_axis_used.length();
    json ms;
    for (auto& [k, v] : sr.ms) ms[k] = median_of(v);
    out["ms"] = ms;
    out["total_ms_all"] = sr.ms["total"];
    std::ifstream info(fs::path(pair_dir) / "info.json");
    if (info) out["info"] = json::parse(info);
    std::cout << out.dump() << std::endl;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"slidemap-bench-length: registration time against tunnel length, and per stage"};
  app.require_subcommand(1);
  std::string out = "bench-out/length", ranges = "5,10,20,40", lengths, pair, method = "fusion";
  double world_length = 200.0, voxel = 0.02, width = 0.0, height = 0.0;
  unsigned seed = 1;
  std::string threads = "0";
  int repeats = 3, index = 0;
  auto* sim = app.add_subcommand("simulate", "simulate one pair per scanner range");
  sim->add_option("--out", out, "output folder")->capture_default_str();
  sim->add_option("--ranges", ranges, "scanner maximum ranges (m), comma-separated")->capture_default_str();
  sim->add_option("--world-length", world_length, "tunnel length (m)")->capture_default_str();
  sim->add_option("--seed", seed, "world and path seed")->capture_default_str();
  sim->add_option("--lengths", lengths, "instead of ranges: merged scans seeing these lengths (m), comma-separated");
  sim->add_option("--width", width, "with --ranges: tunnel width (m; 0 = the default 1.2)");
  sim->add_option("--height", height, "with --ranges: tunnel height (m; 0 = the default 1.8)");
  sim->add_option("--voxel", voxel, "centre-point voxel of the merged scans (m)")->capture_default_str();
  auto* run = app.add_subcommand("run", "register one pair, print a JSON line");
  run->add_option("--pair", pair, "folder with scans/*.pcd + poses_kitti.txt")->required();
  run->add_option("--index", index, "pair index: scans index and index + 1")->capture_default_str();
  run->add_option("--method", method, "icp, slide, fusion or fusion-ndt")->capture_default_str();
  run->add_option("--threads", threads, "TBB threads (0 = all); a list (1,2) runs them interleaved, one JSON line each")
      ->capture_default_str();
  run->add_option("--repeats", repeats, "runs (the median is reported)")->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  try {
    if (sim->parsed()) return lengths.empty() ? cmd_simulate(out, ranges, world_length, seed, width, height) : cmd_submaps(out, lengths, voxel, seed);
    return cmd_run(pair, index, method, threads, repeats);
  } catch (const std::exception& e) {
    std::cerr << "slidemap-bench-length: error: " << e.what() << "\n";
    return 1;
  }
}

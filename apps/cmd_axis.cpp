// SPDX-License-Identifier: GPL-3.0-or-later
// `slidemap axis SCAN [--method M] [--json | --csv FILE] [--ply FILE]`: the natural axis of a scan, its
// confidence and its intersections.
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "apps/command.hpp"
#include "apps/option_checks.hpp"
#include "axis/detect_axis.hpp"
#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/utf8.hpp"

namespace slidemap::app {

namespace {

// The one string -> method table (the core selects by enum).
const std::map<std::string, AxisMethod> kMethodNames = [] {
  std::map<std::string, AxisMethod> names;
  for (AxisMethod m : kAxisMethods) names.emplace(method_name(m), m);
  return names;
}();

nlohmann::ordered_json vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

nlohmann::ordered_json to_json(const std::string& scan, std::size_t n_in, AxisMethod m, const AxisResult& r) {
  nlohmann::ordered_json j;
  j["scan"] = io::valid_utf8(scan);
  j["method"] = method_name(m);
  j["status"] = status_name(r.status);
  j["message"] = r.message;
  auto pts = nlohmann::ordered_json::array(), conf = nlohmann::ordered_json::array(),
       s = nlohmann::ordered_json::array(), tan = nlohmann::ordered_json::array(),
       grav = nlohmann::ordered_json::array();
  for (std::size_t i = 0; i < r.axis.size(); ++i) {
    pts.push_back(vec(r.axis.points()[i]));
    conf.push_back(r.axis.confidence()[i]);
    s.push_back(r.axis.arc_length()[i]);
    tan.push_back(vec(r.axis.tangents()[i]));
    grav.push_back(vec(r.axis.gravity_refs()[i]));
  }
  j["points"] = pts;
  j["confidence"] = conf;
  j["arc_length_m"] = s;
  j["tangents"] = tan;
  j["gravity_ref"] = grav;
  auto br = nlohmann::ordered_json::array();
  for (const auto& b : r.branches) {
    nlohmann::ordered_json o;
    o["s_m"] = b.s_m;
    o["s_begin_m"] = b.s_begin_m;
    o["s_end_m"] = b.s_end_m;
    o["position"] = vec(b.position);
    o["through"] = vec(b.through);
    auto d = nlohmann::ordered_json::array();
    for (const auto& v : b.directions) d.push_back(vec(v));
    o["directions"] = d;
    o["points"] = b.branch_points_count;
    br.push_back(o);
  }
  j["branches"] = br;
  std::size_t side = 0;
  for (auto v : r.side_branch) side += v;
  j["side_branch_points"] = side;
  j["input_points"] = n_in;
  j["used_points"] = r.used_points;
  j["passes"] = r.passes;
  j["length_m"] = r.axis.length();
  j["tunnel_radius_m"] = r.tunnel_radius_m;
  j["point_spacing_m"] = r.point_spacing_m;
  j["timings_ms"] = {{"prepare", r.timings.prepare_ms},
                     {"detect", r.timings.detect_ms},
                     {"assess", r.timings.assess_ms},
                     {"total", r.timings.total_ms}};
  return j;
}

std::string to_csv(const AxisResult& r) {
  std::ostringstream o;
  o << std::setprecision(9) << "s_m,x,y,z,tx,ty,tz,gx,gy,gz,confidence\n";
  for (std::size_t i = 0; i < r.axis.size(); ++i) {
    const auto &p = r.axis.points()[i], &t = r.axis.tangents()[i], &g = r.axis.gravity_refs()[i];
    o << r.axis.arc_length()[i] << "," << p.x() << "," << p.y() << "," << p.z() << "," << t.x() << "," << t.y()
      << "," << t.z() << "," << g.x() << "," << g.y() << "," << g.z() << "," << r.axis.confidence()[i] << "\n";
  }
  return o.str();
}

/// ASCII PLY with vertices and edges: the axis coloured from red (confidence 0) to green (1), and each
/// branch as a blue segment from its branch point along its direction (two tunnel radii long).
std::string to_ply(const AxisResult& r) {
  struct V {
    Eigen::Vector3d p;
    int rgb[3];
  };
  std::vector<V> v;
  std::vector<std::pair<int, int>> e;
  for (std::size_t i = 0; i < r.axis.size(); ++i) {
    const double c = r.axis.confidence()[i];
    v.push_back({r.axis.points()[i], {static_cast<int>(255 * (1 - c)), static_cast<int>(255 * c), 0}});
    if (i > 0) e.emplace_back(static_cast<int>(i) - 1, static_cast<int>(i));
  }
  const double len = 2.0 * std::max(r.tunnel_radius_m, 0.1);
  for (const auto& b : r.branches)
    for (const auto& d : b.directions) {
      v.push_back({b.position, {0, 0, 255}});
      v.push_back({b.position + len * d, {0, 0, 255}});
      e.emplace_back(static_cast<int>(v.size()) - 2, static_cast<int>(v.size()) - 1);
    }
  std::ostringstream o;
  o << "ply\nformat ascii 1.0\ncomment slidemap natural axis\nelement vertex " << v.size()
    << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
       "property uchar blue\nelement edge "
    << e.size() << "\nproperty int vertex1\nproperty int vertex2\nend_header\n"
    << std::setprecision(9);
  for (const auto& x : v)
    o << x.p.x() << " " << x.p.y() << " " << x.p.z() << " " << x.rgb[0] << " " << x.rgb[1] << " " << x.rgb[2] << "\n";
  for (const auto& [a, b] : e) o << a << " " << b << "\n";
  return o.str();
}

}  // namespace

Command add_axis_command(CLI::App& root) {
  struct Options {
    std::string scan, csv, ply;
    AxisMethod method = AxisMethod::slices;
    bool json = false, no_branches = false;
    std::vector<double> gravity;
    double voxel_m = 0, spacing_m = 0;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* app = root.add_subcommand("axis", "Detect the natural axis of a tunnel scan, its confidence and intersections");
  app->add_option("SCAN", opt->scan, "Point cloud file (.pcd .ply .xyz .txt .csv .pts .3d .las .ptx)")->required();
  app->add_option("--method,-m", opt->method, "Detector: projection (thesis), pca, spline, slices, hough")
      ->transform(CLI::CheckedTransformer(kMethodNames, CLI::ignore_case))
      ->default_str("slices");
  auto* json = app->add_flag("--json", opt->json, "Print one JSON object on stdout");
  app->add_option("--csv", opt->csv, "Write the axis as CSV (s, point, tangent, gravity reference, confidence)")
      ->excludes(json);
  app->add_option("--ply", opt->ply, "Write the axis (and branch directions) as a coloured PLY line set");
  app->add_option("--gravity", opt->gravity, "Gravity direction in the scan frame (3 numbers; default 0 0 -1)")
      ->expected(3)
      ->check(finite_in(-1e9, 1e9));
  app->add_option("--voxel", opt->voxel_m, "Working voxel size in metres (default: from the data)")
      ->check(cell_length_m());
  app->add_option("--spacing", opt->spacing_m, "Spacing of the output axis points in metres (default: radius / 4)")
      ->check(finite_in(kMinAxisSpacingM, kMaxCellM));
  app->add_flag("--no-branches", opt->no_branches, "Do not detect intersections");
  return {app, [opt] {
            const io::LoadedCloud loaded = io::read_cloud(opt->scan);
            AxisAssessConfig a;
            if (!opt->gravity.empty()) a.gravity = Eigen::Vector3d(opt->gravity[0], opt->gravity[1], opt->gravity[2]);
            if (!opt->gravity.empty() && a.gravity.norm() == 0) throw UsageError("--gravity", "the vector must not be zero");
            if (opt->voxel_m > 0) a.voxel_m = opt->voxel_m;
            if (opt->spacing_m > 0) a.output_spacing_m = opt->spacing_m;
            a.detect_branches = !opt->no_branches;
            AxisConfig config;
            config.set_assess(a);
            const AxisResult r = detect_axis(loaded.cloud, opt->method, config);
            if (!opt->csv.empty()) io::write_text_atomically(opt->csv, to_csv(r));
            if (!opt->ply.empty()) io::write_text_atomically(opt->ply, to_ply(r));
            if (opt->json) {
              std::cout << to_json(opt->scan, loaded.cloud.size(), opt->method, r).dump(2) << "\n";
            } else {
              std::cout << opt->scan << "\n  method:   " << method_name(opt->method) << "\n  status:   "
                        << status_name(r.status) << " (" << r.message << ")\n  axis:     " << r.axis.size()
                        << " points, " << r.axis.length() << " m\n  radius:   " << r.tunnel_radius_m
                        << " m\n  branches: " << r.branches.size() << "\n";
              for (const auto& b : r.branches) {
                std::cout << "    at s = " << b.s_m << " m (" << b.position.transpose() << "):";
                for (const auto& d : b.directions) std::cout << " [" << d.transpose() << "]";
                std::cout << "\n";
              }
              std::cout << "  time:     " << r.timings.total_ms << " ms\n";
            }
            return r.ok() ? kExitOk : kExitBadInput;
          }};
}

}  // namespace slidemap::app

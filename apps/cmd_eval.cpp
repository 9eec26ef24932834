// SPDX-License-Identifier: GPL-3.0-or-later
// `slidemap eval --est POSES --gt POSES [--scans DIR]`: the thesis's mean point error per pair, ATE
// after SE(3) alignment and RPE (as evo computes them), as Markdown or JSON.
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>

#include "apps/command.hpp"
#include "apps/map_run.hpp"
#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/poses.hpp"
#include "geometry/io/utf8.hpp"
#include "mapping/evaluation.hpp"
#include "slidemap_version.hpp"

namespace slidemap::app {
namespace {
using json = nlohmann::ordered_json;

json stats_json(const ErrorStats& s, double scale) {
  return {{"count", s.count},          {"rmse", s.rmse * scale}, {"mean", s.mean * scale}, {"median", s.median * scale},
          {"std", s.std * scale},      {"min", s.min * scale},   {"max", s.max * scale}};
}

std::string row(const std::string& name, const json& s, int precision) {
  std::ostringstream o;
  o << std::fixed << std::setprecision(precision) << "| " << name << " | " << s["mean"].get<double>() << " | "
    << s["std"].get<double>() << " | " << s["min"].get<double>() << " | " << s["max"].get<double>() << " | "
    << s["rmse"].get<double>() << " |\n";
  return o.str();
}

}  // namespace

json evaluate_json(const std::vector<Eigen::Isometry3d>& est, const std::vector<Eigen::Isometry3d>& gt,
                   const std::vector<std::string>& scan_files) {
  const TrajectoryErrors t = trajectory_errors(est, gt);
  json out;
  out["poses"] = est.size();
  out["ate_m"] = stats_json(t.ate, 1.0);
  out["rpe_translation_m"] = stats_json(t.rpe_translation, 1.0);
  out["rpe_rotation_deg"] = stats_json(t.rpe_rotation_deg, 1.0);
  out["per_pose_ate_m"] = t.ate_m;
  out["per_pair_rpe_m"] = t.rpe_m;
  if (!scan_files.empty()) {
    if (scan_files.size() != est.size())
      throw Error("--scans", std::to_string(scan_files.size()) + " scans for " + std::to_string(est.size()) + " poses");
    std::vector<double> errors;
    for (std::size_t i = 1; i < est.size(); ++i) {
      const PointCloud cloud = io::read_cloud(scan_files[i]).cloud;
      errors.push_back(mean_point_error(est[i - 1].inverse() * est[i], gt[i - 1].inverse() * gt[i], cloud));
    }
    out["pair_error_cm"] = stats_json(error_stats(errors), 100.0);
    std::size_t under10 = 0;
    for (double e : errors) under10 += e < 0.10;
    out["pairs_under_10cm"] = under10;
    json per = json::array();
    for (double e : errors) per.push_back(e * 100.0);
    out["per_pair_error_cm"] = per;
  }
  return out;
}

std::string eval_markdown(const json& e, const std::string& title) {
  std::ostringstream o;
  o << "### " << title << "\n\n| metric | Mean | Std | Min | Max | RMSE |\n|---|---|---|---|---|---|\n";
  if (e.contains("pair_error_cm")) o << row("pair mean point error (cm)", e["pair_error_cm"], 2);
  o << row("ATE (m)", e["ate_m"], 3) << row("RPE translation (m)", e["rpe_translation_m"], 3)
    << row("RPE rotation (deg)", e["rpe_rotation_deg"], 3);
  if (e.contains("pairs_under_10cm"))
    o << "\n" << e["pairs_under_10cm"].get<std::size_t>() << " of " << e["per_pair_error_cm"].size() << " pairs under 10 cm.\n";
  return o.str();
}

Command add_eval_command(CLI::App& root) {
  struct Options {
    std::string est, gt, scans;
    bool json = false;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* app = root.add_subcommand("eval", "Evaluate estimated poses against ground truth: pair error, ATE, RPE");
  app->add_option("--est", opt->est, "Estimated poses (KITTI or TUM, T_world_scan)")->required();
  app->add_option("--gt", opt->gt, "Ground-truth poses (KITTI or TUM)")->required();
  app->add_option("--scans", opt->scans, "The scans (folder or 3DTK folder), for the thesis's mean point error per pair");
  app->add_flag("--json", opt->json, "Print JSON instead of Markdown");
  return {app, [opt] {
            const auto est = io::read_poses(opt->est);
            const auto gt = io::read_poses(opt->gt);
            std::vector<std::string> files;
            if (!opt->scans.empty()) files = resolve_scan_inputs({opt->scans}).files;
            json e = evaluate_json(est, gt, files);
            if (opt->json) {
              e["est"] = io::valid_utf8(opt->est);
              e["gt"] = io::valid_utf8(opt->gt);
              e["slidemap_version"] = SLIDEMAP_VERSION;
              std::cout << e.dump(2) << "\n";
            } else {
              std::cout << eval_markdown(e, opt->est + " vs " + opt->gt);
            }
            return kExitOk;
          }};
}

}  // namespace slidemap::app

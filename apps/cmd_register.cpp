// SPDX-License-Identifier: GPL-3.0-or-later
// `slidemap register BASE NEW`: T_base_new by ICP, slide images, or the Fusion algorithm.
#include <chrono>
#include <cmath>
#include <exception>
#include <iomanip>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <tbb/parallel_invoke.h>

#include "apps/command.hpp"
#include "apps/pair_config.hpp"
#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/poses.hpp"
#include "geometry/io/utf8.hpp"
#include "registration/register_pair.hpp"
#include "slidemap_version.hpp"

namespace slidemap::app {
namespace {

using json = nlohmann::ordered_json;

json matrix_json(const Eigen::Isometry3d& T) {
  json rows = json::array();
  for (int r = 0; r < 4; ++r) rows.push_back({T(r, 0), T(r, 1), T(r, 2), T(r, 3)});
  return rows;
}

json vec_json(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

json axis_json(const AxisResult& a) {
  return {{"status", status_name(a.status)},
          {"message", a.message},
          {"length_m", a.axis.length()},
          {"points", a.axis.size()},
          {"tunnel_radius_m", a.tunnel_radius_m},
          {"branches", a.branches.size()}};
}

/// An initial guess from a 4x4 matrix file or the first line of a KITTI pose file.
Eigen::Isometry3d read_init(const std::string& path) {
  try {
    return io::read_matrix4(path);
  } catch (const Error& first) {
    try {
      const auto poses = io::read_kitti_poses(path);
      if (!poses.empty()) return poses.front();
    } catch (const Error&) {
    }
    throw Error(path, "expected a 4x4 matrix (16 numbers) or a KITTI pose line (12 numbers): " + first.reason());
  }
}

}  // namespace

Command add_register_command(CLI::App& root) {
  struct Options {
    std::string base, cloud_new, method = "fusion", init, config, gravity, axis_method;
    std::vector<std::string> settings;
    bool json = false;
    bool curve = false;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* app = root.add_subcommand("register", "Register NEW to BASE: prints T_base_new (maps NEW's points into BASE's frame)");
  app->add_option("BASE", opt->base, "The base scan")->required();
  app->add_option("NEW", opt->cloud_new, "The new scan")->required();
  app->add_option("--method", opt->method, "icp | slide | fusion | fusion-ndt")
      ->check(CLI::IsMember({"icp", "slide", "fusion", "fusion-ndt"}))
      ->capture_default_str();
  app->add_option("--init", opt->init, "Initial guess: seeds icp; fusion verifies it beside the slide hypotheses. A 4x4 matrix file or a KITTI pose line");
  app->add_option("--config", opt->config, "JSON file of settings (keys as echoed under \"config\" by --json)");
  app->add_option("--set", opt->settings, "One setting key=value (repeatable), e.g. --set slide.images.rot_bins=36");
  app->add_option("--gravity", opt->gravity, "Gravity in the scan frames as x,y,z (default 0,0,-1)");
  app->add_option("--axis-method", opt->axis_method, "Axis detector: projection | pca | spline | slices | hough");
  app->add_flag("--json", opt->json, "Print one JSON object (the transform, per-stage times, diagnostics)");
  app->add_flag("--curve", opt->curve, "With --json, include the whole d score curve (figure data)");

  return {app, [opt] {
            const auto t0 = std::chrono::steady_clock::now();
            PairConfig config;
            if (!opt->config.empty()) apply_pair_config_file(config, opt->config);
            apply_pair_settings(config, opt->settings);
            if (!opt->axis_method.empty()) set_pair_option(config, "axis.method", opt->axis_method, "--axis-method");
            if (!opt->gravity.empty()) config.gravity = parse_vector3(opt->gravity, "--gravity");
            const PairMethod method = opt->method == "icp"     ? PairMethod::Icp
                                      : opt->method == "slide" ? PairMethod::Slide
                                      : opt->method == "fusion-ndt" ? PairMethod::FusionNdt
                                                                    : PairMethod::Fusion;
            std::optional<Eigen::Isometry3d> init;
            if (!opt->init.empty()) init = read_init(opt->init);
            // The two scans are read side by side; an error is reported for BASE first, as reading
            // them in turn would.
            io::LoadedCloud base, nw;
            std::exception_ptr base_error, new_error;
            tbb::parallel_invoke(
                [&] {
                  try {
                    base = io::read_cloud(opt->base);
                  } catch (...) {
                    base_error = std::current_exception();
                  }
                },
                [&] {
                  try {
                    nw = io::read_cloud(opt->cloud_new);
                  } catch (...) {
                    new_error = std::current_exception();
                  }
                });
            if (base_error) std::rethrow_exception(base_error);
            if (new_error) std::rethrow_exception(new_error);
            const double load_ms =
                std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
            const PairResult r = register_pair(base.cloud, nw.cloud, method, config, init);

            json out;
            out["method"] = method_name(method);
            out["status"] = r.status;
            out["registered"] = r.registered;
            out["message"] = r.message;
            out["base"] = io::valid_utf8(opt->base);
            out["new"] = io::valid_utf8(opt->cloud_new);
            out["transform"] = matrix_json(r.T_base_new);
            json times = {{"load", load_ms}, {"thin", r.thin_ms}, {"axis", r.axis_ms},
                          {"axis_prepare", r.axis_timings.prepare_ms}, {"axis_detect", r.axis_timings.detect_ms},
                          {"axis_assess", r.axis_timings.assess_ms}};
            if (r.slide) {
              const auto& s = *r.slide;
              times["images"] = s.images_ms;
              times["compare"] = s.compare_ms;
              times["extract"] = s.extract_ms;
              times["verify"] = s.verify_ms;
              if (method == PairMethod::Fusion || method == PairMethod::FusionNdt) {
                times["refine"] = r.refine_ms;
                times["features"] = r.features_ms;
              }
              json thetas = json::array();
              if (!s.hypotheses.empty())
                for (double t : s.hypotheses.front().theta_rad) thetas.push_back(t);
              json slide = {{"status", status_name(s.status)},
                            {"d_m", s.d_m},
                            {"theta_rad", thetas},
                            {"curve_best_d_m", s.match.d_m},
                            {"verified", !s.hypothesis_fit.empty()},
                            {"hypothesis_chosen", s.hypothesis_chosen},
                            {"hypothesis_fit", s.hypothesis_fit},
                            {"hypothesis_fit_points", s.hypothesis_fit_points},
                            {"verification_quality", s.verification_quality >= 0 ? json(s.verification_quality) : json(nullptr)},
                            {"prealign_roll_rad", s.match.prealign_roll_rad},
                            {"score", s.match.score},
                            {"second_score", std::isfinite(s.match.second_score) ? json(s.match.second_score) : json(nullptr)},
                            {"confidence", s.match.confidence},
                            {"ambiguous", s.match.ambiguous},
                            {"overlap_images", s.match.overlap_images},
                            {"new_axis_reversed", s.new_axis_reversed},
                            {"max_radius_m", s.max_radius_m},
                            {"transform", matrix_json(s.T_base_new)}};
              json hyps = json::array();
              for (const SlideHypothesis& h : s.hypotheses)
                hyps.push_back({{"d_m", h.d_m}, {"selection", h.selection}, {"new_axis_reversed", h.new_axis_reversed},
                                {"transform", matrix_json(h.T_base_new)}});
              slide["hypotheses"] = hyps;
              if (opt->curve) slide["curve"] = {{"d_m", s.match.curve_d_m}, {"score", s.match.curve_score}};
              out["slide"] = slide;
              out["axes"] = {{"base", axis_json(r.base_axis)}, {"new", axis_json(r.new_axis)}};
            }
            if (method == PairMethod::Fusion || method == PairMethod::FusionNdt) {
              json trials = json::array();
              for (const FusionTrial& t : r.trials)
                trials.push_back({{"quality_init", t.quality_init >= 0 ? json(t.quality_init) : json(nullptr)},
                                  {"quality", t.quality},
                                  {"converged", t.converged},
                                  {"moved_m", (t.T_refined.translation() - t.T_init.translation()).norm()},
                                  {"failure", t.failure},
                                  {"time_ms", t.time_ms},
                                  {"free_space", t.free_space},
                                  {"source", t.source},
                                  {"fit", t.point_fit},
                                  {"score", t.score},
                                  {"transform_init", matrix_json(t.T_init)},
                                  {"transform", matrix_json(t.T_refined)}});
              // Every verified hypothesis, as a mapper needs them to decide with more scans.
              json hyps = json::array();
              for (std::size_t k = 0; k < r.trials.size(); ++k) {
                const FusionTrial& t = r.trials[k];
                if (!t.failure.empty()) continue;
                hyps.push_back({{"source", t.source},
                                {"transform", matrix_json(t.T_refined)},
                                {"fit", t.point_fit},
                                {"free_space", t.free_space},
                                {"score", t.score},
                                {"chosen", k == r.hypothesis_chosen},
                                {"runner_up", r.runner_up && *r.runner_up == k}});
              }
              out["hypotheses"] = hyps;
              out["free_space"] = r.free_space >= 0 ? json(r.free_space) : json(nullptr);
              out["features_status"] = r.features_status;
              out["verification"] = {{"quality", r.verification_quality},
                                     {"hypotheses_tried", r.hypotheses_tried},
                                     {"hypothesis_chosen", r.hypothesis_chosen},
                                     {"prior_chosen", r.prior_chosen},
                                     {"trials", trials}};
            }
            if (method == PairMethod::Icp && config.verify_icp) {
              out["verification"] = {{"quality", r.verification_quality}};
              out["free_space"] = r.free_space >= 0 ? json(r.free_space) : json(nullptr);
              out["hypotheses"] = json::array({{{"source", init ? "prior" : "identity"},
                                                {"transform", matrix_json(r.T_base_new)},
                                                {"fit", r.verification_quality},
                                                {"free_space", r.free_space},
                                                {"chosen", true}}});
            }
            if (r.refine) {
              const auto& f = *r.refine;
              out["refine"] = {{"iterations", f.iterations}, {"rmse_m", f.rmse_m},        {"converged", f.converged},
                               {"inliers", f.inliers},       {"fitness", f.fitness},       {"status", f.status},
                               {"accepted", method == PairMethod::Icp || r.refinement_accepted}};
            }
            if (r.degeneracy) {
              const auto& d = *r.degeneracy;
              out["degeneracy"] = {
                  {"eigenvalues", {{"translation", vec_json(d.translation_eigenvalues)}, {"rotation", vec_json(d.rotation_eigenvalues)}}},
                  {"condition", {{"translation", std::isfinite(d.translation_condition) ? json(d.translation_condition) : json(nullptr)},
                                 {"rotation", std::isfinite(d.rotation_condition) ? json(d.rotation_condition) : json(nullptr)}}},
                  {"weak_direction", d.weak_direction},
                  {"weak_translation_direction", vec_json(d.weak_translation_direction)},
                  {"along_axis_strength", d.along_axis_strength},
                  {"roll_strength", d.roll_strength},
                  {"degenerate_along_axis", d.degenerate_along_axis}};
            }
            times["total"] = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
            out["time_ms"] = times;
            out["config"] = pair_config_to_json(config);
            out["slidemap_version"] = SLIDEMAP_VERSION;

            if (r.status == "ambiguous" || r.status == "icp_fallback")
              std::cerr << "slidemap: warning: " << r.message << "\n";
            if (r.degeneracy && r.degeneracy->degenerate_along_axis && method != PairMethod::Icp)
              std::cerr << "slidemap: warning: the refinement did not constrain translation along the tunnel axis; "
                           "that component rests on the slide image match alone\n";
            if (r.degeneracy && method == PairMethod::Icp && r.degeneracy->weak_direction != "none")
              std::cerr << "slidemap: warning: ICP left a direction unconstrained (" << r.degeneracy->weak_direction
                        << "): the result may have slid along it\n";
            // Fewer than half of the new points fit: a small overlap (the simulated tunnel's turnaround
            // pair verifies at 0.28, its registrable pairs at 0.53 and up).
            const bool fused = method == PairMethod::Fusion || method == PairMethod::FusionNdt;
            const bool verified_slide = method == PairMethod::Slide && r.slide && r.slide->verification_quality >= 0;
            if ((fused || verified_slide) && r.registered && r.status != "icp_fallback" && r.verification_quality < 0.5)
              std::cerr << "slidemap: warning: only " << std::lround(100 * r.verification_quality)
                        << "% of the new scan fits the base (verification quality): the overlap is small, check the "
                           "result\n";
            if (opt->json) {
              std::cout << out.dump(2) << "\n";
            } else {
              std::cout << "method: " << out["method"].get<std::string>() << "\nstatus: " << r.status << "\n";
              if (!r.message.empty()) std::cout << "note:   " << r.message << "\n";
              std::cout << "T_base_new:\n" << std::fixed << std::setprecision(6);
              for (int i = 0; i < 4; ++i)
                std::cout << "  " << r.T_base_new(i, 0) << " " << r.T_base_new(i, 1) << " " << r.T_base_new(i, 2) << " "
                          << r.T_base_new(i, 3) << "\n";
              if (r.slide)
                std::cout << "slide:  d = " << r.slide->d_m << " m, confidence " << r.slide->match.confidence << "\n";
              if (r.refine)
                std::cout << "refine: " << r.refine->iterations << " iterations, rmse " << r.refine->rmse_m << " m, "
                          << (r.refine->converged ? "converged" : "not converged") << "\n";
              std::cout << "time:   " << times["total"].get<double>() << " ms\n";
            }
            if (!r.registered) {
              std::cerr << "slidemap: error: " << opt->cloud_new << ": not registered (" << r.status
                        << (r.message.empty() ? "" : ": " + r.message) << ")\n";
              return kExitBadInput;
            }
            if (r.status == "ambiguous") return kExitAmbiguous;
            return kExitOk;
          }};
}

}  // namespace slidemap::app

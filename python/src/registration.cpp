// SPDX-License-Identifier: GPL-3.0-or-later
// register (registration/register_pair.hpp): one scan pair by any method, with every verified
// hypothesis and the stage times (the same content as `slidemap register --json`).
#include "registration/register_pair.hpp"

#include <cmath>
#include <optional>

#include "common.hpp"
#include "geometry/error.hpp"

namespace slidemap::python {

namespace {

py::object optional_number(double v, bool present) { return present ? py::object(py::float_(v)) : py::object(py::none()); }

py::dict trial_dict(const FusionTrial& t) {
  py::dict d;
  d["source"] = t.source;
  d["transform"] = matrix4(t.T_refined);
  d["transform_init"] = matrix4(t.T_init);
  d["fit"] = t.point_fit;
  d["free_space"] = t.free_space;
  d["score"] = t.score;
  d["quality"] = t.quality;
  d["quality_init"] = optional_number(t.quality_init, t.quality_init >= 0);
  d["converged"] = t.converged;
  d["failure"] = t.failure;
  d["time_ms"] = t.time_ms;
  return d;
}

py::dict result_dict(const PairResult& r, const PairConfig& config, bool with_init, double total_ms) {
  const bool fused = r.method == PairMethod::Fusion || r.method == PairMethod::FusionNdt;
  py::dict out;
  out["method"] = method_name(r.method);
  out["status"] = r.status;
  out["registered"] = r.registered;
  out["message"] = r.message;
  out["transform"] = matrix4(r.T_base_new);
  out["verification_quality"] = r.verification_quality;
  out["free_space"] = optional_number(r.free_space, r.free_space >= 0);
  out["features_status"] = r.features_status;
  out["base_axis"] = py::cast(r.base_axis);
  out["new_axis"] = py::cast(r.new_axis);

  py::dict times;
  times["thin"] = r.thin_ms;
  times["axis"] = r.axis_ms;
  times["axis_prepare"] = r.axis_timings.prepare_ms;
  times["axis_detect"] = r.axis_timings.detect_ms;
  times["axis_assess"] = r.axis_timings.assess_ms;

  py::list hypotheses, trials;
  if (fused) {
    for (std::size_t k = 0; k < r.trials.size(); ++k) {
      py::dict t = trial_dict(r.trials[k]);
      t["chosen"] = k == r.hypothesis_chosen;
      t["runner_up"] = r.runner_up && *r.runner_up == k;
      trials.append(t);
      if (r.trials[k].failure.empty()) hypotheses.append(t);
    }
    times["refine"] = r.refine_ms;
    times["features"] = r.features_ms;
  } else if (r.method == PairMethod::Icp && config.verify_icp) {
    py::dict h;
    h["source"] = with_init ? "prior" : "identity";
    h["transform"] = matrix4(r.T_base_new);
    h["fit"] = r.verification_quality;
    h["free_space"] = r.free_space;
    h["chosen"] = true;
    h["runner_up"] = false;
    hypotheses.append(h);
  }
  out["hypotheses"] = hypotheses;
  out["trials"] = trials;
  out["hypothesis_chosen"] = r.hypothesis_chosen;
  out["prior_chosen"] = r.prior_chosen;
  out["runner_up"] = r.runner_up ? py::object(py::int_(*r.runner_up)) : py::object(py::none());

  if (r.slide) {
    const SlideRegistrationResult& s = *r.slide;
    times["images"] = s.images_ms;
    times["compare"] = s.compare_ms;
    times["extract"] = s.extract_ms;
    times["verify"] = s.verify_ms;
    py::dict slide;
    slide["status"] = status_name(s.status);
    slide["transform"] = matrix4(s.T_base_new);
    slide["d_m"] = s.d_m;
    slide["theta_rad"] = s.hypotheses.empty() ? std::vector<double>{} : s.hypotheses.front().theta_rad;
    slide["confidence"] = s.match.confidence;
    slide["ambiguous"] = s.match.ambiguous;
    slide["score"] = s.match.score;
    slide["second_score"] = optional_number(s.match.second_score, std::isfinite(s.match.second_score));
    slide["overlap_images"] = s.match.overlap_images;
    slide["new_axis_reversed"] = s.new_axis_reversed;
    slide["max_radius_m"] = s.max_radius_m;
    slide["verification_quality"] = optional_number(s.verification_quality, s.verification_quality >= 0);
    slide["hypothesis_fit"] = s.hypothesis_fit;
    slide["hypothesis_chosen"] = s.hypothesis_chosen;
    py::list hyps;
    for (const SlideHypothesis& h : s.hypotheses) {
      py::dict hd;
      hd["d_m"] = h.d_m;
      hd["selection"] = h.selection;
      hd["new_axis_reversed"] = h.new_axis_reversed;
      hd["transform"] = matrix4(h.T_base_new);
      hyps.append(hd);
    }
    slide["hypotheses"] = hyps;
    slide["curve_d_m"] = array1(s.match.curve_d_m);
    slide["curve_score"] = array1(s.match.curve_score);
    out["slide"] = slide;
  } else {
    out["slide"] = py::none();
  }
  if (r.refine) {
    const IcpResult& f = *r.refine;
    py::dict refine;
    refine["transform"] = matrix4(f.T_base_new);
    refine["converged"] = f.converged;
    refine["status"] = f.status;
    refine["iterations"] = f.iterations;
    refine["inliers"] = f.inliers;
    refine["rmse_m"] = f.rmse_m;
    refine["fitness"] = f.fitness;
    refine["accepted"] = r.method == PairMethod::Icp || r.refinement_accepted;
    out["refine"] = refine;
  } else {
    out["refine"] = py::none();
  }
  if (r.degeneracy) {
    const DegeneracyReport& d = *r.degeneracy;
    py::dict deg;
    deg["weak_direction"] = d.weak_direction;
    deg["degenerate_along_axis"] = d.degenerate_along_axis;
    deg["along_axis_strength"] = d.along_axis_strength;
    deg["roll_strength"] = d.roll_strength;
    deg["translation_eigenvalues"] = d.translation_eigenvalues;
    deg["rotation_eigenvalues"] = d.rotation_eigenvalues;
    out["degeneracy"] = deg;
  } else {
    out["degeneracy"] = py::none();
  }
  times["total"] = total_ms;
  out["time_ms"] = times;
  return out;
}

}  // namespace

void bind_registration(py::module_& m) {
  m.attr("pair_methods") = [] {
    py::list l;
    for (PairMethod p : {PairMethod::Icp, PairMethod::Slide, PairMethod::Fusion, PairMethod::FusionNdt}) l.append(method_name(p));
    return l;
  }();
  m.def(
      "_register",
      [](const py::handle& base_arg, const py::handle& new_arg, const std::string& method, const py::object& init_arg,
         const PairConfig& config) {
        py::object keep_base, keep_new;
        const PointCloud& base = cloud_arg(base_arg, keep_base, "base");
        const PointCloud& cloud_new = cloud_arg(new_arg, keep_new, "new");
        std::optional<PairMethod> which;
        for (PairMethod p : {PairMethod::Icp, PairMethod::Slide, PairMethod::Fusion, PairMethod::FusionNdt})
          if (method == method_name(p)) which = p;
        if (!which) throw Error("method", "unknown registration method '" + method + "' (icp, slide, fusion, fusion-ndt)");
        std::optional<Eigen::Isometry3d> init;
        if (!init_arg.is_none()) init = isometry_arg(init_arg, "init");
        PairResult r;
        {
          py::gil_scoped_release release;
          r = register_pair(base, cloud_new, *which, config, init);
        }
        return result_dict(r, config, init.has_value(), r.total_ms);
      },
      py::arg("base"), py::arg("new"), py::arg("method"), py::arg("init"), py::arg("config"));
}

}  // namespace slidemap::python

// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/register_pair.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include <tbb/parallel_invoke.h>

#include "geometry/error.hpp"
#include "geometry/stopwatch.hpp"
#include "geometry/knn_search.hpp"
#include "geometry/voxel_grid.hpp"
#include "registration/free_space.hpp"
#include "registration/verification.hpp"

namespace slidemap {
const char* method_name(PairMethod m) {
  switch (m) {
    case PairMethod::Icp: return "icp";
    case PairMethod::Slide: return "slide";
    case PairMethod::Fusion: return "fusion";
    case PairMethod::FusionNdt: return "fusion-ndt";
  }
  return "unknown";
}

namespace {
/// Marks `r` refused for a fit `q` below `min_fit` (status poor_fit, the transform kept): `message`
/// with "{fit}" replaced by "N% of the new scan" and "{limit}" by the threshold as users type it.
void refuse_poor_fit(PairResult& r, double q, double min_fit, std::string message) {
  char limit[32];
  std::snprintf(limit, sizeof limit, "%.2g", min_fit);
  const std::string fit = std::to_string(static_cast<int>(std::lround(100.0 * q))) + "% of the new scan";
  message.replace(message.find("{fit}"), 5, fit);
  message.replace(message.find("{limit}"), 7, limit);
  r.registered = false;
  r.status = "poor_fit";
  r.message = std::move(message) + "; the transform is the best found, not trusted";
}

/// Marks `r` refused for its free-space violation (status free_space_conflict, the transform kept).
void refuse_free_space(PairResult& r) {
  r.registered = false;
  r.status = "free_space_conflict";
  r.message = "the answer puts " + std::to_string(static_cast<int>(std::lround(100 * r.free_space))) +
              "% of the points into space the other scan saw through; the transform is the best found, not trusted";
}

/// The thinned scan, or nothing when thinning is off or merges no points.
std::optional<PointCloud> thinned(const PointCloud& cloud, const PairConfig& config) {
  double v = config.thin_voxel_m;
  if (v <= 0) v = config.fusion.slide.images.blur_min_m > 0 ? config.fusion.slide.images.blur_min_m : 0.01;
  if (!config.thin || cloud.size() < 2) return std::nullopt;
  PointCloud thin = voxel_downsample(cloud, {v, VoxelMode::Centroid});
  if (thin.size() == cloud.size()) return std::nullopt;
  return thin;
}

/// The yardsticks of an answer at full resolution, built on first use: the new scan's point-to-plane
/// fit to the base (per point, as fusion reports it) and both scans' free-space violations.
class AnswerCheck {
 public:
  /// `voxel_m` bounds the residual scale from above (verification_scale).
  AnswerCheck(const PointCloud& base, const PointCloud& cloud_new, double spacing_m, double voxel_m)
      : base_(base), new_(cloud_new), spacing_(spacing_m), voxel_(voxel_m) {}
  double fit(const Eigen::Isometry3d& T) {
    build();
    return plane_fit_quality(*index_, sample_, T, c_);
  }
  double free_space(const Eigen::Isometry3d& T) {
    build();
    return free_space_score(base_image_, base_sample_, new_image_, sample_, T, 3.0 * c_).violation;
  }

 private:
  void build() {
    if (index_) return;
    tbb::parallel_invoke(
        [&] {
          index_.emplace(base_);
          sample_ = verification_sample(new_);
          c_ = verification_scale(spacing_, surface_noise(*index_), voxel_);
        },
        [&] {
          base_image_ = RangeImage(base_);
          new_image_ = RangeImage(new_);
          base_sample_ = verification_sample(base_);
        });
  }
  const PointCloud &base_, &new_;
  double spacing_, voxel_, c_ = 0;
  std::optional<SurfacePlanes> index_;
  std::vector<Eigen::Vector3f> sample_, base_sample_;
  RangeImage base_image_, new_image_;
};

AxisResult detect_thinned_axis(const PointCloud& thinned, const PairConfig& config) {
  AxisConfig axis = config.axis;
  AxisAssessConfig assess = axis.slices.assess;
  assess.gravity = config.gravity;
  axis.set_assess(assess);
  return detect_axis(thinned, config.axis_method, axis);
}
}  // namespace

PointCloud thin_scan(const PointCloud& cloud, const PairConfig& config) {
  auto thin = thinned(cloud, config);
  return thin ? std::move(*thin) : cloud;
}

AxisResult detect_pair_axis(const PointCloud& cloud, const PairConfig& config) {
  const auto thin = thinned(cloud, config);
  return detect_thinned_axis(thin ? *thin : cloud, config);
}

PairResult register_pair(const PointCloud& base_in, const PointCloud& new_in, PairMethod method, const PairConfig& config,
                         const std::optional<Eigen::Isometry3d>& init, const AxisResult* base_axis,
                         const AxisResult* new_axis) {
  const auto t0 = std::chrono::steady_clock::now();
  if (!(config.gravity.norm() > 0)) throw Error("gravity", "the gravity vector must not be zero");
  PairResult r;
  r.method = method;
  if (method == PairMethod::Icp) {
    // The thesis's baseline: ICP on the whole scans from the initial guess (identity without one).
    double voxel = config.icp_voxel_m;
    if (voxel <= 0) voxel = std::max(2.0 * median_point_spacing(base_in), 0.02);
    const PointCloud b = voxel_downsample(base_in, {voxel, VoxelMode::Centroid});
    const PointCloud n = voxel_downsample(new_in, {voxel, VoxelMode::Centroid});
    IcpResult icp = align_icp(b, n, init.value_or(Eigen::Isometry3d::Identity()), config.fusion.icp);
    r.T_base_new = icp.T_base_new;
    r.registered = icp.status != "too_few_correspondences";
    r.status = icp.converged ? "ok" : icp.status;
    r.degeneracy = analyze_degeneracy(icp.hessian, Eigen::Vector3d::Zero(), config.fusion.degeneracy);
    if (r.registered && config.verify_icp) {
      // Verified as fusion's answers are: a local minimum metres off fits the walls of a tunnel but
      // not their texture, and puts points into space the other scan saw through.
      const std::optional<PointCloud> b_thin = thinned(base_in, config), n_thin = thinned(new_in, config);
      const PointCloud& bt = b_thin ? *b_thin : base_in;
      const PointCloud& nt = n_thin ? *n_thin : new_in;
      AnswerCheck check(bt, nt, median_point_spacing(bt), voxel);
      r.verification_quality = check.fit(r.T_base_new);
      r.free_space = check.free_space(r.T_base_new);
      if (!icp.converged) {
        r.registered = false;
        r.message = "ICP stopped at its iteration cap (" + icp.status + ") without converging";
      } else if (r.verification_quality < config.min_fit) {
        refuse_poor_fit(r, r.verification_quality, config.min_fit,
                        "only {fit} fits the base after ICP (verification quality below {limit})");
      } else if (r.free_space > config.max_free_space) {
        refuse_free_space(r);
      } else if (r.degeneracy->weak_direction != "none") {
        r.status = "ambiguous";
        r.message = "ICP left a direction unconstrained (" + r.degeneracy->weak_direction +
                    "): the answer may have slid along it";
      } else if ((r.T_base_new * nt.sensor_origin.cast<double>() - bt.sensor_origin.cast<double>()).norm() <
                 median_range(nt)) {
        // A local answer that keeps the sensors together has the near-field bias of the fit
        // (register_fusion's flag_ambiguity) and no competing hypothesis to be judged against.
        r.status = "ambiguous";
        r.message = "ICP's answer keeps the two sensors together, where a slid alignment of a self-similar "
                    "scene fits as well; nothing else was tried (use fusion)";
      }
    }
    r.refine = std::move(icp);
    r.total_ms = ms_since(t0);
    return r;
  }
  // Every stage below sees the thinned scans (precomputed axes were detected on them too). The two
  // scans are thinned and their axes detected side by side (each task is deterministic on its own);
  // thin_ms is the slower scan's, axis_ms the rest of the block's wall time, axis_timings the sums of
  // the two scans' sub-steps.
  std::optional<PointCloud> base_thin, new_thin;
  double thin_ms[2] = {0, 0}, axis_ms[2] = {0, 0};
  auto prepare = [&](const PointCloud& in, std::optional<PointCloud>& out, const AxisResult* given, AxisResult& axis,
                     int k) {
    const auto tt = std::chrono::steady_clock::now();
    out = thinned(in, config);
    thin_ms[k] = ms_since(tt);
    const auto ta = std::chrono::steady_clock::now();
    axis = given ? *given : detect_thinned_axis(out ? *out : in, config);
    axis_ms[k] = ms_since(ta);
  };
  const auto tp = std::chrono::steady_clock::now();
  tbb::parallel_invoke([&] { prepare(base_in, base_thin, base_axis, r.base_axis, 0); },
                       [&] { prepare(new_in, new_thin, new_axis, r.new_axis, 1); });
  const double prepare_ms = ms_since(tp);
  const PointCloud& base = base_thin ? *base_thin : base_in;
  const PointCloud& cloud_new = new_thin ? *new_thin : new_in;
  r.thin_ms = std::max(thin_ms[0], thin_ms[1]);
  r.axis_ms = std::max(prepare_ms - r.thin_ms, std::max(axis_ms[0], axis_ms[1]));  // the stages sum to the wall
  for (const auto& [given, a] : {std::pair{base_axis, &r.base_axis}, std::pair{new_axis, &r.new_axis}}) {
    if (given) continue;
    r.axis_timings.prepare_ms += a->timings.prepare_ms;
    r.axis_timings.detect_ms += a->timings.detect_ms;
    r.axis_timings.assess_ms += a->timings.assess_ms;
    r.axis_timings.total_ms += a->timings.total_ms;
  }
  // Every answer whose fit was verified is refused below min_fit, whichever path produced it: the
  // path sets the refusal's message ("{fit}" and "{limit}" filled in by refuse_poor_fit).
  std::string refusal;
  if (method == PairMethod::Slide) {
    SlideRegistrationConfig sc = config.fusion.slide;
    SlideRegistrationResult s = register_slide(base, r.base_axis, cloud_new, r.new_axis, sc);
    r.T_base_new = s.T_base_new;
    r.registered = s.registered();
    r.status = status_name(s.status);
    r.message = s.message;
    // Slide's verified answers that fit below min_fit are the turnarounds and the wrong ones
    // (simulated: correct pairs 0.49-0.87, refused 0.04-0.30).
    if (s.verification_quality >= 0) {
      r.verification_quality = s.verification_quality;
      refusal = "only {fit} fits the base at the slide answer (verification quality below {limit})";
    }
    r.slide = std::move(s);
  } else {
    FusionConfig fc = config.fusion;
    fc.refine = method == PairMethod::FusionNdt ? RefineMethod::Ndt : RefineMethod::Icp;
    std::vector<Eigen::Isometry3d> priors;
    if (init) priors.push_back(*init);
    auto take = [&](FusionResult f) {
      r.T_base_new = f.T_base_new;
      r.registered = f.registered();
      r.status = f.status;
      r.message = f.message;
      r.refinement_accepted = f.refinement_accepted;
      r.verification_quality = f.verification_quality;
      r.hypotheses_tried = f.hypotheses_tried;
      r.hypothesis_chosen = f.hypothesis_chosen;
      r.prior_chosen = f.prior_chosen;
      r.trials = f.trials;
      r.runner_up = f.runner_up;
      r.free_space = f.hypothesis_chosen < f.trials.size() ? f.trials[f.hypothesis_chosen].free_space : -1.0;
      r.refine_ms = f.refine_ms;
      r.features_ms = f.features_ms;
      r.features_status = f.features_status;
      if (f.refine.iterations > 0) {
        r.refine = f.refine;
        r.degeneracy = f.degeneracy;
      }
      r.slide = std::move(f.slide);
    };
    FusionResult first = register_fusion(base, r.base_axis, cloud_new, r.new_axis, fc, priors);
    const bool slide_failed = !first.slide.registered();
    const SlideStatus slide_status = first.slide.status;
    const std::string why =
        std::string(status_name(first.slide.status)) + (first.slide.message.empty() ? "" : ": " + first.slide.message);
    take(std::move(first));
    if (!slide_failed) {
      refusal = "only {fit} fits the base after fusion (verification quality below {limit}): too little overlap, "
                "or no alignment found";
    } else {
      // Not a tunnel (no axis) or no usable overlap of the image sequences. The other sources (features,
      // the prior, ICP from no motion) answered on the whole scans; without any, fall back to ICP from
      // the initial guess (or identity), as a user of PCL or Open3D would still expect a local answer.
      const double spacing = r.base_axis.point_spacing_m;
      AnswerCheck check(base, cloud_new, spacing,
                        refinement_voxel(spacing, r.base_axis.tunnel_radius_m > 0 ? r.base_axis.tunnel_radius_m : 1.0));
      std::optional<PairResult> icp;
      if (r.registered) {
        const std::string source = r.hypothesis_chosen < r.trials.size() ? r.trials[r.hypothesis_chosen].source : "";
        r.message = "slide images failed (" + why + "); answered by the " + source + " hypothesis" +
                    (r.message.empty() ? "" : "; " + r.message);
        refusal = r.message + ", which fits only {fit} (verification quality below {limit})";
      } else {
        // On fusion's refinement grid when the scan's size is known (a full-resolution ICP from identity
        // took 5-10 s on the simulated mine's 150k-point scans).
        PairConfig icp_config = config;
        if (icp_config.icp_voxel_m <= 0 && r.base_axis.tunnel_radius_m > 0)
          icp_config.icp_voxel_m = refinement_voxel(r.base_axis.point_spacing_m, r.base_axis.tunnel_radius_m);
        icp_config.verify_icp = false;  // judged here, beside the weak-axis answer
        icp = register_pair(base_in, new_in, PairMethod::Icp, icp_config, init);
        r.T_base_new = icp->T_base_new;
        r.registered = icp->registered;
        r.verification_quality = icp->registered && !base.empty() && !cloud_new.empty() ? check.fit(icp->T_base_new) : 0.0;
        r.message =
            "slide images failed (" + why + "); fell back to ICP from " + (init ? "the initial guess" : "identity");
        r.status = "icp_fallback";
        r.refine = icp->refine;
        r.degeneracy = icp->degeneracy;
        r.free_space = r.registered ? check.free_space(r.T_base_new) : -1.0;
        refusal = r.message + ", which fits only {fit} (verification quality below {limit})";
      }
      // A scan the axis assessment rejected (too few closed cross-sections: a drift with side openings,
      // a short view) still has its centreline; fusion on it is one more answer, and the full-resolution
      // fit chooses between it and the answer above.
      const bool weak = slide_status == SlideStatus::no_axis && config.weak_axis_fallback &&
                        r.base_axis.axis.size() >= 2 && r.new_axis.axis.size() >= 2;
      if (weak) {
        const double q_other = r.registered ? check.fit(r.T_base_new) : 0.0;
        AxisResult b = r.base_axis, n = r.new_axis;
        b.status = n.status = AxisStatus::ok;
        FusionConfig weak_fc = fc;  // the other sources were judged in the first call
        weak_fc.feature_hypotheses = weak_fc.identity_hypothesis = false;
        FusionResult f = register_fusion(base, b, cloud_new, n, weak_fc, priors);
        if (f.registered() && f.slide.registered()) {
          const double q_fusion = check.fit(f.T_base_new);
          if (q_fusion > q_other) {
            take(std::move(f));
            r.verification_quality = q_fusion;
            r.message = "an axis was rejected (" + why + "); fusion on it fitted better than the other answer (" +
                        std::to_string(q_fusion) + " against " + std::to_string(q_other) + ")";
            if (r.status == "ok") r.status = "weak_axis";
            refusal = r.message + ", but it fits only {fit} (verification quality below {limit})";
          }
        }
      }
    }
  }
  if (r.registered && !refusal.empty() && r.verification_quality < config.min_fit)
    refuse_poor_fit(r, r.verification_quality, config.min_fit, refusal);
  else if (r.registered && r.free_space > config.max_free_space)
    refuse_free_space(r);
  r.total_ms = ms_since(t0);
  return r;
}

}  // namespace slidemap

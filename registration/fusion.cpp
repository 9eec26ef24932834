// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/fusion.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string_view>
#include <tuple>

#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include "geometry/error.hpp"
#include "geometry/stopwatch.hpp"
#include "geometry/knn_search.hpp"
#include <Eigen/Eigenvalues>
#include "geometry/transform.hpp"
#include "geometry/voxel_grid.hpp"
#include "registration/feature_hypotheses.hpp"
#include "registration/free_space.hpp"
#include "registration/verification.hpp"

namespace slidemap {
namespace {


/// A rotation taking `direction` to +x (the normalising rotation of Algorithm 6, lines 10-11, in 3D).
Eigen::Matrix3d rotation_to_x(const Eigen::Vector3d& direction) {
  return Eigen::Quaterniond::FromTwoVectors(direction.normalized(), Eigen::Vector3d::UnitX()).toRotationMatrix();
}

struct Bounds {
  Eigen::Vector3d lo, hi;
  bool contains(const Eigen::Vector3d& p) const { return (p.array() >= lo.array()).all() && (p.array() <= hi.array()).all(); }
};

Bounds sigma_bounds(const std::vector<Eigen::Vector3d>& pts, double k) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= double(pts.size());
  for (const auto& p : pts) sq += (p - mean).cwiseAbs2();
  const Eigen::Vector3d sd = (sq / double(std::max<std::size_t>(1, pts.size() - 1))).cwiseSqrt();
  return {mean - k * sd, mean + k * sd};
}

Bounds percentile_range_x(const std::vector<Eigen::Vector3d>& pts, double margin) {
  std::vector<double> x;
  x.reserve(pts.size());
  for (const auto& p : pts) x.push_back(p.x());
  std::sort(x.begin(), x.end());
  const double lo = x[static_cast<std::size_t>(0.01 * double(x.size() - 1))];
  const double hi = x[static_cast<std::size_t>(0.99 * double(x.size() - 1))];
  const double inf = std::numeric_limits<double>::infinity();
  return {Eigen::Vector3d(lo - margin, -inf, -inf), Eigen::Vector3d(hi + margin, inf, inf)};
}

/// RMSE of nearest-neighbour distances below `max_d`, and the share of points that had one.
std::pair<double, double> overlap_fit(const KnnIndex& index, const PointCloud& cloud_new, const Eigen::Isometry3d& T,
                                      double max_d) {
  double sq = 0.0;
  std::size_t used = 0;
  for (const auto& p : cloud_new.points) {
    if (const auto nb = index.nearest_within(T * p.cast<double>(), max_d)) sq += nb->squared_distance_m2, ++used;
  }
  return {used ? std::sqrt(sq / double(used)) : std::numeric_limits<double>::infinity(),
          cloud_new.empty() ? 0.0 : double(used) / double(cloud_new.size())};
}

}  // namespace

double median_range(const PointCloud& cloud) {
  std::vector<float> r;
  const std::size_t step = std::max<std::size_t>(1, cloud.size() / 2000);
  for (std::size_t i = 0; i < cloud.size(); i += step) r.push_back((cloud.points[i] - cloud.sensor_origin).norm());
  if (r.empty()) return 0.0;
  std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
  return double(r[r.size() / 2]);
}

namespace {
/// A length scale for a scan with no tunnel radius (a room, an outdoor scan): half the median range of
/// its points from the sensor.
double scene_radius(const PointCloud& cloud) { return cloud.empty() ? 1.0 : std::max(0.1, 0.5 * median_range(cloud)); }

/// Fusion's refinement side, which needs the base's axis but not the slide answer: built while the
/// slide images are matched when the tunnel radius is known.
struct RefineSide {
  double voxel = 0, fit_d = 0, plane_c = 0;
  PointCloud base_ds, new_ds;
  IcpConfig icp;
  NdtConfig ndt;
  std::optional<IcpTarget> icp_target;  ///< ICP's base side (tree, normals, spacing), shared by every hypothesis
  std::optional<KnnIndex> ndt_index;    ///< NDT builds its own grid; this serves the overlap fit
  std::optional<SurfacePlanes> full_index;  ///< the full-resolution base, for the verification
  std::vector<Eigen::Vector3f> sample;  ///< about 4000 new points, for the verification
  std::vector<Eigen::Vector3f> base_sample;  ///< about 4000 base points, for the free-space check
  RangeImage base_image, new_image;          ///< each scan's free space, about its sensor
  double free_margin = 0;                    ///< free-space margin (m)
};

void prepare_refinement(RefineSide& side, const PointCloud& base, const AxisResult& base_axis,
                        const PointCloud& cloud_new, const FusionConfig& config, double radius) {
  // Downsample for the refinement (scale from the data).
  const double spacing = std::max(base_axis.point_spacing_m, 0.0);
  side.voxel = config.refine_voxel_m > 0 ? config.refine_voxel_m : refinement_voxel(spacing, radius);
  side.base_ds = voxel_downsample(base, {side.voxel, VoxelMode::Centroid});
  side.new_ds = voxel_downsample(cloud_new, {side.voxel, VoxelMode::Centroid});
  side.icp = config.icp;
  if (side.icp.max_correspondence_distance_m == IcpConfig{}.max_correspondence_distance_m)
    side.icp.max_correspondence_distance_m = std::max(radius, 4.0 * side.voxel);  // the slide answer is within a radius
  side.ndt = config.ndt;
  if (side.ndt.resolution_m <= 0) side.ndt.resolution_m = std::clamp(radius / 1.5, 4.0 * side.voxel, 2.0);
  // Each hypothesis's overlap is a mask over ICP's base side.
  if (config.refine == RefineMethod::Icp && side.base_ds.size() >= 3) side.icp_target.emplace(side.base_ds, side.icp);
  else side.ndt_index.emplace(side.base_ds.points);
  side.fit_d = std::max(3.0 * side.voxel, 0.1 * radius);
  tbb::parallel_invoke(
      [&] {
        side.full_index.emplace(base);
        side.sample = verification_sample(cloud_new);
        side.plane_c = verification_scale(spacing, surface_noise(*side.full_index), side.voxel);
      },
      [&] {
        side.base_image = RangeImage(base);
        side.new_image = RangeImage(cloud_new);
        side.base_sample = verification_sample(base);
      });
  side.free_margin = config.free_space.margin_m > 0 ? config.free_space.margin_m : 3.0 * side.plane_c;
}

}  // namespace

bool distinct_alignments(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, const FusionConfig& config) {
  const PoseError e = pose_error(a, b);
  return e.translation_m > config.distinct_translation_m || e.rotation_rad > config.distinct_rotation_deg * M_PI / 180.0;
}

void flag_ambiguity(FusionResult& result, const FusionConfig& config) {
  result.runner_up.reset();
  if (result.trials.empty() || result.hypothesis_chosen >= result.trials.size()) return;
  const FusionTrial& chosen = result.trials[result.hypothesis_chosen];
  for (std::size_t k = 0; k < result.trials.size(); ++k) {
    const FusionTrial& t = result.trials[k];
    if (k == result.hypothesis_chosen || !t.failure.empty() || t.score < 0) continue;
    if (!distinct_alignments(t.T_refined, result.T_base_new, config)) continue;
    if (!result.runner_up || t.score > result.trials[*result.runner_up].score) result.runner_up = k;
  }
  if (!result.runner_up || (result.status != "ok" && result.status != "slide_only")) return;
  const FusionTrial& r = result.trials[*result.runner_up];
  // An answer that puts the two sensors close together lays each scan's dense near field on the
  // other's: in a self-similar tunnel it covers more of the base than the truth does, at the same
  // residuals, and so scores high whether it is right or not. Such an answer must stand out by more.
  const bool sensors_together = result.sensor_separation_m < result.near_range_m;
  const double ratio = sensors_together ? config.ambiguity_ratio_near : config.ambiguity_ratio;
  const double needed = std::max(config.ambiguity_margin, ratio * chosen.score);
  if (r.score < chosen.score - needed) return;
  const PoseError e = pose_error(r.T_refined, result.T_base_new);
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "another alignment %.2f m and %.1f deg away verifies about as well (score %.3f against %.3f; "
                "the answer must lead by %.3f%s): the data do not decide between them",
                e.translation_m, e.rotation_rad * 180.0 / M_PI, r.score, chosen.score, needed,
                sensors_together ? ", more as it puts the sensors together" : "");
  result.status = "ambiguous";
  result.message = buf;
}

IcpResult refine_registration(const PointCloud& base, const PointCloud& cloud_new, const Eigen::Isometry3d& T_init,
                              RefineMethod method, const IcpConfig& icp, const NdtConfig& ndt) {
  switch (method) {
    case RefineMethod::Icp: return align_icp(base, cloud_new, T_init, icp);
    case RefineMethod::Ndt: return align_ndt(base, cloud_new, T_init, ndt);
  }
  return align_icp(base, cloud_new, T_init, icp);
}

FusionResult register_fusion(const PointCloud& base, const AxisResult& base_axis, const PointCloud& cloud_new,
                             const AxisResult& new_axis, const FusionConfig& config,
                             const std::vector<Eigen::Isometry3d>& priors) {
  const auto t0 = std::chrono::steady_clock::now();
  if (config.overlap_sigma <= 0) throw Error("fusion config", "overlap_sigma must be > 0");
  if (config.refine_voxel_m < 0 || config.max_correction_m < 0) throw Error("fusion config", "sizes must be >= 0");
  FusionResult result;
  // Algorithm 6, line 8: the global answer.
  // The slide hypotheses are verified here after refinement, not by the slide registration itself.
  SlideRegistrationConfig slide_config = config.slide;
  slide_config.verify = false;
  RefineSide side;
  const bool radius_known = base_axis.tunnel_radius_m > 0;
  auto run_slide = [&] { result.slide = register_slide(base, base_axis, cloud_new, new_axis, slide_config); };
  // The feature source runs beside the slide images on the same thinned clouds.
  FeatureHypothesesResult features;
  auto run_features = [&] {
    if (!config.feature_hypotheses || base.size() < 3 || cloud_new.size() < 3) return;
    FeatureHypothesesConfig fc = config.features;  // one notion of "distinct" for every source
    fc.distinct_translation_m = config.distinct_translation_m;
    fc.distinct_rotation_deg = config.distinct_rotation_deg;
    features = feature_hypotheses(base, cloud_new, fc);
  };
  if (radius_known)
    tbb::parallel_invoke(run_slide, run_features, [&] {
      prepare_refinement(side, base, base_axis, cloud_new, config, base_axis.tunnel_radius_m);
    });
  else
    tbb::parallel_invoke(run_slide, run_features);
  result.features_status = config.feature_hypotheses ? features.status : "off";
  result.features_ms = features.time_ms;
  result.T_base_new_slide = result.slide.T_base_new;
  result.T_base_new = result.slide.T_base_new;
  // Without a slide answer (no axis: a room, an outdoor scan; no overlap of the image sequences) the
  // other sources still give hypotheses, refined on the whole scans and judged alike.
  const bool slide_ok = result.slide.registered();
  const bool other_seeds = !features.hypotheses.empty() || !priors.empty() || config.identity_hypothesis;
  if (!slide_ok && !(config.without_slide && other_seeds)) {
    result.status = status_name(result.slide.status);
    result.message = result.slide.message;
    result.total_ms = ms_since(t0);
    return result;
  }
  result.answered = true;
  const auto t_refine = std::chrono::steady_clock::now();
  const double radius = base_axis.tunnel_radius_m > 0   ? base_axis.tunnel_radius_m
                        : result.slide.max_radius_m > 0 ? result.slide.max_radius_m / 2.5
                                                        : scene_radius(base);
  if (slide_ok) {
    const Eigen::Vector3d axis_dir = base_axis.axis.points().back() - base_axis.axis.points().front();
    result.base_axis_direction = axis_dir.norm() > 0 ? axis_dir.normalized() : Eigen::Vector3d::UnitX();
  }
  FusionConfig refine_config = config;
  if (!slide_ok) refine_config.overlap = OverlapMode::None;  // no axis frame to cut the overlap in
  if (!radius_known) prepare_refinement(side, base, base_axis, cloud_new, refine_config, radius);
  const PointCloud &base_ds = side.base_ds, &new_ds = side.new_ds;
  const IcpConfig& icp = side.icp;
  const NdtConfig& ndt = side.ndt;
  const std::optional<IcpTarget>& icp_target = side.icp_target;
  const KnnIndex& base_index = icp_target ? icp_target->index : *side.ndt_index;
  const SurfacePlanes& base_full_index = *side.full_index;
  const std::vector<Eigen::Vector3f>& sample = side.sample;
  const double fit_d = side.fit_d, plane_c = side.plane_c;

  const Eigen::Matrix3d R_norm = rotation_to_x(result.base_axis_direction);
  std::vector<Eigen::Vector3d> yb;
  for (const auto& p : base_ds.points) yb.push_back(R_norm * p.cast<double>());
  // The verification score of an alignment: the new scan's point-to-plane fit to the base.
  // With it, the plain per-point fit (plane_fit_scores: one pass for both).
  auto verify = [&](const Eigen::Isometry3d& T) {
    return plane_fit_scores(base_full_index, sample, T, plane_c, config.verification);
  };

  struct Trial {
    Eigen::Isometry3d T_init;
    IcpResult refine;
    std::size_t overlap_base = 0, overlap_new = 0;
    double rmse_init = 0, share_init = 0, rmse = 0, share = 0, quality = -1, quality_init = -1;
    double point_fit = -1, point_fit_init = -1;  ///< per point (-1: not computed)
    FreeSpaceScore free_space;                   ///< of the refined alignment
    std::string failure;
    double time_ms = 0.0;
  };
  // Lines 9-24 for one hypothesis: both clouds in the frame whose x axis is the base's mean axis
  // direction, each cut to the other's bounds, then the refinement on that overlap only.
  auto run_trial = [&](const Eigen::Isometry3d& T_init, std::optional<double> known_quality_init, const IcpConfig& icp) {
    Trial t;
    t.T_init = T_init;
    std::vector<Eigen::Vector3d> xn;
    for (const auto& p : new_ds.points) xn.push_back(R_norm * (T_init * p.cast<double>()));
    PointCloud base_ov, new_ov;
    std::vector<std::uint8_t> base_mask;  // the base's overlap as a mask over base_ds (ICP)
    if (refine_config.overlap == OverlapMode::None || yb.empty() || xn.empty()) {
      if (!icp_target) base_ov = base_ds;
      new_ov = new_ds;
      t.overlap_base = base_ds.size();
    } else {
      const Bounds by = config.overlap == OverlapMode::ThesisSigma ? sigma_bounds(yb, config.overlap_sigma)
                                                                   : percentile_range_x(yb, radius);
      const Bounds bx = config.overlap == OverlapMode::ThesisSigma ? sigma_bounds(xn, config.overlap_sigma)
                                                                   : percentile_range_x(xn, radius);
      base_mask.assign(yb.size(), 0);
      for (std::size_t i = 0; i < yb.size(); ++i)
        if (bx.contains(yb[i])) {
          base_mask[i] = 1;
          ++t.overlap_base;
          if (!icp_target) base_ov.points.push_back(base_ds.points[i]);
        }
      for (std::size_t i = 0; i < xn.size(); ++i)
        if (by.contains(xn[i])) new_ov.points.push_back(new_ds.points[i]);
    }
    t.overlap_new = new_ov.size();
    if (t.overlap_base < 50 || new_ov.size() < 50) {
      t.failure = "the overlap is too small to refine";
      return t;
    }
    try {
      if (icp_target)
        t.refine = align_icp(*icp_target, new_ov, T_init, icp, base_mask);
      else
        t.refine = refine_registration(base_ov, new_ov, T_init, config.refine, icp, ndt);
    } catch (const Error& e) {
      t.failure = std::string("refinement failed: ") + e.reason();
      return t;
    }
    // The fit of the whole new scan to the whole base, before and after: the same yardstick for every
    // hypothesis. A slid alignment keeps its share of overlap in a tunnel, but not the texture: rmse.
    // Independent fits, side by side (a trial that runs long then has the other core's help). The
    // seed's own fit is needed only for the chosen trial (seed_fit, below).
    if (known_quality_init) t.quality_init = *known_quality_init;
    tbb::parallel_invoke(
        [&] { std::tie(t.rmse_init, t.share_init) = overlap_fit(base_index, new_ds, T_init, fit_d); },
        [&] { std::tie(t.rmse, t.share) = overlap_fit(base_index, new_ds, t.refine.T_base_new, fit_d); },
        [&] {
          const PlaneFitScores s = verify(t.refine.T_base_new);
          t.quality = s.selection;
          t.point_fit = s.per_point;
        },
        [&] {
          t.free_space = free_space_score(side.base_image, side.base_sample, side.new_image, sample,
                                          t.refine.T_base_new, side.free_margin);
        });
    return t;
  };

  // known_quality_init: the seed's score when the screening already computed it.
  // ICP from no motion either converges within a few iterations (the scans barely moved) or slides
  // along a tube to the cap; where it stops there it is the same competitor, so it gets a third of the
  // iterations (on the 150k-point bench pair it was half of the refinement's time at the full cap).
  IcpConfig icp_identity = icp;
  icp_identity.max_iterations = std::max(5, icp.max_iterations / 3);
  auto run = [&](const Eigen::Isometry3d& T_init, std::optional<double> known_quality_init = std::nullopt,
                 bool identity = false) {
    const auto t_trial = std::chrono::steady_clock::now();
    Trial t = run_trial(T_init, known_quality_init, identity ? icp_identity : icp);
    t.time_ms = ms_since(t_trial);
    return t;
  };

  // Priors first: when a prior and another hypothesis verify alike, the prior (odometry, the mapper's
  // prediction) is kept. Then the other sources' seeds in order of their score before refinement (the
  // same judge: polished, fit less free-space violations), only the best `refine_hypotheses` of them
  // when that is set. The candidates come in order of preference: the slide hypotheses, the feature
  // hypotheses, no motion; one within a box spacing and a degree of an earlier candidate is left out
  // (it refines to the same alignment). Every trial is independent (read-only shared state): they run
  // in parallel, each into its own slot.
  const std::size_t n_priors = priors.size();
  struct Candidate {
    Eigen::Isometry3d T;
    const char* source;
  };
  std::vector<Candidate> candidates;
  auto near_earlier = [&](const Eigen::Isometry3d& T) {
    for (const Candidate& c : candidates) {
      const PoseError e = pose_error(c.T, T);
      if (e.translation_m < config.slide.images.box_spacing_m && e.rotation_rad < M_PI / 180.0) return true;
    }
    return false;
  };
  for (const SlideHypothesis& h : result.slide.hypotheses) candidates.push_back({h.T_base_new, "slide"});
  if (slide_ok && candidates.empty()) candidates.push_back({result.T_base_new_slide, "slide"});
  for (const FeatureHypothesis& h : features.hypotheses)
    if (!near_earlier(h.T_base_new)) candidates.push_back({h.T_base_new, "features"});
  // ICP from no motion: a prior, when given, already is the expected motion.
  if (config.identity_hypothesis && priors.empty() && !near_earlier(Eigen::Isometry3d::Identity()))
    candidates.push_back({Eigen::Isometry3d::Identity(), "identity"});
  std::vector<std::pair<double, std::size_t>> order(candidates.size());
  // When only some are refined, the screening polishes each seed first (as slide verification does):
  // unpolished, a true seed a few cm off scores below a reversed or slid one.
  const bool polish = config.refine_hypotheses > 0 && config.slide.polish_iterations > 0;
  const std::vector<Eigen::Vector3f> polish_points = polish ? polish_sample(sample) : std::vector<Eigen::Vector3f>{};
  const double polish_c = std::max(plane_c, 0.5 * config.slide.images.box_spacing_m);
  PlaneFitOptions screening = config.verification;
  screening.cached_planes = polish;  // a ranking only: the refined trials are scored exactly
  tbb::parallel_for(std::size_t{0}, order.size(), [&](std::size_t k) {
    const Eigen::Isometry3d& T0 = candidates[k].T;
    const Eigen::Isometry3d T =
        polish ? polish_alignment(base_full_index, polish_points, T0, polish_c, config.slide.polish_iterations) : T0;
    const double fs = config.free_space_weight > 0 ? free_space_score(side.base_image, side.base_sample, side.new_image,
                                                                      sample, T, side.free_margin)
                                                         .violation
                                                   : 0.0;
    order[k] = {-(plane_fit_quality(base_full_index, sample, T, plane_c, screening) - config.free_space_weight * fs), k};
  });
  std::stable_sort(order.begin(), order.end());
  if (config.refine_hypotheses > 0 && order.size() > static_cast<std::size_t>(config.refine_hypotheses))
    order.resize(static_cast<std::size_t>(config.refine_hypotheses));
  // The refined seeds that turn the robot round (more than 90 degrees) from the expected motion go
  // after those that do not, so such a turn must verify clearly better to be chosen (turns_around in
  // verification.hpp). The expected motion is the first prior when there is one (the mapper's
  // prediction: at a loop closure between the way out and the way back it is itself a turnaround),
  // else no turn.
  const Eigen::Vector3d gravity = base_axis.axis.gravity();
  const Eigen::Isometry3d expected_inv = priors.empty() ? Eigen::Isometry3d::Identity() : priors.front().inverse();
  std::stable_partition(order.begin(), order.end(), [&](const auto& o) {
    return !turns_around(expected_inv * candidates[o.second].T, gravity);
  });
  std::vector<std::pair<Eigen::Isometry3d, std::optional<double>>> seeds;
  std::vector<const char*> sources;  // where each seed came from
  for (const auto& T : priors) seeds.emplace_back(T, std::nullopt), sources.push_back("prior");
  for (const auto& [neg_q, k] : order) {  // a screening score with free space is not the seed's own fit
    const bool own = !polish && config.free_space_weight == 0;
    seeds.emplace_back(candidates[k].T, own ? std::optional<double>(-neg_q) : std::nullopt);
    sources.push_back(candidates[k].source);
  }
  // Keep the slide answer when the refinement diverged or fits worse; a refinement that moved far
  // from the slide answer is kept only if it verifies better than it.
  const double max_move = config.max_correction_m > 0 ? config.max_correction_m : 2.0 * radius;
  // The refinement is judged against its seed per point (the share of the new scan that fits), as
  // the answer's quality is reported: the selection score weighs the far field most, where an
  // overlap-only refinement may trade a little fit for a better near field (simulated tunnel pair
  // 17 -> 18: area-weighted 0.54 -> 0.51 while the refinement moved 3 cm and stayed right).
  const bool per_point = config.verification.weighting == FitWeighting::Points && !config.verification.sparse_base_hits;
  struct Verdict {
    double q_seed = 0, q_refined = 0;
    bool accepted = false;
    std::string message;  ///< why the refinement was rejected
  };
  // The seed's fit of a trial the choice fell on (3 of 4 trials never need it). Per point, a seed
  // score the screening knew is already the one judge needs.
  auto seed_fit = [&](Trial& t) {
    if (t.point_fit_init >= 0 || !t.failure.empty() || (per_point && t.quality_init >= 0)) return;
    const PlaneFitScores s = verify(t.T_init);
    if (t.quality_init < 0) t.quality_init = s.selection;
    t.point_fit_init = s.per_point;
  };
  auto judge = [&](Trial& t) {
    seed_fit(t);
    Verdict v;
    v.q_seed = t.quality_init;
    v.q_refined = t.quality;
    if (!per_point) {  // from the trial's and seed_fit's passes
      v.q_refined = t.point_fit;
      v.q_seed = t.point_fit_init;
    }
    const double moved = pose_error(t.T_init, t.refine.T_base_new).translation_m;
    if (!t.failure.empty())
      v.message = t.failure;
    else if (!t.refine.converged && t.refine.status == "too_few_correspondences")
      v.message = "refinement found too few correspondences";
    else if (v.q_refined < v.q_seed - 0.01)
      v.message = "refinement fitted the overlap worse: rejected";
    else if (moved > max_move && v.q_refined < v.q_seed + 0.05)
      v.message = "refinement moved the estimate " + std::to_string(moved) + " m, more than " +
                  std::to_string(max_move) + " m, without fitting clearly better: rejected";
    else
      v.accepted = true;
    return v;
  };

  // Every seed side by side; with refine_in_doubt_only the priors and the best slide seed first, and
  // the other seeds only when that round leaves a doubt (see FusionConfig).
  std::vector<Trial> trials(seeds.size());
  auto refine_seeds = [&](std::size_t from, std::size_t to) {
    tbb::parallel_for(from, to, std::size_t{1}, [&](std::size_t k) {
      trials[k] = run(seeds[k].first, seeds[k].second, std::string_view(sources[k]) == "identity");
    });
  };
  // The judge: the surface fit less the free-space violations (both in [0, 1]); a failed trial -1.
  auto judge_score = [&](const Trial& t) {
    if (!t.failure.empty() || t.quality < 0) return -1.0;
    return t.quality - config.free_space_weight * t.free_space.violation;
  };
  // A later hypothesis must verify clearly better (kClearlyBetterFit): trials that reach the same
  // alignment keep the order of the seeds.
  auto choose = [&](std::size_t n) {
    std::vector<double> qualities;
    for (std::size_t k = 0; k < n; ++k) qualities.push_back(judge_score(trials[k]));
    return choose_clearly_better(qualities);
  };
  std::size_t tried = config.refine_in_doubt_only ? std::min(seeds.size(), n_priors + 1) : seeds.size();
  refine_seeds(0, tried);
  std::size_t best = choose(tried);
  std::optional<Verdict> verdict = judge(trials[best]);
  if (tried < seeds.size() && (result.slide.status == SlideStatus::ambiguous || !verdict->accepted ||
                               verdict->q_refined < config.confident_fit)) {
    refine_seeds(tried, seeds.size());
    tried = seeds.size();
    const std::size_t b = choose(tried);
    if (b != best) best = b, verdict.reset();
  }
  trials.resize(tried);
  result.hypotheses_tried = trials.size();
  for (const Trial& tr : trials)
    result.trials.push_back({tr.T_init, tr.refine.T_base_new, tr.share_init, tr.rmse_init, tr.share, tr.rmse,
                             tr.quality_init, tr.quality, tr.refine.converged, tr.failure, tr.time_ms,
                             tr.free_space.violation, tr.point_fit, judge_score(tr), sources[result.trials.size()]});
  result.hypothesis_chosen = best;
  result.prior_chosen = best < n_priors;
  Trial& t = trials[best];
  // The kept trial's seed (the slide curve's best, another hypothesis or a prior) is what the
  // refinement is judged against.
  result.T_base_new_slide = t.T_init;
  result.T_base_new = t.T_init;
  result.overlap_base_points = t.overlap_base;
  result.overlap_new_points = t.overlap_new;
  if (!t.failure.empty()) {
    result.status = "slide_only";
    result.message = t.failure;
    result.total_ms = ms_since(t0);
    return result;
  }
  result.refine = t.refine;
  result.degeneracy = analyze_degeneracy(result.refine.hessian, result.base_axis_direction, config.degeneracy);
  result.overlap_rmse_slide_m = t.rmse_init;
  result.overlap_rmse_refined_m = t.rmse;
  if (!verdict) verdict = judge(t);
  const double q_seed = verdict->q_seed, q_refined = verdict->q_refined;
  if (!verdict->accepted) {
    result.status = "slide_only";
    result.message = verdict->message;
  } else {
    result.refinement_accepted = true;
    result.T_base_new = result.refine.T_base_new;  // line 25: the refined composition
    result.status = result.slide.status == SlideStatus::ambiguous && trials.size() < 2 ? "ambiguous" : "ok";
    if (result.status == "ambiguous") result.message = result.slide.message;
  }
  // The answer's fit per point, whatever weighting chose it: the area-weighted selection score runs
  // lower on correct pairs (far, grazing points weigh most) and is comparable only between hypotheses
  // of one pair; min_fit, the warnings and the mapper's trust are calibrated on the per-point share.
  result.verification_quality = result.refinement_accepted ? q_refined : q_seed;
  result.sensor_separation_m = (result.T_base_new * cloud_new.sensor_origin.cast<double>() -
                                base.sensor_origin.cast<double>()).norm();
  // The scale of "together": the tunnel's diameter when the slide images found one, else the new
  // scan's median range (a room, an outdoor scan).
  result.near_range_m = base_axis.tunnel_radius_m > 0 ? 2.0 * base_axis.tunnel_radius_m : median_range(cloud_new);
  flag_ambiguity(result, config);
  if (result.degeneracy.degenerate_along_axis && result.message.empty())
    result.message = "the refinement did not constrain translation along the axis: it rests on the slide image match";
  result.refine_ms = ms_since(t_refine);
  result.total_ms = ms_since(t0);
  return result;
}

}  // namespace slidemap

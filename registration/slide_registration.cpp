// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/slide_registration.hpp"

#include "geometry/knn_search.hpp"
#include "registration/verification.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>

#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include "geometry/error.hpp"
#include "geometry/stopwatch.hpp"
#include "registration/icp.hpp"

namespace slidemap {

const char* status_name(SlideStatus s) {
  switch (s) {
    case SlideStatus::ok: return "ok";
    case SlideStatus::ambiguous: return "ambiguous";
    case SlideStatus::no_axis: return "no_axis";
    case SlideStatus::too_little_overlap: return "too_little_overlap";
    case SlideStatus::too_few_points: return "too_few_points";
    case SlideStatus::gravity_mismatch: return "gravity_mismatch";
  }
  return "unknown";
}

Eigen::Isometry3d extract_slide_transform(const SlideImageSet& base, const SlideImageSet& nw, const SlideCandidate& match,
                                          double r, std::size_t& pairs_used, bool recentre, bool robust) {
  std::vector<Eigen::Vector3d> target, source;
  std::vector<double> weights;
  const int rot = base.rot_bins, rad = base.rad_bins;
  const std::size_t bins = static_cast<std::size_t>(rot) * rad;
  for (const ThetaGroup& g : match.groups) {
    // The group's lateral offset between the two axes, from its summed images (as its theta was).
    Eigen::Vector2d delta = Eigen::Vector2d::Zero();
    if (recentre) {
      std::vector<float> xs(bins, 0.0f), ys(bins, 0.0f);
      for (std::size_t i = g.new_first; i <= g.new_last; ++i) {
        const std::size_t bi = static_cast<std::size_t>(static_cast<long>(i) + match.offset);
        if (bi >= base.images.size() || !nw.images[i].valid || !base.images[bi].valid) continue;
        const std::vector<float>& hx = nw.images[i].at_level(base.images[bi].level);
        const std::vector<float>& hy = base.images[bi].at_level(nw.images[i].level);
        for (std::size_t b = 0; b < bins; ++b) xs[b] += hx[b], ys[b] += hy[b];
      }
      const int shift = static_cast<int>(std::lround(g.theta_rad * rot / (2 * M_PI)));
      if (const auto off = profile_offset(xs, ys, rot, rad, shift, base.max_radius_m / rad)) delta = *off;
    }
    for (std::size_t i = g.new_first; i <= g.new_last; ++i) {
      const std::size_t bi = static_cast<std::size_t>(static_cast<long>(i) + match.offset);
      if (bi >= base.images.size() || !nw.images[i].valid || !base.images[bi].valid) continue;
      const double s_new = nw.images[i].s_m;
      const double s_base = s_new + match.d_m;
      if (s_base < 0 || s_base > base.axis.length()) continue;
      const AxisFrame fx = nw.axis.frame_at(s_new), fy = base.axis.frame_at(s_base);
      // Algorithm 5, lines 12-21: the axis point and the point at radius r along theta (0 for the new
      // image, the matched roll for the base); the base's axis point moved by the profiles' offset.
      const Eigen::Vector3d y_dir = std::cos(g.theta_rad) * fy.gravity_ref +
                                    std::sin(g.theta_rad) * fy.tangent.cross(fy.gravity_ref);
      const Eigen::Vector3d y0 = fy.origin + delta.x() * fy.gravity_ref + delta.y() * fy.tangent.cross(fy.gravity_ref);
      const double w = std::min(nw.axis.confidence_at(s_new), base.axis.confidence_at(s_base));
      source.push_back(fx.origin);
      target.push_back(y0);
      source.push_back(fx.origin + r * fx.gravity_ref);
      target.push_back(y0 + r * y_dir);
      weights.push_back(std::max(w, 1e-3));
      weights.push_back(std::max(w, 1e-3));
    }
  }
  pairs_used = source.size();
  if (source.size() < 4) throw Error("slide transform", "fewer than two matched images");
  if (!robust) return fit_rigid_svd(target, source, weights);
  // The matched images do not all agree: detected axes hook where the sections are partial (the
  // simulated tunnel: 13-17 degrees of pitch in the first 2 m in front of a nodding scanner) and a
  // group's roll can flip there. A rigid transform cannot follow a hook, so the images that do not fit
  // the rest are down-weighted: Tukey's biweight per image (its two reference pairs together) at 4.685
  // robust sigmas (MAD of the image residuals, at least a box spacing).
  Eigen::Isometry3d T = fit_rigid_svd(target, source, weights);
  const std::size_t n_img = source.size() / 2;
  std::vector<double> res(n_img), w(weights);
  for (int it = 0; it < 10; ++it) {
    for (std::size_t k = 0; k < n_img; ++k)
      res[k] = std::max((T * source[2 * k] - target[2 * k]).norm(), (T * source[2 * k + 1] - target[2 * k + 1]).norm());
    std::vector<double> sorted = res;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(n_img / 2), sorted.end());
    const double c = 4.685 * std::max(1.4826 * sorted[n_img / 2], base.box_spacing_m);
    std::size_t kept = 0;
    for (std::size_t k = 0; k < n_img; ++k) {
      const double q = res[k] / c, tukey = q < 1 ? (1 - q * q) * (1 - q * q) : 0.0;
      w[2 * k] = weights[2 * k] * tukey, w[2 * k + 1] = weights[2 * k + 1] * tukey;
      if (tukey > 0) ++kept;
    }
    if (kept < 2) break;
    const Eigen::Isometry3d next = fit_rigid_svd(target, source, w);
    const bool converged = (next.translation() - T.translation()).norm() < 1e-4 &&
                           Eigen::AngleAxisd(next.linear().transpose() * T.linear()).angle() < 1e-5;
    T = next;
    if (converged) break;
  }
  return T;
}

SlideRegistrationResult register_slide(const PointCloud& base, const AxisResult& base_axis, const PointCloud& cloud_new,
                                       const AxisResult& new_axis, const SlideRegistrationConfig& config) {
  const auto t0 = std::chrono::steady_clock::now();
  SlideRegistrationResult result;
  if (config.reference_radius_m < 0) throw Error("slide config", "reference_radius_m must be >= 0");
  if (!(config.max_tilt_deg > 0)) throw Error("slide config", "max_tilt_deg must be > 0");
  if (!base_axis.ok() || base_axis.axis.size() < 2) {
    result.status = SlideStatus::no_axis;
    result.message = "the base scan has no natural axis";
    return result;
  }
  if (!new_axis.ok() || new_axis.axis.size() < 2) {
    result.status = SlideStatus::no_axis;
    result.message = "the new scan has no natural axis";
    return result;
  }

  // Both image sets must bin the same radius: derive it once, from the base. The two sets and the
  // verification's nearest-neighbour index over the base are built side by side.
  SlideImageConfig icfg = config.images;
  icfg.max_radius_m = slide_image_radius(base, base_axis, config.images);
  result.max_radius_m = icfg.max_radius_m;
  SlideImageSet base_images, forward;
  std::optional<SurfacePlanes> index;
  const auto t_images = std::chrono::steady_clock::now();
  tbb::parallel_invoke([&] { base_images = make_slide_images(base, base_axis, icfg); },
                       [&] { forward = make_slide_images(cloud_new, new_axis, icfg); },
                       [&] {
                         if (config.verify) index.emplace(base);
                       });
  const double images_wall_ms = ms_since(t_images);
  // Both orientations of the new scan are compared side by side (each comparison is deterministic on
  // its own); compare_ms is the wall time of the pair, the mirrored set included.
  const auto t_compare = std::chrono::steady_clock::now();
  SlideMatch best, m2;
  SlideImageSet backward;
  // The base's hull profiles serve both comparisons and the reversed set's are the forward's mirrored.
  const bool by_profile = config.compare.metric == SlideMetric::Profile;
  HullProfiles base_profiles, forward_profiles, backward_profiles;
  if (by_profile) {
    const int levels = compared_levels(base_images, forward);
    tbb::parallel_invoke([&] { base_profiles = hull_profiles(base_images, levels); },
                         [&] { forward_profiles = hull_profiles(forward, levels); });
    if (config.try_reversed_axis) backward_profiles = reversed_hull_profiles(forward_profiles);
  }
  const HullProfiles* bp = by_profile ? &base_profiles : nullptr;
  const HullProfiles* fp = by_profile ? &forward_profiles : nullptr;
  const HullProfiles* rp = by_profile ? &backward_profiles : nullptr;
  tbb::parallel_invoke([&] { best = compare_slide_images(base_images, forward, config.compare, bp, fp); },
                       [&] {
                         if (!config.try_reversed_axis) return;
                         backward = reversed_slide_images(forward);
                         m2 = compare_slide_images(base_images, backward, config.compare, bp, rp);
                       });
  const double compare_wall_ms = ms_since(t_compare);
  const SlideImageSet* chosen = &forward;
  SlideMatch other_match;
  const SlideImageSet* other_set = nullptr;
  if (config.try_reversed_axis) {
    if (m2.found && (!best.found || m2.selection < best.selection)) {
      // The rejected orientation's best is a competitor too: a match is only as sure as its margin.
      const double other = best.found ? best.selection : m2.second_selection;
      other_match = std::move(best);
      other_set = &forward;
      best = std::move(m2);
      chosen = &backward;
      result.new_axis_reversed = true;
      best.second_selection = std::min(best.second_selection, other);
    } else if (m2.found) {
      best.second_selection = std::min(best.second_selection, m2.selection);
      other_match = std::move(m2);
      other_set = &backward;
    }
    if (std::isfinite(best.second_selection) && best.second_selection > 0)
      best.confidence = std::clamp(1.0 - best.selection / best.second_selection, 0.0, 1.0);
    best.ambiguous = best.confidence < config.compare.min_confidence;
  }
  result.base_axis_used = base_images.axis;
  result.new_axis_used = chosen->axis;
  result.images_ms = images_wall_ms;  // the side-by-side block's wall time
  result.compare_ms = compare_wall_ms;  // both orientations, side by side (the mirrored set included)
  result.match = best;
  if (!best.found) {
    result.status = SlideStatus::too_little_overlap;
    result.message = "no offset of the two image sequences overlaps enough";
    result.total_ms = ms_since(t0);
    return result;
  }
  const auto t_extract = std::chrono::steady_clock::now();
  const double r = config.reference_radius_m > 0 ? config.reference_radius_m : base_images.reference_radius_m;
  // Every candidate of both orientations, best first, as a transform hypothesis.
  struct Tagged {
    const SlideCandidate* c;
    const SlideImageSet* set;
    bool reversed;
  };
  std::vector<Tagged> all;
  for (const auto& c : best.candidates) all.push_back({&c, chosen, result.new_axis_reversed});
  if (config.try_reversed_axis && other_match.found)
    for (const auto& c : other_match.candidates) all.push_back({&c, other_set, !result.new_axis_reversed});
  std::stable_sort(all.begin(), all.end(), [](const Tagged& a, const Tagged& b) { return a.c->selection < b.c->selection; });
  if (config.max_hypotheses > 0 && all.size() > static_cast<std::size_t>(config.max_hypotheses))
    all.resize(static_cast<std::size_t>(config.max_hypotheses));
  std::vector<const SlideImageSet*> hypothesis_sets;  // the new image set each hypothesis came from
  const Eigen::Vector3d g_base = base_axis.axis.gravity().normalized(), g_new = new_axis.axis.gravity().normalized();
  const double min_cos_tilt = config.max_tilt_deg >= 180 ? -2.0 : std::cos(config.max_tilt_deg * M_PI / 180.0);
  std::size_t tilted = 0;
  for (const Tagged& t : all) {
    std::size_t used = 0;
    try {
      SlideHypothesis h;
      h.T_base_new = extract_slide_transform(base_images, *t.set, *t.c, r, used, config.recentre, config.robust_extraction);
      if ((h.T_base_new.linear() * g_new).dot(g_base) < min_cos_tilt) {
        ++tilted;
        continue;
      }
      h.d_m = t.c->d_m;
      h.selection = t.c->selection;
      h.new_axis_reversed = t.reversed;
      for (const auto& g : t.c->groups) h.theta_rad.push_back(g.theta_rad);
      result.hypotheses.push_back(h);
      hypothesis_sets.push_back(t.set);
      if (result.hypotheses.size() == 1) result.matched_pairs = used;
    } catch (const Error&) {
      // a candidate with too few matched images is no hypothesis
    }
  }
  if (result.hypotheses.empty() && tilted > 0) {
    result.status = SlideStatus::gravity_mismatch;
    result.message = "every hypothesis turns gravity by more than max_tilt_deg (" + std::to_string(config.max_tilt_deg) +
                     " degrees): check --gravity";
    result.total_ms = ms_since(t0);
    return result;
  }
  if (result.hypotheses.empty()) {
    result.status = SlideStatus::too_few_points;
    result.message = "fewer than two matched images";
    result.total_ms = ms_since(t0);
    return result;
  }
  result.extract_ms = ms_since(t_extract);
  // A single hypothesis is verified too: its fit is what min_fit refuses on.
  if (config.verify) {
    // Every hypothesis scored by the same full-resolution fit; a later one must fit clearly better
    // (kClearlyBetterFit) to displace the curve's order.
    const auto t_verify = std::chrono::steady_clock::now();
    const std::vector<Eigen::Vector3f> sample = verification_sample(cloud_new);
    const double radius = base_axis.tunnel_radius_m > 0 ? base_axis.tunnel_radius_m : result.max_radius_m / 2.5;
    // Unrefined hypotheses are only as exact as the d search (about half a box spacing), so the fit is
    // judged at that scale at least: at the refinement's 3 cm a 5 cm-off true seed scores like a wrong
    // one. Simulated pairs under 10 cm, 3 cm -> half a box spacing (5 cm): tunnel seeds 1 / 2 / 7
    // 82 / 64 / 50 -> 82 / 68 / 75 %, mine 45 -> 55 %; hall 5 -> 5 % (its mean 250 -> 352 cm).
    const double c_fine = verification_scale(base_axis.point_spacing_m, surface_noise(*index),
                                             refinement_voxel(base_axis.point_spacing_m, radius));
    const double c = std::max(c_fine, 0.5 * base_images.box_spacing_m);
    // A polished hypothesis is as exact as the planes allow: scored at the fine scale.
    const double c_score = config.polish_iterations > 0 ? c_fine : c;
    const std::vector<Eigen::Vector3f> polish_points = polish_sample(sample);
    const std::size_t n_hyp = result.hypotheses.size();
    std::vector<Eigen::Isometry3d> polished(n_hyp);
    std::vector<PlaneFitSums> sums(n_hyp);
    // The polish in two parts: a hypothesis whose fit to the polish's planes after the first
    // polish_prune_after steps lies more than polish_prune below the best is polished no further and not
    // scored (see polish_prune).
    const int steps = config.polish_iterations;
    const int first_half = config.polish_prune_after > 0 ? std::min(config.polish_prune_after, steps)
                                                         : (steps >= 2 ? steps / 2 : steps);
    std::vector<double> half_fit(n_hyp, 0.0);
    std::vector<char> converged(n_hyp, 0), alive(n_hyp, 1);
    tbb::parallel_for(std::size_t{0}, n_hyp, [&](std::size_t k) {
      const Eigen::Isometry3d& T = result.hypotheses[k].T_base_new;
      bool done = false;
      polished[k] = steps > 0 ? polish_alignment(*index, polish_points, T, c, first_half, &half_fit[k], &done) : T;
      converged[k] = done;
    });
    if (steps > 0 && config.polish_prune > 0) {
      const double best_half = *std::max_element(half_fit.begin(), half_fit.end());
      for (std::size_t k = 0; k < n_hyp; ++k) alive[k] = half_fit[k] >= best_half - config.polish_prune;
    }
    // Every hypothesis left is scored on the polish's quarter of the sample first; only those within
    // kPruneFit of the best quarter are scored on the rest (see kPruneFit for the measured margins).
    tbb::parallel_for(std::size_t{0}, n_hyp, [&](std::size_t k) {
      if (!alive[k]) return;
      if (steps > first_half && !converged[k])
        polished[k] = polish_alignment(*index, polish_points, polished[k], c, steps - first_half);
      sums[k] = plane_fit_sums(*index, polish_points, polished[k], c_score, config.verification);
    });
    std::vector<double> quarter(n_hyp, -std::numeric_limits<double>::infinity());
    for (std::size_t k = 0; k < n_hyp; ++k)
      if (alive[k]) quarter[k] = sums[k].scores(c_score).selection;
    const double best_quarter = *std::max_element(quarter.begin(), quarter.end());
    std::vector<char> scored_fully(n_hyp, 0);
    for (std::size_t k = 0; k < n_hyp; ++k) scored_fully[k] = alive[k] && quarter[k] >= best_quarter - kPruneFit;
    const std::vector<Eigen::Vector3f> rest_points = polish_sample_rest(sample);
    tbb::parallel_for(std::size_t{0}, n_hyp, [&](std::size_t k) {
      if (scored_fully[k])
        sums[k] += plane_fit_sums(*index, rest_points, polished[k], c_score, config.verification);
    });
    result.hypothesis_fit.assign(n_hyp, 0.0);
    result.hypothesis_fit_points.assign(n_hyp, 0);
    for (std::size_t k = 0; k < n_hyp; ++k) {
      result.hypothesis_fit[k] = sums[k].scores(c_score).selection;
      result.hypothesis_fit_points[k] = sums[k].points;
    }
    // In the curve's order, but those that turn the robot round after those that do not (turns_around
    // in verification.hpp): a turnaround must fit clearly better to be chosen.
    std::vector<std::size_t> order(result.hypotheses.size());
    for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
    std::stable_partition(order.begin(), order.end(),
                          [&](std::size_t k) { return !turns_around(result.hypotheses[k].T_base_new, g_base); });
    std::vector<double> fits_in_order;
    for (std::size_t k : order)
      fits_in_order.push_back(scored_fully[k] ? result.hypothesis_fit[k] : -std::numeric_limits<double>::infinity());
    const std::size_t best_k = order[choose_clearly_better(fits_in_order)];
    result.hypothesis_chosen = static_cast<int>(best_k);
    // The answer's fit per point at the scale it was scored at (the share of the new scan that fits),
    // as fusion reports it: comparable across pairs, unlike an area-weighted selection score.
    result.verification_quality = sums[best_k].scores(c_score).per_point;
    std::rotate(result.hypotheses.begin(), result.hypotheses.begin() + static_cast<std::ptrdiff_t>(best_k),
                result.hypotheses.begin() + static_cast<std::ptrdiff_t>(best_k) + 1);
    result.new_axis_reversed = result.hypotheses.front().new_axis_reversed;
    result.new_axis_used = hypothesis_sets[best_k]->axis;
    result.verify_ms = ms_since(t_verify);
  }
  result.T_base_new = result.hypotheses.front().T_base_new;
  result.d_m = result.hypotheses.front().d_m;
  result.status = best.ambiguous ? SlideStatus::ambiguous : SlideStatus::ok;
  if (best.ambiguous)
    result.message = "the d score curve is flat or periodic (confidence " + std::to_string(best.confidence) +
                     "): the position along the axis is not determined by the data";
  result.total_ms = ms_since(t0);
  return result;
}

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Slide image registration (thesis Algorithm 2): images along both scans' natural axes, the (d, theta)
/// match, and the rigid transform from matched axis reference points (Algorithm 5, Arun et al. 1987).
#include <Eigen/Geometry>
#include <string>

#include "axis/axis_result.hpp"
#include "geometry/point_cloud.hpp"
#include "registration/slide_compare.hpp"
#include "registration/slide_image.hpp"
#include "registration/verification.hpp"

namespace slidemap {

enum class SlideStatus {
  ok,
  ambiguous,           ///< a transform is returned, but the d curve is flat or periodic
  no_axis,             ///< a scan has no natural axis
  too_little_overlap,  ///< no offset of the image sequences overlaps enough
  too_few_points,      ///< too few valid images to compare
  gravity_mismatch,    ///< every hypothesis turns gravity further than max_tilt_deg
};
const char* status_name(SlideStatus s);

struct SlideRegistrationConfig {
  SlideImageConfig images;
  SlideCompareConfig compare;
  /// Radius of the rotational reference points (m); 0 = the base's tunnel radius (Algorithm 5, line 4).
  double reference_radius_m = 0.0;
  /// Also try the new scan's axis reversed (the robot may face the other way) and keep the better.
  bool try_reversed_axis = true;
  /// Hypotheses whose rotation turns the new scan's gravity further than this from the base's
  /// (degrees) are dropped: a ground robot does not turn over between two scans, and a tunnel whose
  /// section is symmetric about its centre matches upside down as well as upright. >= 180 = none dropped.
  double max_tilt_deg = 45.0;
  /// Hypotheses kept over both orientations, best selection first (0 = every candidate of both:
  /// 2 x compare.candidates). The true offset is often not the best minimum of either orientation's
  /// curve in a featureless tube (the simulated tunnel's pair 6-7: third of four), so the refinement
  /// verifies them all rather than the best four of the eight.
  int max_hypotheses = 0;
  /// Choose among the hypotheses by the new scan's point-to-plane fit to the base at full resolution
  /// (verification.hpp) rather than by the d curve alone; the curve's own choice stays in `match`.
  /// Off reproduces the thesis's Algorithm 2 (the ablation); Fusion verifies after refinement instead.
  bool verify = true;
  /// How that fit is scored (PlaneFitOptions).
  PlaneFitOptions verification{FitWeighting::Area, true};
  /// Each hypothesis is polished by this many point-to-plane steps (polish_alignment) before it is
  /// scored; the answer stays the hypothesis's own transform (Algorithm 5's). 0 = scored as it is.
  int polish_iterations = 8;
  /// After polish_prune_after polish steps, a hypothesis whose fit to the polish's planes
  /// (polish_alignment's `fit`, at the polish's scale) lies more than this below the best hypothesis's
  /// is polished no further and not scored: it is not a candidate. <= 0: every hypothesis is polished
  /// and scored. Measured without the pruning on the 996 hypotheses of 130 verified simulated pairs:
  /// after 2 steps the chosen one lay at most 0.23 below the best (after 4: 0.25; after 1: 0.28), and
  /// 0.4 drops 57 % of them (after 4: 57 %; after 1: 53 %).
  double polish_prune = 0.4;
  /// The polish steps taken before that pruning (at most polish_iterations); 0 = half of them.
  int polish_prune_after = 2;
  /// Algorithm 5 with the base's axis points moved, per theta group, by the lateral offset the two
  /// groups' hull profiles show (profile_offset): the detected axes need not pass through the same
  /// point of the section. Off (default) = the thesis's reference points: measured, it moves wrong
  /// hypotheses onto the walls as well, and verification then prefers them (tunnel 86 -> 73 %).
  bool recentre = false;
  /// Algorithm 5's SVD with the matched images that disagree with the rest down-weighted (IRLS, Tukey):
  /// detected axes hook where the sections are partial. Off = the plain weighted SVD of the thesis.
  bool robust_extraction = true;
};

/// A transform hypothesis from one local minimum of the d curve (either axis orientation).
struct SlideHypothesis {
  Eigen::Isometry3d T_base_new = Eigen::Isometry3d::Identity();
  double d_m = 0.0;
  double selection = 0.0;  ///< the curve's value there (with the overlap penalty): lower is better
  bool new_axis_reversed = false;
  std::vector<double> theta_rad;  ///< roll per theta group of the candidate
};

struct SlideRegistrationResult {
  Eigen::Isometry3d T_base_new = Eigen::Isometry3d::Identity();
  SlideStatus status = SlideStatus::no_axis;
  std::string message;
  SlideMatch match;
  /// Up to max_hypotheses hypotheses, best first; hypotheses[0].T_base_new == T_base_new.
  std::vector<SlideHypothesis> hypotheses;
  bool new_axis_reversed = false;
  std::size_t matched_pairs = 0;   ///< reference point pairs in the SVD (two per matched image)
  /// With verify: the selection score of every hypothesis (same order as `hypotheses` before the
  /// chosen one was moved to the front), the index chosen, and the answer's (polished) fit per point,
  /// the share of the new scan that fits; -1 when not verified.
  std::vector<double> hypothesis_fit;
  /// The sample points each hypothesis_fit was scored on: the whole sample, or a quarter of it for a
  /// hypothesis that scored more than kPruneFit below the best on that quarter (not a candidate).
  std::vector<std::size_t> hypothesis_fit_points;
  int hypothesis_chosen = 0;
  double verification_quality = -1.0;
  double d_m = 0.0;                ///< d of the answer (the chosen hypothesis; match.d_m is the curve's best)
  double max_radius_m = 0.0;       ///< radius binned in both image sets
  NaturalAxis base_axis_used, new_axis_used;  ///< the axes the images were cut along (extended, oriented)
  /// Wall times: images_ms covers both image sets and the verification's index over the base (built
  /// side by side), compare_ms both orientations' comparisons.
  double images_ms = 0.0, compare_ms = 0.0, extract_ms = 0.0, verify_ms = 0.0, total_ms = 0.0;
  bool registered() const { return status == SlideStatus::ok || status == SlideStatus::ambiguous; }
};

/// Registers `cloud_new` to `base` given each one's axis (from axis/detect_axis.hpp). Throws
/// slidemap::Error only for an invalid Config; every data problem is a status.
SlideRegistrationResult register_slide(const PointCloud& base, const AxisResult& base_axis, const PointCloud& cloud_new,
                                       const AxisResult& new_axis, const SlideRegistrationConfig& config = {});

/// Algorithm 5: for each matched image pair, the axis point and a point at `reference_radius_m` along
/// the image's theta direction (0 for the new image, the group's theta for the base), then the SVD fit.
/// Returns the number of point pairs used in `pairs_used`. With `recentre`, each theta group's base axis
/// points are moved by the group's profile_offset (slide_compare.hpp) first.
Eigen::Isometry3d extract_slide_transform(const SlideImageSet& base, const SlideImageSet& images_new,
                                          const SlideCandidate& match, double reference_radius_m, std::size_t& pairs_used,
                                          bool recentre = false, bool robust = true);

}  // namespace slidemap

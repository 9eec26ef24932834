// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Slide image comparison (thesis III.2.5, Algorithm 4): the offset d along the axis by the mean image
/// difference over the overlap, then the roll theta by circular shifts of the rotation bins, per group
/// of m consecutive matched images summed together (the "compression"), since theta can vary along a
/// curved axis (Figure III.9). The whole score curve over d is kept: it is figure data and it says how
/// sure the match is.
#include <Eigen/Core>
#include <cstddef>
#include <optional>
#include <vector>

#include "registration/slide_image.hpp"

namespace slidemap {

enum class SlideMetric {
  MeanAbsolute,  ///< sum |a - b| (Algorithm 4, line 9)
  ChiSquare,     ///< 0.5 sum (a - b)^2 / (a + b)   (Bradley et al. 2004)
  Correlation,   ///< 1 - normalised cross-correlation
  /// Hull profile: per rotation bin, the mean radius of the image's mass; the mean |difference| over
  /// the rotation bins occupied in both images, capped at 4 radial bins, divided by the cap. Empty
  /// bins are unknown, not zero, so the density and visibility pattern of the scanner (which depend on
  /// the range from the sensor, not on the tunnel) drop out.
  Profile,
};

enum class SlideSearch {
  Decoupled,  ///< d first with theta = 0, then theta per group (the thesis)
  Joint,      ///< d and one global theta searched together (ablation; rot_bins times the cost)
};

struct SlideCompareConfig {
  SlideMetric metric = SlideMetric::Profile;
  SlideSearch search = SlideSearch::Decoupled;
  int compression = 10;              ///< m: consecutive images summed per theta group (>= 1)
  /// Least overlap of the two image sequences, in valid image pairs times the spacing (m); 0 = derived:
  /// the larger of 1 m and one tunnel diameter (the binned radius / 1.25), but never more than half the
  /// shorter sequence.
  double min_overlap_m = 0.0;
  /// The best offset minimises score + overlap_penalty / sqrt(valid pairs): a short overlap's mean is
  /// noisier, so it must be better by about one standard error to win (0 = plain minimum).
  double overlap_penalty = 0.3;
  /// Minima of the d curve closer than this to the best are the same minimum (m); 0 = derived: the
  /// binned radius (a tunnel width).
  double separation_m = 0.0;
  double min_confidence = 0.05;      ///< below this the match is reported ambiguous
  double intensity_weight = 0.5;     ///< weight of the intensity channel's difference, when both have it
  /// Search d at the roll that best aligns the two scans' summed images, rather than at theta = 0.
  bool prealign_roll = true;
  /// Largest roll between the scans searched, either way about theta = 0 (degrees). Each scan's images
  /// are referenced to its own gravity, so the true roll is only the two sensors' tilt disagreement
  /// about the axis; a rectangular or square section also matches rolled by 180 or 90 degrees (the
  /// simulated hall: upside-down answers 5-6 m off that verified as well as the truth), which this
  /// window excludes. >= 180 = the full circle (the thesis; for scans whose gravity is not known).
  double max_roll_deg = 45.0;
  int candidates = 4;  ///< local minima kept for verification (>= 1)
};

struct ThetaGroup {
  std::size_t new_first = 0, new_last = 0;  ///< new-image index range [first, last] of the group
  double theta_rad = 0.0;                   ///< roll from new to base, in (-pi, pi]
  double score = 0.0;
};

/// One local minimum of the d curve, with its theta groups: a hypothesis for the refinement to verify.
struct SlideCandidate {
  int offset = 0;
  double offset_refined = 0.0, d_m = 0.0, score = 0.0, selection = 0.0;
  std::size_t overlap_images = 0;
  std::vector<ThetaGroup> groups;
};

struct SlideMatch {
  bool found = false;                ///< false: no offset had enough overlap
  int offset = 0;                    ///< base image index = new image index + offset
  double offset_refined = 0.0;       ///< sub-image offset (parabolic fit of the curve's minimum)
  double d_m = 0.0;                  ///< s_base - s_new of matched positions (m)
  double score = 0.0;                ///< curve value at the best offset
  double second_score = 0.0;         ///< best value of the curve at least separation_m away
  double selection = 0.0;            ///< score + the overlap penalty: what the offset was chosen on
  double second_selection = 0.0;     ///< best selection value at least separation_m away
  double confidence = 0.0;           ///< 1 - selection / second_selection, in [0, 1]; ~0 = flat or periodic curve
  bool ambiguous = true;
  std::size_t overlap_images = 0;    ///< valid image pairs at the best offset
  std::vector<double> curve_d_m;     ///< figure data: d for each offset tried ...
  std::vector<double> curve_score;   ///< ... and the mean image difference there
  std::vector<ThetaGroup> groups;
  /// The best local minima of the curve, best first (candidates[0] is the match above), at least
  /// separation_m apart: the Fusion algorithm verifies each with the refinement.
  std::vector<SlideCandidate> candidates;
  double prealign_roll_rad = 0.0;    ///< the global roll the d search used (0 without pre-alignment)
  double compare_ms = 0.0;
};

/// The hull profiles of a set's images at blur levels 0 .. levels - 1 (hull_profile of at_level(l)),
/// as the Profile metric compares them; empty for an invalid image.
struct HullProfiles {
  int levels = 0;
  std::vector<std::vector<std::vector<double>>> of;  ///< [image][level][rotation row]
};
/// The blur levels compare_slide_images compares two sets at: the most either set's images keep.
int compared_levels(const SlideImageSet& a, const SlideImageSet& b);
HullProfiles hull_profiles(const SlideImageSet& set, int levels);
/// The profiles of reversed_slide_images(set), from those of `set` (rows mirrored, images in reverse
/// order): the same numbers hull_profiles computes on the reversed set.
HullProfiles reversed_hull_profiles(const HullProfiles& profiles);

/// Compares two image sets built with the same bins and radius (throws slidemap::Error otherwise).
/// Under the Profile metric, the sets' hull profiles at compared_levels(base, images_new) may be
/// given (a base compared with both orientations of a new scan needs them once); else computed here.
SlideMatch compare_slide_images(const SlideImageSet& base, const SlideImageSet& images_new,
                                const SlideCompareConfig& config = {}, const HullProfiles* base_profiles = nullptr,
                                const HullProfiles* new_profiles = nullptr);

/// The difference of two images under `metric` (image layout rot-major, rad_bins per rotation bin);
/// `shift` rotates `a` by that many rotation bins first: a'[t] = a[t - shift].
double image_difference(const std::vector<float>& a, const std::vector<float>& b, int rot_bins, int rad_bins,
                        SlideMetric metric, int shift = 0);

/// The hull profile of an image (the Profile metric's representation): per rotation row, the mean
/// radial bin of its mass (bin centres at r + 0.5), NaN where the row holds less than a quarter of a
/// uniform row's mass (unknown, not empty). All NaN for an empty image. The image's mass is summed
/// over pairs of mirrored rows (t, rot_bins - 1 - t), so the profile of the image with its rows
/// mirrored is exactly this profile mirrored.
std::vector<double> hull_profile(const std::vector<float>& image, int rot_bins, int rad_bins);

/// The Profile metric between two hull profiles, `a` rotated by `shift` rows first (a'[t] = a[t - shift]):
/// the mean of min(|a' - b|, 4 bins) / 4 over the rows occupied in both; NaN when fewer than a quarter of
/// the rows are. image_difference(Profile) is this on the two images' profiles.
double profile_difference(const std::vector<double>& a, const std::vector<double>& b, int shift = 0);

/// The lateral offset between the axis points of two matched images (Algorithm 5's reference points
/// assume the two axes pass through the same point of the cross-section; detected axes are off by
/// centimetres to decimetres where the sections are partial). Per rotation bin t occupied in both,
/// the hull profile (mean radius of the mass) gives rho_base(t) - rho_new(t - shift) = delta . u(theta_t)
/// to first order, with u(theta) = (cos theta, sin theta) in the base image's (gravity_ref,
/// tangent x gravity_ref) basis; delta is solved by least squares with Tukey weights (walls seen
/// through openings are outliers). `radius_bin_m` converts bins to metres. Returns delta (m) in that
/// basis: the new image's axis point lies at the base axis point + delta; nullopt when fewer than a
/// quarter of the rows are comparable or the rows do not span two directions.
std::optional<Eigen::Vector2d> profile_offset(const std::vector<float>& image_new, const std::vector<float>& image_base,
                                              int rot_bins, int rad_bins, int shift, double radius_bin_m);

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Slide images (thesis III.2.4, Algorithm 3; Bradley et al. 2004): the scan is cut into boxes centred
/// on the natural axis every `box_spacing_m`, the large face normal to the axis; each box becomes a
/// rot_bins x rad_bins histogram of the angle about the axis and the distance from it.
///
/// Angle convention: theta is the right-handed rotation about the local tangent t from the gravity
/// reference g (gravity projected onto the plane normal to t, so theta = 0 is "down", the floor):
/// the direction at theta is cos(theta) g + sin(theta) (t x g), theta in [0, 2 pi). Bin b covers
/// [b, b+1) * 2 pi / rot_bins. r is the distance from the local axis line (box centre, tangent).
#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "axis/axis_result.hpp"
#include "geometry/point_cloud.hpp"

namespace slidemap {

enum class PartitionSearch {
  OrientedBox3d,  ///< CGAL Kd_tree search with the oriented box (exact)
  Rect2dVertical, ///< the thesis's variant: 2D oriented rectangle in the horizontal plane, then a vertical check
};

struct SlideImageConfig {
  double box_spacing_m = 0.10;  ///< distance along the axis between box centres (m)
  /// Box length along the axis (m); 0 = 2 x box_spacing (consecutive boxes overlap by half).
  double box_length_m = 0.0;
  /// Largest radius binned (m); 0 = derived: 2.5 x the axis result's tunnel radius (walls, clutter,
  /// side openings), or 2.5 x the median point distance from the axis when the radius is unknown.
  double max_radius_m = 0.0;
  int rot_bins = 72;            ///< 5 degree bins
  int rad_bins = 24;
  /// Gaussian splat (Figure III.8): sigma on the surface grows with the point's range from the sensor,
  /// sigma_m = clamp(blur_per_range * range_m, blur_min_m, blur_max_m); 0 gain = plain histogram.
  double blur_per_range = 0.01;  ///< m of sigma per m of range
  double blur_min_m = 0.01;
  double blur_max_m = 0.15;
  /// PerPoint: each point splats its own Gaussian (sigma from its own range). PerImage: the raw
  /// histogram is blurred with one sigma from the box centre's range (the thesis's wording).
  /// Matched (default): each image is kept at the blur levels blur_min_m * 2^l (up to blur_max_m) from
  /// its own range-derived level upward, and a pair is compared at the coarser of its two levels, so a
  /// near, sharp image is never compared with a far, smooth one: the same geometry seen from different
  /// ranges then gives the same images (without this, range-dependent blur biases d towards 0).
  enum class Blur { None, PerPoint, PerImage, Matched } blur = Blur::Matched;
  Eigen::Vector3d sensor_origin = Eigen::Vector3d::Zero();  ///< scan frame position of the sensor (m)
  /// Points the axis module marked as side branches: 0 = excluded, 1 = full weight, between = down-weighted.
  double side_branch_weight = 0.0;
  /// Extend the axis straight beyond both ends, along the end directions, as far as the scan still has
  /// hull points there (a forward-looking scanner sees the tunnel far past where its axis detector
  /// stops, sparsely; those sparse images hold most of the overlap with the next scan).
  /// 0 = off; < 0 = automatic (up to 30 m); > 0 = at most that many metres at each end.
  double extend_axis_m = -1.0;
  bool intensity_channel = false;  ///< also build a mean-intensity image per box (attributed slide images)
  std::size_t min_points_per_image = 30;  ///< fewer points: the image is marked invalid (not compared)
  bool normalize = true;  ///< scale each image to unit sum, so density differences between scans cancel
  PartitionSearch search = PartitionSearch::OrientedBox3d;
};

struct SlideImage {
  double s_m = 0.0;                       ///< arc length of the box centre on the axis (m)
  std::size_t point_count = 0;            ///< points that fell in the box (before weighting)
  bool valid = false;                     ///< enough points to be compared
  std::vector<float> histogram;           ///< rot_bins * rad_bins, index = rot * rad_bins + rad
  std::vector<float> intensity;           ///< same layout (mean intensity per bin), if requested
  /// Matched blur only: the histogram at blur level l is levels[l] (empty below `level`);
  /// `histogram` is then levels[level].
  int level = 0;
  std::vector<std::vector<float>> levels;
  /// The histogram to compare against an image at level `other_level`.
  const std::vector<float>& at_level(int other_level) const {
    if (levels.empty()) return histogram;
    const int l = other_level > level ? other_level : level;
    return levels[static_cast<std::size_t>(l < static_cast<int>(levels.size()) ? l : static_cast<int>(levels.size()) - 1)];
  }
};

struct SlideImageSet {
  std::vector<SlideImage> images;         ///< ordered along the axis
  NaturalAxis axis;                       ///< the axis the images were cut along (possibly reversed)
  int rot_bins = 0, rad_bins = 0;
  double box_spacing_m = 0.0, box_length_m = 0.0, max_radius_m = 0.0;
  double first_s_m = 0.0;                 ///< arc length of images[0]
  double reference_radius_m = 0.0;        ///< radius used for the rotational reference points (Algorithm 5)
  double build_ms = 0.0;
};

/// Builds the images of `cloud` along `axis_result.axis` (for the reversed axis, see
/// reversed_slide_images). Throws slidemap::Error for an invalid Config or an axis result without an
/// axis.
SlideImageSet make_slide_images(const PointCloud& cloud, const AxisResult& axis_result, const SlideImageConfig& config);

/// The largest radius make_slide_images bins for this scan and config: config.max_radius_m, or the
/// derived one (2.5 x the axis result's tunnel radius, else 2.5 x the median point distance from it).
/// Two scans compared must be binned with the same radius: derive it from the base, set it for both.
double slide_image_radius(const PointCloud& cloud, const AxisResult& axis_result, const SlideImageConfig& config);

/// The same images for the reversed axis, without recomputing: the boxes are placed symmetrically, so
/// reversing the axis reverses their order and mirrors each image in theta (theta -> -theta).
SlideImageSet reversed_slide_images(const SlideImageSet& set);

/// The axis extended straight beyond both ends while the data support it (see extend_axis_m);
/// extension points get confidence 0.5 x the end point's.
NaturalAxis extend_axis_to_data(const NaturalAxis& axis, const PointCloud& cloud, double max_radius_m,
                                double box_length_m, std::size_t min_points, double max_extension_m);

/// The (theta, r) of a point about the local axis frame at arc length s: the polar coordinates used for
/// binning (theta in [0, 2 pi), r >= 0).
struct PolarCoordinates {
  double theta_rad = 0.0;
  double r_m = 0.0;
};
PolarCoordinates polar_about_axis(const NaturalAxis& axis, double s_m, const Eigen::Vector3d& p);

}  // namespace slidemap

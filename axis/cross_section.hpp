// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Robust 2D fits of a tunnel cross-section (a slice of the scan normal to the axis, in the axis frame:
/// x lateral, y along the gravity reference). Clutter inside the hull (ducts, cables) and outside
/// (openings) is rejected by RANSAC and by taking the dominant wall peaks.
#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

namespace slidemap {

enum class SectionModel { circle, rectangle };

struct SectionFit {
  SectionModel model = SectionModel::circle;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double radius_m = 0.0;                                    ///< circle
  Eigen::Vector2d half_size_m = Eigen::Vector2d::Zero();    ///< rectangle (x, y)
  double inlier_fraction = 0.0;  ///< share of slice points within the threshold of the model
  double coverage = 0.0;         ///< share of angular sectors (about the centre) holding inliers
  std::size_t inliers = 0;
  int sides_from_prior = 0;      ///< rectangle: 0, 1 or 2 axes whose centre came from the typical size
};

/// RANSAC circle (3-point samples) then Gauss-Newton refinement on the inliers. `threshold_m` is the
/// inlier distance. `min_radius_m` / `max_radius_m` bound plausible circles. Deterministic (fixed seed).
/// With `min_fraction` in (0, 1), circles holding less than that share of the points are of no use to
/// the caller: sampling stops early, as in adaptive RANSAC, once such a circle would have been drawn
/// from three of its inliers with probability kCircleConfidence, and when the best circle sampled holds
/// less it is not refined and nothing is returned. Otherwise every iteration runs.
std::optional<SectionFit> fit_circle_ransac(const std::vector<Eigen::Vector2d>& pts, double threshold_m,
                                            double min_radius_m, double max_radius_m, int iterations = 200,
                                            std::uint32_t seed = 1, double min_fraction = 1.0);

/// The probability that adaptive sampling draws an all-inlier triple of a circle it must not miss.
inline constexpr double kCircleConfidence = 0.999;

/// Axis-aligned rectangle (walls along y, floor and ceiling along x): the dominant histogram peak of x on
/// each side of the median is a wall, of y a floor/ceiling. Also fits a circle's bounding square.
/// With `typical_half` (half width, half height measured on other slices), a wall pair whose spacing
/// is off by more than 15% keeps only its stronger wall and takes the typical size.
std::optional<SectionFit> fit_rectangle(const std::vector<Eigen::Vector2d>& pts, double threshold_m,
                                        const std::optional<Eigen::Vector2d>& typical_half = std::nullopt);

/// Best of the circle and rectangle by inlier fraction (rectangle must beat the circle clearly).
std::optional<SectionFit> fit_section(const std::vector<Eigen::Vector2d>& pts, double threshold_m,
                                      double min_radius_m, double max_radius_m,
                                      const std::optional<Eigen::Vector2d>& typical_half = std::nullopt);

/// Share of `sectors` angular sectors about `centre` that contain at least one of `pts`.
double angular_coverage(const std::vector<Eigen::Vector2d>& pts, const Eigen::Vector2d& centre, int sectors);

namespace detail {
/// The points m in [begin, end) of (xs, ys) with |(x - cx, y - cy).norm() - r| <= t, counted exactly as
/// that expression counts them but without its square root (fit_circle_ransac's scoring). With
/// `stop_at` > 0 counting may end early once the count can no longer exceed stop_at (the count returned
/// is then at most stop_at).
std::size_t count_ring_inliers(const std::vector<double>& xs, const std::vector<double>& ys, std::size_t begin,
                               std::size_t end, double cx, double cy, double r, double t, std::size_t stop_at = 0);
}  // namespace detail

/// Centre of the band between the low and high `trim` quantiles of each coordinate (midrange).
Eigen::Vector2d robust_midrange(const std::vector<Eigen::Vector2d>& pts, double trim);

}  // namespace slidemap

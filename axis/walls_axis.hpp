// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Thesis future work (V.1, probabilistic wall detection): in each slice normal to the current axis, the
/// cross-section is explained by a mixture, fitted by EM, of either four walls (two vertical walls, floor
/// and ceiling: Gaussian residuals about lines along the slice's lateral and gravity axes) or one ring
/// (Gaussian residual about a circle), each with a uniform outlier component for clutter and openings.
/// Every point gets an inlier probability per wall; the model with the lower BIC wins. The centre is the
/// middle of the detected walls (or the ring's centre); a wall whose mixture weight is negligible is
/// not detected, and its side is placed a typical half size (the median over slices) from the
/// opposite wall.
#include <optional>

#include "axis/assess.hpp"

namespace slidemap {

struct WallsAxisConfig {
  AxisAssessConfig assess;
  std::optional<double> slice_spacing_m;    ///< distance between slices (m); unset: radius / 2
  std::optional<double> slice_thickness_m;  ///< slab thickness (m); unset: max(spacing, 4 voxels)
  std::optional<double> sigma_m;            ///< initial residual std of a wall (m); unset: max(1 voxel, radius / 50)
  std::optional<double> smoothing_m;        ///< kernel standard deviation of the centre filter (m); unset: radius
  int em_iterations = 40;                   ///< EM steps per slice and model (stops early on convergence)
  double min_wall_share = 0.04;             ///< mixture weight below which a wall counts as not detected
  double size_tolerance = 0.15;             ///< a wall pair this far (relative) off the typical size has one wrong wall
  int iterations = 4;                       ///< re-slicing passes
};

/// Throws slidemap::Error for non-positive lengths, em_iterations or iterations < 1, or a share or
/// tolerance outside (0, 1).
AxisResult detect_axis_walls(const PointCloud& cloud, const WallsAxisConfig& config = {});

}  // namespace slidemap

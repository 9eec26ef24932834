// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Thesis future work (V.1, "Hough transforms"): the local axis direction from the surface normals on the
/// Gaussian sphere (the normals of a tube lie on the great circle whose pole is the axis), by a Hough
/// vote over directions in a window along the current estimate; then each slice's centre by a Hough
/// vote on the in-plane normals: dominant normal directions (walls, floor, ceiling) give the centre as
/// the midpoint of opposite walls (the median position of the points facing each; a wall that is missing
/// or off the typical spacing is completed from that spacing); a round bore (no dominant direction)
/// gives it where most normal lines meet. Centres off the smoothed curve are dropped.
#include <optional>

#include "axis/assess.hpp"

namespace slidemap {

struct HoughAxisConfig {
  AxisAssessConfig assess;
  std::optional<double> station_spacing_m;  ///< distance between stations (m); unset: radius / 2
  std::optional<double> window_m;           ///< length of the direction vote window (m); unset: 2 x radius
  double sphere_tolerance_deg = 5.0;        ///< a normal votes for directions within this of its normal plane
  int sphere_directions = 3000;             ///< directions on the hemisphere (Fibonacci lattice)
  int normal_neighbours = 16;               ///< k of the PCA normals
  int iterations = 3;                       ///< re-voting passes along the new curve
};

/// Throws slidemap::Error for non-positive lengths, tolerance outside (0, 45) deg, fewer than 100
/// directions, fewer than 3 neighbours or iterations < 1.
AxisResult detect_axis_hough(const PointCloud& cloud, const HoughAxisConfig& config = {});

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Internal to axis/: the re-slicing loop shared by the walls, cylinder and features detectors. Stations
/// every `spacing` along the current curve (plus one past each end, so the curve can grow to the data's
/// ends); a detector-specific fit gives each station a centre and a weight; the centres are smoothed
/// with the local quadratic filter over arc length; repeat along the new curve.
#include <Eigen/Core>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "axis/natural_axis.hpp"

namespace slidemap::detail {

struct StationCentre {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  ///< m, scan frame
  double weight = 0.0;                               ///< 0: no usable fit at this station
};

/// Fits every station of `axis` (one per point of `axis`, at its arc lengths); `pass` counts from 0.
using StationFitter = std::function<std::vector<StationCentre>(const NaturalAxis& axis, int pass)>;

struct StationRefineConfig {
  double spacing_m = 0.5;     ///< station spacing
  double smoothing_m = 1.0;   ///< kernel standard deviation of the local quadratic filter
  int iterations = 3;         ///< passes (stops early when the curve moves less than stop_shift_m)
  double stop_shift_m = 0.0;
  Eigen::Vector3d gravity = -Eigen::Vector3d::UnitZ();
};

/// Runs the loop from `curve`. The output spans the first to the last station with a fit. nullopt (and
/// `msg`) when fewer than 3 stations are fitted.
std::optional<std::vector<Eigen::Vector3d>> refine_by_stations(std::vector<Eigen::Vector3d> curve,
                                                               const StationRefineConfig& cfg,
                                                               const StationFitter& fit, std::string& msg);

}  // namespace slidemap::detail

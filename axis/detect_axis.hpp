// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// One entry point for every axis detector, selected by an enum (the string names live in the command
/// line only).
#include "axis/cylinder_axis.hpp"
#include "axis/features_axis.hpp"
#include "axis/hough_axis.hpp"
#include "axis/pca_axis.hpp"
#include "axis/projection_axis.hpp"
#include "axis/slices_axis.hpp"
#include "axis/spline_axis.hpp"
#include "axis/walls_axis.hpp"

#include <optional>
#include <string_view>

namespace slidemap {

enum class AxisMethod { projection, pca, spline, slices, hough, walls, cylinder, features };
/// Every detector, in enum order (experiment drivers and the command line iterate over this).
inline constexpr AxisMethod kAxisMethods[] = {AxisMethod::projection, AxisMethod::pca, AxisMethod::spline,
                                              AxisMethod::slices, AxisMethod::hough, AxisMethod::walls,
                                              AxisMethod::cylinder, AxisMethod::features};
const char* method_name(AxisMethod m);
/// The inverse of method_name; nullopt for an unknown name.
std::optional<AxisMethod> axis_method_from_name(std::string_view name);

struct AxisConfig {
  ProjectionAxisConfig projection;
  PcaAxisConfig pca;
  SplineAxisConfig spline;
  SlicesAxisConfig slices;
  HoughAxisConfig hough;
  WallsAxisConfig walls;
  CylinderAxisConfig cylinder;
  FeaturesAxisConfig features;
  /// Sets the shared assessment settings (gravity, voxel, branches) of every detector at once.
  void set_assess(const AxisAssessConfig& a);
};

/// Runs the detector `method` with its part of `config`.
AxisResult detect_axis(const PointCloud& cloud, AxisMethod method, const AxisConfig& config = {});

}  // namespace slidemap

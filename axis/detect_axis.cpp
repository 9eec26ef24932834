// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/detect_axis.hpp"

#include "axis/axis_result.hpp"
#include "geometry/error.hpp"

namespace slidemap {

const char* status_name(AxisStatus s) {
  switch (s) {
    case AxisStatus::ok: return "ok";
    case AxisStatus::no_axis_found: return "no_axis_found";
    case AxisStatus::too_few_points: return "too_few_points";
    case AxisStatus::failed: return "failed";
  }
  return "unknown";
}

const char* method_name(AxisMethod m) {
  switch (m) {
    case AxisMethod::projection: return "projection";
    case AxisMethod::pca: return "pca";
    case AxisMethod::spline: return "spline";
    case AxisMethod::slices: return "slices";
    case AxisMethod::hough: return "hough";
    case AxisMethod::walls: return "walls";
    case AxisMethod::cylinder: return "cylinder";
    case AxisMethod::features: return "features";
  }
  return "unknown";
}

std::optional<AxisMethod> axis_method_from_name(std::string_view name) {
  for (AxisMethod m : kAxisMethods)
    if (name == method_name(m)) return m;
  return std::nullopt;
}

void AxisConfig::set_assess(const AxisAssessConfig& a) {
  projection.assess = a;
  pca.assess = a;
  spline.assess = a;
  slices.assess = a;
  hough.assess = a;
  walls.assess = a;
  cylinder.assess = a;
  features.assess = a;
}

AxisResult detect_axis(const PointCloud& cloud, AxisMethod method, const AxisConfig& config) {
  switch (method) {
    case AxisMethod::projection: return detect_axis_projection(cloud, config.projection);
    case AxisMethod::pca: return detect_axis_pca(cloud, config.pca);
    case AxisMethod::spline: return detect_axis_spline(cloud, config.spline);
    case AxisMethod::slices: return detect_axis_slices(cloud, config.slices);
    case AxisMethod::hough: return detect_axis_hough(cloud, config.hough);
    case AxisMethod::walls: return detect_axis_walls(cloud, config.walls);
    case AxisMethod::cylinder: return detect_axis_cylinder(cloud, config.cylinder);
    case AxisMethod::features: return detect_axis_features(cloud, config.features);
  }
  throw Error("method", "unknown axis method");
}

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// What every detector shares after it has a candidate curve: the tunnel check ("no axis found"),
/// per-point confidence, and intersections (thesis IV.1.2: the slide image failed at intersections
/// because the side branches' points pulled the axis; here they are found, marked and excluded).
///
/// Cross-sections are cut normal to the axis at stations; each is summarised by a polar profile about
/// the axis point (sectors of angle measured from the gravity reference). The typical hull profile is
/// the median over stations. A station is *open* when a share of its points lies well beyond the
/// typical hull (a side branch, a door): consecutive open stations make one branch point.
#include <Eigen/Core>
#include <functional>
#include <optional>

#include "axis/axis_result.hpp"
#include "axis/scene_scale.hpp"
#include "geometry/point_cloud.hpp"

namespace slidemap {

struct AxisAssessConfig {
  Eigen::Vector3d gravity = -Eigen::Vector3d::UnitZ();  ///< gravity in the scan frame (any length)
  std::optional<double> voxel_m;        ///< working voxel size (m); unset: max(1.5 spacing, radius / 30)
  std::optional<double> output_spacing_m;  ///< spacing of the returned axis points (m); unset: radius / 4
  int sectors = 36;                     ///< angular sectors of a cross-section profile
  double min_coverage = 0.5;            ///< fraction of sectors a tunnel cross-section must occupy
  double max_inner_fraction = 0.1;      ///< share of slice points allowed closer than 0.5 x median radius
  double min_valid_stations = 0.5;      ///< share of stations that must look like a closed hull
  double min_length_diameters = 1.5;    ///< the axis must be at least this many tunnel diameters long
  double branch_margin = 0.3;           ///< a point is beyond the hull past (1 + margin) x typical radius
  double open_fraction = 0.05;          ///< share of a station's points beyond the hull that makes it open
  bool detect_branches = true;
  bool exclude_side_branches = true;    ///< re-run the detector once without the side-branch points
  /// Where the axis arms on the two sides of an intersection meet at more than this angle (deg), the
  /// axis has turned from one passage into another: only the through arm is kept (see `sensor_origin`).
  double max_through_turn_deg = 45.0;
  /// The sensor's position in the scan frame (m). The scanner stands in the through tunnel: of two
  /// arms that turn into each other, the one it stands in (or, at the junction, the one whose
  /// collinear continuation is observed) is the through path.
  Eigen::Vector3d sensor_origin = Eigen::Vector3d::Zero();
};

/// Assesses `axis` against `cloud`: sets status (ok / no_axis_found), message, confidence of each axis
/// point, branches and the side-branch mask (one entry per point of `cloud`). `radius_m` is the scale's
/// tunnel radius, used for station spacing; the typical hull is measured from the data.
void assess_axis(const PointCloud& cloud, const AxisAssessConfig& config, double radius_m, AxisResult& result);

namespace detail {
/// The skeleton shared by every detector: validate, measure scale, downsample, run `core` on the
/// working cloud, assess, and (if branches were found) re-run `core` without the side-branch points.
/// `core` returns the raw curve (ordered points) or std::nullopt with a message on failure.
using AxisCore = std::function<std::optional<std::vector<Eigen::Vector3d>>(
    const PointCloud& working, const SceneScale& scale, double voxel_m, std::string& message)>;
AxisResult run_detector(const PointCloud& cloud, const AxisAssessConfig& config, const AxisCore& core);
}  // namespace detail

}  // namespace slidemap

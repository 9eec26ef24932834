// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The natural axis of a tunnel (thesis III.2.3): a smooth curve down the centre of the tunnel, stored
/// as an ordered polyline with an arc-length parameter s (metres, 0 at the first point).
///
/// Conventions, said once here: the tangent t points from the first point to the last; the gravity
/// reference g is the gravity vector (default -z) projected onto the plane normal to t and normalised
/// (Algorithm 3, line 7: v_gravity = t x [0,0,-1] x t); the lateral axis is l = g x t (to the right when
/// looking along +t with gravity down). The frame (l, g, t) is right-handed. Angles about the axis are measured from g, counter-clockwise looking along +t.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <vector>

namespace slidemap {

/// The local frame of the axis at one arc length.
struct AxisFrame {
  double s_m = 0.0;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();     ///< point on the axis (m)
  Eigen::Vector3d tangent = Eigen::Vector3d::UnitX();   ///< unit, along increasing s
  Eigen::Vector3d gravity_ref = -Eigen::Vector3d::UnitZ();  ///< unit, normal to the tangent
  Eigen::Vector3d lateral = Eigen::Vector3d::UnitY();   ///< gravity_ref x tangent
  /// Columns (lateral, gravity_ref, tangent): maps frame coordinates to the cloud frame's directions.
  Eigen::Matrix3d rotation() const;
};

/// Where a 3D point projects onto the axis.
struct AxisProjection {
  double s_m = 0.0;          ///< arc length of the closest axis point (m)
  double distance_m = 0.0;   ///< distance from the point to the axis (m)
  std::size_t segment = 0;   ///< index i of the segment [i, i+1] holding the closest point
  Eigen::Vector3d closest = Eigen::Vector3d::Zero();
  bool beyond_ends = false;  ///< the closest point is an end point and the point lies past it
};

class NaturalAxis {
 public:
  NaturalAxis() = default;
  /// Builds the axis from points ordered along it. Consecutive duplicates are dropped; tangents come
  /// from central differences. `confidence` is empty (all 1) or one value in [0, 1] per point.
  /// Throws slidemap::Error if fewer than 2 distinct points remain, a value is not finite, the
  /// confidence size differs, or gravity is zero.
  NaturalAxis(std::vector<Eigen::Vector3d> points, std::vector<double> confidence = {},
              const Eigen::Vector3d& gravity = -Eigen::Vector3d::UnitZ());

  std::size_t size() const { return points_.size(); }
  bool empty() const { return points_.empty(); }
  const std::vector<Eigen::Vector3d>& points() const { return points_; }
  const std::vector<Eigen::Vector3d>& tangents() const { return tangents_; }
  const std::vector<Eigen::Vector3d>& gravity_refs() const { return gravity_refs_; }
  const std::vector<double>& confidence() const { return confidence_; }
  std::vector<double>& confidence() { return confidence_; }
  const std::vector<double>& arc_length() const { return arc_length_; }  ///< cumulative s per point (m)
  double length() const { return arc_length_.empty() ? 0.0 : arc_length_.back(); }
  const Eigen::Vector3d& gravity() const { return gravity_; }

  /// Closest point on the polyline: the first segment (lowest index) at the least distance. Segments
  /// whose bounding sphere lies farther than the best so far are skipped; `hint` (a segment index,
  /// e.g. the previous point's when points come in spatial order) is measured first, so most are. The
  /// answer is the same for any hint.
  AxisProjection project(const Eigen::Vector3d& p, std::size_t hint = 0) const;
  /// Point on the axis at arc length s (clamped to [0, length]), linearly interpolated.
  Eigen::Vector3d point_at(double s_m) const;
  /// Frame at arc length s (clamped): tangent interpolated between the neighbouring points' tangents.
  AxisFrame frame_at(double s_m) const;
  /// Confidence at s, linearly interpolated.
  double confidence_at(double s_m) const;
  /// The axis resampled at (about) equal arc-length spacing, keeping both end points.
  /// Throws slidemap::Error if spacing is not > 0.
  NaturalAxis resampled(double spacing_m) const;
  /// The same curve with the opposite direction.
  NaturalAxis reversed() const;

 private:
  std::size_t segment_at(double s_m) const;
  std::vector<Eigen::Vector3d> points_, tangents_, gravity_refs_;
  std::vector<double> confidence_, arc_length_;
  /// Per segment [i, i+1]: its midpoint and half length (project's bounding spheres).
  std::vector<Eigen::Vector3d> segment_mid_;
  std::vector<double> segment_half_;
  Eigen::Vector3d gravity_ = -Eigen::Vector3d::UnitZ();
};

/// The gravity reference for a tangent: gravity projected onto the plane normal to `tangent`,
/// normalised. For a tangent (nearly) parallel to gravity, the projection of +x (then +y) is used.
Eigen::Vector3d gravity_reference(const Eigen::Vector3d& tangent, const Eigen::Vector3d& gravity);

/// Distance statistics between an estimated axis and a reference curve (both polylines): for each point
/// of `estimate` whose projection falls inside `truth` (not past its ends), the distance to `truth`.
struct AxisDistance {
  double mean_m = 0.0;
  double max_m = 0.0;
  std::size_t compared = 0;
};
AxisDistance axis_distance(const NaturalAxis& estimate, const NaturalAxis& truth);

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Primitive shapes chained along the scan: in short segments along the current axis estimate, CGAL's
/// Shape_detection Efficient_RANSAC (Schnabel et al. 2007) finds cylinders and planes on jet-estimated
/// normals. A round bore's segment is explained by one cylinder whose axis is near the tangent: the
/// station's centre is where that axis crosses the station's normal plane. A walled segment is explained
/// by planes parallel to the tangent: the centre lies midway between opposite planes (two pairs fix it;
/// one pair moves it along that pair's normal only). The centres are chained by the local quadratic
/// filter, and the segments re-cut along the new curve.
#include <cstdint>
#include <optional>

#include "axis/assess.hpp"

namespace slidemap {

struct CylinderAxisConfig {
  AxisAssessConfig assess;
  std::optional<double> station_spacing_m;  ///< distance between segment centres (m); unset: radius / 2
  std::optional<double> segment_length_m;   ///< length of each RANSAC segment along the axis (m); unset: radius
  std::optional<double> voxel_m;            ///< voxel of the cloud the shapes are fitted on (m); unset: 2 working voxels
  std::optional<double> epsilon_m;          ///< max point-to-shape distance (m); unset: max(1 voxel, radius / 50)
  std::optional<double> smoothing_m;        ///< kernel standard deviation of the centre filter (m); unset: radius
  int jet_neighbours = 12;                  ///< k of CGAL::jet_estimate_normals (degree-2 jets)
  double normal_threshold = 0.9;            ///< min |cos| between a point's normal and its shape's
  double probability = 0.05;                ///< Efficient_RANSAC's chance of missing the largest shape
  double min_shape_share = 0.05;            ///< a shape must hold this share of its segment's points
  double max_tilt_deg = 20.0;               ///< a cylinder axis (a plane) must be within this of (parallel to) the tangent
  bool planes = true;                       ///< also detect planes (walled sections); false: cylinders only
  int iterations = 1;                       ///< re-cutting passes along the new curve (a primitive's centre does not
                                            ///< depend on where the segment was cut, so one usually suffices)
  std::uint32_t seed = 1;                   ///< RANSAC seed (each segment uses seed + its index)
};

/// Throws slidemap::Error for non-positive lengths, k < 6, a threshold, probability or share outside
/// (0, 1), a tilt outside (0, 60) deg, or iterations < 1.
AxisResult detect_axis_cylinder(const PointCloud& cloud, const CylinderAxisConfig& config = {});

}  // namespace slidemap

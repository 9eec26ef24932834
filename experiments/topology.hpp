// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Which scan pairs of a sequence span an intersection, from the ground-truth centerline topology
/// (thesis Table IV.3 drops the hall's intersection pairs; here they are chosen by where the side
/// passages leave the main one, not by hand). Pure.
#include <Eigen/Geometry>
#include <utility>
#include <vector>

#include "simulation/world.hpp"

namespace slidemap::experiments {

/// Arc lengths (m) along the main centerline (branch_id 0) where each side passage (branch_id > 0)
/// meets it: the main-line projection of the side line's point nearest to the main line.
std::vector<double> junction_arc_lengths(const std::vector<sim::Centerline>& centerlines);

/// For each pair (a, b) of scan indices: true when the stretch of main centerline between the two
/// sensors' projections, widened by `margin_m` at both ends, contains a junction. Without a main
/// centerline or side passages every pair is false.
std::vector<bool> intersection_pairs(const std::vector<sim::Centerline>& centerlines,
                                     const std::vector<Eigen::Isometry3d>& T_world_scan,
                                     const std::vector<std::pair<std::size_t, std::size_t>>& pairs, double margin_m);

/// Arc length of the projection of p onto a polyline (closest point, brute force over segments).
double project_arc_length(const std::vector<Eigen::Vector3d>& line, const Eigen::Vector3d& p);

}  // namespace slidemap::experiments

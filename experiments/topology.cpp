// SPDX-License-Identifier: GPL-3.0-or-later
#include "experiments/topology.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace slidemap::experiments {
namespace {

const sim::Centerline* main_line(const std::vector<sim::Centerline>& lines) {
  for (const auto& l : lines)
    if (l.branch_id == 0 && l.points.size() >= 2) return &l;
  return nullptr;
}

/// Distance from p to the polyline and the arc length of the closest point.
std::pair<double, double> closest(const std::vector<Eigen::Vector3d>& line, const Eigen::Vector3d& p) {
  double best = std::numeric_limits<double>::infinity(), best_s = 0, s = 0;
  for (std::size_t i = 0; i + 1 < line.size(); ++i) {
    const Eigen::Vector3d a = line[i], ab = line[i + 1] - line[i];
    const double len2 = ab.squaredNorm(), len = std::sqrt(len2);
    const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
    const double d = (a + t * ab - p).norm();
    if (d < best) best = d, best_s = s + t * len;
    s += len;
  }
  return {best, best_s};
}

}  // namespace

double project_arc_length(const std::vector<Eigen::Vector3d>& line, const Eigen::Vector3d& p) { return closest(line, p).second; }

std::vector<double> junction_arc_lengths(const std::vector<sim::Centerline>& centerlines) {
  std::vector<double> out;
  const sim::Centerline* main = main_line(centerlines);
  if (!main) return out;
  for (const auto& l : centerlines) {
    if (l.branch_id == 0 || l.points.empty()) continue;
    double best = std::numeric_limits<double>::infinity(), s = 0;
    for (const auto& p : l.points) {
      const auto [d, sp] = closest(main->points, p);
      if (d < best) best = d, s = sp;
    }
    out.push_back(s);
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::vector<bool> intersection_pairs(const std::vector<sim::Centerline>& centerlines,
                                     const std::vector<Eigen::Isometry3d>& T_world_scan,
                                     const std::vector<std::pair<std::size_t, std::size_t>>& pairs, double margin_m) {
  std::vector<bool> out(pairs.size(), false);
  const sim::Centerline* main = main_line(centerlines);
  if (!main) return out;
  const std::vector<double> junctions = junction_arc_lengths(centerlines);
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const auto [a, b] = pairs[k];
    if (a >= T_world_scan.size() || b >= T_world_scan.size()) continue;
    const double sa = project_arc_length(main->points, T_world_scan[a].translation());
    const double sb = project_arc_length(main->points, T_world_scan[b].translation());
    const double lo = std::min(sa, sb) - margin_m, hi = std::max(sa, sb) + margin_m;
    for (double j : junctions) out[k] = out[k] || (j >= lo && j <= hi);
  }
  return out;
}

}  // namespace slidemap::experiments

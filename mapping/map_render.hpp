// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The map products: all scans merged in the map frame on a voxel grid (keeping which scan each point
/// came from), a colour per scan, and raster views (top-down density with the robot path and a scale
/// bar; a side view along the path's main direction). Pure: images are pixel buffers, written by
/// geometry/io/png.hpp.
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <functional>
#include <utility>
#include <vector>

#include "geometry/io/map_writer.hpp"
#include "geometry/io/png.hpp"
#include "geometry/point_cloud.hpp"

namespace slidemap {

/// A distinct colour for scan i of n (hue around the wheel).
std::array<std::uint8_t, 3> scan_colour(std::size_t i, std::size_t n);

/// Merges the scans (loaded one at a time) moved by T_world_scan into one cloud on a voxel grid of
/// `voxel_m`: the first point to reach a voxel keeps it, with its scan index and colour.
io::MapCloud merge_scans(std::size_t n, const std::function<PointCloud(std::size_t)>& load,
                         const std::vector<Eigen::Isometry3d>& T_world_scan, double voxel_m);

struct MapImageConfig {
  int max_pixels = 1400;         ///< longest image side (px), margins included
  double min_pixel_m = 0.02;     ///< never finer than this (m per pixel)
  int margin_px = 40;
};

enum class MapView { Top, Side };

/// What the mapper decided, drawn over the map: pairs it did not use (orange lines between the two
/// scans' positions) and scans it could not place or use (blue rings).
struct MapMarks {
  std::vector<std::pair<std::size_t, std::size_t>> rejected_pairs;
  std::vector<std::size_t> gap_scans;
};

/// Top: x-y density (darker = more points) with the path in red (start green) and a scale bar.
/// Side: the path's main horizontal direction against z.
io::RgbImage render_map(const PointCloud& map, const std::vector<Eigen::Isometry3d>& T_world_scan, MapView view,
                        const MapImageConfig& config = {}, const MapMarks& marks = {});

}  // namespace slidemap

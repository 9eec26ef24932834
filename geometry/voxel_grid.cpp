// SPDX-License-Identifier: GPL-3.0-or-later
#include "geometry/voxel_grid.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "geometry/error.hpp"

namespace slidemap {

namespace {
/// The grid for the cloud's keys in `Key` (32 bits when the span's cells fit: half the memory to sort).
template <typename Key>
PointCloud downsample_keyed(const PointCloud& cloud, const VoxelGridConfig& config, double size,
                            const Eigen::Vector3d& lo, const Eigen::Vector3d& span) {
  PointCloud out;
  out.sensor_origin = cloud.sensor_origin;
  const Key ny = static_cast<Key>(span.y()) + 1, nz = static_cast<Key>(span.z()) + 1;
  // Keys in mixed radix (lexicographic in x, y, z like the 21-bit packing), sorted by a stable LSD radix
  // sort on the bits the span needs: the same order as sorting (key, index) pairs, 3-5x faster.
  // Plain storage, not value-initialised: every entry is written before it is read (zeroing the two
  // buffers first, and growing the output, took a 150k-point scan 22.7 instead of 17 ms).
  struct Keyed {
    Key first;
    std::uint32_t second;
  };
  const std::size_t n_points = cloud.size();
  const auto keyed_buf = std::make_unique_for_overwrite<Keyed[]>(n_points);
  const auto tmp_buf = std::make_unique_for_overwrite<Keyed[]>(n_points);
  Keyed* keyed = keyed_buf.get();
  Key max_key = 0;
  for (std::size_t i = 0; i < n_points; ++i) {
    const Eigen::Vector3d v = (cloud.points[i].cast<double>() / size).array().floor() - lo.array();
    const auto ix = static_cast<Key>(std::clamp(v.x(), 0.0, span.x()));
    const auto iy = static_cast<Key>(std::clamp(v.y(), 0.0, span.y()));
    const auto iz = static_cast<Key>(std::clamp(v.z(), 0.0, span.z()));
    keyed[i] = {static_cast<Key>((ix * ny + iy) * nz + iz), static_cast<std::uint32_t>(i)};
    max_key = std::max(max_key, keyed[i].first);
  }
  {
    constexpr int kBits = 11;
    constexpr std::size_t kBuckets = std::size_t(1) << kBits;
    Keyed* tmp = tmp_buf.get();
    std::vector<std::size_t> count(kBuckets);
    for (int shift = 0; shift < int(8 * sizeof(Key)) && (max_key >> shift) != 0; shift += kBits) {
      std::fill(count.begin(), count.end(), 0);
      for (std::size_t i = 0; i < n_points; ++i) ++count[(keyed[i].first >> shift) & (kBuckets - 1)];
      std::size_t sum = 0;
      for (auto& c : count) sum += std::exchange(c, sum);
      for (std::size_t i = 0; i < n_points; ++i) tmp[count[(keyed[i].first >> shift) & (kBuckets - 1)]++] = keyed[i];
      std::swap(keyed, tmp);
    }
  }
  std::size_t voxels = 0;
  for (std::size_t i = 0; i < n_points; ++i) voxels += i == 0 || keyed[i].first != keyed[i - 1].first;
  out.points.reserve(voxels);

  const bool with_intensity = cloud.has_intensity();
  if (with_intensity) out.intensity.reserve(voxels);
  for (std::size_t a = 0; a < n_points;) {
    std::size_t b = a;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double isum = 0.0;
    while (b < n_points && keyed[b].first == keyed[a].first) {
      sum += cloud.points[std::size_t{keyed[b].second}].cast<double>();
      if (with_intensity) isum += cloud.intensity[keyed[b].second];
      ++b;
    }
    const double n = static_cast<double>(b - a);
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    switch (config.mode) {
      case VoxelMode::Center: {
        const std::uint64_t k = keyed[a].first;  // widened: ny * nz may not fit in Key
        const Eigen::Vector3d idx(double(k / (ny * nz)), double((k / nz) % ny), double(k % nz));
        p = (idx + lo + Eigen::Vector3d::Constant(0.5)) * size;
        break;
      }
      case VoxelMode::Centroid:
        p = sum / n;
        break;
      case VoxelMode::First:
        p = cloud.points[std::size_t{keyed[a].second}].cast<double>();  // sort is stable on (key, index)
        break;
    }
    out.points.push_back(p.cast<float>());
    if (with_intensity) out.intensity.push_back(static_cast<float>(isum / n));
    a = b;
  }
  return out;
}
}  // namespace

PointCloud voxel_downsample(const PointCloud& cloud, const VoxelGridConfig& config) {
  const double size = config.voxel_size_m;
  if (!(size > 0.0) || !std::isfinite(size))
    throw Error("voxel grid", "voxel size must be a positive number of metres, got " + std::to_string(size));
  cloud.check_consistent();
  PointCloud out;
  out.sensor_origin = cloud.sensor_origin;
  if (cloud.empty()) return out;

  // Integer voxel coordinates relative to the smallest one, packed 21 bits per axis into one key.
  const BoundingBox box = bounding_box(cloud);
  const Eigen::Vector3d lo = (box.min / size).array().floor();
  const Eigen::Vector3d span = (box.max / size).array().floor() - lo.array();
  constexpr double kMaxCells = double((1u << 21) - 1);
  if (span.maxCoeff() > kMaxCells)
    throw Error("voxel grid", "voxel size " + std::to_string(size) + " m is too fine for a cloud " +
                                  std::to_string(box.extent().maxCoeff()) + " m across (over 2^21 voxels per axis)");

  // Keys in mixed radix (lexicographic in x, y, z like the 21-bit packing), 32-bit when every cell of
  // the span fits (a 20 m scan at 1 cm: 2000 x 400 x 200 cells), else 64-bit.
  const double cells = (span.x() + 1) * (span.y() + 1) * (span.z() + 1);
  if (cells <= double(std::numeric_limits<std::uint32_t>::max()))
    return downsample_keyed<std::uint32_t>(cloud, config, size, lo, span);
  return downsample_keyed<std::uint64_t>(cloud, config, size, lo, span);
}

}  // namespace slidemap

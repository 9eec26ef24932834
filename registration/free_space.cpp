// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/free_space.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <tbb/parallel_invoke.h>

#include "geometry/error.hpp"

namespace slidemap {
namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr float kInf = std::numeric_limits<float>::infinity();

struct Grid {
  double res;
  int width, height;
  explicit Grid(double r)
      : res(r), width(std::max(1, int(std::ceil(2 * kPi / r)))), height(std::max(1, int(std::ceil(kPi / r)))) {}
  Grid(double r, int w, int h) : res(r), width(w), height(h) {}  ///< a grid whose size is known
  /// The pixel of direction d (any length > 0), or -1.
  long pixel(const Eigen::Vector3d& d, double* range = nullptr) const {
    const double h = std::hypot(d.x(), d.y());
    const double r = std::hypot(h, d.z());
    if (range) *range = r;
    if (!(r > 0) || !std::isfinite(r)) return -1;
    int u = int(std::floor((std::atan2(d.y(), d.x()) + kPi) / res));
    int v = int(std::floor((std::atan2(d.z(), h) + 0.5 * kPi) / res));
    u = ((u % width) + width) % width;
    v = std::clamp(v, 0, height - 1);
    return long(v) * width + u;
  }
};

/// The pixel size that gives about `ppp` points per pixel over the part of the sphere the scan covers.
double derived_resolution(const PointCloud& cloud, const Eigen::Vector3d& origin, const RangeImageConfig& c) {
  const double coarse = c.max_resolution_rad;
  const Grid g(coarse);
  std::vector<unsigned char> seen(std::size_t(g.width) * std::size_t(g.height), 0);
  for (const auto& p : cloud.points) {
    const long k = g.pixel(p.cast<double>() - origin);
    if (k >= 0) seen[std::size_t(k)] = 1;
  }
  double solid = 0.0;  // steradians covered
  for (int v = 0; v < g.height; ++v) {
    const double el = (v + 0.5) * coarse - 0.5 * kPi;
    for (int u = 0; u < g.width; ++u)
      if (seen[std::size_t(v) * std::size_t(g.width) + std::size_t(u)]) solid += coarse * coarse * std::cos(el);
  }
  const double res = std::sqrt(solid * c.points_per_pixel / double(std::max<std::size_t>(1, cloud.size())));
  return std::clamp(res, c.min_resolution_rad, c.max_resolution_rad);
}
}  // namespace

RangeImage::RangeImage(const PointCloud& cloud, const RangeImageConfig& config) {
  if (config.resolution_rad < 0 || config.points_per_pixel <= 0 || !(config.min_resolution_rad > 0) ||
      config.max_resolution_rad < config.min_resolution_rad)
    throw Error("range image config", "resolution bounds must be positive and ordered, points_per_pixel > 0");
  origin_ = cloud.sensor_origin.cast<double>();
  resolution_ = config.resolution_rad > 0 ? std::clamp(config.resolution_rad, config.min_resolution_rad, 2 * kPi)
                                          : derived_resolution(cloud, origin_, config);
  const Grid g(resolution_);
  width_ = g.width;
  height_ = g.height;
  std::vector<float> raw(std::size_t(width_) * std::size_t(height_), kInf);
  for (const auto& p : cloud.points) {
    double r = 0;
    const long k = g.pixel(p.cast<double>() - origin_, &r);
    if (k >= 0) raw[std::size_t(k)] = std::min(raw[std::size_t(k)], float(r));
  }
  // 3x3 minimum: first along azimuth (wrapping), then along elevation (clamped).
  std::vector<float> row(raw.size(), kInf);
  for (int v = 0; v < height_; ++v) {
    const float* in = raw.data() + std::size_t(v) * std::size_t(width_);
    float* out = row.data() + std::size_t(v) * std::size_t(width_);
    for (int u = 0; u < width_; ++u) {
      const int l = u == 0 ? width_ - 1 : u - 1, rr = u + 1 == width_ ? 0 : u + 1;
      out[u] = std::min({in[l], in[u], in[rr]});
    }
  }
  nearest_.assign(raw.size(), kInf);
  for (int v = 0; v < height_; ++v) {
    const int lo = std::max(0, v - 1), hi = std::min(height_ - 1, v + 1);
    float* out = nearest_.data() + std::size_t(v) * std::size_t(width_);
    for (int w = lo; w <= hi; ++w) {
      const float* in = row.data() + std::size_t(w) * std::size_t(width_);
      for (int u = 0; u < width_; ++u) out[u] = std::min(out[u], in[u]);
    }
  }
  for (float r : raw) occupied_ += r < kInf;
}

float RangeImage::nearest_range(const Eigen::Vector3d& p) const {
  if (nearest_.empty()) return kInf;
  const long k = Grid(resolution_, width_, height_).pixel(p - origin_);
  return k < 0 ? kInf : nearest_[std::size_t(k)];
}

FreeSpaceCount free_space_violations(const RangeImage& image, const std::vector<Eigen::Vector3f>& points,
                                     const Eigen::Isometry3d& T_image_points, double margin_m) {
  FreeSpaceCount count;
  if (image.empty()) return count;
  for (const auto& pf : points) {
    const Eigen::Vector3d p = T_image_points * pf.cast<double>();
    const float seen = image.nearest_range(p);
    if (!(seen < kInf)) continue;
    ++count.tested;
    const double r = (p - image.origin()).norm();
    if (r < double(seen) - margin_m) ++count.violations;
  }
  return count;
}

FreeSpaceScore free_space_score(const RangeImage& base_image, const std::vector<Eigen::Vector3f>& base_sample,
                                const RangeImage& new_image, const std::vector<Eigen::Vector3f>& new_sample,
                                const Eigen::Isometry3d& T_base_new, double margin_m) {
  FreeSpaceScore s;
  tbb::parallel_invoke([&] { s.new_in_base = free_space_violations(base_image, new_sample, T_base_new, margin_m); },
                       [&] { s.base_in_new = free_space_violations(new_image, base_sample, T_base_new.inverse(), margin_m); });
  s.violation = 0.5 * (s.new_in_base.fraction() + s.base_in_new.fraction());
  return s;
}

}  // namespace slidemap

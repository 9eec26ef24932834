// SPDX-License-Identifier: GPL-3.0-or-later
#include "mapping/map_render.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <string>
#include <unordered_map>

#include "geometry/error.hpp"

namespace slidemap {
namespace {

// 3x5 digits and 'm' for the scale bar label.
const char* glyph(char c) {
  switch (c) {
    case '0': return "111101101101111";
    case '1': return "010110010010111";
    case '2': return "111001111100111";
    case '3': return "111001111001111";
    case '4': return "101101111001001";
    case '5': return "111100111001111";
    case '6': return "111100111101111";
    case '7': return "111001001001001";
    case '8': return "111101111101111";
    case '9': return "111101111001111";
    case '.': return "000000000000010";
    case 'm': return "000000111111101";
    default: return "000000000000000";
  }
}

void draw_text(io::RgbImage& img, int x, int y, const std::string& s, int scale) {
  for (char c : s) {
    const char* g = glyph(c);
    for (int r = 0; r < 5; ++r)
      for (int q = 0; q < 3; ++q)
        if (g[r * 3 + q] == '1')
          for (int a = 0; a < scale; ++a)
            for (int b = 0; b < scale; ++b) img.set(x + q * scale + a, y + r * scale + b, 0, 0, 0);
    x += 4 * scale;
  }
}

void draw_line(io::RgbImage& img, double x0, double y0, double x1, double y1, std::array<std::uint8_t, 3> c, int thick) {
  const int steps = std::max(1, static_cast<int>(std::ceil(std::max(std::abs(x1 - x0), std::abs(y1 - y0)))));
  for (int s = 0; s <= steps; ++s) {
    const double t = double(s) / steps;
    const int x = int(std::lround(x0 + t * (x1 - x0))), y = int(std::lround(y0 + t * (y1 - y0)));
    for (int a = -thick / 2; a <= thick / 2; ++a)
      for (int b = -thick / 2; b <= thick / 2; ++b) img.set(x + a, y + b, c[0], c[1], c[2]);
  }
}

void draw_dot(io::RgbImage& img, double x, double y, int r, std::array<std::uint8_t, 3> c) {
  for (int a = -r; a <= r; ++a)
    for (int b = -r; b <= r; ++b)
      if (a * a + b * b <= r * r) img.set(int(std::lround(x)) + a, int(std::lround(y)) + b, c[0], c[1], c[2]);
}

// A voxel's integer coordinates, whole: a packed key of fewer bits would wrap and merge voxels far
// apart (21 bits a coordinate merged every voxel of a fine grid into a handful).
struct VoxelKey {
  std::int64_t x, y, z;
  bool operator==(const VoxelKey&) const = default;
};
std::string shortest(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

struct VoxelKeyHash {
  std::size_t operator()(const VoxelKey& k) const {
    std::uint64_t h = static_cast<std::uint64_t>(k.x) * 0x9E3779B97F4A7C15ull;
    h ^= static_cast<std::uint64_t>(k.y) * 0xC2B2AE3D27D4EB4Full + (h << 6) + (h >> 2);
    h ^= static_cast<std::uint64_t>(k.z) * 0x165667B19E3779F9ull + (h << 6) + (h >> 2);
    return static_cast<std::size_t>(h ^ (h >> 29));
  }
};

}  // namespace

std::array<std::uint8_t, 3> scan_colour(std::size_t i, std::size_t n) {
  // HSV with full saturation/value; golden-ratio hue steps keep neighbours distinct.
  const double h = std::fmod(double(i) * 0.618033988749895, 1.0) * 6.0;
  (void)n;
  const double f = h - std::floor(h);
  const auto v = std::uint8_t(230), p = std::uint8_t(40);
  const auto q = std::uint8_t(40 + (1 - f) * 190), t = std::uint8_t(40 + f * 190);
  switch (int(h) % 6) {
    case 0: return {v, t, p};
    case 1: return {q, v, p};
    case 2: return {p, v, t};
    case 3: return {p, q, v};
    case 4: return {t, p, v};
    default: return {v, p, q};
  }
}

io::MapCloud merge_scans(std::size_t n, const std::function<PointCloud(std::size_t)>& load,
                         const std::vector<Eigen::Isometry3d>& T_world_scan, double voxel_m) {
  if (!(voxel_m > 0.0) || !std::isfinite(voxel_m)) throw Error("map voxel", "must be a positive number of metres");
  if (T_world_scan.size() != n) throw Error("map", "pose count differs from the scan count");
  io::MapCloud out;
  std::unordered_map<VoxelKey, std::size_t, VoxelKeyHash> seen;
  // Voxel coordinates stay exact integers in double and in int64 up to 2^52 (no cast overflow).
  constexpr double kMaxCoordinate = 4503599627370496.0;
  for (std::size_t i = 0; i < n; ++i) {
    const PointCloud scan = load(i);
    const auto colour = scan_colour(i, n);
    for (const auto& p : scan.points) {
      const Eigen::Vector3d w = T_world_scan[i] * p.cast<double>();
      const Eigen::Vector3d v = (w / voxel_m).array().floor();
      if (!(v.cwiseAbs().maxCoeff() <= kMaxCoordinate))  // also refuses NaN and inf
        throw Error("map voxel", "a voxel of " + shortest(voxel_m) + " m is too fine for scan " + std::to_string(i) +
                                     "'s points " + shortest(w.cwiseAbs().maxCoeff()) + " m from the map origin");
      const VoxelKey key{static_cast<std::int64_t>(v.x()), static_cast<std::int64_t>(v.y()), static_cast<std::int64_t>(v.z())};
      if (seen.emplace(key, out.cloud.points.size()).second) {
        out.cloud.points.push_back(w.cast<float>());
        out.scan.push_back(static_cast<std::uint32_t>(i));
        out.colour.push_back(colour);
      }
    }
  }
  return out;
}

io::RgbImage render_map(const PointCloud& map, const std::vector<Eigen::Isometry3d>& T_world_scan, MapView view,
                        const MapImageConfig& config, const MapMarks& marks) {
  // Projection axes: top = (x, y); side = (main horizontal direction of the path, z).
  Eigen::Vector3d u = Eigen::Vector3d::UnitX(), w = Eigen::Vector3d::UnitY();
  if (view == MapView::Side) {
    Eigen::Matrix2d C = Eigen::Matrix2d::Zero();
    Eigen::Vector2d m = Eigen::Vector2d::Zero();
    for (const auto& T : T_world_scan) m += T.translation().head<2>();
    if (!T_world_scan.empty()) m /= double(T_world_scan.size());
    for (const auto& T : T_world_scan) {
      const Eigen::Vector2d d = T.translation().head<2>() - m;
      C += d * d.transpose();
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(C);
    Eigen::Vector2d dir = es.eigenvectors().col(1);
    if (dir.x() < 0) dir = -dir;
    u = Eigen::Vector3d(dir.x(), dir.y(), 0);
    w = Eigen::Vector3d::UnitZ();
  }
  double umin = 1e300, umax = -1e300, wmin = 1e300, wmax = -1e300;
  auto grow = [&](const Eigen::Vector3d& p) {
    const double a = u.dot(p), b = w.dot(p);
    umin = std::min(umin, a), umax = std::max(umax, a), wmin = std::min(wmin, b), wmax = std::max(wmax, b);
  };
  for (const auto& p : map.points) grow(p.cast<double>());
  for (const auto& T : T_world_scan) grow(T.translation());
  if (umin > umax) umin = wmin = -1, umax = wmax = 1;
  const int inner = config.max_pixels - 2 * config.margin_px;
  const double px = std::max(config.min_pixel_m, std::max(umax - umin, wmax - wmin) / std::max(inner, 10));
  const int W = int(std::ceil((umax - umin) / px)) + 1 + 2 * config.margin_px;
  const int H = int(std::ceil((wmax - wmin) / px)) + 1 + 2 * config.margin_px + 30;  // room for the scale bar
  auto to_px = [&](const Eigen::Vector3d& p) {
    return Eigen::Vector2d(config.margin_px + (u.dot(p) - umin) / px, config.margin_px + (wmax - w.dot(p)) / px);
  };
  std::vector<std::uint32_t> count(std::size_t(W) * std::size_t(H), 0);
  std::uint32_t cmax = 0;
  for (const auto& p : map.points) {
    const Eigen::Vector2d q = to_px(p.cast<double>());
    const int x = int(q.x()), y = int(q.y());
    if (x < 0 || y < 0 || x >= W || y >= H) continue;
    cmax = std::max(cmax, ++count[std::size_t(y) * std::size_t(W) + std::size_t(x)]);
  }
  io::RgbImage img(W, H, 255);
  const double lmax = std::log1p(double(std::max<std::uint32_t>(cmax, 1)));
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      if (const auto c = count[std::size_t(y) * std::size_t(W) + std::size_t(x)]) {
        const auto g = std::uint8_t(200 - 200 * std::log1p(double(c)) / lmax);
        img.set(x, y, g, g, g);
      }
  for (std::size_t i = 0; i + 1 < T_world_scan.size(); ++i) {
    const Eigen::Vector2d a = to_px(T_world_scan[i].translation()), b = to_px(T_world_scan[i + 1].translation());
    draw_line(img, a.x(), a.y(), b.x(), b.y(), {220, 30, 30}, 2);
  }
  for (const auto& [i, j] : marks.rejected_pairs) {
    if (i >= T_world_scan.size() || j >= T_world_scan.size()) continue;
    const Eigen::Vector2d a = to_px(T_world_scan[i].translation()), b = to_px(T_world_scan[j].translation());
    draw_line(img, a.x(), a.y(), b.x(), b.y(), {240, 140, 0}, 1);
  }
  for (std::size_t i : marks.gap_scans)
    if (i < T_world_scan.size()) {
      const Eigen::Vector2d a = to_px(T_world_scan[i].translation());
      draw_dot(img, a.x(), a.y(), 7, {30, 60, 220});
    }
  for (std::size_t i = 0; i < T_world_scan.size(); ++i) {
    const Eigen::Vector2d a = to_px(T_world_scan[i].translation());
    draw_dot(img, a.x(), a.y(), i == 0 ? 5 : 3, i == 0 ? std::array<std::uint8_t, 3>{20, 160, 20} : std::array<std::uint8_t, 3>{220, 30, 30});
  }
  // Scale bar: the largest 1/2/5 x 10^k metres not longer than a fifth of the width.
  const double target = (W - 2 * config.margin_px) * px / 5.0;
  double len = std::pow(10.0, std::floor(std::log10(std::max(target, 1e-3))));
  if (5 * len <= target) len *= 5;
  else if (2 * len <= target) len *= 2;
  const int bar = int(std::lround(len / px));
  const int by = H - config.margin_px / 2 - 10, bx = config.margin_px;
  for (int x = bx; x <= bx + bar; ++x)
    for (int t = 0; t < 4; ++t) img.set(x, by + t, 0, 0, 0);
  for (int t = -6; t < 4; ++t) img.set(bx, by + t, 0, 0, 0), img.set(bx + bar, by + t, 0, 0, 0);
  std::string label = len >= 1 ? std::to_string(int(std::lround(len))) : std::to_string(len).substr(0, 4);
  draw_text(img, bx + bar + 10, by - 6, label + "m", 3);
  return img;
}

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/scene_scale.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <utility>

#include "axis/cross_section.hpp"
#include "geometry/error.hpp"
#include "geometry/knn_search.hpp"
#include "geometry/voxel_grid.hpp"

namespace slidemap {
namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

/// The distance from each of the points `samples` of `cloud` to its nearest other point, exactly, by a
/// uniform grid instead of a k-d tree: building the tree over a 68k-point scan took 12 of the scale
/// estimate's 15.5 ms (now 4 ms in all). The cell is the edge of a cube holding half a point on
/// average in the bounding box (on a surface scan the occupied cells hold more, many next to the sensor);
/// the search grows shell by shell until the nearest point found lies within the shells searched, so
/// the answer is exact.
std::vector<double> nearest_distances(const PointCloud& cloud, const std::vector<std::size_t>& samples) {
  const std::size_t n = cloud.size();
  const BoundingBox box = bounding_box(cloud);
  const Eigen::Vector3d extent = box.extent().cwiseMax(1e-9);
  // About two cells per point (h^3 = volume / 2n: a surface scan's occupied cells hold fewer points
  // to search than at one per point; 4 per point searched no faster, 1 per point 8 % slower), and
  // never more than 4 n cells (a flat or linear cloud, whose volume is near zero): the cells are
  // counted into one dense table.
  double h = std::max(std::cbrt(extent.prod() / (2.0 * double(n))), 1e-9);
  auto dims_for = [&](double edge) { return ((extent / edge).array().floor() + 1.0).eval(); };
  while (dims_for(h).prod() > 4.0 * double(n) + 64.0) h *= 1.25;
  const Eigen::Array3i dims = dims_for(h).cast<int>();
  auto cell_of = [&](const Eigen::Vector3d& p) {
    return ((p - box.min) / h).array().floor().cast<int>().max(0).min(dims - 1).eval();
  };
  auto index_of = [&](const Eigen::Array3i& c) {
    return (std::size_t(c.x()) * std::size_t(dims.y()) + std::size_t(c.y())) * std::size_t(dims.z()) + std::size_t(c.z());
  };
  // Counting sort of the points by cell: start[k] .. start[k + 1] index `order`.
  const std::size_t cells = std::size_t(dims.x()) * std::size_t(dims.y()) * std::size_t(dims.z());
  std::vector<std::uint32_t> start(cells + 1, 0), cell(n), order(n);
  for (std::size_t i = 0; i < n; ++i) ++start[(cell[i] = std::uint32_t(index_of(cell_of(cloud.points[i].cast<double>())))) + 1];
  for (std::size_t k = 0; k < cells; ++k) start[k + 1] += start[k];
  {
    std::vector<std::uint32_t> next(start.begin(), start.end() - 1);
    for (std::size_t i = 0; i < n; ++i) order[next[cell[i]]++] = std::uint32_t(i);
  }
  // The samples side by side; one still unsure after the grid's shells is answered afterwards.
  std::vector<double> out(samples.size(), -1.0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, samples.size(), 256), [&](const auto& range) {
    for (std::size_t s = range.begin(); s != range.end(); ++s) {
      const std::size_t i = samples[s];
      const Eigen::Vector3d q = cloud.points[i].cast<double>();
      const Eigen::Array3i c = cell_of(q);
      double best2 = std::numeric_limits<double>::infinity();
      auto visit = [&](const Eigen::Array3i& at) {
        if ((at < 0).any() || (at >= dims).any()) return;
        // A cell no nearer than the best point found cannot hold a nearer one (the scan's density is
        // uneven: next to the sensor a cell holds hundreds of points).
        const Eigen::Array3d cell_lo = box.min.array() + at.cast<double>() * h;
        const Eigen::Array3d gap = (cell_lo - q.array()).max(q.array() - (cell_lo + h)).max(0.0);
        if (gap.matrix().squaredNorm() >= best2) return;
        const std::size_t k = index_of(at);
        for (std::uint32_t m = start[k]; m < start[k + 1]; ++m)
          if (order[m] != i)
            best2 = std::min(best2, (cloud.points[order[m]].cast<double>() - q).squaredNorm());
      };
      // Cube shells of Chebyshev radius R around the sample's cell: after shell R every point within R h
      // of the sample has been seen (it lies at most R cells away on each axis). A sample still unsure
      // after 3 shells (an isolated point) asks a k-d tree, built for the first such sample.
      bool sure = false;
      for (int R = 0; R <= 3 && !sure; ++R) {
        for (int dx = -R; dx <= R; ++dx)
          for (int dy = -R; dy <= R; ++dy)
            for (int dz = -R; dz <= R; ++dz)
              if (std::max({std::abs(dx), std::abs(dy), std::abs(dz)}) == R) visit(c + Eigen::Array3i(dx, dy, dz));
        sure = R >= 1 && best2 <= double(R) * h * double(R) * h;
      }
      if (sure) out[s] = std::sqrt(best2);
    }
  });
  // The unsure (isolated) samples ask a k-d tree, built for the first of them.
  std::optional<KnnIndex> tree;
  for (std::size_t s = 0; s < samples.size(); ++s) {
    if (out[s] >= 0.0) continue;
    if (!tree) tree.emplace(cloud.points);
    const auto k = tree->knn(cloud.points[samples[s]].cast<double>(), 2);
    out[s] = std::sqrt(k.size() == 2 ? k[1].squared_distance_m2 : 0.0);
  }
  return out;
}

}  // namespace

SceneScale estimate_scene_scale(const PointCloud& cloud, bool measure_spacing) {
  if (cloud.size() < 10) throw Error("estimate_scene_scale", "needs at least 10 points");
  SceneScale s;
  s.centroid = centroid(cloud);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(covariance(cloud, s.centroid));
  // Eigen sorts ascending: reverse into major, second, third.
  for (int i = 0; i < 3; ++i) {
    s.axes.col(i) = eig.eigenvectors().col(2 - i);
    s.eigenvalues(i) = eig.eigenvalues()(2 - i);
  }
  if (s.axes.determinant() < 0) s.axes.col(2) = -s.axes.col(2);

  // Point spacing: median nearest-neighbour distance over an even subsample of up to 4000 points.
  auto spacing = [&] {
    const std::size_t stride = std::max<std::size_t>(1, cloud.size() / 4000);
    std::vector<std::size_t> samples;
    for (std::size_t i = 0; i < cloud.size(); i += stride) samples.push_back(i);
    return median(nearest_distances(cloud, samples));
  };
  if (measure_spacing) s.spacing_m = spacing();

  // Radius: slabs along the major axis; in each, the median distance from the slab's midrange centre.
  const Eigen::Vector3d e1 = s.axes.col(0);
  s.major_min_m = 1e300;
  s.major_max_m = -1e300;
  std::vector<double> u(cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    u[i] = (cloud.points[i].cast<double>() - s.centroid).dot(e1);
    s.major_min_m = std::min(s.major_min_m, u[i]);
    s.major_max_m = std::max(s.major_max_m, u[i]);
  }
  const int slabs = 20;
  const double w = std::max((s.major_max_m - s.major_min_m) / slabs, 1e-6);
  std::vector<std::vector<Eigen::Vector2d>> slab(slabs);
  auto slab_of = [&](std::size_t i) { return std::clamp(static_cast<int>((u[i] - s.major_min_m) / w), 0, slabs - 1); };
  {
    std::vector<std::size_t> count(slabs, 0);
    for (std::size_t i = 0; i < cloud.size(); ++i) ++count[static_cast<std::size_t>(slab_of(i))];
    for (int b = 0; b < slabs; ++b) slab[static_cast<std::size_t>(b)].reserve(count[static_cast<std::size_t>(b)]);
  }
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const int b = slab_of(i);
    const Eigen::Vector3d d = cloud.points[i].cast<double>() - s.centroid;
    slab[b].emplace_back(d.dot(s.axes.col(1)), d.dot(s.axes.col(2)));
  }
  std::vector<double> radii;
  for (const auto& pts : slab) {
    if (pts.size() < 30) continue;
    const Eigen::Vector2d c = robust_midrange(pts, 0.02);
    std::vector<double> r;
    r.reserve(pts.size());
    for (const auto& p : pts) r.push_back((p - c).norm());
    radii.push_back(median(std::move(r)));
  }
  s.radius_m = radii.empty() ? std::sqrt(std::max(s.eigenvalues(1), 1e-12)) : median(radii);
  if (!(s.radius_m > 0)) {
    if (!measure_spacing) s.spacing_m = spacing();
    s.radius_m = std::max(s.spacing_m, 1e-3);
  }
  return s;
}

PointCloud working_cloud(const PointCloud& cloud, const SceneScale& scale, std::optional<double> voxel_m,
                         double* used_voxel_m) {
  double v = voxel_m ? *voxel_m : std::max(1.5 * scale.spacing_m, scale.radius_m / 30.0);
  if (!(v > 0) || !std::isfinite(v)) throw Error("voxel_m", "must be > 0");
  if (used_voxel_m) *used_voxel_m = v;
  VoxelGridConfig vc;
  vc.voxel_size_m = v;
  vc.mode = VoxelMode::Centroid;
  return voxel_downsample(cloud, vc);
}

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
// The only file that includes CGAL's Kd_tree: an oriented box is a custom fuzzy query object
// (contains / inner_range_intersects / outer_range_contains), so the tree prunes whole cells.
#include "geometry/box_search.hpp"

#include <CGAL/Kd_tree.h>
#include <CGAL/Search_traits_3.h>
#include <CGAL/Search_traits_adapter.h>
#include <CGAL/Simple_cartesian.h>
#include <CGAL/property_map.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace slidemap {
namespace {

// The cloud's own float coordinates: the same values as a double kernel would hold, in half the
// memory, so the tree's splits read half as much (every reported point is still tested in double by
// OrientedBox::contains, and the cells' bounds are the points' own coordinates or splits between them,
// so the answers are the same).
using K = CGAL::Simple_cartesian<float>;
using Point = K::Point_3;
using BaseTraits = CGAL::Search_traits_3<K>;
using PointMap = CGAL::Pointer_property_map<Point>::type;
using Traits = CGAL::Search_traits_adapter<std::size_t, PointMap, BaseTraits>;
using Tree = CGAL::Kd_tree<Traits>;
using Rectangle = CGAL::Kd_tree_rectangle<float, Traits::Dimension>;
// Points per leaf: the answers are the same for any size. A slide image box (about 4 x 4 x 0.2 m on
// the simulated tunnel) holds tens of leaves either way, so big leaves cost its query little and save
// most of the build: a 68k-point scan's tree builds in 8.0 / 4.7 / 4.1 / 3.4 ms with 32 / 256 / 512 /
// 1024 points per leaf, and its slide images (build included) take 19.4 / 16.4 / 15.9 / 15.7 ms
// (measured at d3e6ccf, 2026-12-17, one core, best of 9); at 99b2048, 2026-12-18, 13.0 / 12.6 / 12.3 ms
// with 256 / 512 / 1024 (medians of 9, one core); the axis's slices, a coarser cloud, 27.3 ms with
// 256 and 1024 alike.
constexpr unsigned kBucketSize = 1024;

/// CGAL fuzzy query object for an oriented box.
struct OrientedBoxQuery {
  using Point_d = std::size_t;  // the tree stores indices; positions come from the property map
  const OrientedBox* box;
  const std::vector<Point>* points;
  Eigen::Vector3d aabb_min, aabb_max;  // axis-aligned bounds of the oriented box

  OrientedBoxQuery(const OrientedBox& b, const std::vector<Point>& pts) : box(&b), points(&pts) {
    const Eigen::Vector3d r = b.rotation.cwiseAbs() * b.half_extent_m;
    aabb_min = b.center - r;
    aabb_max = b.center + r;
  }

  bool contains(std::size_t i) const {
    const Point& p = (*points)[i];
    return box->contains(Eigen::Vector3d(p.x(), p.y(), p.z()));
  }

  // May answer true for a cell that misses the box (only pruning is lost), never false for one that
  // touches it: separating-axis test on the three world axes and the three box axes.
  bool inner_range_intersects(const Rectangle& rect) const {
    Eigen::Vector3d lo, hi;
    for (int d = 0; d < 3; ++d) {
      lo[d] = rect.min_coord(d);
      hi[d] = rect.max_coord(d);
      if (hi[d] < aabb_min[d] || lo[d] > aabb_max[d]) return false;
    }
    const Eigen::Vector3d c = 0.5 * (lo + hi), h = 0.5 * (hi - lo);
    for (int a = 0; a < 3; ++a) {
      const Eigen::Vector3d u = box->rotation.col(a);
      const double dist = std::abs(u.dot(c - box->center));
      const double reach = h.dot(u.cwiseAbs()) + box->half_extent_m[a];
      if (dist > reach) return false;
    }
    return true;
  }

  bool outer_range_contains(const Rectangle& rect) const {
    for (int corner = 0; corner < 8; ++corner) {
      Eigen::Vector3d p;
      for (int d = 0; d < 3; ++d) p[d] = (corner >> d) & 1 ? rect.max_coord(d) : rect.min_coord(d);
      if (!box->contains(p)) return false;
    }
    return true;
  }
};

/// Sorts distinct indices ascending: a bitmap over their range, read out word by word (a box's
/// thousand-odd points span a few thousand indices; std::sort took 3.5 % of a slide registration).
void sort_unique_indices(std::vector<std::size_t>& v) {
  if (v.size() < 64) {
    std::sort(v.begin(), v.end());
    return;
  }
  const auto [lo_it, hi_it] = std::minmax_element(v.begin(), v.end());
  const std::size_t lo = *lo_it, span = *hi_it - lo + 1;
  if (span / 64 > 16 * v.size()) {  // sparse over a wide range: the bitmap would cost more
    std::sort(v.begin(), v.end());
    return;
  }
  std::vector<std::uint64_t> bits((span + 63) / 64, 0);
  for (std::size_t i : v) bits[(i - lo) >> 6] |= std::uint64_t{1} << ((i - lo) & 63);
  std::size_t k = 0;
  for (std::size_t w = 0; w < bits.size(); ++w)
    for (std::uint64_t word = bits[w]; word != 0; word &= word - 1)
      v[k++] = lo + 64 * w + static_cast<std::size_t>(__builtin_ctzll(word));
  v.resize(k);  // the tree reports each point once, so k == v.size()
}

}  // namespace

bool OrientedBox::contains(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d d = p - center;
  // A point well outside the slab of the box's third axis (a slice's or an image's thin one) is
  // rejected on that axis alone; the margin lies far above the rounding of either way of computing the
  // coordinate, so every other point gets the full test below and the answer is the same.
  const double margin = 1e-12 * (std::abs(d.x()) + std::abs(d.y()) + std::abs(d.z()));
  if (std::abs(rotation.col(2).dot(d)) > half_extent_m.z() + margin) return false;
  const Eigen::Vector3d local = rotation.transpose() * d;
  return (local.cwiseAbs().array() <= half_extent_m.array()).all();
}

struct BoxSearch::Impl {
  std::vector<Point> points;
  Tree tree;
  explicit Impl(const std::vector<Eigen::Vector3f>& pts)
      : points(make_points(pts)), tree(Tree::Splitter(kBucketSize), Traits(PointMap(points.data()))) {
    // An empty tree is never built: CGAL's build dereferences its first point (UBSan: a reference
    // bound to null), and query() answers an empty cloud before touching the tree.
    if (points.empty()) return;
    std::vector<std::size_t> ids(points.size());
    for (std::size_t i = 0; i < ids.size(); ++i) ids[i] = i;
    tree.insert(ids.begin(), ids.end());
    // Subtrees side by side (the same splits, so the same tree): when the other core is free, it helps.
#ifdef CGAL_LINKED_WITH_TBB
    tree.build<CGAL::Parallel_tag>();
#else
    tree.build();
#endif
  }
  static std::vector<Point> make_points(const std::vector<Eigen::Vector3f>& pts) {
    std::vector<Point> out;
    out.reserve(pts.size());
    for (const auto& p : pts) out.emplace_back(p.x(), p.y(), p.z());
    return out;
  }
};

BoxSearch::BoxSearch(const std::vector<Eigen::Vector3f>& points) : impl_(std::make_unique<Impl>(points)) {}
BoxSearch::~BoxSearch() = default;

std::vector<std::size_t> BoxSearch::query(const OrientedBox& box) const {
  std::vector<std::size_t> out;
  if (impl_->points.empty()) return out;
  OrientedBoxQuery q(box, impl_->points);
  impl_->tree.search(std::back_inserter(out), q);
  sort_unique_indices(out);
  return out;
}

}  // namespace slidemap

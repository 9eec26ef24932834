// SPDX-License-Identifier: GPL-3.0-or-later
// The only file that includes nanoflann: an upstream API change touches this file alone.
#include "geometry/knn_search.hpp"

#include <algorithm>
#include <cmath>
#include <nanoflann.hpp>

#include "geometry/error.hpp"

namespace slidemap {
namespace {

struct PointsAdaptor {
  const std::vector<Eigen::Vector3f>* points;
  std::size_t kdtree_get_point_count() const { return points->size(); }
  float kdtree_get_pt(std::size_t i, std::size_t dim) const { return (*points)[i][static_cast<int>(dim)]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, PointsAdaptor>, PointsAdaptor, 3,
                                                 std::size_t>;

double squared_distance(const Eigen::Vector3f& p, const Eigen::Vector3d& q) {
  return (p.cast<double>() - q).squaredNorm();
}

void sort_neighbors(std::vector<Neighbor>& n) {
  std::sort(n.begin(), n.end(), [](const Neighbor& a, const Neighbor& b) {
    return a.squared_distance_m2 != b.squared_distance_m2 ? a.squared_distance_m2 < b.squared_distance_m2
                                                          : a.index < b.index;
  });
}

}  // namespace

struct KnnIndex::Impl {
  PointsAdaptor adaptor;
  Tree tree;
  Impl(const std::vector<Eigen::Vector3f>& pts, int leaf)
      : adaptor{&pts}, tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf))) {
    tree.buildIndex();
  }
};

KnnIndex::KnnIndex(const std::vector<Eigen::Vector3f>& points, int leaf_size) {
  if (leaf_size < 1) throw Error("KnnIndex", "leaf_size must be >= 1");
  impl_ = std::make_unique<Impl>(points, leaf_size);
}
KnnIndex::~KnnIndex() = default;
KnnIndex::KnnIndex(KnnIndex&&) noexcept = default;
KnnIndex& KnnIndex::operator=(KnnIndex&&) noexcept = default;

std::size_t KnnIndex::size() const { return impl_->adaptor.points->size(); }

std::vector<Neighbor> KnnIndex::knn(const Eigen::Vector3d& query, std::size_t k) const {
  k = std::min(k, size());
  std::vector<Neighbor> out;
  if (k == 0) return out;
  const Eigen::Vector3f q = query.cast<float>();
  // Small k (every caller) on the stack: a query allocates only its answer.
  constexpr std::size_t kStack = 32;
  std::size_t idx_s[kStack];
  float d2_s[kStack];
  std::vector<std::size_t> idx_h;
  std::vector<float> d2_h;
  std::size_t* idx = idx_s;
  float* d2 = d2_s;
  if (k > kStack) idx_h.resize(k), d2_h.resize(k), idx = idx_h.data(), d2 = d2_h.data();
  const std::size_t found = impl_->tree.knnSearch(q.data(), k, idx, d2);
  out.reserve(found);
  const auto& pts = *impl_->adaptor.points;
  for (std::size_t i = 0; i < found; ++i) out.push_back({idx[i], squared_distance(pts[idx[i]], query)});
  sort_neighbors(out);
  return out;
}

Neighbor KnnIndex::nearest(const Eigen::Vector3d& query) const {
  if (size() == 0) throw Error("KnnIndex", "nearest() on an empty cloud");
  const Eigen::Vector3f q = query.cast<float>();
  std::size_t i = 0;
  float d2 = 0;
  impl_->tree.knnSearch(q.data(), 1, &i, &d2);
  return {i, squared_distance((*impl_->adaptor.points)[i], query)};
}

std::optional<Neighbor> KnnIndex::nearest_within(const Eigen::Vector3d& query, double max_distance_m) const {
  return nearest_within(query, max_distance_m, size());
}

std::optional<Neighbor> KnnIndex::nearest_within(const Eigen::Vector3d& query, double max_distance_m,
                                                 std::size_t hint) const {
  if (size() == 0 || !(max_distance_m >= 0.0)) return std::nullopt;
  const Eigen::Vector3f q = query.cast<float>();
  std::size_t i = 0;
  float d2 = 0;
  nanoflann::KNNResultSet<float, std::size_t, std::size_t> result(1);
  result.init(&i, &d2);
  // The search bound starts at the limit, or at the hint's distance when nearer, instead of infinity,
  // so farther subtrees are never visited. The tree measures in float from the query rounded to float:
  // the hint's distance is widened by that rounding (as ICP's bound is), so the hint and any point the
  // tree finds nearer stay inside and the answer is the same. The exact test is below in double.
  const double r2 = max_distance_m * max_distance_m;
  double bound2 = r2;
  if (hint < size()) {
    const double d = std::sqrt(squared_distance((*impl_->adaptor.points)[hint], query)) + 1e-5 +
                     1e-6 * query.lpNorm<Eigen::Infinity>();
    bound2 = std::min(bound2, d * d);
  }
  d2 = static_cast<float>(bound2 * (1.0 + 1e-5) + 1e-12);
  impl_->tree.findNeighbors(result, q.data(), nanoflann::SearchParams());
  if (result.size() == 0) return std::nullopt;
  const Neighbor nb{i, squared_distance((*impl_->adaptor.points)[i], query)};
  if (nb.squared_distance_m2 > r2) return std::nullopt;
  return nb;
}

std::vector<Neighbor> KnnIndex::radius(const Eigen::Vector3d& query, double radius_m) const {
  std::vector<Neighbor> out;
  if (!(radius_m >= 0.0) || size() == 0) return out;
  const Eigen::Vector3f q = query.cast<float>();
  // nanoflann's radius test is strict and in float: widen slightly, then filter exactly in double.
  const double r2 = radius_m * radius_m;
  const float search_r2 = static_cast<float>(r2 * (1.0 + 1e-5) + 1e-12);
  std::vector<std::pair<std::size_t, float>> matches;
  impl_->tree.radiusSearch(q.data(), search_r2, matches, nanoflann::SearchParams(32, 0.0f, false));
  const auto& pts = *impl_->adaptor.points;
  out.reserve(matches.size());
  for (const auto& [i, d2f] : matches) {
    (void)d2f;
    const double d2 = squared_distance(pts[i], query);
    if (d2 <= r2) out.push_back({i, d2});
  }
  sort_neighbors(out);
  return out;
}

namespace {
struct FeaturesAdaptor {
  const float* data;
  std::size_t count, dim;
  std::size_t kdtree_get_point_count() const { return count; }
  float kdtree_get_pt(std::size_t i, std::size_t d) const { return data[i * dim + d]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};
// L2_Adaptor (not _Simple): it stops summing a candidate's 33 bins once it exceeds the current worst.
using FeatureMetric = nanoflann::L2_Adaptor<float, FeaturesAdaptor>;
using FeatureTree = nanoflann::KDTreeSingleIndexAdaptor<FeatureMetric, FeaturesAdaptor, -1, std::size_t>;
}  // namespace

struct FeatureIndex::Impl {
  FeaturesAdaptor adaptor;
  FeatureTree tree;
  Impl(const float* data, std::size_t count, std::size_t dim, int leaf)
      : adaptor{data, count, dim},
        tree(static_cast<int>(dim), adaptor,
             nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf))) {
    tree.buildIndex();
  }
};

FeatureIndex::FeatureIndex(const float* data, std::size_t count, std::size_t dim, int leaf_size) {
  if (leaf_size < 1) throw Error("FeatureIndex", "leaf_size must be >= 1");
  if (dim < 1) throw Error("FeatureIndex", "dim must be >= 1");
  if (count > 0 && data == nullptr) throw Error("FeatureIndex", "no data");
  impl_ = std::make_unique<Impl>(data, count, dim, leaf_size);
}
FeatureIndex::~FeatureIndex() = default;

std::size_t FeatureIndex::size() const { return impl_->adaptor.count; }
std::size_t FeatureIndex::dim() const { return impl_->adaptor.dim; }

Neighbor FeatureIndex::nearest(const float* query) const {
  if (size() == 0) throw Error("FeatureIndex", "nearest() on an empty index");
  std::size_t i = 0;
  float d2 = 0;
  impl_->tree.knnSearch(query, 1, &i, &d2);
  return {i, static_cast<double>(d2)};
}

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Nearest-neighbour search over a point cloud, and among feature vectors (nanoflann kd-trees behind
/// this one header).
/// The index keeps a reference to the points: the cloud must outlive it and must not change.
#include <Eigen/Core>
#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

#include "geometry/point_cloud.hpp"

namespace slidemap {

struct Neighbor {
  std::size_t index = 0;
  double squared_distance_m2 = 0.0;
};

class KnnIndex {
 public:
  /// `leaf_size`: points per leaf; 32 builds a 68k-point scan's tree in 10.5 ms against 16's 12.4 at the
  /// same query speed (1- and 10-NN).
  explicit KnnIndex(const std::vector<Eigen::Vector3f>& points, int leaf_size = 32);
  ~KnnIndex();
  KnnIndex(const KnnIndex&) = delete;
  KnnIndex& operator=(const KnnIndex&) = delete;
  KnnIndex(KnnIndex&&) noexcept;
  KnnIndex& operator=(KnnIndex&&) noexcept;

  std::size_t size() const;
  /// The k nearest points, closest first (fewer if the cloud is smaller). Ties broken by index.
  std::vector<Neighbor> knn(const Eigen::Vector3d& query, std::size_t k) const;
  /// The nearest point; std::nullopt-free: the cloud must be non-empty.
  Neighbor nearest(const Eigen::Vector3d& query) const;
  /// The nearest point if one lies within `max_distance_m` (inclusive): the same point nearest() finds
  /// then, but the search prunes everything farther (ICP's correspondence search).
  std::optional<Neighbor> nearest_within(const Eigen::Vector3d& query, double max_distance_m) const;
  /// The same answer, the search starting from the distance to point `hint` (an index into the cloud,
  /// e.g. the previous iteration's neighbour) when that is nearer than `max_distance_m`: the nearest
  /// point lies no farther than the hint, so only the pruning changes.
  std::optional<Neighbor> nearest_within(const Eigen::Vector3d& query, double max_distance_m, std::size_t hint) const;
  /// All points within `radius_m` (inclusive), sorted by distance.
  std::vector<Neighbor> radius(const Eigen::Vector3d& query, double radius_m) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Nearest-neighbour search among `count` feature vectors of `dim` floats each (row-major, vector i at
/// data[i * dim]), by Euclidean distance: descriptor matching (FPFH's 33 bins). Keeps a pointer to the
/// data, which must outlive the index and must not change.
class FeatureIndex {
 public:
  /// `leaf_size`: 4 to 128 matched 2,000 FPFH keypoints against as many alike (within the noise of a
  /// shared two-core machine).
  FeatureIndex(const float* data, std::size_t count, std::size_t dim, int leaf_size = 16);
  ~FeatureIndex();
  FeatureIndex(const FeatureIndex&) = delete;
  FeatureIndex& operator=(const FeatureIndex&) = delete;

  std::size_t size() const;
  std::size_t dim() const;
  /// The nearest vector to `query` (`dim` floats); squared_distance_m2 holds the squared feature
  /// distance. The index must be non-empty.
  Neighbor nearest(const float* query) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace slidemap

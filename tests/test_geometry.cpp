// SPDX-License-Identifier: GPL-3.0-or-later
// geometry/: point clouds, transforms, voxel grid, k-NN and oriented box search (against brute force),
// normals and outlier removal (against analytic surfaces).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <random>
#include <tuple>

#include "geometry/box_search.hpp"
#include "geometry/error.hpp"
#include "geometry/knn_search.hpp"
#include "geometry/normals.hpp"
#include "geometry/outlier_filter.hpp"
#include "geometry/point_cloud.hpp"
#include "geometry/transform.hpp"
#include "geometry/voxel_grid.hpp"

using namespace slidemap;

namespace {

PointCloud random_cloud(std::size_t n, std::uint64_t seed, double extent = 10.0, bool intensity = false) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-extent, extent);
  PointCloud c;
  for (std::size_t i = 0; i < n; ++i) {
    c.points.emplace_back(float(u(rng)), float(u(rng)), float(0.3 * u(rng)));
    if (intensity) c.intensity.push_back(float(std::abs(u(rng))));
  }
  return c;
}

Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> g;
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  return q.normalized().toRotationMatrix();
}

}  // namespace

TEST(PointCloud, CentroidAndCovarianceOfKnownPoints) {
  PointCloud c;
  c.points = {{1, 0, 0}, {-1, 0, 0}, {0, 2, 0}, {0, -2, 0}};
  EXPECT_TRUE(centroid(c).isZero(1e-12));
  const Eigen::Matrix3d C = covariance(c, centroid(c));
  EXPECT_NEAR(C(0, 0), 0.5, 1e-12);
  EXPECT_NEAR(C(1, 1), 2.0, 1e-12);
  EXPECT_NEAR(C(2, 2), 0.0, 1e-12);
  const BoundingBox b = bounding_box(c);
  EXPECT_EQ(b.min, Eigen::Vector3d(-1, -2, 0));
  EXPECT_EQ(b.max, Eigen::Vector3d(1, 2, 0));
  EXPECT_TRUE(bounding_box(PointCloud{}).empty());
}

TEST(PointCloud, InconsistentIntensityIsAnError) {
  PointCloud c;
  c.points = {{0, 0, 0}, {1, 1, 1}};
  c.intensity = {1.0f};
  EXPECT_THROW(c.check_consistent(), Error);
}

TEST(Transform, FramesComposeLeftToRight) {
  const Eigen::Isometry3d T_a_b = make_isometry(0.1, -0.2, 0.7, {1, 2, 3});
  const Eigen::Isometry3d T_b_c = make_isometry(-0.3, 0.05, -1.1, {-0.5, 0.25, 2});
  PointCloud c;
  c.points = {{0.5f, -1.0f, 2.0f}};
  const PointCloud in_b = transformed(c, T_b_c);
  const PointCloud in_a = transformed(in_b, T_a_b);
  const Eigen::Vector3d expect = (T_a_b * T_b_c) * Eigen::Vector3d(0.5, -1.0, 2.0);
  EXPECT_LT((in_a.points[0].cast<double>() - expect).norm(), 1e-5);
}

TEST(Transform, IsometryFromMatrixRejectsNonRigidAndRepairsRounding) {
  Eigen::Matrix4d M = make_isometry(0.3, 0.2, 0.1, {1, 0, 0}).matrix();
  Eigen::Matrix4d rounded = (M * 1e5).array().round() / 1e5;
  const Eigen::Isometry3d T = isometry_from_matrix(rounded);
  EXPECT_NEAR((T.linear().transpose() * T.linear() - Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-12);
  EXPECT_LT(pose_error(T, Eigen::Isometry3d(M)).rotation_rad, 1e-4);
  Eigen::Matrix4d scaled = M;
  scaled.topLeftCorner<3, 3>() *= 1.5;
  EXPECT_THROW(isometry_from_matrix(scaled), Error);
  Eigen::Matrix4d reflect = Eigen::Matrix4d::Identity();
  reflect(0, 0) = -1;
  EXPECT_THROW(isometry_from_matrix(reflect), Error);
  Eigen::Matrix4d nan = M;
  nan(1, 3) = std::nan("");
  EXPECT_THROW(isometry_from_matrix(nan), Error);
}

TEST(Transform, PoseErrorOfKnownDifference) {
  const Eigen::Isometry3d A = make_isometry(0, 0, 0.5, {1, 1, 1});
  const Eigen::Isometry3d B = A * make_isometry(0, 0.2, 0, {0.3, 0.4, 0});
  const PoseError e = pose_error(A, B);
  EXPECT_NEAR(e.translation_m, 0.5, 1e-12);
  EXPECT_NEAR(e.rotation_rad, 0.2, 1e-12);
}

// --- voxel grid: oracle is a std::map from integer voxel to its points -------------------------

class VoxelGridModes : public ::testing::TestWithParam<VoxelMode> {};

TEST(VoxelGrid, WideCloudGroupsExactlyWithWideKeys) {
  // Clusters 3 km apart at 1 cm voxels: more cells than 32-bit keys hold (the 64-bit path, five radix
  // passes). Oracle: the voxels grouped by a map, and each output point the centroid of its voxel.
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0.0f, 0.3f);
  PointCloud c;
  for (int k = 0; k < 3; ++k)
    for (int i = 0; i < 4000; ++i) c.points.emplace_back(1500.0f * k + u(rng), -700.0f * k + u(rng), 90.0f * k + u(rng));
  const double size = 0.01;
  std::map<std::tuple<long, long, long>, Eigen::Vector3d> sum;
  std::map<std::tuple<long, long, long>, int> count;
  for (const auto& pf : c.points) {
    const Eigen::Vector3d p = pf.cast<double>();
    const std::tuple<long, long, long> key{long(std::floor(p.x() / size)), long(std::floor(p.y() / size)),
                                           long(std::floor(p.z() / size))};
    sum.emplace(key, Eigen::Vector3d::Zero()).first->second += p;
    ++count[key];
  }
  const PointCloud out = voxel_downsample(c, {size, VoxelMode::Centroid});
  ASSERT_EQ(out.size(), count.size());
  // Sorted by key, as the oracle's map is: the i-th output is the i-th voxel's centroid.
  std::size_t j = 0;
  for (const auto& [key, n] : count) {
    const Eigen::Vector3d mean = sum[key] / double(n);
    ASSERT_LT((out.points[j].cast<double>() - mean).norm(), 1e-3) << j;
    ++j;
  }
}

TEST_P(VoxelGridModes, MatchesBruteForceGrouping) {
  const PointCloud c = random_cloud(20000, 7, 1.0, true);
  const double size = 0.05;
  std::map<std::tuple<long, long, long>, std::vector<std::size_t>> oracle;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const Eigen::Vector3d p = c.points[i].cast<double>();
    oracle[{long(std::floor(p.x() / size)), long(std::floor(p.y() / size)), long(std::floor(p.z() / size))}].push_back(i);
  }
  const PointCloud out = voxel_downsample(c, {size, GetParam()});
  ASSERT_EQ(out.size(), oracle.size());
  ASSERT_EQ(out.intensity.size(), out.size());
  // Every output point falls in a distinct occupied voxel and carries that voxel's statistics.
  std::map<std::tuple<long, long, long>, int> seen;
  for (std::size_t j = 0; j < out.size(); ++j) {
    const Eigen::Vector3d q = out.points[j].cast<double>();
    const std::tuple<long, long, long> key{long(std::floor(q.x() / size)), long(std::floor(q.y() / size)),
                                           long(std::floor(q.z() / size))};
    ASSERT_TRUE(oracle.count(key)) << "output point outside every occupied voxel";
    EXPECT_EQ(++seen[key], 1);
    const auto& members = oracle[key];
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    double imean = 0;
    for (auto i : members) mean += c.points[i].cast<double>(), imean += c.intensity[i];
    mean /= double(members.size());
    imean /= double(members.size());
    EXPECT_NEAR(out.intensity[j], imean, 1e-4);
    const Eigen::Vector3d center = (Eigen::Vector3d(double(std::get<0>(key)), double(std::get<1>(key)),
                                                    double(std::get<2>(key))) +
                                    Eigen::Vector3d::Constant(0.5)) * size;
    switch (GetParam()) {
      case VoxelMode::Center: EXPECT_LT((q - center).norm(), 1e-6); break;
      case VoxelMode::Centroid: EXPECT_LT((q - mean).norm(), 1e-6); break;
      case VoxelMode::First: EXPECT_EQ(out.points[j], c.points[members.front()]); break;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(AllModes, VoxelGridModes,
                         ::testing::Values(VoxelMode::Center, VoxelMode::Centroid, VoxelMode::First));

TEST(VoxelGrid, DeterministicAndIndependentOfInputOrder) {
  PointCloud c = random_cloud(5000, 3, 2.0);
  const PointCloud a = voxel_downsample(c, {0.1, VoxelMode::Center});
  std::reverse(c.points.begin(), c.points.end());
  const PointCloud b = voxel_downsample(c, {0.1, VoxelMode::Center});
  EXPECT_EQ(a.points, b.points);
}

TEST(VoxelGrid, RejectsBadSizes) {
  const PointCloud c = random_cloud(10, 1);
  EXPECT_THROW(voxel_downsample(c, {0.0, VoxelMode::Center}), Error);
  EXPECT_THROW(voxel_downsample(c, {-1.0, VoxelMode::Center}), Error);
  EXPECT_THROW(voxel_downsample(c, {std::nan(""), VoxelMode::Center}), Error);
  EXPECT_THROW(voxel_downsample(c, {1e-9, VoxelMode::Center}), Error);  // 2e10 voxels across
}

// --- k-NN and radius search against brute force -------------------------------------------------

TEST(KnnSearch, MatchesBruteForce) {
  const PointCloud c = random_cloud(3000, 11, 5.0);
  const KnnIndex index(c.points);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-6, 6);
  for (int q = 0; q < 200; ++q) {
    const Eigen::Vector3d query(u(rng), u(rng), u(rng) * 0.3);
    std::vector<double> d2(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) d2[i] = (c.points[i].cast<double>() - query).squaredNorm();
    std::vector<double> sorted = d2;
    std::sort(sorted.begin(), sorted.end());
    for (std::size_t k : {std::size_t(1), std::size_t(8), std::size_t(40)}) {
      const auto nn = index.knn(query, k);
      ASSERT_EQ(nn.size(), k);
      for (std::size_t j = 0; j < k; ++j) {
        EXPECT_NEAR(nn[j].squared_distance_m2, sorted[j], 1e-6);
        EXPECT_NEAR(nn[j].squared_distance_m2, d2[nn[j].index], 1e-12);
      }
    }
    const double r = 0.8;
    const auto inside = index.radius(query, r);
    const auto expected = std::count_if(d2.begin(), d2.end(), [&](double v) { return v <= r * r; });
    EXPECT_EQ(static_cast<long>(inside.size()), expected);
    for (const auto& n : inside) EXPECT_LE(n.squared_distance_m2, r * r);
    EXPECT_TRUE(std::is_sorted(inside.begin(), inside.end(), [](auto& a, auto& b) {
      return a.squared_distance_m2 < b.squared_distance_m2;
    }));
  }
}

TEST(KnnSearch, NearestWithinMatchesBruteForce) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<Eigen::Vector3f> pts(3000);
  for (auto& p : pts) p = {u(rng), u(rng), 0.2f * u(rng)};
  const KnnIndex index(pts);
  int found = 0, missed = 0;
  for (int t = 0; t < 400; ++t) {
    const Eigen::Vector3d q(1.3 * u(rng), 1.3 * u(rng), 0.5 * u(rng));
    const double r = 0.2 * (u(rng) + 1.0f);
    std::size_t best = 0;
    double best_d2 = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (const double d2 = (pts[i].cast<double>() - q).squaredNorm(); d2 < best_d2) best_d2 = d2, best = i;
    const auto nb = index.nearest_within(q, r);
    if (best_d2 <= r * r) {
      ASSERT_TRUE(nb.has_value()) << t;
      EXPECT_EQ(nb->index, best);
      EXPECT_NEAR(nb->squared_distance_m2, best_d2, 1e-9);
      ++found;
    } else {
      EXPECT_FALSE(nb.has_value()) << t;
      ++missed;
    }
  }
  EXPECT_GT(found, 50);  // both branches exercised
  EXPECT_GT(missed, 50);
  // Inclusive: a point at exactly the limit is found; negative limits and empty clouds find nothing.
  const std::vector<Eigen::Vector3f> one = {{0.5f, 0, 0}};
  const KnnIndex single(one);
  EXPECT_TRUE(single.nearest_within({0, 0, 0}, 0.5).has_value());
  EXPECT_FALSE(single.nearest_within({0, 0, 0}, 0.49).has_value());
  EXPECT_FALSE(single.nearest_within({0, 0, 0}, -1).has_value());
  const std::vector<Eigen::Vector3f> none;
  EXPECT_FALSE(KnnIndex(none).nearest_within({0, 0, 0}, 10).has_value());
}

TEST(KnnSearch, SmallAndEmptyClouds) {
  PointCloud c;
  c.points = {{0, 0, 0}, {1, 0, 0}};
  const KnnIndex index(c.points);
  EXPECT_EQ(index.knn({0.9, 0, 0}, 10).size(), 2u);
  EXPECT_EQ(index.nearest({0.9, 0, 0}).index, 1u);
  const std::vector<Eigen::Vector3f> none;
  const KnnIndex empty(none);
  EXPECT_TRUE(empty.knn({0, 0, 0}, 3).empty());
  EXPECT_TRUE(empty.radius({0, 0, 0}, 1.0).empty());
  EXPECT_THROW(empty.nearest({0, 0, 0}), Error);
}

TEST(KnnSearch, RadiusIsInclusiveOnExactBoundary) {
  PointCloud c;
  c.points = {{0.5f, 0, 0}, {0.25f, 0, 0}, {0.5000001f, 0, 0}};
  const KnnIndex index(c.points);
  const auto r = index.radius({0, 0, 0}, 0.5);
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0].index, 1u);
  EXPECT_EQ(r[1].index, 0u);
}

// --- oriented box search against brute force ----------------------------------------------------

TEST(BoxSearch, MatchesBruteForceForRandomOrientedBoxes) {
  const PointCloud c = random_cloud(20000, 21, 5.0);
  const BoxSearch search(c.points);
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> u(-5, 5), h(0.01, 3.0);
  std::size_t total_hits = 0;
  for (int q = 0; q < 300; ++q) {
    OrientedBox box;
    box.center = {u(rng), u(rng), 0.3 * u(rng)};
    box.rotation = random_rotation(rng);
    box.half_extent_m = {h(rng), h(rng), q % 3 == 0 ? 0.05 : h(rng)};  // thin slabs like slide boxes
    std::vector<std::size_t> expected;
    for (std::size_t i = 0; i < c.size(); ++i) {
      const Eigen::Vector3d local = box.rotation.transpose() * (c.points[i].cast<double>() - box.center);
      if ((local.cwiseAbs().array() <= box.half_extent_m.array()).all()) expected.push_back(i);
    }
    EXPECT_EQ(search.query(box), expected) << "box " << q;
    total_hits += expected.size();
  }
  EXPECT_GT(total_hits, 1000u);  // the boxes were not all empty
}

TEST(BoxSearch, BoxOutsideTheCloudAndEmptyCloud) {
  const PointCloud c = random_cloud(1000, 2, 1.0);
  const BoxSearch search(c.points);
  OrientedBox far;
  far.center = {100, 100, 100};
  EXPECT_TRUE(search.query(far).empty());
  OrientedBox all;
  all.half_extent_m = {5, 5, 5};
  EXPECT_EQ(search.query(all).size(), c.size());
  const std::vector<Eigen::Vector3f> none;
  EXPECT_TRUE(BoxSearch(none).query(all).empty());
}

// --- normals against analytic surfaces ----------------------------------------------------------

TEST(Normals, PlaneAndCylinderHaveAnalyticNormals) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-1, 1), a(0, 2 * M_PI);
  PointCloud plane;
  for (int i = 0; i < 2000; ++i) plane.points.emplace_back(float(u(rng)), float(u(rng)), 0.0f);
  NormalConfig cfg;
  cfg.viewpoint = {0, 0, 5};
  const auto pn = estimate_normals(plane, cfg);
  for (const auto& n : pn.normals) EXPECT_GT(n.z(), 0.999);

  // Inside a cylinder of radius 1 about x, viewed from the axis: normals point at the axis.
  PointCloud cyl;
  for (int i = 0; i < 8000; ++i) {
    const double t = a(rng), x = 2 * u(rng);
    cyl.points.emplace_back(float(x), float(std::cos(t)), float(std::sin(t)));
  }
  cfg.viewpoint = {0, 0, 0};
  const auto cn = estimate_normals(cyl, cfg);
  int checked = 0;
  for (std::size_t i = 0; i < cyl.size(); ++i) {
    if (std::abs(cyl.points[i].x()) > 1.5) continue;  // the viewpoint is near x = 0
    const Eigen::Vector3d inward = -Eigen::Vector3d(0, cyl.points[i].y(), cyl.points[i].z()).normalized();
    EXPECT_GT(cn.normals[i].cast<double>().dot(inward), 0.99);
    ++checked;
  }
  EXPECT_GT(checked, 4000);
  EXPECT_THROW(estimate_normals(plane, {2, {0, 0, 0}}), Error);
}

// --- statistical outlier removal ----------------------------------------------------------------

TEST(OutlierFilter, RemovesIsolatedPointsOnly) {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(0, 1);
  PointCloud c;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) c.points.emplace_back(float(i * 0.025), float(j * 0.025), float(0.001 * u(rng)));
  const std::vector<Eigen::Vector3f> outliers = {{5, 5, 5}, {-3, 0, 1}, {0.5f, 0.5f, 2.0f}};
  for (const auto& p : outliers) c.points.push_back(p);
  const auto r = remove_statistical_outliers(c, {8, 2.0});
  EXPECT_EQ(r.removed, outliers.size());
  EXPECT_EQ(r.inliers.size(), 1600u);
  for (const auto& p : r.inliers.points) EXPECT_LT(p.z(), 0.01);
}

// SPDX-License-Identifier: GPL-3.0-or-later
// registration/: ICP and degeneracy analysis against analytic scenes with known transforms.
#include <gtest/gtest.h>

#include "tests/temp_root.hpp"

#include <cmath>
#include <random>

#include "geometry/error.hpp"
#include "geometry/transform.hpp"
#include "registration/degeneracy.hpp"
#include "registration/free_space.hpp"
#include "registration/icp.hpp"

using namespace slidemap;

namespace {

/// Points on the walls, floor and ceiling of a 6 x 4 x 2.5 m room with two boxes on the floor: every
/// degree of freedom is constrained.
PointCloud room(std::uint64_t seed, std::size_t n = 20000, double noise = 0.0) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, noise > 0 ? noise : 1);
  PointCloud c;
  const Eigen::Vector3d lo(-3, -2, 0), hi(3, 2, 2.5);
  auto add = [&](Eigen::Vector3d p) {
    if (noise > 0) p += Eigen::Vector3d(g(rng), g(rng), g(rng));
    c.points.push_back(p.cast<float>());
  };
  for (std::size_t i = 0; i < n; ++i) {
    const double a = u(rng), b = u(rng);
    switch (i % 8) {
      case 0: add({lo.x() + a * 6, lo.y() + b * 4, lo.z()}); break;
      case 1: add({lo.x() + a * 6, lo.y() + b * 4, hi.z()}); break;
      case 2: add({lo.x(), lo.y() + a * 4, b * 2.5}); break;
      case 3: add({hi.x(), lo.y() + a * 4, b * 2.5}); break;
      case 4: add({lo.x() + a * 6, lo.y(), b * 2.5}); break;
      case 5: add({lo.x() + a * 6, hi.y(), b * 2.5}); break;
      case 6: add({1.0 + a * 0.8, -1.5 + b * 0.5, 0.6}); break;   // top of a box
      case 7: add({-2.0, 0.5 + a * 0.9, b * 1.2}); break;          // face of a cabinet
    }
  }
  return c;
}

/// A smooth straight tube of radius 1 m along +x, 10 m long, optionally with a side branch along +y.
PointCloud tube(bool with_branch, std::uint64_t seed = 3) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  PointCloud c;
  for (int i = 0; i < 30000; ++i) {
    const double x = -5 + 10 * u(rng), t = 2 * M_PI * u(rng);
    const Eigen::Vector3d p(x, std::cos(t), std::sin(t));
    if (with_branch && p.y() > 0 && std::hypot(x, p.z()) < 0.8) continue;  // the branch's opening
    c.points.push_back(p.cast<float>());
  }
  if (with_branch)
    for (int i = 0; i < 10000; ++i) {
      const double y = 0.6 + 4 * u(rng), t = 2 * M_PI * u(rng);
      c.points.emplace_back(float(0.8 * std::cos(t)), float(y), float(0.8 * std::sin(t)));
    }
  return c;
}

}  // namespace

TEST(RigidFit, RecoversKnownTransformAndFixesReflection) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  const Eigen::Isometry3d T = make_isometry(0.4, -0.3, 2.0, {1, -2, 0.5});
  std::vector<Eigen::Vector3d> src, tgt;
  for (int i = 0; i < 50; ++i) {
    src.emplace_back(u(rng), u(rng), 0.0);  // planar: the naive SVD solution can be a reflection
    tgt.push_back(T * src.back());
  }
  const Eigen::Isometry3d est = fit_rigid_svd(tgt, src);
  EXPECT_GT(est.linear().determinant(), 0.0);
  const PoseError e = pose_error(est, T);
  EXPECT_LT(e.translation_m, 1e-9);
  EXPECT_LT(e.rotation_rad, 1e-9);
  EXPECT_THROW(fit_rigid_svd({{0, 0, 0}}, {{0, 0, 0}}), Error);
}

struct IcpCase {
  IcpMethod method;
  RobustLoss loss;
  double trim;
};

class IcpVariants : public ::testing::TestWithParam<IcpCase> {};

TEST_P(IcpVariants, RecoversSmallPerturbationOfAScanAgainstItself) {
  const PointCloud base = room(5);
  IcpConfig cfg;
  cfg.method = GetParam().method;
  cfg.loss = GetParam().loss;
  cfg.trim_fraction = GetParam().trim;
  cfg.max_iterations = 100;
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> ang(-5 * M_PI / 180, 5 * M_PI / 180), tr(-0.2, 0.2);
  for (int trial = 0; trial < 4; ++trial) {
    // The new cloud is the base seen from a pose T_base_new: p_new = T_base_new^-1 p_base.
    const Eigen::Isometry3d T_true = make_isometry(ang(rng), ang(rng), ang(rng), {tr(rng), tr(rng), tr(rng)});
    const PointCloud moved = transformed(base, T_true.inverse());
    const IcpResult r = align_icp(base, moved, Eigen::Isometry3d::Identity(), cfg);
    const PoseError e = pose_error(r.T_base_new, T_true);
    EXPECT_TRUE(r.converged) << r.status;
    EXPECT_LT(e.translation_m, 1e-3) << "trial " << trial;
    EXPECT_LT(e.rotation_rad, 1e-3 / 3.0) << "trial " << trial;  // < 1 mm at the room's 3 m walls
    EXPECT_GT(r.fitness, 0.95 * (1.0 - cfg.trim_fraction));  // trimming drops that share by design
    EXPECT_LT(r.rmse_m, 1e-3);
  }
}

INSTANTIATE_TEST_SUITE_P(All, IcpVariants,
                         ::testing::Values(IcpCase{IcpMethod::PointToPlane, RobustLoss::None, 0.0},
                                           IcpCase{IcpMethod::PointToPlane, RobustLoss::Huber, 0.0},
                                           IcpCase{IcpMethod::PointToPlane, RobustLoss::Cauchy, 0.1},
                                           IcpCase{IcpMethod::PointToPoint, RobustLoss::None, 0.0},
                                           IcpCase{IcpMethod::PointToPoint, RobustLoss::Huber, 0.1}));

TEST(Icp, ForwardAndInverseAgreeOnIndependentNoisySamples) {
  // Two independent noisy samplings of the same room: no exact correspondences exist.
  const PointCloud a = room(7, 30000, 0.003);
  const Eigen::Isometry3d T_a_b = make_isometry(0.03, -0.02, 0.06, {0.12, -0.08, 0.03});
  const PointCloud b = transformed(room(8, 30000, 0.003), T_a_b.inverse());
  const IcpResult fwd = align_icp(a, b, Eigen::Isometry3d::Identity());
  const IcpResult inv = align_icp(b, a, Eigen::Isometry3d::Identity());
  EXPECT_LT(pose_error(fwd.T_base_new, T_a_b).translation_m, 0.005);
  EXPECT_LT(pose_error(inv.T_base_new, T_a_b.inverse()).translation_m, 0.005);
  EXPECT_LT(pose_error(fwd.T_base_new * inv.T_base_new, Eigen::Isometry3d::Identity()).translation_m, 0.005);
  // A start perturbed away from the truth converges to the same answer.
  const IcpResult perturbed = align_icp(a, b, make_isometry(0, 0, 0.05, {0.1, 0.1, 0}) * T_a_b);
  EXPECT_LT(pose_error(perturbed.T_base_new, fwd.T_base_new).translation_m, 0.003);
}

TEST(Icp, DeterministicResult) {
  const PointCloud a = room(9), b = transformed(room(10), make_isometry(0.01, 0, 0.05, {0.1, 0, 0}));
  const IcpResult r1 = align_icp(a, b, Eigen::Isometry3d::Identity());
  const IcpResult r2 = align_icp(a, b, Eigen::Isometry3d::Identity());
  EXPECT_EQ(r1.T_base_new.matrix(), r2.T_base_new.matrix());
  EXPECT_EQ(r1.iterations, r2.iterations);
}

TEST(Icp, FarApartCloudsReportTooFewCorrespondences) {
  const PointCloud a = room(11);
  const PointCloud b = transformed(a, make_isometry(0, 0, 0, {100, 0, 0}));
  const IcpResult r = align_icp(a, b, Eigen::Isometry3d::Identity());
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.status, "too_few_correspondences");
}

TEST(Icp, InvalidConfigAndInputThrow) {
  const PointCloud a = room(12, 100);
  IcpConfig bad;
  bad.max_correspondence_distance_m = -1;
  EXPECT_THROW(align_icp(a, a, Eigen::Isometry3d::Identity(), bad), Error);
  EXPECT_THROW(align_icp(a, PointCloud{}, Eigen::Isometry3d::Identity()), Error);
}

TEST(Degeneracy, StraightTubeIsUnconstrainedAlongItsAxisAndInRoll) {
  const PointCloud t = tube(false);
  const PointCloud shifted = transformed(t, make_isometry(0, 0, 0, {0.0, 0.02, 0.01}));
  const IcpResult r = align_icp(t, shifted, Eigen::Isometry3d::Identity());
  const DegeneracyReport d = analyze_degeneracy(r.hessian, Eigen::Vector3d::UnitX());
  EXPECT_TRUE(d.degenerate_along_axis);
  EXPECT_TRUE(d.degenerate_roll);
  EXPECT_EQ(d.weak_direction, "along");
  EXPECT_GT(std::abs(d.weak_translation_direction.x()), 0.99);
  EXPECT_LT(d.along_axis_strength, 0.01);
}

TEST(Degeneracy, TubeWithIntersectionAndRoomAreConstrained) {
  const PointCloud t = tube(true);
  const IcpResult r = align_icp(t, transformed(t, make_isometry(0, 0, 0, {0.05, 0, 0})), Eigen::Isometry3d::Identity());
  const DegeneracyReport d = analyze_degeneracy(r.hessian, Eigen::Vector3d::UnitX());
  EXPECT_FALSE(d.degenerate_along_axis) << "along strength " << d.along_axis_strength;
  const PointCloud rm = room(13);
  const IcpResult rr = align_icp(rm, rm, Eigen::Isometry3d::Identity());
  const DegeneracyReport dr = analyze_degeneracy(rr.hessian, Eigen::Vector3d::UnitX());
  EXPECT_EQ(dr.weak_direction, "none");
  EXPECT_LT(dr.translation_condition, 10.0);
}

// --- slide images -------------------------------------------------------------------------------

#include "registration/slide_registration.hpp"

namespace {

/// A synthetic tunnel along +x in its own frame: radius ~0.8 m with a flat floor at z = -0.6, a wall
/// texture that varies along x, timber ribs at irregular positions, a cable on the left wall and a duct
/// under the ceiling. `featureless` leaves only a smooth round tube.
PointCloud synthetic_tunnel(double x0, double x1, std::uint64_t seed, bool featureless = false, int n = 120000) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  const std::vector<double> ribs = {1.3, 2.1, 4.6, 5.2, 7.9, 9.4, 10.1, 12.8, 14.0, 16.7, 17.2, 19.5, 21.1, 23.8, 25.0};
  PointCloud c;
  for (int k = 0; k < n; ++k) {
    const double x = x0 + (x1 - x0) * u(rng);
    const double phi = 2 * M_PI * u(rng);  // angle from straight down, right-handed about +x
    double r = 0.8;
    if (!featureless) {
      r += 0.04 * std::sin(2.3 * x + 3 * phi) + 0.03 * std::sin(0.7 * x) * std::cos(2 * phi);
      for (double rx : ribs)
        if (std::abs(x - rx) < 0.08) r -= 0.12;  // a timber support ring
      if (std::abs(phi - 1.9) < 0.05) r -= 0.05;  // cable on one wall
      if (std::abs(phi - 3.6) < 0.25) r -= 0.2;   // duct under the ceiling, off centre
    }
    // direction at phi: cos(phi) * (0,0,-1) + sin(phi) * (x_hat cross (0,0,-1)) = (0, sin, -cos)
    Eigen::Vector3d p(x, r * std::sin(phi), -r * std::cos(phi));
    if (!featureless && p.z() < -0.6) p.z() = -0.6;  // flat floor
    c.points.push_back(p.cast<float>());
  }
  return c;
}

AxisResult straight_axis(double length, const Eigen::Isometry3d& T_scan_line = Eigen::Isometry3d::Identity()) {
  AxisResult a;
  std::vector<Eigen::Vector3d> pts;
  for (double x = 0; x <= length + 1e-9; x += 0.25) pts.push_back(T_scan_line * Eigen::Vector3d(x, 0, 0));
  a.axis = NaturalAxis(pts);
  a.status = AxisStatus::ok;
  a.tunnel_radius_m = 0.8;
  return a;
}

}  // namespace

TEST(SlideImage, PolarCoordinatesFollowTheConvention) {
  const AxisResult a = straight_axis(10);
  // theta = 0 straight down (gravity), pi/2 at +y (t x g = x cross -z = +y), pi up.
  EXPECT_NEAR(polar_about_axis(a.axis, 5, {5, 0, -1}).theta_rad, 0.0, 1e-9);
  EXPECT_NEAR(polar_about_axis(a.axis, 5, {5, 1, 0}).theta_rad, M_PI / 2, 1e-9);
  EXPECT_NEAR(polar_about_axis(a.axis, 5, {5, 0, 2}).theta_rad, M_PI, 1e-9);
  EXPECT_NEAR(polar_about_axis(a.axis, 5, {5, 0, 2}).r_m, 2.0, 1e-9);
}

TEST(SlideImage, HistogramCountsMatchBruteForceBinning) {
  const PointCloud c = synthetic_tunnel(0, 6, 1, false, 20000);
  const AxisResult a = straight_axis(6);
  SlideImageConfig cfg;
  cfg.blur = SlideImageConfig::Blur::None;
  cfg.normalize = false;
  cfg.max_radius_m = 1.2;
  for (PartitionSearch search : {PartitionSearch::OrientedBox3d, PartitionSearch::Rect2dVertical}) {
    cfg.search = search;
    const SlideImageSet set = make_slide_images(c, a, cfg);
    ASSERT_EQ(set.images.size(), 61u);
    const SlideImage& im = set.images[30];  // box centred at x = 3, 0.2 m long
    std::vector<float> expect(cfg.rot_bins * cfg.rad_bins, 0.0f);
    for (const auto& p : c.points) {
      if (std::abs(p.x() - 3.0) > 0.1 || std::abs(p.y()) > 1.2 || std::abs(p.z()) > 1.2) continue;
      const double r = std::hypot(p.y(), p.z());
      if (r >= 1.2) continue;
      double th = std::atan2(p.y(), -p.z());
      if (th < 0) th += 2 * M_PI;
      expect[int(th / (2 * M_PI / cfg.rot_bins)) * cfg.rad_bins + int(r / (1.2 / cfg.rad_bins))] += 1.0f;
    }
    EXPECT_EQ(im.histogram, expect);
  }
}

struct SlideCase {
  double shift_m;
  double roll_deg;
  bool facing_back;
};

class SlideExact : public ::testing::TestWithParam<SlideCase> {};

TEST_P(SlideExact, RecoversShiftAlongTheAxisAndRollWithinABin) {
  const SlideCase k = GetParam();
  const double len = 14.0;
  const PointCloud base_world = synthetic_tunnel(0, 26, 11);
  // The new scan sees [shift, shift + len] of the same tunnel from its own frame.
  Eigen::Isometry3d T_base_new = make_isometry(k.roll_deg * M_PI / 180, 0, 0, {k.shift_m, 0, 0});
  if (k.facing_back) T_base_new = make_isometry(0, 0, M_PI, {k.shift_m + len, 0, 0}) * make_isometry(k.roll_deg * M_PI / 180, 0, 0, {0, 0, 0});
  PointCloud base, seen;
  for (const auto& p : base_world.points)
    if (p.x() <= 16.0) base.points.push_back(p);
  const PointCloud other = synthetic_tunnel(k.shift_m, k.shift_m + len, 12);  // an independent sampling
  seen = transformed(other, T_base_new.inverse());
  // Axes: the base's along +x; the new scan's along its own +x (it walks forward from its origin).
  const AxisResult base_axis = straight_axis(16.0);
  const AxisResult new_axis = straight_axis(len);
  const SlideRegistrationResult r = register_slide(base, base_axis, seen, new_axis);
  ASSERT_TRUE(r.registered()) << r.message;
  EXPECT_EQ(r.status, SlideStatus::ok) << r.message << " confidence " << r.match.confidence;
  const PoseError e = pose_error(r.T_base_new, T_base_new);
  EXPECT_LT(e.translation_m, 0.10) << "one box spacing";
  EXPECT_LT(e.rotation_rad, 5.0 * M_PI / 180) << "one rotation bin";
  EXPECT_GT(r.match.confidence, 0.1);
  EXPECT_EQ(r.match.curve_d_m.size(), r.match.curve_score.size());
  EXPECT_GT(r.match.curve_d_m.size(), 50u);
}

INSTANTIATE_TEST_SUITE_P(Cases, SlideExact,
                         ::testing::Values(SlideCase{2.5, 0.0, false}, SlideCase{1.7, 12.0, false},
                                           SlideCase{0.0, -7.0, false}, SlideCase{3.1, 25.0, false},
                                           SlideCase{2.0, 4.0, true}));

TEST(SlideRegistration, FeaturelessStraightTubeIsAmbiguous) {
  const PointCloud base = synthetic_tunnel(0, 16, 21, true);
  const PointCloud seen = transformed(synthetic_tunnel(2.5, 16.5, 22, true), make_isometry(0, 0, 0, {-2.5, 0, 0}));
  const SlideRegistrationResult r = register_slide(base, straight_axis(16), seen, straight_axis(14));
  EXPECT_EQ(r.status, SlideStatus::ambiguous) << "confidence " << r.match.confidence;
}

TEST(SlideRegistration, NoAxisAndNoOverlapAreStatuses) {
  const PointCloud base = synthetic_tunnel(0, 10, 31, false, 20000);
  AxisResult none;
  none.status = AxisStatus::no_axis_found;
  EXPECT_EQ(register_slide(base, none, base, straight_axis(10)).status, SlideStatus::no_axis);
  SlideRegistrationConfig cfg;
  cfg.compare.min_overlap_m = 50.0;  // longer than either scan
  EXPECT_EQ(register_slide(base, straight_axis(10), base, straight_axis(10), cfg).status, SlideStatus::too_little_overlap);
  cfg = {};
  cfg.images.rot_bins = 2;
  EXPECT_THROW(register_slide(base, straight_axis(10), base, straight_axis(10), cfg), Error);
}

namespace {
/// Image sets of n images whose every rotation row holds its mass at one radial bin: a random profile
/// along the axis that repeats after half a turn (a section symmetric about its centre) but for a
/// small asymmetry. `roll_bins` rotates every image (a'[t] = a[t - roll]).
SlideImageSet profile_images(int n, int roll_bins, std::uint64_t seed) {
  SlideImageSet set;
  set.rot_bins = 72, set.rad_bins = 24, set.box_spacing_m = 0.1, set.box_length_m = 0.2, set.max_radius_m = 2.4;
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> rho(6, 17);
  for (int i = 0; i < n; ++i) {
    SlideImage im;
    im.s_m = 0.1 * i, im.valid = true, im.point_count = 1000;
    im.histogram.assign(72 * 24, 0.0f);
    std::vector<int> half(36);
    for (int& r : half) r = rho(rng);
    for (int t = 0; t < 72; ++t) {
      const int r = half[t % 36] + (t >= 36 && t % 9 == 0 ? 2 : 0);  // the asymmetry: 4 rows differ by 2 bins
      im.histogram[((t + roll_bins) % 72) * 24 + r] = 1.0f;
    }
    set.images.push_back(std::move(im));
  }
  return set;
}
}  // namespace

TEST(SlideCompare, HullProfileAndItsDifferenceByHand) {
  // 8 rotation rows x 4 radial bins. Rows 0-5 hold unit mass at radial bin t % 4 (profile t % 4 + 0.5);
  // row 6 holds 0.1 (under a quarter of the mean row mass 6.1 / 8 = 0.76: unknown), row 7 nothing.
  std::vector<float> a(8 * 4, 0.0f);
  for (int t = 0; t < 6; ++t) a[t * 4 + t % 4] = 1.0f;
  a[6 * 4 + 3] = 0.1f;
  const std::vector<double> p = hull_profile(a, 8, 4);
  ASSERT_EQ(p.size(), 8u);
  for (int t = 0; t < 6; ++t) EXPECT_DOUBLE_EQ(p[t], t % 4 + 0.5) << t;
  EXPECT_TRUE(std::isnan(p[6]) && std::isnan(p[7]));
  // Two occupied rows split 1:3 between bins 0 and 2: mean radius 0.25 * 0.5 + 0.75 * 2.5 = 2.0.
  std::vector<float> b(8 * 4, 0.0f);
  for (int t = 0; t < 8; ++t) b[t * 4 + 0] = 0.25f, b[t * 4 + 2] = 0.75f;
  const std::vector<double> q = hull_profile(b, 8, 4);
  for (double v : q) EXPECT_DOUBLE_EQ(v, 2.0);
  // Rows 0-5 in common: |0.5-2|, |1.5-2|, |2.5-2|, |3.5-2|, |0.5-2|, |1.5-2| = 1.5 + 0.5 + 0.5 + 1.5 + 1.5 + 0.5
  // = 6, over 4 (the cap) x 6 rows.
  EXPECT_DOUBLE_EQ(profile_difference(p, q), 6.0 / 24.0);
  EXPECT_DOUBLE_EQ(image_difference(a, b, 8, 4, SlideMetric::Profile), 6.0 / 24.0);
  // Shifted by 2 rows, a's rows 0-5 land on 2-7 (b is uniform: the same differences).
  EXPECT_DOUBLE_EQ(profile_difference(p, q, 2), 6.0 / 24.0);
  // Fewer than a quarter of the rows in common: NaN.
  std::vector<double> sparse(8, std::numeric_limits<double>::quiet_NaN());
  sparse[0] = 1.0;
  EXPECT_TRUE(std::isnan(profile_difference(sparse, q)));
}

TEST(SlideCompare, ReversedSetsProfilesAreTheMirroredProfilesAndMayBeGiven) {
  // Oracle: hull_profile on each image of the reversed set itself, at every compared level, bit for bit
  // (NaN where the row is unknown); and the comparison with the profiles given equals the one that
  // computes them.
  const PointCloud c = synthetic_tunnel(0, 8, 1, false, 30000);
  const AxisResult a = straight_axis(8);
  const SlideImageSet set = make_slide_images(c, a, SlideImageConfig{});
  const SlideImageSet back = reversed_slide_images(set);
  const int levels = compared_levels(set, back);
  ASSERT_GT(levels, 1);
  const HullProfiles mirrored = reversed_hull_profiles(hull_profiles(set, levels));
  ASSERT_EQ(mirrored.of.size(), back.images.size());
  std::size_t rows = 0;
  for (std::size_t i = 0; i < back.images.size(); ++i) {
    if (!back.images[i].valid) {
      EXPECT_TRUE(mirrored.of[i].empty());
      continue;
    }
    ASSERT_EQ(mirrored.of[i].size(), std::size_t(levels));
    for (int l = 0; l < levels; ++l) {
      const std::vector<double> own = hull_profile(back.images[i].at_level(l), back.rot_bins, back.rad_bins);
      const std::vector<double>& got = mirrored.of[i][std::size_t(l)];
      ASSERT_EQ(got.size(), own.size());
      for (std::size_t t = 0; t < own.size(); ++t, ++rows) {
        if (std::isnan(own[t])) EXPECT_TRUE(std::isnan(got[t])) << i << " " << l << " " << t;
        else EXPECT_EQ(got[t], own[t]) << i << " " << l << " " << t;
      }
    }
  }
  EXPECT_GT(rows, 1000u);
  const HullProfiles base_p = hull_profiles(set, levels);
  const SlideMatch own = compare_slide_images(set, back, SlideCompareConfig{});
  const SlideMatch given = compare_slide_images(set, back, SlideCompareConfig{}, &base_p, &mirrored);
  ASSERT_EQ(own.found, given.found);
  EXPECT_EQ(own.d_m, given.d_m);
  EXPECT_EQ(own.score, given.score);
  EXPECT_EQ(own.curve_score, given.curve_score);
  // Profiles of other sets are refused.
  const HullProfiles short_p = hull_profiles(set, levels - 1);
  EXPECT_THROW(compare_slide_images(set, back, SlideCompareConfig{}, &short_p, &mirrored), Error);
}

TEST(SlideCompare, RollWindowExcludesTheHalfTurnOfASymmetricSection) {
  // The new images are the base's rotated by 190 degrees: the roll back, -190 = 170 degrees, matches
  // them exactly, and -10 degrees all but the asymmetric rows. Searched over the full circle the roll is
  // 170 degrees; within the default 45-degree window (gravity known) it must be the upright -10.
  const SlideImageSet base = profile_images(40, 0, 11), rolled = profile_images(40, 38, 11);
  SlideCompareConfig full;
  full.max_roll_deg = 180;
  for (const SlideCompareConfig& cfg : {full, SlideCompareConfig{}}) {
    const SlideMatch m = compare_slide_images(base, rolled, cfg);
    ASSERT_TRUE(m.found);
    EXPECT_EQ(m.offset, 0);
    ASSERT_FALSE(m.groups.empty());
    const double expect = cfg.max_roll_deg >= 180 ? 170.0 : -10.0;
    for (const ThetaGroup& g : m.groups) EXPECT_NEAR(g.theta_rad * 180 / M_PI, expect, 2.5) << cfg.max_roll_deg;
  }
  SlideCompareConfig bad;
  bad.max_roll_deg = 0;
  EXPECT_THROW(compare_slide_images(base, rolled, bad), Error);
}

TEST(SlideRegistration, HypothesesThatTurnGravityOverAreDropped) {
  // The new scan is upside down (rolled 180 degrees about the axis) but both declare gravity -z, as a
  // scanner mounted upside down without --gravity would. Searched over the full circle, the images
  // match at theta = 180 degrees and Algorithm 5 finds the true transform, which turns gravity over:
  // the tilt gate drops it, and every hypothesis left keeps gravity within 45 degrees. With the gate
  // off (max_tilt_deg 180) the same pair registers at the truth. (gravity_mismatch, when nothing is
  // left, is a status of the command's JSON.)
  const PointCloud base = synthetic_tunnel(0, 16, 41);
  const Eigen::Isometry3d T_base_new = make_isometry(M_PI, 0, 0, {2.0, 0, 0});
  const PointCloud seen = transformed(synthetic_tunnel(2.0, 14.0, 42), T_base_new.inverse());
  SlideRegistrationConfig cfg;
  cfg.compare.max_roll_deg = 180;
  const SlideRegistrationResult r = register_slide(base, straight_axis(16), seen, straight_axis(12), cfg);
  for (const SlideHypothesis& h : r.hypotheses)
    EXPECT_GE((h.T_base_new.linear() * Eigen::Vector3d::UnitZ()).z(), std::cos(M_PI / 4) - 1e-9) << h.d_m;
  EXPECT_GT(pose_error(r.T_base_new, T_base_new).rotation_rad, M_PI / 2);
  cfg.max_tilt_deg = 180;
  const SlideRegistrationResult off = register_slide(base, straight_axis(16), seen, straight_axis(12), cfg);
  ASSERT_TRUE(off.registered()) << off.message;
  const PoseError e = pose_error(off.T_base_new, T_base_new);
  EXPECT_LT(e.translation_m, 0.10);
  EXPECT_LT(e.rotation_rad, 5.0 * M_PI / 180);
}

// --- Verification --------------------------------------------------------------------------------

#include "registration/verification.hpp"
#include <Eigen/Eigenvalues>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

namespace {
/// The plane z = 0 sampled on a square grid of `step` over [-1, 1]^2.
PointCloud grid_plane(double step) {
  PointCloud c;
  const int n = static_cast<int>(std::lround(2.0 / step));
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) c.points.emplace_back(float(-1 + i * step), float(-1 + j * step), 0.0f);
  return c;
}
}  // namespace

TEST(Verification, ScoresResidualsAnalytically) {
  // A 1 cm grid; sample points at cell centres (0.71 cm from the grid, well inside 3c) lifted off the
  // plane by h: the residual is h, so the score is 1 - min(h^2, c^2) / c^2.
  const PointCloud base = grid_plane(0.01);
  const SurfacePlanes index(base);
  const double c = 0.02;
  for (double h : {0.0, 0.01, 0.015, 0.05}) {
    std::vector<Eigen::Vector3f> sample;
    for (int i = -5; i < 5; ++i)
      for (int j = -5; j < 5; ++j) sample.emplace_back(0.1f * i + 0.005f, 0.1f * j + 0.005f, float(h));
    const double expected = h < 3 * c ? 1.0 - std::min(h * h, c * c) / (c * c) : 0.0;
    EXPECT_NEAR(plane_fit_quality(index, sample, Eigen::Isometry3d::Identity(), c), expected, 1e-4) << h;
    // The nearest grid point's cached plane is the same plane z = 0.
    EXPECT_NEAR(plane_fit_quality(index, sample, Eigen::Isometry3d::Identity(), c, {FitWeighting::Points, false, true}),
                expected, 1e-4)
        << h;
  }
  // Area weighting (each point by its squared range from the new sensor, the sample frame's origin):
  // two points that land on the plane (at cell centres once moved by T) and two that miss it by 0.5 m.
  // Per point 0.5; by area the fitting points' share of the squared ranges.
  const std::vector<Eigen::Vector3f> sample = {{0.4f, 0, 0}, {-0.9f, 0, 0}, {-0.5f, 0, 0.5f}, {0.45f, 0, 0.5f}};
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.505, 0.005, 0);
  const double w_fit = 0.4 * 0.4 + 0.9 * 0.9, w_miss = 0.5 * 0.5 * 2 + 0.45 * 0.45 + 0.5 * 0.5;
  EXPECT_NEAR(plane_fit_quality(index, sample, T, c), 0.5, 1e-4);
  EXPECT_NEAR(plane_fit_quality(index, sample, T, c, {FitWeighting::Area, false}), w_fit / (w_fit + w_miss), 1e-4);
}

TEST(Verification, CachedPlanesAreThePlanesOfTheTenNearestPoints) {
  // Oracle: brute-force 10 nearest points and their PCA, against SurfacePlanes' cached planes, asked
  // for from many threads at once (each plane is computed once and must come out the same).
  const PointCloud base = room(3, 3000);
  const SurfacePlanes planes(base);
  std::vector<SurfacePlanes::Plane> got(base.size());
  tbb::parallel_for(std::size_t{0}, 4 * base.size(), [&](std::size_t k) {
    const std::size_t i = k % base.size();
    const SurfacePlanes::Plane p = planes.plane(i);
    if (k < base.size()) got[i] = p;
  });
  for (std::size_t i = 0; i < base.size(); i += 37) {
    std::vector<std::pair<double, std::size_t>> d;
    for (std::size_t j = 0; j < base.size(); ++j) d.emplace_back((base.points[j] - base.points[i]).cast<double>().squaredNorm(), j);
    std::partial_sort(d.begin(), d.begin() + 10, d.end());
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int k = 0; k < 10; ++k) mean += base.points[d[k].second].cast<double>() / 10.0;
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (int k = 0; k < 10; ++k) {
      const Eigen::Vector3d v = base.points[d[k].second].cast<double>() - mean;
      C += v * v.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    const SurfacePlanes::Plane p = planes.plane(i);
    ASSERT_TRUE(p.valid);
    EXPECT_LT((p.mean - mean).norm(), 1e-6) << i;
    EXPECT_GT(std::abs(p.normal.dot(es.eigenvectors().col(0))), 1.0 - 1e-6) << i;
    EXPECT_NEAR(p.reach2, d[9].first, 1e-6 * d[9].first) << i;  // the tree computes in float
    EXPECT_EQ(got[i].mean, p.mean) << i;
    EXPECT_EQ(got[i].normal, p.normal) << i;
  }
}

TEST(Verification, SparseBaseIsNoEvidenceAgainstAnAlignment) {
  // The base sampled at 10 cm (far from its sensor): sample points on its plane at cell centres lie
  // 7 cm from the nearest base point, beyond 3c = 6 cm. Plain scoring calls them misses (score 0); with
  // sparse_base_hits they are judged by their residual, 0 on the plane. Points 1 cm above the plane
  // then score 1 - 0.25; points 7 cm off a 1 cm grid (dense base) still miss.
  const PointCloud sparse = grid_plane(0.10);
  const SurfacePlanes index(sparse);
  const double c = 0.02;
  for (double h : {0.0, 0.01}) {
    std::vector<Eigen::Vector3f> sample;
    for (int i = -5; i < 5; ++i)
      for (int j = -5; j < 5; ++j) sample.emplace_back(0.1f * i + 0.05f, 0.1f * j + 0.05f, float(h));
    const auto I = Eigen::Isometry3d::Identity();
    EXPECT_NEAR(plane_fit_quality(index, sample, I, c), 0.0, 1e-9) << h;
    EXPECT_NEAR(plane_fit_quality(index, sample, I, c, {FitWeighting::Points, true}), 1.0 - h * h / (c * c), 1e-4) << h;
  }
  const PointCloud dense = grid_plane(0.01);
  const SurfacePlanes dense_index(dense);
  const std::vector<Eigen::Vector3f> off = {{0.005f, 0.005f, 0.07f}, {-0.305f, 0.215f, 0.07f}};
  EXPECT_NEAR(plane_fit_quality(dense_index, off, Eigen::Isometry3d::Identity(), c, {FitWeighting::Points, true}), 0.0, 1e-9);
  // With cached planes the spacing is the nearest grid point's own: its 10th neighbour at 20 cm on the
  // 10 cm grid (spacing 11.2 cm, so cell centres 7.1 cm away hit), at 2 cm on the 1 cm grid (1.1 cm:
  // points 7 cm off still miss).
  for (double h : {0.0, 0.01}) {
    std::vector<Eigen::Vector3f> sample;
    for (int i = -5; i < 5; ++i)
      for (int j = -5; j < 5; ++j) sample.emplace_back(0.1f * i + 0.05f, 0.1f * j + 0.05f, float(h));
    EXPECT_NEAR(plane_fit_quality(index, sample, Eigen::Isometry3d::Identity(), c, {FitWeighting::Points, true, true}),
                1.0 - h * h / (c * c), 1e-4)
        << h;
  }
  EXPECT_NEAR(plane_fit_quality(dense_index, off, Eigen::Isometry3d::Identity(), c, {FitWeighting::Points, true, true}),
              0.0, 1e-9);
}

TEST(Verification, OnePassGivesTheSelectionAndThePerPointFit) {
  // The analytic cases above, both scores from one pass. On the 10 cm grid with points 1 cm above it
  // (cell centres, 7 cm from the nearest base point): sparse hits score 1 - 0.25, the plain per-point
  // score calls them misses (0). On the 1 cm grid, area weighting: two points fit, two miss by 0.5 m.
  const double c = 0.02;
  const PointCloud sparse = grid_plane(0.10);
  const SurfacePlanes sparse_index(sparse);
  std::vector<Eigen::Vector3f> lifted;
  for (int i = -5; i < 5; ++i)
    for (int j = -5; j < 5; ++j) lifted.emplace_back(0.1f * i + 0.05f, 0.1f * j + 0.05f, 0.01f);
  const auto I = Eigen::Isometry3d::Identity();
  for (bool cached : {false, true}) {
    const PlaneFitScores s = plane_fit_scores(sparse_index, lifted, I, c, {FitWeighting::Points, true, cached});
    EXPECT_NEAR(s.selection, 0.75, 1e-4) << cached;
    EXPECT_NEAR(s.per_point, 0.0, 1e-9) << cached;
  }
  const PointCloud dense = grid_plane(0.01);
  const SurfacePlanes index(dense);
  const std::vector<Eigen::Vector3f> sample = {{0.4f, 0, 0}, {-0.9f, 0, 0}, {-0.5f, 0, 0.5f}, {0.45f, 0, 0.5f}};
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.505, 0.005, 0);
  const double w_fit = 0.4 * 0.4 + 0.9 * 0.9, w_miss = 0.5 * 0.5 * 2 + 0.45 * 0.45 + 0.5 * 0.5;
  const PlaneFitScores s = plane_fit_scores(index, sample, T, c, {FitWeighting::Area, true});
  EXPECT_NEAR(s.selection, w_fit / (w_fit + w_miss), 1e-4);
  EXPECT_NEAR(s.per_point, 0.5, 1e-4);
}

TEST(Verification, ScoresOfASampleInPartsAddUp) {
  // A quarter (polish_sample) and the rest (polish_sample_rest) partition the sample; their sums add
  // up to the whole sample's scores. The sample: cell centres at heights 0-5 cm above a 1 cm grid plane
  // (some fit, some miss beyond 3c), at varying ranges from the sensor (the area weights differ).
  const PointCloud base = grid_plane(0.01);
  const SurfacePlanes index(base);
  const double c = 0.02;
  std::vector<Eigen::Vector3f> sample;
  for (int i = 0; i < 61; ++i) sample.emplace_back(-0.9f + 0.03f * i + 0.005f, 0.005f, 0.001f * float(i % 7) * 8.0f);
  const std::vector<Eigen::Vector3f> quarter = polish_sample(sample), rest = polish_sample_rest(sample);
  ASSERT_EQ(quarter.size() + rest.size(), sample.size());
  const auto I = Eigen::Isometry3d::Identity();
  const PlaneFitOptions area{FitWeighting::Area, true};
  PlaneFitSums parts = plane_fit_sums(index, quarter, I, c, area);
  parts += plane_fit_sums(index, rest, I, c, area);
  EXPECT_EQ(parts.points, sample.size());
  EXPECT_NEAR(parts.scores(c).selection, plane_fit_quality(index, sample, I, c, area), 1e-12);
  EXPECT_NEAR(parts.scores(c).per_point, plane_fit_quality(index, sample, I, c), 1e-12);
  // Not a trivial case: some points miss, so the score is strictly between 0 and 1.
  EXPECT_GT(parts.scores(c).per_point, 0.1);
  EXPECT_LT(parts.scores(c).per_point, 0.9);
}

TEST(Verification, ALaterCandidateMustFitClearlyBetter) {
  // By hand, margin 0.02: 0.53 beats 0.50 (by 0.03), 0.52 does not beat 0.53, 0.56 beats 0.53.
  EXPECT_EQ(choose_clearly_better({0.50, 0.51, 0.53, 0.52, 0.56}), 4u);
  EXPECT_EQ(choose_clearly_better({0.50, 0.51, 0.53, 0.52, 0.545}), 2u);
  // A chain of small gains displaces nothing: each is within the margin of the first.
  EXPECT_EQ(choose_clearly_better({0.60, 0.61, 0.615, 0.619}), 0u);
  EXPECT_EQ(choose_clearly_better({0.60, 0.70}, 0.2), 0u);
  EXPECT_EQ(choose_clearly_better({}), 0u);
}

TEST(Verification, TurnsAroundIsAYawOfMoreThanAQuarterTurnAboutGravity) {
  for (double yaw_deg : {0.0, 60.0, 89.0, -89.0, 91.0, -120.0, 180.0}) {
    const bool expect = std::abs(yaw_deg) > 90;
    EXPECT_EQ(turns_around(make_isometry(0, 0, yaw_deg * M_PI / 180, {3, 1, 0})), expect) << yaw_deg;
    // Tilted by 10 degrees of roll and pitch, still decided by the yaw.
    EXPECT_EQ(turns_around(make_isometry(0.17, -0.17, yaw_deg * M_PI / 180, {0, 0, 0})), expect) << yaw_deg;
    // With gravity along -x, the turn about gravity is a rotation about x.
    EXPECT_EQ(turns_around(make_isometry(yaw_deg * M_PI / 180, 0, 0, {0, 0, 0}), -Eigen::Vector3d::UnitX()), expect)
        << yaw_deg;
  }
}

/// Two independent samples of the same room: the base, and a new sample moved by T_true^-1; T0 starts
/// 4 cm and 1.5 degrees off T_true.
struct RoomPolishCase {
  PointCloud base = room(5, 60000);
  SurfacePlanes index{base};
  Eigen::Isometry3d T_true = make_isometry(0.05, -0.02, 0.3, {0.4, -0.2, 0.1});
  std::vector<Eigen::Vector3f> sample = [this] {
    std::vector<Eigen::Vector3f> out;
    for (const auto& p : transformed(room(6, 4000), T_true.inverse()).points) out.push_back(p);
    return out;
  }();
  Eigen::Isometry3d T0 = make_isometry(0.015, -0.01, 0.02, {0.03, -0.02, 0.015}) * T_true;
};

TEST(Verification, PolishConvergesOnIndependentSamplesAndLeavesFreeDirectionsAlone) {
  // Two independent samples of the same room: the new one moved by T_true^-1, the polish started 4 cm
  // and 1.5 degrees off T_true must land within 5 mm and 0.2 degrees of it.
  const RoomPolishCase rc;
  const Eigen::Isometry3d T = polish_alignment(rc.index, rc.sample, rc.T0, 0.05, 8);
  const PoseError e = pose_error(T, rc.T_true);
  EXPECT_LT(e.translation_m, 0.005);
  EXPECT_LT(e.rotation_rad, 0.2 * M_PI / 180);
  EXPECT_GT(pose_error(rc.T0, rc.T_true).translation_m, 0.03);
  // A featureless tube along x: a 30 cm offset along the axis is invisible to the planes. The damped
  // steps must leave it (no drift beyond 2 cm), while a 3 cm lateral offset is corrected.
  const PointCloud t = tube(false);
  const SurfacePlanes tube_index(t);
  std::vector<Eigen::Vector3f> tube_sample;
  for (std::size_t i = 0; i < t.size(); i += 10) tube_sample.push_back(t.points[i]);
  Eigen::Isometry3d T1 = Eigen::Isometry3d::Identity();
  T1.translation() = Eigen::Vector3d(0.30, 0.03, 0.0);
  const Eigen::Isometry3d Tt = polish_alignment(tube_index, tube_sample, T1, 0.05, 8);
  EXPECT_NEAR(Tt.translation().x(), 0.30, 0.02);
  EXPECT_LT(std::abs(Tt.translation().y()), 0.005);
}

TEST(Verification, PolishInTwoHalvesIsThePolishInOneAndReportsItsFit) {
  // Slide verification polishes in two halves (polish_prune): steps taken in two runs must be the
  // steps of one run, unless the first run converged (two steps and six here: this start needs more
  // than two). The reported fit is 1 - the mean capped squared residual: high at the truth, lower
  // 30 cm off it, within [0, 1].
  const RoomPolishCase rc;
  double fit_half = -1.0;
  bool converged = true;
  const Eigen::Isometry3d half =
      polish_alignment(rc.index, rc.sample, rc.T0, 0.05, 2, &fit_half, &converged);
  ASSERT_FALSE(converged);
  const Eigen::Isometry3d two = polish_alignment(rc.index, rc.sample, half, 0.05, 6);
  const Eigen::Isometry3d one = polish_alignment(rc.index, rc.sample, rc.T0, 0.05, 8);
  EXPECT_TRUE(two.matrix() == one.matrix()) << (two.matrix() - one.matrix()).norm();
  double fit_true = -1.0, fit_off = -1.0;
  polish_alignment(rc.index, rc.sample, rc.T_true, 0.05, 1, &fit_true);
  Eigen::Isometry3d off = rc.T_true;
  off.translation() += Eigen::Vector3d(0.3, 0.0, 0.0);
  polish_alignment(rc.index, rc.sample, off, 0.05, 1, &fit_off);
  EXPECT_GT(fit_true, 0.9);
  EXPECT_LT(fit_off, fit_true - 0.3);
  EXPECT_GE(fit_off, 0.0);
  EXPECT_GT(fit_half, fit_off);
  EXPECT_LE(fit_half, 1.0);
}

TEST(Verification, ScoresAndPolishAreTheSameOnAnyNumberOfThreads) {
  // The per-point terms are computed side by side and summed in the sample's order: one thread and
  // two give the same bits.
  const RoomPolishCase rc;
  const PlaneFitOptions area{FitWeighting::Area, true};
  auto run_with = [&](int threads) {
    tbb::global_control gc(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
    const PlaneFitSums s = plane_fit_sums(rc.index, rc.sample, rc.T0, 0.02, area);
    const Eigen::Matrix4d T = polish_alignment(rc.index, rc.sample, rc.T0, 0.05, 8).matrix();
    return std::make_tuple(s.cost, s.weight, s.plain_cost, T);
  };
  const auto a = run_with(1), b = run_with(2);
  EXPECT_EQ(std::get<0>(a), std::get<0>(b));
  EXPECT_EQ(std::get<1>(a), std::get<1>(b));
  EXPECT_EQ(std::get<2>(a), std::get<2>(b));
  EXPECT_TRUE(std::get<3>(a) == std::get<3>(b));
  EXPECT_GT(std::get<0>(a), 0.0);
}

// --- NDT and Fusion -----------------------------------------------------------------------------

#include "registration/fusion.hpp"
#include "registration/ndt.hpp"

namespace {
/// The range from `o` along unit direction `d` to the inside of the box [lo, hi] (o inside).
double box_range(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  double t = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    if (d[k] > 1e-12) t = std::min(t, (hi[k] - o[k]) / d[k]);
    if (d[k] < -1e-12) t = std::min(t, (lo[k] - o[k]) / d[k]);
  }
  return t;
}

/// A 360-degree scan of the inside of the box [lo, hi] from `o` (rays uniform on the sphere), in the
/// scan frame whose origin is `o` unless `origin_in_frame`, where the points stay in the box's frame and
/// the sensor origin says where `o` is.
PointCloud box_scan(const Eigen::Vector3d& o, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, std::uint64_t seed,
                    int n = 60000, bool origin_in_frame = false) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 1);
  PointCloud c;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    const Eigen::Vector3d p = o + box_range(o, d, lo, hi) * d;
    c.points.push_back((origin_in_frame ? p : Eigen::Vector3d(p - o)).cast<float>());
  }
  if (origin_in_frame) c.sensor_origin = o.cast<float>();
  return c;
}
}  // namespace

TEST(FreeSpace, ASameScanAgreesAndAShiftedOneViolatesAsARayCastSays) {
  const Eigen::Vector3d lo(-5, -3, -1.5), hi(5, 3, 1.5);
  const PointCloud base = box_scan(Eigen::Vector3d::Zero(), lo, hi, 1);
  const PointCloud other = box_scan(Eigen::Vector3d::Zero(), lo, hi, 2);  // independent rays
  const RangeImage image(base);
  EXPECT_GT(image.occupied_pixels(), 1000u);
  std::vector<Eigen::Vector3f> sample(other.points.begin(), other.points.begin() + 5000);
  const double margin = 0.05;
  const FreeSpaceCount same = free_space_violations(image, sample, Eigen::Isometry3d::Identity(), margin);
  EXPECT_GT(same.tested, 4900u);
  EXPECT_LT(same.fraction(), 0.002);
  // Moved by 2 m along x: the oracle casts each moved point's ray against the box itself.
  for (const Eigen::Vector3d shift : {Eigen::Vector3d(2, 0, 0), Eigen::Vector3d(0, -1, 0.5)}) {
    const Eigen::Isometry3d T{Eigen::Translation3d(shift)};
    std::size_t expected = 0;
    for (const auto& pf : sample) {
      const Eigen::Vector3d p = T * pf.cast<double>();
      expected += p.norm() < box_range(Eigen::Vector3d::Zero(), p.normalized(), lo, hi) - margin - 0.1;
    }
    const FreeSpaceCount moved = free_space_violations(image, sample, T, margin);
    EXPECT_GT(double(expected) / double(sample.size()), 0.02) << shift.transpose();
    EXPECT_NEAR(moved.fraction(), double(expected) / double(sample.size()), 0.03) << shift.transpose();
  }
}

TEST(FreeSpace, ScoreIsBothWaysAndUsesTheSensorOrigin) {
  const Eigen::Vector3d lo(-6, -2, -1.2), hi(6, 2, 1.8);
  const Eigen::Vector3d o_base(-1.5, 0.3, 0), o_new(1.5, -0.2, 0.1);
  // Scans in their own frames; the truth maps new into base by the offset of the sensors.
  const PointCloud base = box_scan(o_base, lo, hi, 3), cloud_new = box_scan(o_new, lo, hi, 4);
  const Eigen::Isometry3d truth{Eigen::Translation3d(o_new - o_base)};
  const RangeImage bi(base), ni(cloud_new);
  const auto bs = verification_sample(base), ns = verification_sample(cloud_new);
  const FreeSpaceScore right = free_space_score(bi, bs, ni, ns, truth, 0.05);
  EXPECT_LT(right.violation, 0.005);
  // Turned round about z (a reversed alignment of a box-shaped corridor): the off-centre sensors make
  // walls land in each other's open space.
  const Eigen::Isometry3d reversed = truth * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ());
  const FreeSpaceScore wrong = free_space_score(bi, bs, ni, ns, reversed, 0.05);
  EXPECT_GT(wrong.violation, 0.02);
  EXPECT_GT(wrong.new_in_base.violations, 0u);
  EXPECT_GT(wrong.base_in_new.violations, 0u);
  // The same base with its points in the box's frame and VIEWPOINT-style sensor origin: the rays start
  // there, so the same alignment (now o_new - 0 = the new sensor in the box frame) agrees.
  const PointCloud base_world = box_scan(o_base, lo, hi, 3, 60000, true);
  const RangeImage bw(base_world);
  EXPECT_LT((bw.origin() - o_base).norm(), 1e-6);
  const Eigen::Isometry3d truth_world{Eigen::Translation3d(o_new)};
  EXPECT_LT(free_space_violations(bw, ns, truth_world, 0.05).fraction(), 0.005);
  // Seen from the sensor, the ranges are those of the scan in its own frame.
  for (const Eigen::Vector3d d : {Eigen::Vector3d(1, 0.2, 0), Eigen::Vector3d(-0.3, 1, 0.4), Eigen::Vector3d(0.3, 0.2, -1)}) {
    const Eigen::Vector3d dir = d.normalized();
    EXPECT_NEAR(bw.nearest_range(o_base + 2.0 * dir), bi.nearest_range(2.0 * dir), 0.05);
    EXPECT_LE(bi.nearest_range(dir), box_range(o_base, dir, lo, hi) + 1e-3);
  }
}

TEST(FreeSpace, RanksTheTruthAboveAReversedAndASlidAlignmentOfACorridor) {
  // A closed corridor 8 m long: scans from 2.5 m apart, off the centre line. Slid by 2 m along it or
  // turned round, one scan's end wall lands in the other's open corridor.
  const Eigen::Vector3d lo(-4, -1, -1), hi(4, 1.2, 1.5);
  const Eigen::Vector3d o_base(-1.5, 0.2, 0), o_new(1, -0.3, 0.1);
  const PointCloud base = box_scan(o_base, lo, hi, 11), cloud_new = box_scan(o_new, lo, hi, 12);
  const RangeImage bi(base), ni(cloud_new);
  const auto bs = verification_sample(base), ns = verification_sample(cloud_new);
  const Eigen::Isometry3d truth{Eigen::Translation3d(o_new - o_base)};
  const Eigen::Isometry3d slid = Eigen::Translation3d(2, 0, 0) * truth;
  const Eigen::Isometry3d reversed = truth * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ());
  const double v_truth = free_space_score(bi, bs, ni, ns, truth, 0.05).violation;
  EXPECT_LT(v_truth, 0.005);
  EXPECT_GT(free_space_score(bi, bs, ni, ns, slid, 0.05).violation, v_truth + 0.005);
  EXPECT_GT(free_space_score(bi, bs, ni, ns, reversed, 0.05).violation, v_truth + 0.005);
}

TEST(FreeSpace, InvalidConfigThrows) {
  const PointCloud base = box_scan(Eigen::Vector3d::Zero(), Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(1, 1, 1), 5, 100);
  RangeImageConfig bad;
  bad.points_per_pixel = 0;
  EXPECT_THROW(RangeImage(base, bad), Error);
  bad = {};
  bad.max_resolution_rad = 0.0001;
  EXPECT_THROW(RangeImage(base, bad), Error);
}

TEST(Ndt, RecoversSmallPerturbationOnIndependentSamples) {
  const PointCloud a = room(41, 30000, 0.002);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> ang(-3 * M_PI / 180, 3 * M_PI / 180), tr(-0.15, 0.15);
  for (int trial = 0; trial < 3; ++trial) {
    const Eigen::Isometry3d T_true = make_isometry(ang(rng), ang(rng), ang(rng), {tr(rng), tr(rng), tr(rng)});
    const PointCloud b = transformed(room(42 + trial, 30000, 0.002), T_true.inverse());
    NdtConfig cfg;
    cfg.resolution_m = 0.5;
    const IcpResult r = align_ndt(a, b, Eigen::Isometry3d::Identity(), cfg);
    const PoseError e = pose_error(r.T_base_new, T_true);
    EXPECT_TRUE(r.converged) << r.status;
    EXPECT_LT(e.translation_m, 0.01) << "trial " << trial;
    EXPECT_LT(e.rotation_rad, 0.2 * M_PI / 180) << "trial " << trial;
  }
  NdtConfig bad;
  bad.outlier_ratio = 1.5;
  EXPECT_THROW(align_ndt(a, a, Eigen::Isometry3d::Identity(), bad), Error);
}

class FusionRefine : public ::testing::TestWithParam<RefineMethod> {};

TEST_P(FusionRefine, RefinesTheSlideAnswerOnTheOverlap) {
  const double len = 14.0;
  const Eigen::Isometry3d T_true = make_isometry(3 * M_PI / 180, 1 * M_PI / 180, 2 * M_PI / 180, {2.4, 0.05, -0.03});
  PointCloud base;
  for (const auto& p : synthetic_tunnel(0, 16, 51).points) base.points.push_back(p);
  const PointCloud seen = transformed(synthetic_tunnel(2.4, 2.4 + len, 52), T_true.inverse());
  // The new scan's axis, as its detector would see it: the tunnel's centre line in its own frame.
  const AxisResult new_axis = straight_axis(len, T_true.inverse() * make_isometry(0, 0, 0, {2.4, 0, 0}));
  FusionConfig cfg;
  cfg.refine = GetParam();
  const FusionResult r = register_fusion(base, straight_axis(16), seen, new_axis, cfg);
  ASSERT_TRUE(r.registered()) << r.message;
  EXPECT_TRUE(r.refinement_accepted) << r.message;
  const PoseError e_slide = pose_error(r.T_base_new_slide, T_true);
  const PoseError e = pose_error(r.T_base_new, T_true);
  EXPECT_LT(e.translation_m, 0.03) << "slide alone: " << e_slide.translation_m;
  EXPECT_LT(e.rotation_rad, 0.5 * M_PI / 180);
  EXPECT_GT(r.overlap_new_points, 100u);
  if (GetParam() == RefineMethod::Icp) {  // NDT's cells smooth the 16 cm ribs away; ICP's Hessian sees them
    EXPECT_FALSE(r.degeneracy.degenerate_along_axis) << "the ribs fix the position along the axis";
  }
}

INSTANTIATE_TEST_SUITE_P(Methods, FusionRefine, ::testing::Values(RefineMethod::Icp, RefineMethod::Ndt));

// --- the command line and simulated ground truth --------------------------------------------------

#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <tuple>

#include <unistd.h>

#include "geometry/io/cloud_io.hpp"
#include "geometry/io/poses.hpp"
#include "geometry/voxel_grid.hpp"
#include "registration/register_pair.hpp"

namespace {

struct CliRun {
  int code = -1;
  std::string out;
};

CliRun run(const std::string& args) {
  CliRun r;
  const std::string cmd = std::string(SLIDEMAP_BINARY) + " " + args + " 2>/dev/null";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  char buf[4096];
  std::size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

/// Thesis metric: mean distance between the new scan's points moved by the estimate and by the truth.
double mean_point_error(const PointCloud& cloud, const Eigen::Isometry3d& est, const Eigen::Isometry3d& truth) {
  double sum = 0.0;
  for (const auto& p : cloud.points) sum += (est * p.cast<double>() - truth * p.cast<double>()).norm();
  return cloud.empty() ? 0.0 : sum / double(cloud.size());
}

std::filesystem::path temp_dir(const std::string& name) {
  const auto dir = slidemap::testing::process_temp_root("registration") / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace

TEST(RegisterCommand, JsonContractOnSyntheticPairAndCleanErrors) {
  const auto dir = temp_dir("cli");
  const Eigen::Isometry3d T_true = make_isometry(2 * M_PI / 180, 0, 1.5 * M_PI / 180, {2.2, 0.04, 0.02});
  io::write_cloud((dir / "base.pcd").string(), synthetic_tunnel(0, 16, 61));
  io::write_cloud((dir / "new.pcd").string(), transformed(synthetic_tunnel(2.2, 16.2, 62), T_true.inverse()));
  const CliRun r = run("register " + (dir / "base.pcd").string() + " " + (dir / "new.pcd").string() + " --method fusion --json");
  ASSERT_EQ(r.code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["method"], "fusion");
  Eigen::Matrix4d M;
  for (int a = 0; a < 4; ++a)
    for (int b = 0; b < 4; ++b) M(a, b) = j["transform"][a][b].get<double>();
  EXPECT_LT(pose_error(Eigen::Isometry3d(M), T_true).translation_m, 0.05) << r.out.substr(0, 400);
  EXPECT_TRUE(j.contains("time_ms") && j["time_ms"].contains("total"));
  EXPECT_TRUE(j["slide"].contains("confidence") && j["refine"].contains("rmse_m") && j["degeneracy"].contains("eigenvalues"));
  // Bad input: exit 1 with the file named; usage errors: exit 2.
  EXPECT_EQ(run("register " + (dir / "missing.pcd").string() + " " + (dir / "new.pcd").string()).code, 1);
  EXPECT_EQ(run("register " + (dir / "base.pcd").string() + " " + (dir / "new.pcd").string() + " --set no.such.key=1").code, 2);
  EXPECT_EQ(run("register " + (dir / "base.pcd").string() + " " + (dir / "new.pcd").string() + " --method magic").code, 2);
  EXPECT_EQ(run("register " + (dir / "base.pcd").string() + " " + (dir / "new.pcd").string() + " --gravity 0,0,0").code, 2);
}

/// A simulated sequence (`slidemap simulate WORLD --out DIR ARGS`) and its ground-truth poses.
struct SimulatedRun {
  std::filesystem::path dir;
  std::vector<Eigen::Isometry3d> T_world;
  /// Scans i and i + 1, and the true T_i_(i+1).
  std::tuple<PointCloud, PointCloud, Eigen::Isometry3d> pair(std::size_t i) const {
    char a[64], b[64];
    std::snprintf(a, sizeof a, "scans/scan_%03zu.pcd", i);
    std::snprintf(b, sizeof b, "scans/scan_%03zu.pcd", i + 1);
    return {io::read_cloud((dir / a).string()).cloud, io::read_cloud((dir / b).string()).cloud,
            T_world[i].inverse() * T_world[i + 1]};
  }
};

SimulatedRun simulate_run(const std::string& world, const std::string& args) {
  SimulatedRun r;
  r.dir = temp_dir(world);
  const CliRun sim = run("simulate " + world + " --out " + r.dir.string() + " " + args);
  EXPECT_EQ(sim.code, 0) << sim.out;
  r.T_world = io::read_kitti_poses((r.dir / "poses_kitti.txt").string());
  return r;
}

/// Registers pair i of a simulated run with `method` and prints its point error against the truth.
struct SimulatedPair {
  PairResult result;
  double error_m = 0.0;
};
SimulatedPair register_simulated(const SimulatedRun& sim, std::size_t i, PairMethod method,
                                 const PairConfig& config = {}) {
  const auto [base, nw, truth] = sim.pair(i);
  SimulatedPair p;
  p.result = register_pair(base, nw, method, config);
  p.error_m = mean_point_error(nw, p.result.T_base_new, truth);
  std::printf("PAIR %zu %s %.3f m (%s, fit %.2f) %s\n", i, method_name(method), p.error_m, p.result.status.c_str(),
              p.result.verification_quality, p.result.message.c_str());
  return p;
}

TEST(SimulatedTunnel, FusionBeatsIcpAgainstGroundTruth) {
  const SimulatedRun sim = simulate_run("tunnel", "--scans 5 --forward --seed 7");
  ASSERT_EQ(sim.T_world.size(), 5u);
  PairConfig cfg;
  std::vector<double> fusion_err, icp_err, slide_err;
  for (std::size_t i = 0; i + 1 < sim.T_world.size(); ++i) {
    const auto [base, nw, truth] = sim.pair(i);
    const PairResult f = register_pair(base, nw, PairMethod::Fusion, cfg);
    fusion_err.push_back(mean_point_error(nw, f.T_base_new, truth));
    const PairResult icp = register_pair(base, nw, PairMethod::Icp, cfg);
    icp_err.push_back(mean_point_error(nw, icp.T_base_new, truth));
    const PairResult sl = register_pair(base, nw, PairMethod::Slide, cfg, std::nullopt, &f.base_axis, &f.new_axis);
    slide_err.push_back(mean_point_error(nw, sl.T_base_new, truth));
    std::printf("PAIR %zu fusion %.3f m (%s)  slide %.3f m  icp %.3f m\n", i, fusion_err.back(), f.status.c_str(),
                slide_err.back(), icp_err.back());
  }
  // Slide images alone (choosing among the curve's minima by the plane fit): issue #5 asks 90% of
  // pairs under 30 cm; measured 82% on the 22 pairs of seed 1 and 3 of these 4 (seed 7), which is what
  // this holds. The gap is in docs/registration.md.
  EXPECT_GE(std::count_if(slide_err.begin(), slide_err.end(), [](double e) { return e < 0.30; }), 3);
  std::vector<double> sorted = fusion_err;
  std::sort(sorted.begin(), sorted.end());
  const auto under = std::count_if(fusion_err.begin(), fusion_err.end(), [](double e) { return e < 0.10; });
  EXPECT_GE(under, 3) << "at least 3 of 4 forward pairs under 10 cm";
  EXPECT_LT(0.5 * (sorted[1] + sorted[2]), 0.05) << "median under 5 cm";
  std::vector<double> isorted = icp_err;
  std::sort(isorted.begin(), isorted.end());
  EXPECT_GT(0.5 * (isorted[1] + isorted[2]), 0.5) << "ICP from identity slides along the tunnel (the thesis's finding)";
}

TEST(SimulatedTunnel, SlideVerificationDoesNotTakeTheReversedScan) {
  // Seed 1's pair 1 -> 2 (the same scans as the full sequence's): scored as they are, the reversed
  // axis hypothesis (180 degrees, 3.2 m of mean point error) fits the base's planes better (0.67)
  // than the true offset's seed (0.63), which is a few cm off. Polished first, then scored at the
  // fine scale and by area, the true offset wins: slide alone must land under 30 cm.
  const SimulatedRun sim = simulate_run("tunnel", "--scans 3 --forward --seed 1");
  ASSERT_EQ(sim.T_world.size(), 3u);
  EXPECT_LT(register_simulated(sim, 1, PairMethod::Slide).error_m, 0.30);
}

TEST(SimulatedTunnel, SlidePolishDropsOnlyHypothesesThatCouldNotWin) {
  // Seed 1's pairs with the default polish_prune and without it: the same answer (under 30 cm of the
  // truth where the unpruned one is), and every hypothesis the pruning dropped either was not scored
  // in full without it either or fitted clearly worse than the answer there.
  const SimulatedRun sim = simulate_run("tunnel", "--scans 4 --forward --seed 1");
  ASSERT_EQ(sim.T_world.size(), 4u);
  std::size_t dropped = 0;
  for (std::size_t k = 0; k + 1 < sim.T_world.size(); ++k) {
    const auto [base, nw, truth] = sim.pair(k);
    PairConfig pruned, all;
    ASSERT_GT(pruned.fusion.slide.polish_prune, 0.0);
    all.fusion.slide.polish_prune = 0.0;
    const PairResult a = register_pair(base, nw, PairMethod::Slide, all);
    const PairResult b = register_pair(base, nw, PairMethod::Slide, pruned, std::nullopt, &a.base_axis, &a.new_axis);
    ASSERT_TRUE(a.slide && b.slide);
    EXPECT_TRUE(a.T_base_new.matrix() == b.T_base_new.matrix()) << k;
    if (mean_point_error(nw, a.T_base_new, truth) < 0.30) {
      EXPECT_LT(mean_point_error(nw, b.T_base_new, truth), 0.30) << k;
    }
    const SlideRegistrationResult &sa = *a.slide, &sb = *b.slide;
    ASSERT_EQ(sa.hypothesis_fit.size(), sb.hypothesis_fit.size());
    const double chosen = sa.hypothesis_fit[static_cast<std::size_t>(sa.hypothesis_chosen)];
    const std::size_t whole = *std::max_element(sa.hypothesis_fit_points.begin(), sa.hypothesis_fit_points.end());
    for (std::size_t h = 0; h < sa.hypothesis_fit.size(); ++h) {
      if (sb.hypothesis_fit_points[h] > 0) continue;  // not dropped
      ++dropped;
      if (sa.hypothesis_fit_points[h] == whole) {  // scored on the whole sample without the pruning
        EXPECT_LT(sa.hypothesis_fit[h], chosen - kClearlyBetterFit) << k << " hypothesis " << h;
      }
    }
  }
  EXPECT_GE(dropped, 1u);
}

TEST(SimulatedTunnel, FusionRefinesTheOtherSeedsOnlyWhenInDoubtIfAsked) {
  // Seed 1's pairs: by default every screened seed is refined; with refine_in_doubt_only the first
  // slide seed is the only trial when its refinement fits above confident_fit and the slide match is
  // not ambiguous, and every seed is refined otherwise. Both answers against the ground truth, and
  // at least one pair must take the single-trial path.
  const SimulatedRun sim = simulate_run("tunnel", "--scans 4 --forward --seed 1");
  ASSERT_EQ(sim.T_world.size(), 4u);
  int single = 0;
  for (std::size_t k = 0; k + 1 < sim.T_world.size(); ++k) {
    const auto [base, nw, truth] = sim.pair(k);
    PairConfig all, first;
    first.fusion.refine_in_doubt_only = true;
    const PairResult a = register_pair(base, nw, PairMethod::Fusion, all);
    const PairResult b = register_pair(base, nw, PairMethod::Fusion, first, std::nullopt, &a.base_axis, &a.new_axis);
    ASSERT_TRUE(a.registered && b.registered) << k << ": " << a.status << " / " << b.status;
    ASSERT_FALSE(b.trials.empty());
    EXPECT_GE(a.hypotheses_tried, 2u) << k;
    ASSERT_TRUE(b.slide.has_value());
    if (b.hypotheses_tried == 1) {  // only when the first seed's refinement was trusted
      EXPECT_NE(b.slide->status, SlideStatus::ambiguous) << k;
      EXPECT_TRUE(b.refinement_accepted) << k;
      EXPECT_GE(b.verification_quality, first.fusion.confident_fit) << k;
      ++single;
    } else {  // in doubt: every seed
      EXPECT_EQ(b.hypotheses_tried, a.hypotheses_tried) << k;
    }
    if (b.slide->status == SlideStatus::ambiguous) {
      EXPECT_EQ(b.hypotheses_tried, a.hypotheses_tried) << k;
    }
    EXPECT_LT(mean_point_error(nw, a.T_base_new, truth), 0.10) << k;
    EXPECT_LT(mean_point_error(nw, b.T_base_new, truth), 0.10) << k;
  }
  EXPECT_GE(single, 1);
}

TEST(SimulatedMine, CoarseGridNeedsTheOtherSeeds) {
  // The bench's mine pair 1 -> 2 on its common 0.1 m grid (simulate mine --scans 4 --seed 1): the
  // first slide seed refines to an alignment 2.9 m off (near no motion) that still fits 70 % of the
  // new scan per point; a later seed refines to the truth and fits clearly better. Every seed is
  // refined by default, so fusion lands under 10 cm.
  const SimulatedRun sim = simulate_run("mine", "--scans 4 --seed 1");
  ASSERT_EQ(sim.T_world.size(), 4u);
  const auto [base_full, nw_full, truth] = sim.pair(1);
  const PointCloud base = voxel_downsample(base_full, {0.1, VoxelMode::Centroid});
  const PointCloud nw = voxel_downsample(nw_full, {0.1, VoxelMode::Centroid});
  const PairResult r = register_pair(base, nw, PairMethod::Fusion, PairConfig{});
  std::printf("COARSE MINE fusion %.3f m (%s, fit %.2f, %zu trials)\n", mean_point_error(nw_full, r.T_base_new, truth),
              r.status.c_str(), r.verification_quality, r.hypotheses_tried);
  EXPECT_LT(mean_point_error(nw_full, r.T_base_new, truth), 0.10);
}

TEST(SimulatedHall, SymmetricCorridorIsNotRegisteredUpsideDownOrReversed) {
  // The simulated hall (seed 1) is a straight corridor of rounded-rectangle section, alike upside down
  // and both ways but for its door recesses. At 1fda19a fusion registered pair 8 -> 9 upside down and
  // reversed (5.6 m off: the roll was searched over the full circle) and pair 11 -> 12 reversed (5.7 m
  // off); with the roll window alone, 16 -> 17 came out reversed (4.3 m), its two answers verifying
  // within 0.01 of each other. With the window, the tilt gate and turnarounds ranked after forward
  // answers, each must land under 10 cm of the ground truth.
  const SimulatedRun sim = simulate_run("hall", "--scans 18 --seed 1");
  ASSERT_EQ(sim.T_world.size(), 18u);
  for (std::size_t i : {8u, 11u, 16u}) {
    const SimulatedPair f = register_simulated(sim, i, PairMethod::Fusion);
    EXPECT_LT(f.error_m, 0.10) << "pair " << i << ": " << f.result.status;
    // The judge ranks the truth above every reversed or slid alternative it refined, or says the pair
    // is ambiguous: never a wrong answer with status ok.
    const auto [base, nw, truth] = sim.pair(i);
    double truth_score = -1, best_wrong = -1;
    for (const FusionTrial& t : f.result.trials) {
      const PoseError e = pose_error(t.T_refined, truth);
      if (e.translation_m < 0.1 && e.rotation_rad < 2 * M_PI / 180) truth_score = std::max(truth_score, t.score);
      if (e.translation_m > 0.5 || e.rotation_rad > 5 * M_PI / 180) best_wrong = std::max(best_wrong, t.score);
    }
    EXPECT_GE(truth_score, 0) << "pair " << i << ": the truth is among the refined hypotheses";
    if (f.result.status == "ok") EXPECT_GT(truth_score, best_wrong) << "pair " << i;
    else EXPECT_EQ(f.result.status, "ambiguous") << "pair " << i;
  }
}

TEST(Fusion, FeaturelessTubeIsAmbiguousAndListsTheAlternatives) {
  // A smooth straight tube: every shift along it fits alike, so the answer must not be "ok".
  const PointCloud base = synthetic_tunnel(0, 16, 21, true, 60000);
  const PointCloud seen = transformed(synthetic_tunnel(2.5, 16.5, 22, true, 60000), make_isometry(0, 0, 0, {-2.5, 0, 0}));
  const PairResult r = register_pair(base, seen, PairMethod::Fusion, PairConfig{});
  EXPECT_NE(r.status, "ok") << r.message;
  if (r.registered) {
    EXPECT_EQ(r.status, "ambiguous") << r.message;
    ASSERT_TRUE(r.runner_up.has_value());
    EXPECT_TRUE(distinct_alignments(r.trials[*r.runner_up].T_refined, r.T_base_new, PairConfig{}.fusion));
  }
  // The command: exit 3 for ambiguous (1 if refused), and the JSON lists every verified hypothesis.
  const auto dir = temp_dir("ambiguous");
  io::write_cloud((dir / "base.pcd").string(), base);
  io::write_cloud((dir / "new.pcd").string(), seen);
  const CliRun c = run("register " + (dir / "base.pcd").string() + " " + (dir / "new.pcd").string() + " --json");
  const auto j = nlohmann::json::parse(c.out);
  EXPECT_EQ(c.code, j["status"] == "ambiguous" ? 3 : 1) << j["status"];
  EXPECT_GE(j["hypotheses"].size(), 2u);
  for (const auto& h : j["hypotheses"])
    EXPECT_TRUE(h.contains("source") && h.contains("transform") && h.contains("fit") && h.contains("free_space"));
}

TEST(Fusion, UnrelatedScansAreRefusedWithExitOne) {
  // A tunnel and a room share nothing: whatever the sources propose is refused (or ambiguous).
  const auto dir = temp_dir("refused");
  io::write_cloud((dir / "base.pcd").string(), synthetic_tunnel(0, 8, 71, false, 40000));
  io::write_cloud((dir / "new.pcd").string(), room(72, 40000));
  const CliRun c = run("register " + (dir / "base.pcd").string() + " " + (dir / "new.pcd").string() + " --json");
  const auto j = nlohmann::json::parse(c.out);
  if (j["status"] == "ambiguous") EXPECT_EQ(c.code, 3);
  else EXPECT_EQ(c.code, 1) << j["status"] << " " << j["message"];
  EXPECT_NE(j["status"], "ok");
}

TEST(SimulatedMine, RejectedAxisStillRegistersWhenItFitsBetterThanIcp) {
  // In the simulated mine (seed 1) scans 10, 11 and 22 are rejected by the axis assessment (fewer than
  // half of their cross-sections close: side drifts). Pairs 9-10 and 11-12 then fell back to ICP from
  // identity (2.3 and 2.5 m off); fusion on the rejected centreline, kept when it fits better, must
  // register them against the simulator's ground truth.
  const SimulatedRun sim = simulate_run("mine", "--scans 13 --seed 1");
  ASSERT_EQ(sim.T_world.size(), 13u);
  for (std::size_t i : {9u, 11u}) {
    const SimulatedPair f = register_simulated(sim, i, PairMethod::Fusion);
    EXPECT_LT(f.error_m, 0.10) << "pair " << i << ": " << f.result.status;
  }
}

TEST(SimulatedMine, WeakAxisAnswerThatFitsLittleIsRefused) {
  // Seed 2's last pair (21 -> 22): the base's axis is rejected, and fusion on its centreline alone (the
  // slide seeds only) fits 28% of the new scan and lands 1.6 m off. Every answer below min_fit is refused.
  const SimulatedRun sim = simulate_run("mine", "--seed 2");
  ASSERT_EQ(sim.T_world.size(), 23u);
  PairConfig slide_seeds_only;
  slide_seeds_only.fusion.feature_hypotheses = false;
  slide_seeds_only.fusion.identity_hypothesis = false;
  const SimulatedPair f = register_simulated(sim, 21, PairMethod::Fusion, slide_seeds_only);
  EXPECT_GT(f.error_m, 0.30) << "the premise: this pair's slide answer is wrong";
  EXPECT_FALSE(f.result.registered) << f.result.status;
  EXPECT_EQ(f.result.status, "poor_fit");
  // With every source, the pair is registered right or refused, never accepted wrong.
  const SimulatedPair all = register_simulated(sim, 21, PairMethod::Fusion);
  if (all.result.registered && all.result.status == "ok") EXPECT_LT(all.error_m, 0.10) << all.result.message;
}

TEST(ThinScan, MergesOnlyPointsCloserThanTheFinestScale) {
  // A 1 cm grid of points (the simulator's output) is the finest scale the stages resolve: left as it
  // is, same points in the same order; exact copies of every point are merged back to one each.
  PointCloud grid;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 30; ++j) grid.points.emplace_back(0.01f * i + 0.005f, 0.01f * j + 0.005f, 1.0f);
  const PairConfig cfg;
  const PointCloud same = thin_scan(grid, cfg);
  ASSERT_EQ(same.size(), grid.size());
  EXPECT_TRUE(same.points == grid.points);
  PointCloud doubled = grid;
  doubled.points.insert(doubled.points.end(), grid.points.begin(), grid.points.end());
  EXPECT_EQ(thin_scan(doubled, cfg).size(), grid.size());
  PairConfig off;
  off.thin = false;
  EXPECT_EQ(thin_scan(doubled, off).size(), doubled.size());
}

TEST(SimulatedTunnel, DenseJitteredScansRegisterLikeTheOriginals) {
  // Each scan resampled to 150k points (random returns repeated, each copy with 5 mm of Gaussian
  // jitter: a dense, noisy scanner; the bench's points-scaling run). The verification's 10-point planes
  // then span a few millimetres of noise: before the scans were thinned to the finest scale the stages
  // resolve, slide chose a 180-degree-reversed hypothesis on this pair (3.0 m off).
  const SimulatedRun sim = simulate_run("tunnel", "--scans 6 --seed 1");
  ASSERT_EQ(sim.T_world.size(), 6u);
  auto [base, nw, truth] = sim.pair(0);
  auto densify = [](const PointCloud& c, std::uint32_t seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<float> jitter(0.0f, 0.005f);
    std::uniform_int_distribution<std::size_t> pick(0, c.size() - 1);
    PointCloud out = c;
    out.intensity.clear();
    while (out.points.size() < 150000) out.points.push_back(c.points[pick(rng)] + Eigen::Vector3f(jitter(rng), jitter(rng), jitter(rng)));
    return out;
  };
  const PointCloud dense_base = densify(base, 1), dense_new = densify(nw, 2);
  const PairConfig cfg;
  const PairResult s = register_pair(dense_base, dense_new, PairMethod::Slide, cfg);
  const PairResult f = register_pair(dense_base, dense_new, PairMethod::Fusion, cfg);
  const double es = mean_point_error(nw, s.T_base_new, truth), ef = mean_point_error(nw, f.T_base_new, truth);
  std::printf("dense pair: slide %.3f m, fusion %.3f m (%s)\n", es, ef, f.status.c_str());
  EXPECT_LT(es, 0.30);
  EXPECT_LT(ef, 0.10);
}

// ---- feature hypotheses ----
#include <tbb/global_control.h>

#include "geometry/knn_search.hpp"
#include "geometry/normals.hpp"
#include "registration/feature_hypotheses.hpp"

namespace {

struct Box {
  Eigen::Vector3d lo, hi;
};

/// A ray from `o` along unit `d`: the distance to where it leaves `room` from inside, or enters
/// `box` from outside (+inf if it misses). Slab method.
double ray_exit(const Box& room, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  double t = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a)
    if (d[a] != 0.0) t = std::min(t, ((d[a] > 0 ? room.hi[a] : room.lo[a]) - o[a]) / d[a]);
  return t;
}
double ray_enter(const Box& box, const Eigen::Vector3d& o, const Eigen::Vector3d& d) {
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0) {
      if (o[a] < box.lo[a] || o[a] > box.hi[a]) return std::numeric_limits<double>::infinity();
      continue;
    }
    double ta = (box.lo[a] - o[a]) / d[a], tb = (box.hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta), t1 = std::min(t1, tb);
  }
  return t0 <= t1 && t0 > 0.0 ? t0 : std::numeric_limits<double>::infinity();
}

/// A 12 x 8 x 3 m room (floor 1.2 m below the base sensor) with boxes, a shelf and two pillars, no two
/// alike, scanned from a sensor at pose `T_world_sensor` by `n` rays spread evenly over the sphere
/// (golden spiral, jittered; none steeper than 60 degrees down: the tripod) with 2 mm range noise:
/// occlusion and a density falling with range, as a terrestrial scanner sees it. Points in the
/// sensor's frame, sensor_origin zero.
PointCloud scan_box_room(const Eigen::Isometry3d& T_world_sensor, std::uint64_t seed, std::size_t n = 50000) {
  const Box room{{-6, -4, -1.2}, {6, 4, 1.8}};
  const std::vector<Box> obstacles = {
      {{2.0, 1.0, -1.2}, {3.2, 1.8, -0.2}},     // a crate
      {{-4.0, -3.0, -1.2}, {-3.0, -1.5, 0.4}},  // a cabinet
      {{0.5, -2.5, -1.2}, {0.9, -2.1, 1.8}},    // a pillar
      {{-1.5, 2.0, -1.2}, {-0.9, 2.6, 1.8}},    // a wider pillar
      {{4.0, -3.6, -1.2}, {5.5, -2.8, -0.5}},   // a low bench
      {{-6.0, 0.0, -1.2}, {-5.6, 2.5, 0.8}},    // a shelf on the wall
      {{3.5, 2.5, 0.2}, {6.0, 4.0, 0.6}},       // a ledge in a corner, off the floor
  };
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.5, 0.5);
  std::normal_distribution<double> noise(0.0, 0.002);
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  const Eigen::Vector3d o = T_world_sensor.translation();
  PointCloud c;
  for (std::size_t i = 0; i < n; ++i) {
    const double z = std::clamp(1.0 - 2.0 * (double(i) + 0.5 + jitter(rng)) / double(n), -1.0, 1.0);
    if (z < -std::sin(60.0 * M_PI / 180.0)) continue;
    const double r = std::sqrt(1.0 - z * z), phi = golden * (double(i) + jitter(rng));
    const Eigen::Vector3d d_sensor(r * std::cos(phi), r * std::sin(phi), z);
    const Eigen::Vector3d d = T_world_sensor.linear() * d_sensor;
    double t = ray_exit(room, o, d);
    for (const Box& b : obstacles) t = std::min(t, ray_enter(b, o, d));
    c.points.push_back(((t + noise(rng)) * d_sensor).cast<float>());
  }
  return c;
}

/// The fast_gicp pair (tests/data/fastgicp: 251370668 the base, 251371071 the new scan) and its
/// reference T_base_new (fast_gicp's relative.txt).
std::tuple<PointCloud, PointCloud, Eigen::Isometry3d> fastgicp_pair() {
  const std::string dir = std::string(SLIDEMAP_TEST_DATA) + "/fastgicp/";
  Eigen::Matrix4d M;
  M << 0.999941, 0.0108432, -0.000635437, 0.485657,  //
      -0.0108468, 0.999924, -0.00587782, 0.10642,    //
      0.000571654, 0.00588436, 0.999983, -0.0131581,  //
      0, 0, 0, 1;
  return {io::read_cloud(dir + "251370668_sub.pcd").cloud, io::read_cloud(dir + "251371071_sub.pcd").cloud,
          isometry_from_matrix(M)};
}

void print_feature_result(const char* name, const FeatureHypothesesResult& r, const Eigen::Isometry3d& truth) {
  std::printf("%s: %s, voxel %.3f m, keypoints %zu/%zu, %zu %s correspondences, %d iterations; %.1f ms "
              "(keypoints %.1f, features %.1f, matching %.1f, ransac %.1f, refine %.1f)\n",
              name, r.status.c_str(), r.voxel_m, r.keypoints_base, r.keypoints_new, r.correspondences,
              r.mutual ? "mutual" : "one-way", r.iterations, r.time_ms, r.time_keypoints_ms, r.time_features_ms,
              r.time_matching_ms, r.time_ransac_ms, r.time_refine_ms);
  for (const auto& h : r.hypotheses) {
    const PoseError e = pose_error(h.T_base_new, truth);
    std::printf("  %.3f m %.3f deg off: %zu inliers (%.2f), rmse %.3f m, %zu correspondence inliers\n",
                e.translation_m, e.rotation_rad * 180 / M_PI, h.inliers, h.inlier_ratio, h.rmse_m,
                h.correspondence_inliers);
  }
}

}  // namespace

TEST(FeatureIndex, NearestMatchesBruteForceIn33Dimensions) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<float> u(0.0f, 100.0f);
  constexpr std::size_t dim = 33, n = 700;
  std::vector<float> data(n * dim), query(dim);
  for (auto& x : data) x = u(rng);
  const FeatureIndex index(data.data(), n, dim);
  EXPECT_EQ(index.size(), n);
  for (int q = 0; q < 50; ++q) {
    for (auto& x : query) x = u(rng);
    std::size_t best = 0;
    double best_d2 = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < n; ++i) {
      double d2 = 0;
      for (std::size_t j = 0; j < dim; ++j) d2 += double(data[i * dim + j] - query[j]) * (data[i * dim + j] - query[j]);
      if (d2 < best_d2) best_d2 = d2, best = i;
    }
    const Neighbor nb = index.nearest(query.data());
    EXPECT_EQ(nb.index, best);
    EXPECT_NEAR(nb.squared_distance_m2, best_d2, 1e-3 * best_d2);
  }
  EXPECT_THROW(FeatureIndex(data.data(), 0, dim).nearest(query.data()), Error);
}

TEST(FeatureHypotheses, FpfhOfAPlaneIsOneBinPerAngleAndInvariantToMotion) {
  // On a plane every pair has n1 = n2 perpendicular to the line joining them: theta = alpha = phi = 0,
  // the middle bin (5) of each block. SPFH puts 100 there, the neighbours' normalised sum another 100.
  std::vector<Eigen::Vector3f> pts, normals;
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j) pts.emplace_back(0.1f * i, 0.1f * j, 0.0f), normals.emplace_back(0, 0, 1);
  const std::vector<float> f = fpfh_features(pts, normals, 0.25);
  ASSERT_EQ(f.size(), pts.size() * 33);
  for (std::size_t i = 0; i < pts.size(); ++i)
    for (std::size_t j = 0; j < 33; ++j) EXPECT_NEAR(f[i * 33 + j], j % 11 == 5 ? 200.0f : 0.0f, 1e-3) << i << " " << j;
  // A rigid motion of points and normals leaves any scene's features alone.
  const PointCloud scan = scan_box_room(Eigen::Isometry3d::Identity(), 3, 8000);
  const PointCloud down = voxel_downsample(scan, {0.3, VoxelMode::Centroid});
  const NormalResult nr = estimate_normals(down, {});
  const Eigen::Isometry3d T = make_isometry(0.3, -0.2, 1.0, {5, -3, 2});
  std::vector<Eigen::Vector3f> moved, moved_normals;
  for (std::size_t i = 0; i < down.size(); ++i) {
    moved.push_back((T * down.points[i].cast<double>()).cast<float>());
    moved_normals.push_back((T.linear() * nr.normals[i].cast<double>()).cast<float>());
  }
  const std::vector<float> a = fpfh_features(down.points, nr.normals, 1.5);
  const std::vector<float> b = fpfh_features(moved, moved_normals, 1.5);
  double worst = 0.0;
  for (std::size_t k = 0; k < a.size(); ++k) worst = std::max(worst, double(std::abs(a[k] - b[k])));
  // Float rounding only (a pair moved across a bin edge would shift two bins by ~100 / its pairs).
  EXPECT_LT(worst, 0.5) << "of bins summing to 600";
}

TEST(FeatureHypotheses, BoxRoomFromAPoseSixtyDegreesAndTwoMetresAway) {
  // Two independent scans of the box room; the new sensor 55 degrees of yaw, 1.9 m and a tilt away.
  const Eigen::Isometry3d T_true =
      make_isometry(1.0 * M_PI / 180, -2.0 * M_PI / 180, 55.0 * M_PI / 180, {1.5, -1.2, 0.05});
  const PointCloud base = scan_box_room(Eigen::Isometry3d::Identity(), 11);
  const PointCloud nw = scan_box_room(T_true, 12);
  const FeatureHypothesesResult r = feature_hypotheses(base, nw);
  print_feature_result("box room", r, T_true);
  ASSERT_EQ(r.status, "ok");
  ASSERT_FALSE(r.hypotheses.empty());
  EXPECT_LE(r.hypotheses.size(), 3u);
  const PoseError e = pose_error(r.hypotheses[0].T_base_new, T_true);
  EXPECT_LT(e.translation_m, 0.05);
  EXPECT_LT(e.rotation_rad, 1.0 * M_PI / 180);
  // The derived grid keeps about target_keypoints voxels (the denser cloud sets it).
  EXPECT_GT(std::max(r.keypoints_base, r.keypoints_new), 1000u);
  EXPECT_LT(std::max(r.keypoints_base, r.keypoints_new), 3000u);
  for (std::size_t i = 1; i < r.hypotheses.size(); ++i) {
    EXPECT_LE(r.hypotheses[i].inliers, r.hypotheses[i - 1].inliers);
    const PoseError d = pose_error(r.hypotheses[i].T_base_new, r.hypotheses[0].T_base_new);
    EXPECT_TRUE(d.translation_m > 0.5 || d.rotation_rad > 5.0 * M_PI / 180) << "hypotheses must be distinct";
  }
}

TEST(FeatureHypotheses, RealLidarPairFromAFarStart) {
  // fast_gicp's outdoor lidar pair, the new scan also turned by 40 degrees and moved 3 m (its sensor
  // with it), so the answer is nowhere near the identity.
  auto [base, nw, T_ref] = fastgicp_pair();
  const Eigen::Isometry3d X = make_isometry(0, 0, 40.0 * M_PI / 180, {3.0, -1.0, 0.2});
  PointCloud moved = transformed(nw, X);
  moved.sensor_origin = (X * nw.sensor_origin.cast<double>()).cast<float>();
  const Eigen::Isometry3d truth = T_ref * X.inverse();
  const FeatureHypothesesResult r = feature_hypotheses(base, moved);
  print_feature_result("fast_gicp pair", r, truth);
  ASSERT_EQ(r.status, "ok");
  ASSERT_FALSE(r.hypotheses.empty());
  const PoseError e = pose_error(r.hypotheses[0].T_base_new, truth);
  // Measured 3.1 cm and 0.16 degrees off fast_gicp's own answer, on keypoints 0.62 m apart.
  EXPECT_LT(e.translation_m, 0.10);
  EXPECT_LT(e.rotation_rad, 0.5 * M_PI / 180);
}

TEST(FeatureHypotheses, SameInputSameOutputOnAnyNumberOfThreads) {
  const Eigen::Isometry3d T_true = make_isometry(0, 0, 0.5, {1.0, 0.5, 0});
  const PointCloud base = scan_box_room(Eigen::Isometry3d::Identity(), 21, 20000);
  const PointCloud nw = scan_box_room(T_true, 22, 20000);
  FeatureHypothesesConfig cfg;
  cfg.confidence = 1.0;  // all max_iterations: every chunk and wave
  cfg.max_iterations = 5000;
  const FeatureHypothesesResult a = feature_hypotheses(base, nw, cfg), b = feature_hypotheses(base, nw, cfg);
  FeatureHypothesesResult c;
  {
    const tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    c = feature_hypotheses(base, nw, cfg);
  }
  for (const FeatureHypothesesResult* o : {&b, static_cast<const FeatureHypothesesResult*>(&c)}) {
    EXPECT_EQ(o->status, a.status);
    EXPECT_EQ(o->voxel_m, a.voxel_m);
    EXPECT_EQ(o->keypoints_base, a.keypoints_base);
    EXPECT_EQ(o->correspondences, a.correspondences);
    EXPECT_EQ(o->iterations, a.iterations);
    ASSERT_EQ(o->hypotheses.size(), a.hypotheses.size());
    for (std::size_t i = 0; i < a.hypotheses.size(); ++i) {
      EXPECT_EQ(o->hypotheses[i].T_base_new.matrix(), a.hypotheses[i].T_base_new.matrix());
      EXPECT_EQ(o->hypotheses[i].inliers, a.hypotheses[i].inliers);
      EXPECT_EQ(o->hypotheses[i].rmse_m, a.hypotheses[i].rmse_m);
    }
  }
  // Another seed draws other samples (and still finds the room).
  cfg.seed = 2;
  const FeatureHypothesesResult d = feature_hypotheses(base, nw, cfg);
  ASSERT_FALSE(d.hypotheses.empty());
  EXPECT_LT(pose_error(d.hypotheses[0].T_base_new, T_true).translation_m, 0.05);
}

TEST(FeatureHypotheses, InvalidConfigAndEmptyCloudsThrow) {
  const PointCloud c = scan_box_room(Eigen::Isometry3d::Identity(), 31, 3000);
  auto bad = [&](auto change) {
    FeatureHypothesesConfig cfg;
    change(cfg);
    EXPECT_THROW(feature_hypotheses(c, c, cfg), Error);
  };
  bad([](auto& k) { k.voxel_m = -0.1; });
  bad([](auto& k) { k.voxel_m = std::numeric_limits<double>::quiet_NaN(); });
  bad([](auto& k) { k.target_keypoints = 0; });
  bad([](auto& k) { k.normal_radius_factor = 0; });
  bad([](auto& k) { k.feature_radius_factor = -1; });
  bad([](auto& k) { k.min_mutual_correspondences = 2; });
  bad([](auto& k) { k.max_iterations = 0; });
  bad([](auto& k) { k.confidence = 0; });
  bad([](auto& k) { k.confidence = 1.5; });
  bad([](auto& k) { k.edge_similarity = 1.0; });
  bad([](auto& k) { k.edge_similarity = 0.0; });
  bad([](auto& k) { k.inlier_distance_factor = 0; });
  bad([](auto& k) { k.max_hypotheses = 0; });
  bad([](auto& k) { k.distinct_translation_m = -1; });
  EXPECT_THROW(feature_hypotheses(PointCloud{}, c), Error);
  EXPECT_THROW(feature_hypotheses(c, PointCloud{}), Error);
  // Degenerate data is a status, not an exception.
  PointCloud line;
  for (int i = 0; i < 100; ++i) line.points.emplace_back(0.1f * i, 0.0f, 0.0f);
  const FeatureHypothesesResult r = feature_hypotheses(line, line);
  EXPECT_EQ(r.status, "too_few_keypoints");
  EXPECT_TRUE(r.hypotheses.empty());
}

TEST(FeatureHypotheses, SimulatedHallPairsPutTheTruthFirst) {
  // The simulated hall (a corridor with doors, pillars and alcoves): the best hypothesis of each
  // consecutive pair is the truth (measured 0.3, 0.8 and 4.2 cm off). The runners-up are the
  // corridor's repeats (1.2 - 3 m along it) and its reversal, for the verification to reject.
  const SimulatedRun sim = simulate_run("hall", "--scans 4");
  ASSERT_EQ(sim.T_world.size(), 4u);
  for (std::size_t i = 0; i + 1 < sim.T_world.size(); ++i) {
    const auto [base, nw, truth] = sim.pair(i);
    const FeatureHypothesesResult r = feature_hypotheses(base, nw);
    print_feature_result(("hall pair " + std::to_string(i)).c_str(), r, truth);
    ASSERT_FALSE(r.hypotheses.empty()) << r.status;
    const PoseError e = pose_error(r.hypotheses[0].T_base_new, truth);
    EXPECT_LT(e.translation_m, 0.10) << "pair " << i;
    EXPECT_LT(e.rotation_rad, 1.0 * M_PI / 180) << "pair " << i;
  }
}

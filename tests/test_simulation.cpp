// SPDX-License-Identifier: GPL-3.0-or-later
// simulation/: ray casting against analytic worlds (cylinder, box), ground-truth consistency of a scan
// sequence, determinism, nodder ghosting, world sanity (closed, centerline in free space, realistic
// dimensions), the survey world, and the `slidemap simulate` command line.

#include <gtest/gtest.h>

#include "tests/temp_root.hpp"
#include <tbb/global_control.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <set>
#include <sstream>

#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/poses.hpp"
#include "geometry/knn_search.hpp"
#include "geometry/transform.hpp"
#include "simulation/hall_world.hpp"
#include "simulation/mine_world.hpp"
#include "simulation/ray_caster.hpp"
#include "simulation/scanner.hpp"
#include "simulation/sequence.hpp"
#include "simulation/survey_world.hpp"
#include "simulation/tunnel_world.hpp"

using namespace slidemap;
using namespace slidemap::sim;
namespace fs = std::filesystem;

namespace {
constexpr double kPi = 3.14159265358979323846;

// An ideal cylinder of radius r about the z axis (z in [-h, h]), n sides, facing inwards, with caps.
TriangleMesh cylinder_mesh(double r, double h, int n) {
  TriangleMesh m;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * kPi * i / n;
    m.vertices.emplace_back(float(r * std::cos(a)), float(r * std::sin(a)), float(-h));
    m.vertices.emplace_back(float(r * std::cos(a)), float(r * std::sin(a)), float(h));
  }
  for (int i = 0; i < n; ++i) {
    const std::uint32_t a0 = 2 * i, a1 = 2 * i + 1, b0 = 2 * ((i + 1) % n), b1 = b0 + 1;
    m.faces.push_back({a0, a1, b1});  // normal towards the axis
    m.faces.push_back({a0, b1, b0});
  }
  m.albedo.assign(m.faces.size(), 0.5f);
  m.surface.assign(m.faces.size(), Surface::Wall);
  return m;
}

// Box [lo, hi] seen from inside: two triangles per face, the floor (z = lo.z) labelled Floor.
TriangleMesh box_mesh(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  TriangleMesh m;
  for (int k = 0; k < 6; ++k) {
    const int ax = k / 2, u = (ax + 1) % 3, v = (ax + 2) % 3;
    const double c = (k % 2) ? hi[ax] : lo[ax];
    const auto base = static_cast<std::uint32_t>(m.vertices.size());
    for (int i = 0; i < 4; ++i) {
      Eigen::Vector3d p;
      p[ax] = c;
      p[u] = (i == 1 || i == 2) ? hi[u] : lo[u];
      p[v] = (i >= 2) ? hi[v] : lo[v];
      m.vertices.push_back(p.cast<float>());
    }
    m.faces.push_back({base, base + 1, base + 2});
    m.faces.push_back({base, base + 2, base + 3});
    for (int t = 0; t < 2; ++t) {
      auto& f = m.faces[m.faces.size() - 1 - t];
      const Eigen::Vector3d n = m.face_normal(m.faces.size() - 1 - t);
      const double inward = (k % 2) ? -1.0 : 1.0;
      if (n[ax] * inward < 0) std::swap(f[1], f[2]);
      m.albedo.push_back(0.5f);
      m.surface.push_back(k == 4 ? Surface::Floor : Surface::Wall);
    }
  }
  return m;
}

ScannerConfig exact_scanner(ScannerType type) {
  ScannerConfig c;
  c.type = type;
  c.noise.range_sigma_m = 0.0;
  c.noise.range_sigma_per_m = 0.0;
  c.noise.range_resolution_m = 0.0;
  c.noise.grazing_start_deg = 89.9;
  c.noise.grazing_full_deg = 90.0;
  c.slip_probability = 0.0;
  c.lines_per_pass = 20;
  c.omni_lines = 30;
  return c;
}

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

int run_cli(const std::string& args, std::string* err = nullptr) {
  // One log per call, in this test process's own folder (ctest runs processes in parallel).
  static int calls = 0;
  const fs::path root = slidemap::testing::process_temp_root("sim");
  fs::create_directories(root);
  const fs::path log = root / ("cli_" + std::to_string(calls++) + ".log");
  const std::string cmd = std::string(SLIDEMAP_BINARY) + " " + args + " >" + log.string() + " 2>&1";
  const int rc = std::system(cmd.c_str());
  if (err) *err = read_file(log);
  fs::remove(log);
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

fs::path temp_dir(const std::string& name) {
  const fs::path p = slidemap::testing::process_temp_root("sim") / name;
  fs::remove_all(p);
  fs::create_directories(p.parent_path());
  return p;
}
}  // namespace

// --- Ray casting against analytic worlds -------------------------------------------------------------

TEST(RayCaster, CylinderRangesAreAnalytic) {
  const double r = 1.0;
  const TriangleMesh m = cylinder_mesh(r, 50.0, 2048);  // chord sag r(1 - cos(pi/n)) ~ 1.2e-6 m
  const RayCaster caster(m);
  const Eigen::Vector3d o(0.2, -0.1, 0.3);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g;
  for (int i = 0; i < 2000; ++i) {
    Eigen::Vector3d d(g(rng), g(rng), 0.5 * g(rng));
    d.normalize();
    // |o_xy + t d_xy| = r  =>  a t^2 + b t + c = 0
    const double a = d.head<2>().squaredNorm(), b = 2 * o.head<2>().dot(d.head<2>()), c = o.head<2>().squaredNorm() - r * r;
    const double t = (-b + std::sqrt(b * b - 4 * a * c)) / (2 * a);
    const auto hit = caster.cast({o, d}, 100.0);
    ASSERT_TRUE(hit.has_value()) << i;
    EXPECT_NEAR(hit->range_m, t, 1e-5 / std::sqrt(a)) << "ray " << i;
  }
}

TEST(RayCaster, BoxRangesAreAnalyticAndParallelIsDeterministic) {
  const Eigen::Vector3d lo(-2.0, -1.5, -1.0), hi(3.0, 1.0, 1.2);
  const RayCaster caster(box_mesh(lo, hi));
  const Eigen::Vector3d o(0.4, 0.2, -0.3);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g;
  std::vector<Ray> rays;
  for (int i = 0; i < 20000; ++i) rays.push_back({o, Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized()});
  const auto hits = caster.cast_all(rays, 100.0);
  for (std::size_t i = 0; i < rays.size(); ++i) {
    const Eigen::Vector3d& d = rays[i].direction;
    double t = 1e9;
    for (int k = 0; k < 3; ++k)
      if (std::abs(d[k]) > 1e-12) t = std::min(t, ((d[k] > 0 ? hi[k] : lo[k]) - o[k]) / d[k]);
    ASSERT_TRUE(hits[i].has_value());
    EXPECT_NEAR(hits[i]->range_m, t, 1e-6 * (1 + t)) << i;  // vertices are stored as float
    EXPECT_EQ(hits[i]->range_m, caster.cast(rays[i], 100.0)->range_m);  // parallel == serial
  }
  EXPECT_FALSE(caster.cast({o, Eigen::Vector3d::UnitX()}, 1.0).has_value()) << "beyond max range";
}

// Every scanner, exact (noise-free): each point, put in the world by the true pose, lies on the
// analytic surface. This checks the beam geometry (tilt, mirror offset, omni rotation) and frames.
class ScannerGeometry : public ::testing::TestWithParam<ScannerType> {};

TEST_P(ScannerGeometry, PointsLieOnCylinderAndBox) {
  const ScannerConfig sc = exact_scanner(GetParam());
  const Eigen::Isometry3d T = make_isometry(0.03, -0.05, 0.7, Eigen::Vector3d(0.1, 0.2, 0.4));
  {
    const TriangleMesh m = cylinder_mesh(1.0, 50.0, 2048);
    const RayCaster caster(m);
    const Scan s = simulate_scan(caster, m, T, sc, 1, 0);
    ASSERT_GT(s.cloud.size(), 10000u);
    for (const auto& p : s.cloud.points) {
      const Eigen::Vector3d w = T * p.cast<double>();
      ASSERT_NEAR(w.head<2>().norm(), 1.0, 1e-4);
    }
  }
  {
    const Eigen::Vector3d lo(-2.0, -1.5, -1.0), hi(3.0, 1.0, 1.2);
    const TriangleMesh m = box_mesh(lo, hi);
    const RayCaster caster(m);
    const Scan s = simulate_scan(caster, m, T, sc, 1, 0);
    ASSERT_GT(s.cloud.size(), 10000u);
    for (const auto& p : s.cloud.points) {
      const Eigen::Vector3d w = T * p.cast<double>();
      const double d = std::min((w - lo).cwiseAbs().minCoeff(), (hi - w).cwiseAbs().minCoeff());
      ASSERT_LT(d, 1e-4);
      ASSERT_TRUE((w.array() > lo.array() - 1e-4).all() && (w.array() < hi.array() + 1e-4).all());
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Scanners, ScannerGeometry, ::testing::Values(ScannerType::Nod, ScannerType::Omni),
                         [](const auto& info) { return std::string(scanner_name(info.param)); });

TEST(Scanner, RangeNoiseMatchesConfig) {
  // Inside the cylinder, the radial error of each point is range noise along the beam.
  const TriangleMesh m = cylinder_mesh(2.0, 50.0, 2048);
  const RayCaster caster(m);
  ScannerConfig sc = exact_scanner(ScannerType::Omni);
  sc.noise.range_sigma_m = 0.01;
  const Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const Scan s = simulate_scan(caster, m, T, sc, 3, 0);
  double sum = 0, sum2 = 0;
  std::size_t n = 0;
  for (const auto& p : s.cloud.points) {
    const Eigen::Vector3d d = p.cast<double>();
    const double range_err = (d.head<2>().norm() - 2.0) * d.norm() / d.head<2>().norm();  // along the beam
    if (d.head<2>().norm() < 0.5) continue;
    sum += range_err, sum2 += range_err * range_err, ++n;
  }
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 0.001);
  EXPECT_NEAR(sd, 0.01, 0.001);
}

TEST(Scanner, SameOutputOnOneThreadAndOnAll) {
  TunnelConfig tc;
  tc.length_m = 15.0;
  tc.branch_length_m = 0.0;
  const World w = make_tunnel_world(tc);
  const RayCaster caster(w.mesh);
  const Eigen::Isometry3d T = plan_scan_poses(w, [] { PathConfig p; p.scans = 1; return p; }(), 4)[0];
  ScannerConfig sc;
  sc.slip_probability = 0.5;
  const Scan all = simulate_scan(caster, w.mesh, T, sc, 9, 2);
  Scan one;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    one = simulate_scan(caster, w.mesh, T, sc, 9, 2);
  }
  ASSERT_EQ(all.cloud.size(), one.cloud.size());
  for (std::size_t i = 0; i < all.cloud.size(); ++i) {
    ASSERT_EQ(all.cloud.points[i], one.cloud.points[i]) << i;
    ASSERT_EQ(all.cloud.intensity[i], one.cloud.intensity[i]) << i;
  }
  const Scan other = simulate_scan(caster, w.mesh, T, sc, 10, 2);
  EXPECT_NE(other.cloud.points[other.cloud.size() / 2], all.cloud.points[all.cloud.size() / 2]) << "the seed drives the noise";
}

TEST(Scanner, InvalidConfigThrows) {
  ScannerConfig sc;
  sc.fan_deg = -1;
  EXPECT_THROW(validate(sc), Error);
  sc = {};
  sc.tilt_min_deg = 30, sc.tilt_max_deg = 10;
  EXPECT_THROW(validate(sc), Error);
  sc = {};
  sc.slip_probability = 2.0;
  EXPECT_THROW(validate(sc), Error);
}

// --- Ghosting -----------------------------------------------------------------------------------------

TEST(Scanner, SlippageGhostsTheFloorAndNoSlippageDoesNot) {
  const TriangleMesh m = box_mesh({-10.0, -1.0, 0.0}, {10.0, 1.0, 2.0});  // floor: z = 0
  const RayCaster caster(m);
  const Eigen::Isometry3d T = make_isometry(0, 0, 0, Eigen::Vector3d(-3.0, 0.0, 0.45));
  ScannerConfig sc;
  sc.noise.range_sigma_m = 0.002;
  sc.noise.range_sigma_per_m = 0.0;
  auto off_floor_share = [&](double p_slip, std::uint64_t scan_index) {
    ScannerConfig c = sc;
    c.slip_probability = p_slip;
    c.slip_min_deg = 1.5;
    const Scan s = simulate_scan(caster, m, T, c, 11, scan_index);
    std::size_t floor = 0, off = 0;
    for (std::size_t i = 0; i < s.cloud.size(); ++i) {
      if (s.surface[i] != Surface::Floor) continue;
      ++floor;
      off += std::abs((T * s.cloud.points[i].cast<double>()).z()) > 0.02;
    }
    EXPECT_GT(floor, 1000u);
    return double(off) / double(floor);
  };
  EXPECT_EQ(off_floor_share(0.0, 0), 0.0);
  const double ghost = off_floor_share(1.0, 0);
  EXPECT_GT(ghost, 0.05) << "slipped lines should put a share of the floor off its plane";
  EXPECT_LT(ghost, 0.95);
}

// --- Worlds -------------------------------------------------------------------------------------------

namespace {
// From p, rays in 26 directions must all meet a surface (closed world, p in free space), nearly all of
// them a front face: where two passages meet, the cut leaves zero-thickness stubs of wall (a few cm)
// whose back a ray may graze; `back_faces` counts those.
::testing::AssertionResult in_free_space(const RayCaster& caster, const TriangleMesh& m, const Eigen::Vector3d& p,
                                         std::size_t* back_faces = nullptr, std::size_t* rays = nullptr) {
  for (int x = -1; x <= 1; ++x)
    for (int y = -1; y <= 1; ++y)
      for (int z = -1; z <= 1; ++z) {
        if (!x && !y && !z) continue;
        const Eigen::Vector3d d = Eigen::Vector3d(x, y, z).normalized();
        const auto h = caster.cast({p, d}, 1000.0);
        if (!h) return ::testing::AssertionFailure() << "ray escapes from " << p.transpose() << " along " << d.transpose();
        if (rays) ++*rays;
        if (m.face_normal(h->face).dot(d) >= 0) {
          if (!back_faces) return ::testing::AssertionFailure() << "back face seen from " << p.transpose() << " along " << d.transpose();
          ++*back_faces;
        }
        if (h->range_m < 0.05) return ::testing::AssertionFailure() << p.transpose() << " touches a surface";
      }
  return ::testing::AssertionSuccess();
}

struct Extent { double width, height; };
// Median free width (left + right ranges) and height (up + down) over the main centerline's middle.
Extent median_section(const RayCaster& caster, const World& w) {
  std::vector<double> widths, heights;
  const auto& cl = w.centerlines.at(0).points;
  for (std::size_t i = 20; i + 20 < cl.size(); i += 7) {
    const Eigen::Vector3d t = (cl[i + 1] - cl[i - 1]).normalized();
    const Eigen::Vector3d n = Eigen::Vector3d::UnitZ().cross(t).normalized();
    const auto l = caster.cast({cl[i], n}, 50), r = caster.cast({cl[i], -n}, 50);
    const auto u = caster.cast({cl[i], Eigen::Vector3d::UnitZ()}, 50), d = caster.cast({cl[i], -Eigen::Vector3d::UnitZ()}, 50);
    if (l && r) widths.push_back(l->range_m + r->range_m);
    if (u && d) heights.push_back(u->range_m + d->range_m);
  }
  std::sort(widths.begin(), widths.end());
  std::sort(heights.begin(), heights.end());
  return {widths[widths.size() / 2], heights[heights.size() / 2]};
}

struct WorldCase {
  std::string name;
  std::function<World()> make;
  double wmin, wmax, hmin, hmax;
  std::size_t branches;
};
}  // namespace

class Worlds : public ::testing::TestWithParam<int> {
 public:
  static std::vector<WorldCase> cases() {
    return {
        {"tunnel_rough", [] { TunnelConfig c; return make_tunnel_world(c); }, 1.0, 1.4, 1.5, 2.0, 2},
        {"tunnel_semi", [] { TunnelConfig c; c.finish = Finish::Semi; c.seed = 2; return make_tunnel_world(c); }, 1.0, 1.4, 1.5, 2.0, 2},
        {"tunnel_finished", [] { TunnelConfig c; c.finish = Finish::Finished; c.floor = FloorCover::Rail; c.seed = 3; return make_tunnel_world(c); }, 1.0, 1.4, 1.5, 2.0, 2},
        {"hall", [] { return make_hall_world(HallConfig{}); }, 2.1, 2.3, 2.5, 2.7, 5},
        {"mine", [] { return make_mine_world(MineConfig{}); }, 3.0, 4.0, 2.5, 3.5, 2},
    };
  }
};

TEST_P(Worlds, ClosedRealisticAndCenterlineInFreeSpace) {
  const WorldCase wc = cases()[GetParam()];
  const World w = wc.make();
  ASSERT_GT(w.mesh.size(), 1000u);
  ASSERT_EQ(w.mesh.albedo.size(), w.mesh.size());
  ASSERT_EQ(w.mesh.surface.size(), w.mesh.size());
  EXPECT_EQ(w.centerlines.size(), wc.branches);
  EXPECT_NEAR(polyline_length(w.centerlines[0].points), 60.0, 1.0);
  EXPECT_NEAR(w.length_m, 60.0, 1.5);
  const RayCaster caster(w.mesh);
  std::size_t back = 0, rays = 0;
  for (const auto& cl : w.centerlines)
    for (std::size_t i = 3; i + 3 < cl.points.size(); i += 10)
      ASSERT_TRUE(in_free_space(caster, w.mesh, cl.points[i], &back, &rays)) << wc.name << " branch " << cl.branch_id << " point " << i;
  // Every stop of a default run puts the sensor in free space too.
  PathConfig pc;
  pc.up_and_back = wc.name.rfind("tunnel", 0) == 0;
  for (const auto& T : plan_scan_poses(w, pc, 1)) ASSERT_TRUE(in_free_space(caster, w.mesh, T.translation(), &back, &rays)) << wc.name;
  EXPECT_LT(double(back), 0.01 * double(rays)) << wc.name << ": " << back << " of " << rays << " rays meet a back face";
  const Extent e = median_section(caster, w);
  EXPECT_GE(e.width, wc.wmin) << wc.name;
  EXPECT_LE(e.width, wc.wmax) << wc.name;
  EXPECT_GE(e.height, wc.hmin) << wc.name;
  EXPECT_LE(e.height, wc.hmax) << wc.name;
}

INSTANTIATE_TEST_SUITE_P(All, Worlds, ::testing::Range(0, 5),
                         [](const auto& info) { return Worlds::cases()[info.param].name; });

TEST(Worlds, FinishSetsTextureAmplitude) {
  // Wall roughness, measured by ranges from the centerline, grows rough > semi > finished.
  auto roughness = [](Finish f) {
    TunnelConfig c;
    c.finish = f;
    c.cable = c.duct = false;
    c.support_spacing_m = 0;
    c.width_variation_m = 0;
    const World w = make_tunnel_world(c);
    const RayCaster caster(w.mesh);
    const auto& cl = w.centerlines[0].points;
    std::vector<double> d;
    for (std::size_t i = 10; i + 10 < cl.size(); ++i) {
      const Eigen::Vector3d t = (cl[i + 1] - cl[i - 1]).normalized(), n = Eigen::Vector3d::UnitZ().cross(t).normalized();
      if (const auto h = caster.cast({cl[i], n}, 10)) d.push_back(h->range_m);
    }
    double mean = 0;
    for (double x : d) mean += x;
    mean /= d.size();
    double var = 0;
    for (double x : d) var += (x - mean) * (x - mean);
    return std::sqrt(var / d.size());
  };
  const double r = roughness(Finish::Rough), s = roughness(Finish::Semi), f = roughness(Finish::Finished);
  EXPECT_GT(r, s);
  EXPECT_GT(s, f);
  EXPECT_GT(r, 0.01);
  EXPECT_LT(f, 0.005);
}

TEST(Worlds, InvalidConfigThrows) {
  TunnelConfig t;
  t.width_m = 0.1;
  EXPECT_THROW(make_tunnel_world(t), Error);
  HallConfig h;
  h.height_m = 1.0;
  EXPECT_THROW(make_hall_world(h), Error);
  MineConfig m;
  m.height_m = 1.0;
  EXPECT_THROW(make_mine_world(m), Error);
  PathConfig p;
  p.scans = 200;
  EXPECT_THROW(plan_scan_poses(make_tunnel_world({}), p, 1), Error);
}

// --- Sequences ----------------------------------------------------------------------------------------

TEST(Sequence, OverlappingScansLieOnEachOtherByTruePoses) {
  TunnelConfig tc;
  tc.length_m = 20.0;
  tc.branch_length_m = 0;
  const World w = make_tunnel_world(tc);
  SequenceConfig sc;
  sc.path.scans = 3;
  sc.path.up_and_back = false;
  sc.scanner.slip_probability = 0.0;
  std::vector<SequenceScan> scans;
  simulate_sequence(w, sc, [&](SequenceScan&& s) { scans.push_back(std::move(s)); });
  ASSERT_EQ(scans.size(), 3u);
  for (std::size_t k = 0; k + 1 < scans.size(); ++k) {
    const PointCloud a = transformed(scans[k].cloud, scans[k].T_world_sensor);
    const KnnIndex index(a.points);
    // Point-to-plane distance to the other scan's local surface (8 neighbours within 8 cm): the scan
    // lines are centimetres apart, so a point-to-point distance would measure sampling, not error.
    // Points the other scan did not see (occluded, or outside its field of view) have no surface there.
    auto to_surface = [&](const Eigen::Vector3d& q) -> std::optional<double> {
      const auto nn = index.knn(q, 8);
      if (nn.size() < 8 || nn.back().squared_distance_m2 > 0.08 * 0.08) return std::nullopt;
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (const auto& n : nn) mean += a.points[n.index].cast<double>();
      mean /= double(nn.size());
      Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
      for (const auto& n : nn) {
        const Eigen::Vector3d d = a.points[n.index].cast<double>() - mean;
        C += d * d.transpose();
      }
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
      return std::abs((q - mean).dot(es.eigenvectors().col(0)));
    };
    // Median distance to the surface, and the share of overlap points that have a surface within 8 cm.
    auto median_nn = [&](const Eigen::Isometry3d& T_err, double* share = nullptr) {
      const PointCloud b = transformed(scans[k + 1].cloud, T_err * scans[k + 1].T_world_sensor);
      std::vector<double> d;
      std::size_t overlap = 0;
      for (std::size_t i = 0; i < b.size(); i += 3) {
        const Eigen::Vector3d q = b.points[i].cast<double>();
        // Overlap: within 4 m of both sensors, where both scans sample the walls densely.
        if ((q - scans[k].T_world_sensor.translation()).norm() > 4.0 || (q - scans[k + 1].T_world_sensor.translation()).norm() > 4.0)
          continue;
        ++overlap;
        if (const auto e = to_surface(q)) d.push_back(*e);
      }
      if (share) *share = double(d.size()) / double(std::max<std::size_t>(1, overlap));
      if (share) {
        EXPECT_GT(d.size(), 500u);
      }
      if (d.empty()) return 1.0;
      std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
      return d[d.size() / 2];
    };
    double share = 0.0;
    const double truth = median_nn(Eigen::Isometry3d::Identity(), &share);
    EXPECT_LT(truth, 0.007) << "scans " << k << "," << k + 1 << ": 1 cm voxels (+-5 mm) and ~6 mm range noise";
    // Far along a narrow tunnel the walls are seen at grazing incidence and sparsely: only part of the
    // 4 m overlap has a surface of the other scan within 8 cm.
    EXPECT_GT(share, 0.15);
    const double off = median_nn(make_isometry(0, 0, 0.02, Eigen::Vector3d(0.03, 0.03, 0.0)));
    EXPECT_GT(off, 2.0 * truth) << "a 4 cm / 1 deg pose error must show";
  }
}

TEST(Sequence, PathHasThesisShapeAndImperfections) {
  const World w = make_tunnel_world({});
  const auto poses = plan_scan_poses(w, PathConfig{}, 1);
  ASSERT_EQ(poses.size(), 23u);
  // Up, then back: the x axis turns around after the 12th stop.
  EXPECT_GT(poses[11].translation().x(), poses[0].translation().x() + 25.0);
  EXPECT_GT(poses[0].linear().col(0).x(), 0.9);
  EXPECT_LT(poses[22].linear().col(0).x(), -0.9);
  double max_tilt = 0;
  for (std::size_t i = 1; i < 12; ++i) {
    EXPECT_NEAR((poses[i].translation() - poses[i - 1].translation()).norm(), 2.5, 0.8);
    max_tilt = std::max(max_tilt, std::acos(poses[i].linear().col(2).z()));
  }
  EXPECT_GT(max_tilt, 0.005) << "roll/pitch from the floor";
  EXPECT_LT(max_tilt, 0.15);
}

// --- Survey world -------------------------------------------------------------------------------------

TEST(Survey, ScansComeFromTheMapAndNeverSharePoints) {
  const fs::path zip = fs::path(SLIDEMAP_SHARED_DIR) / "datasets/subt-urban-alpha-lower/Urban_Circuit_LowRes_Scan_alpha_LowerFloor.pcd.zip";
  if (!fs::exists(zip)) GTEST_SKIP() << "no " << zip;
  const fs::path dir = temp_dir("subt");
  fs::create_directories(dir);
  const std::string cmd = "python3 -m zipfile -e '" + zip.string() + "' '" + dir.string() + "' >/dev/null 2>&1 || unzip -o -q '" +
                          zip.string() + "' -d '" + dir.string() + "'";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  PointCloud map = io::read_cloud((dir / "Urban_Circuit_LowRes_Scan_alpha_LowerFloor.pcd").string()).cloud;
  fs::remove_all(dir);
  SurveyConfig c;
  c.waypoints = {{-5.0, 10.0}, {-5.0, 40.0}};  // the long corridor
  const SurveyWorld sw(map, c);
  const KnnIndex map_index(sw.map().points);
  SequenceConfig sc;
  sc.path.scans = 2;
  sc.path.up_and_back = false;
  sc.scanner.type = ScannerType::Omni;
  sc.raw = true;
  std::vector<SequenceScan> scans;
  simulate_survey_sequence(sw, sc, [&](SequenceScan&& s) { scans.push_back(std::move(s)); });
  ASSERT_EQ(scans.size(), 2u);
  std::set<std::tuple<float, float, float>> seen;
  for (const auto& s : scans) {
    ASSERT_GT(s.cloud.size(), 10000u);
    const PointCloud w = transformed(s.cloud, s.T_world_sensor);
    std::size_t near = 0, shared = 0;
    for (const auto& p : w.points) {
      near += map_index.nearest(p.cast<double>()).squared_distance_m2 < 0.08 * 0.08;
      shared += !seen.insert({p.x(), p.y(), p.z()}).second;
    }
    EXPECT_GT(double(near) / w.size(), 0.98) << "scan points are re-sampled map surface";
    EXPECT_EQ(shared, 0u);
    // Visibility: a scan keeps a fraction of the map points in range, not all of them (walls hide rooms).
    std::size_t in_range = 0;
    for (const auto& p : sw.map().points) in_range += (p.cast<double>() - s.T_world_sensor.translation()).norm() < 30.0;
    EXPECT_LT(double(s.stats.rays), 0.9 * in_range);
  }
}

// --- Command line -------------------------------------------------------------------------------------

TEST(Cli, WritesAllFilesDeterministically) {
  const fs::path a = temp_dir("cli_a"), b = temp_dir("cli_b"), c = temp_dir("cli_c");
  std::string err;
  ASSERT_EQ(run_cli("simulate tunnel --out " + a.string() + " --scans 3 --seed 5", &err), 0) << err;
  ASSERT_EQ(run_cli("simulate tunnel --out " + b.string() + " --scans 3 --seed 5", &err), 0) << err;
  ASSERT_EQ(run_cli("simulate tunnel --out " + c.string() + " --scans 3 --seed 6", &err), 0) << err;
  for (const char* f : {"scans/scan_000.pcd", "scans/scan_001.pcd", "scans/scan_002.pcd", "poses_kitti.txt", "poses_tum.txt",
                        "world.ply", "centerline.csv", "meta.json"}) {
    ASSERT_TRUE(fs::exists(a / f)) << f;
    EXPECT_EQ(read_file(a / f), read_file(b / f)) << f << " differs for the same seed";
  }
  EXPECT_NE(read_file(a / "world.ply"), read_file(c / "world.ply")) << "a different seed, a different texture";
  EXPECT_NE(read_file(a / "scans/scan_000.pcd"), read_file(c / "scans/scan_000.pcd"));
  EXPECT_FALSE(fs::exists(a / "scans/scan_003.pcd"));
  // A shorter run into the same folder leaves no scans of the longer one behind.
  ASSERT_EQ(run_cli("simulate tunnel --out " + c.string() + " --scans 1 --seed 6", &err), 0) << err;
  EXPECT_TRUE(fs::exists(c / "scans/scan_000.pcd"));
  EXPECT_FALSE(fs::exists(c / "scans/scan_001.pcd"));

  // The files read back as what they claim.
  const auto poses = io::read_kitti_poses((a / "poses_kitti.txt").string());
  ASSERT_EQ(poses.size(), 3u);
  const auto loaded = io::read_cloud((a / "scans/scan_001.pcd").string());
  EXPECT_GT(loaded.cloud.size(), 10000u);
  EXPECT_TRUE(loaded.cloud.has_intensity());
  const auto meta = nlohmann::json::parse(read_file(a / "meta.json"));
  EXPECT_EQ(meta["seed"], 5);
  EXPECT_EQ(meta["world"], "tunnel");
  EXPECT_EQ(meta["path"]["scans"], 3);
  EXPECT_EQ(meta["voxel_size_m"], 0.01);
  EXPECT_TRUE(meta.contains("slidemap_version"));
  EXPECT_EQ(meta["scans"].size(), 3u);
  const std::string csv = read_file(a / "centerline.csv");
  EXPECT_EQ(csv.rfind("branch_id,x,y,z\n", 0), 0u);
  EXPECT_NE(csv.find("\n1,"), std::string::npos) << "the side passage's centerline";
  EXPECT_EQ(read_file(a / "world.ply").rfind("ply\n", 0), 0u);
  for (const auto& p : {a, b, c}) fs::remove_all(p);
}

TEST(Cli, HallOmniRawAndMine) {
  const fs::path h = temp_dir("cli_hall"), m = temp_dir("cli_mine");
  std::string err;
  ASSERT_EQ(run_cli("simulate hall --out " + h.string() + " --scans 2 --raw --noise 0.002", &err), 0) << err;
  const auto meta = nlohmann::json::parse(read_file(h / "meta.json"));
  EXPECT_EQ(meta["scanner"]["type"], "omni");
  EXPECT_TRUE(meta["raw"].get<bool>());
  EXPECT_EQ(meta["noise"]["range_sigma_m"], 0.002);
  ASSERT_EQ(run_cli("simulate mine --out " + m.string() + " --scans 2 --scanner omni --spacing 4", &err), 0) << err;
  EXPECT_TRUE(fs::exists(m / "scans/scan_001.pcd"));
  fs::remove_all(h);
  fs::remove_all(m);
}

TEST(Cli, BadArgumentsGiveClearErrors) {
  const fs::path d = temp_dir("cli_bad");
  std::string err;
  EXPECT_EQ(run_cli("simulate hall --out " + d.string() + " --finish rough", &err), 1);
  EXPECT_NE(err.find("applies to the tunnel world only"), std::string::npos) << err;
  EXPECT_EQ(run_cli("simulate tunnel --out " + d.string() + " --scans 500", &err), 1);
  EXPECT_NE(err.find("does not fit"), std::string::npos) << err;
  EXPECT_EQ(run_cli("simulate survey --out " + d.string(), &err), 1);
  EXPECT_NE(err.find("--survey"), std::string::npos) << err;
  EXPECT_EQ(run_cli("simulate cave --out " + d.string(), &err), 2);
  EXPECT_EQ(run_cli("simulate tunnel --out " + d.string() + " --scanner laser", &err), 2);
  EXPECT_EQ(run_cli("simulate tunnel", &err), 2);
  fs::remove_all(d);
}

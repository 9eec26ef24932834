// SPDX-License-Identifier: GPL-3.0-or-later
// mapping: evaluation against hand-computed values, the pose graph against a known trajectory with a
// wrong closure, an information-weighted mean and a 10,000-pose graph with 5% wrong edges (truth and
// least-squares oracles), whole-sequence mapping of a short simulated tunnel (ATE with and without loop
// closure), resume after a kill, the PNG encoder's checksums, and clean errors on bad input.
#include <gtest/gtest.h>

#include "tests/temp_root.hpp"
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/png.hpp"
#include "geometry/io/poses.hpp"
#include "geometry/transform.hpp"
#include "mapping/consistent_selection.hpp"
#include "mapping/evaluation.hpp"
#include "mapping/map_render.hpp"
#include "mapping/mapper.hpp"
#include "mapping/pose_graph.hpp"
#include "mapping/synthetic_graph.hpp"

namespace fs = std::filesystem;
using namespace slidemap;

namespace {

Eigen::Isometry3d at(double x, double y, double z, double yaw = 0) { return make_isometry(0, 0, yaw, {x, y, z}); }

std::string run(const std::string& cmd, int* code) {
  const std::string full = cmd + " 2>&1";
  FILE* p = popen(full.c_str(), "r");
  std::string out;
  char buf[4096];
  while (p && fgets(buf, sizeof buf, p)) out += buf;
  const int st = p ? pclose(p) : -1;
  *code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return out;
}

fs::path temp_dir(const std::string& name) {
  const fs::path d = slidemap::testing::process_temp_root("mapping") / name;
  fs::create_directories(d);
  return d;
}

// An up-and-back drive of n stops with a turn (with `turn_offset_m` of translation) in the middle:
// the ground truth of the selection tests.
std::vector<Eigen::Isometry3d> up_and_back_truth(std::size_t n, double spacing, double turn_offset_m, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> jitter(0.0, 0.05), yaw(0.0, 0.03);
  std::vector<Eigen::Isometry3d> T;
  const std::size_t up = (n + 1) / 2;
  for (std::size_t i = 0; i < n; ++i) {
    const bool back = i >= up;
    const double x = back ? (up - 1) * spacing - turn_offset_m - double(i - up) * spacing : double(i) * spacing;
    T.push_back(make_isometry(yaw(rng) * 0.3, yaw(rng) * 0.3, (back ? M_PI : 0.0) + yaw(rng), {x + jitter(rng), jitter(rng), 0.4}));
  }
  return T;
}

// The true relative transform with a registration's centimetre error.
Eigen::Isometry3d measured(const std::vector<Eigen::Isometry3d>& gt, std::size_t a, std::size_t b, std::mt19937_64& rng) {
  std::normal_distribution<double> t(0.0, 0.003), r(0.0, 0.001);  // a good registration's error
  return gt[a].inverse() * gt[b] * make_isometry(r(rng), r(rng), r(rng), {t(rng), t(rng), t(rng)});
}

// The pairs of the last k scans, each with its true answer (weight 1).
std::vector<CandidateEdge> true_edges(const std::vector<Eigen::Isometry3d>& gt, std::size_t k, std::mt19937_64& rng) {
  std::vector<CandidateEdge> edges;
  for (std::size_t i = 1; i < gt.size(); ++i)
    for (std::size_t j = i - std::min(i, k); j < i; ++j) edges.push_back({j, i, {{measured(gt, j, i, rng), 1.0, "answer"}}});
  return edges;
}

CandidateEdge* edge_of(std::vector<CandidateEdge>& edges, std::size_t a, std::size_t b) {
  for (auto& e : edges)
    if (e.base == a && e.scan == b) return &e;
  return nullptr;
}

double max_position_error(const std::vector<Eigen::Isometry3d>& est, const std::vector<Eigen::Isometry3d>& gt) {
  double m = 0;
  // The selection places scan 0 at the identity.
  for (std::size_t i = 0; i < gt.size(); ++i) m = std::max(m, (est[i].translation() - (gt[0].inverse() * gt[i]).translation()).norm());
  return m;
}

// The selection on a 23-scan up-and-back drive whose pairs include confident wrong answers: two
// reversed (the new scan turned 180 deg), two slid by metres along the tunnel, one at the turn, each
// the registration's only answer with full weight. The placement must match the truth as closely as
// without them, and none of the wrong answers may be chosen.
TEST(ConsistentSelection, InjectedWrongEdgesDoNotMoveTheMap) {
  for (double turn_offset : {0.0, 1.0, 2.0, 5.0}) {
    const auto gt = up_and_back_truth(23, 2.5, turn_offset, 7);
    std::mt19937_64 rng(11);
    std::vector<CandidateEdge> clean = true_edges(gt, 3, rng);
    std::vector<CandidateEdge> dirty = clean;
    const Eigen::Isometry3d flip = make_isometry(0, 0, M_PI, {0, 0, 0});
    const std::vector<std::pair<std::size_t, std::size_t>> wrong = {{4, 5}, {15, 16}, {7, 9}, {18, 19}, {11, 12}};
    edge_of(dirty, 4, 5)->hypotheses[0].T_base_scan = edge_of(dirty, 4, 5)->hypotheses[0].T_base_scan * flip;
    edge_of(dirty, 15, 16)->hypotheses[0].T_base_scan = edge_of(dirty, 15, 16)->hypotheses[0].T_base_scan * flip;
    edge_of(dirty, 7, 9)->hypotheses[0].T_base_scan.translation().x() += 3.0;
    edge_of(dirty, 18, 19)->hypotheses[0].T_base_scan.translation().x() -= 4.0;
    // At the turn (scan 11 is the last one out, 12 the first one back): the "no turn" answer.
    edge_of(dirty, 11, 12)->hypotheses[0].T_base_scan.linear() = Eigen::Matrix3d::Identity();
    const SelectionResult a = select_consistent(gt.size(), clean);
    const SelectionResult b = select_consistent(gt.size(), dirty);
    // Placed right: within the consistency tolerance (the chained placement drifts by centimetres).
    EXPECT_LT(max_position_error(a.T_world, gt), 0.25) << "turn offset " << turn_offset;
    EXPECT_LT(max_position_error(b.T_world, gt), 0.25) << "turn offset " << turn_offset;
    // The map, as the mapper makes it: the pose graph over the chosen hypotheses.
    auto optimise = [&](const SelectionResult& r, const std::vector<CandidateEdge>& edges) {
      std::vector<PoseGraphEdge> g;
      for (std::size_t k = 0; k < edges.size(); ++k)
        if (r.chosen[k] >= 0) g.push_back({edges[k].base, edges[k].scan, edges[k].hypotheses[std::size_t(r.chosen[k])].T_base_scan, 0.01, 0.003, std::nullopt});
      return optimize_pose_graph(r.T_world, g).T_world;
    };
    const auto map_a = optimise(a, clean), map_b = optimise(b, dirty);
    EXPECT_LT(max_position_error(map_a, gt), 0.06) << "turn offset " << turn_offset;
    for (std::size_t i = 0; i < gt.size(); ++i) {
      EXPECT_TRUE(b.placed[i]) << i;
      EXPECT_LT((map_a[i].translation() - map_b[i].translation()).norm(), 0.01) << "scan " << i << ", turn " << turn_offset;
    }
    for (std::size_t k = 0; k < dirty.size(); ++k) {
      const bool is_wrong = std::count(wrong.begin(), wrong.end(), std::make_pair(dirty[k].base, dirty[k].scan)) > 0;
      EXPECT_EQ(b.chosen[k], is_wrong ? -1 : 0) << dirty[k].base << " -> " << dirty[k].scan << ", turn " << turn_offset;
    }
  }
}

// Ambiguous pairs (the true and the reversed answer, alike in weight, in either order) are settled
// by their neighbours; a scan every pair into which was refused is placed from its pairs to later
// scans; a scan no pair reaches stays unplaced.
TEST(ConsistentSelection, AmbiguousPairsAreSettledAndGapsReported) {
  const auto gt = up_and_back_truth(15, 2.0, 1.0, 3);
  std::mt19937_64 rng(5);
  std::vector<CandidateEdge> edges = true_edges(gt, 3, rng);
  const Eigen::Isometry3d flip = make_isometry(0, 0, M_PI, {0, 0, 0});
  for (std::size_t i : {3u, 6u, 9u}) {
    CandidateEdge* e = edge_of(edges, i - 1, i);
    const WeightedHypothesis truth = e->hypotheses[0];
    e->hypotheses = {{truth.T_base_scan * flip, 0.6, "slide"}, {truth.T_base_scan, 0.55, "features"}};
  }
  // Scan 5: every pair into it refused (its pairs to scans 6-8 stand).
  for (std::size_t j : {2u, 3u, 4u}) edge_of(edges, j, 5)->hypotheses.clear();
  const SelectionResult r = select_consistent(gt.size(), edges);
  EXPECT_LT(max_position_error(r.T_world, gt), 0.25);
  for (std::size_t i : {3u, 6u, 9u}) {
    for (std::size_t k = 0; k < edges.size(); ++k)
      if (edges[k].base == i - 1 && edges[k].scan == i) EXPECT_EQ(r.chosen[k], 1) << "pair into " << i;
  }
  EXPECT_TRUE(r.placed[5]);

  // The last scan: no pair at all, so it is unplaced.
  std::vector<CandidateEdge> cut;
  for (const auto& e : edges)
    if (e.scan != 14) cut.push_back(e);
  const SelectionResult g = select_consistent(gt.size(), cut);
  EXPECT_FALSE(g.placed[14]);
  for (std::size_t i = 0; i < 14; ++i) EXPECT_TRUE(g.placed[i]) << i;
}

// A brute-force oracle on short sequences: every assignment of one hypothesis (or none) per scan's
// first pair, the best total weight of consistent hypotheses; the beam must reach it.
TEST(ConsistentSelection, BeamReachesTheBruteForceOptimum) {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const auto gt = up_and_back_truth(6, 2.0, 1.0, seed);
    std::mt19937_64 rng(seed * 31);
    std::vector<CandidateEdge> edges = true_edges(gt, 2, rng);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (auto& e : edges) {
      if (u(rng) < 0.4) e.hypotheses.push_back({e.hypotheses[0].T_base_scan * make_isometry(0, 0, M_PI, {0, 0, 0}), 0.2 + 0.8 * u(rng), "slide"});
      if (u(rng) < 0.3) std::swap(e.hypotheses[0].weight, e.hypotheses.back().weight);
    }
    // Brute force: placements from every chain of hypotheses of the (i-1, i) pairs.
    const SelectionConfig c;
    double best = -1;
    std::vector<std::size_t> choice(6, 0);
    std::function<void(std::size_t, std::vector<Eigen::Isometry3d>&)> rec = [&](std::size_t i, std::vector<Eigen::Isometry3d>& T) {
      if (i == gt.size()) {
        double score = 0;
        for (const auto& e : edges) {
          double w = 0;
          for (const auto& h : e.hypotheses)
            if (placements_agree(T[e.base] * h.T_base_scan, T[e.scan], c)) w = std::max(w, h.weight);
          score += w;
        }
        best = std::max(best, score);
        return;
      }
      std::vector<Eigen::Isometry3d> options;
      for (const auto& e : edges)
        if (e.scan == i)
          for (const auto& h : e.hypotheses) options.push_back(T[e.base] * h.T_base_scan);
      for (const auto& P : options) {
        T.push_back(P);
        rec(i + 1, T);
        T.pop_back();
      }
    };
    std::vector<Eigen::Isometry3d> T0 = {Eigen::Isometry3d::Identity()};
    rec(1, T0);
    const SelectionResult r = select_consistent(gt.size(), edges);
    EXPECT_NEAR(r.score, best, 1e-9) << "seed " << seed;
  }
}

TEST(ConsistentSelection, BadInputIsAnError) {
  EXPECT_THROW(select_consistent(3, {{2, 1, {}}}), Error);
  EXPECT_THROW(select_consistent(3, {{0, 3, {}}}), Error);
  EXPECT_THROW(select_consistent(3, {{0, 1, {{Eigen::Isometry3d::Identity(), 0.0, ""}}}}), Error);
  SelectionConfig c;
  c.beam_width = 0;
  EXPECT_THROW(select_consistent(3, {}, c), Error);
}

// A short simulated tunnel sequence (one way: the up-and-back turnaround is a known weak pair, see
// docs/mapping.md), simulated once for the whole file.
class SimulatedTunnel : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = temp_dir("sim").string();
    int code = 0;
    const std::string out = run(std::string(SLIDEMAP_BINARY) + " simulate tunnel --forward --scans 6 --out " + dir_, &code);
    ASSERT_EQ(code, 0) << out;
  }
  static std::vector<std::string> scans() {
    std::vector<std::string> f;
    for (const auto& e : fs::directory_iterator(fs::path(dir_) / "scans")) f.push_back(e.path().string());
    std::sort(f.begin(), f.end());
    return f;
  }
  static std::string dir_;
};
std::string SimulatedTunnel::dir_;

}  // namespace

// gt along x at 1 m steps; est offset sideways by +0.1, -0.1, -0.1, +0.1: zero mean and no correlation
// with x, so the Umeyama alignment is the identity and every ATE is 0.1 m. Relative motions differ by
// (0, -0.2, 0), 0, (0, 0.2, 0): RPE 0.2, 0, 0.2 (RMSE sqrt(0.08 / 3), mean 0.4 / 3), and with pure
// translations every point of the scan moves by the same 0.2, 0, 0.2 m.
TEST(Eval, HandComputedExample) {
  const std::vector<Eigen::Isometry3d> gt{at(0, 0, 0), at(1, 0, 0), at(2, 0, 0), at(3, 0, 0)};
  const std::vector<Eigen::Isometry3d> est{at(0, 0.1, 0), at(1, -0.1, 0), at(2, -0.1, 0), at(3, 0.1, 0)};
  const TrajectoryErrors t = trajectory_errors(est, gt);
  EXPECT_NEAR(t.T_gt_est.translation().norm(), 0.0, 1e-12);
  EXPECT_NEAR(rotation_angle(t.T_gt_est.linear()), 0.0, 1e-12);
  EXPECT_NEAR(t.ate.rmse, 0.1, 1e-12);
  EXPECT_NEAR(t.ate.max, 0.1, 1e-12);
  EXPECT_NEAR(t.rpe_translation.rmse, std::sqrt(0.08 / 3), 1e-12);
  EXPECT_NEAR(t.rpe_translation.mean, 0.4 / 3, 1e-12);
  EXPECT_NEAR(t.rpe_translation.median, 0.2, 1e-12);
  EXPECT_NEAR(t.rpe_rotation_deg.max, 0.0, 1e-9);

  PointCloud c;
  c.points = {{1, 2, 3}, {-4, 0, 1}, {0, 0, 0}};
  const std::vector<PointCloud> scans(4, c);
  const auto pe = pair_point_errors(est, gt, scans);
  ASSERT_EQ(pe.size(), 3u);
  EXPECT_NEAR(pe[0], 0.2, 1e-6);
  EXPECT_NEAR(pe[1], 0.0, 1e-6);
  EXPECT_NEAR(pe[2], 0.2, 1e-6);
  const ErrorStats s = error_stats(pe);
  EXPECT_NEAR(s.mean, 0.4 / 3, 1e-6);
  EXPECT_NEAR(s.std, std::sqrt(0.08 / 3 - (0.4 / 3) * (0.4 / 3)), 1e-6);  // population std, as evo
}

// An estimate that is the truth moved by a rigid transform has zero ATE and zero RPE.
TEST(Eval, RigidlyMovedTrajectoryHasZeroError) {
  std::vector<Eigen::Isometry3d> gt, est;
  const Eigen::Isometry3d M = make_isometry(0.3, -0.2, 1.9, {5, -3, 2});
  for (int i = 0; i < 10; ++i) {
    gt.push_back(make_isometry(0.01 * i, 0.02, 0.1 * i, {double(i), std::sin(i * 0.5), 0.1 * i}));
    est.push_back(M * gt.back());
  }
  const TrajectoryErrors t = trajectory_errors(est, gt);
  EXPECT_LT(t.ate.max, 1e-9);
  EXPECT_LT(t.rpe_translation.max, 1e-9);
  EXPECT_LT(t.rpe_rotation_deg.max, 1e-6);
  // A rotation of a point about a pose: mean point error of the same relative transforms is zero too.
  EXPECT_THROW(trajectory_errors(est, std::vector<Eigen::Isometry3d>(3)), Error);
}

// A square loop, odometry with a heading bias (drifts), one true closure and one wrong closure: the
// robust graph lands where least squares without the wrong closure does, and gives that edge a small weight.
TEST(PoseGraph, ClosesLoopAndRejectsWrongClosure) {
  std::vector<Eigen::Isometry3d> truth;
  for (int i = 0; i < 16; ++i) {
    const int side = i / 4, k = i % 4;
    const double yaw = side * M_PI / 2;
    Eigen::Vector3d corner[4] = {{0, 0, 0}, {4, 0, 0}, {4, 4, 0}, {0, 4, 0}};
    const Eigen::Vector3d dir(std::cos(yaw), std::sin(yaw), 0);
    truth.push_back(make_isometry(0, 0, yaw, corner[side] + dir * k));
  }
  std::vector<PoseGraphEdge> edges;
  std::vector<Eigen::Isometry3d> odo{truth[0]};
  const Eigen::Isometry3d bias = make_isometry(0, 0, 0.03, {0.02, 0, 0});
  for (int i = 1; i < 16; ++i) {
    const Eigen::Isometry3d Z = truth[i - 1].inverse() * truth[i] * bias;
    edges.push_back({std::size_t(i - 1), std::size_t(i), Z, 0.05, 0.02, std::nullopt});
    odo.push_back(odo.back() * Z);
  }
  edges.push_back({0, 15, truth[0].inverse() * truth[15], 0.05, 0.02, std::nullopt});  // true closure
  edges.push_back({2, 10, make_isometry(0, 0, 0.5, {3, 1, 0}), 0.05, 0.02, std::nullopt});  // wrong closure
  const double drift_before = (odo[15].translation() - truth[15].translation()).norm();
  const PoseGraphResult r = optimize_pose_graph(odo, edges);
  // The oracle: least squares on the graph without the wrong closure.
  std::vector<PoseGraphEdge> clean(edges.begin(), edges.end() - 1);
  PoseGraphConfig plain;
  plain.loss = RobustLoss::None;
  const PoseGraphResult ref = optimize_pose_graph(odo, clean, plain);
  double worst = 0;
  for (int i = 0; i < 16; ++i) worst = std::max(worst, (r.T_world[i].translation() - ref.T_world[i].translation()).norm());
  EXPECT_GT(drift_before, 0.8);
  EXPECT_LT(worst, 0.1);
  EXPECT_LT((r.T_world[15].translation() - truth[15].translation()).norm(), 0.3 * drift_before);
  EXPECT_LT(r.edge_weights.back(), 0.05);
  EXPECT_GT(r.edge_weights[15], 0.2);
  EXPECT_NEAR((r.T_world[0].translation() - odo[0].translation()).norm(), 0.0, 1e-6);  // the gauge holds

  std::vector<PoseGraphEdge> bad{{0, 99, Eigen::Isometry3d::Identity(), 0.05, 0.02, std::nullopt}};
  EXPECT_THROW(optimize_pose_graph(odo, bad), Error);
}

// Two measurements of where node 1 is, each precise in another direction (full, correlated
// information matrices): least squares is the information-weighted mean, x = (I_a + I_b)^-1 (I_a z_a +
// I_b z_b), exactly, because with pure translations the residual is linear in the position.
TEST(PoseGraph, InformationWeightedMeanOfTwoMeasurements) {
  Matrix6d Ia = Matrix6d::Identity() * 1e4, Ib = Ia;
  Eigen::Matrix3d Ra = Eigen::Matrix3d::Zero(), Rb = Eigen::Matrix3d::Zero();
  Ra.diagonal() << 1e4, 1e2, 1e3;
  Rb.diagonal() << 1e2, 1e4, 4e3;
  const Eigen::Matrix3d turn = Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  Ia.topLeftCorner<3, 3>() = turn * Ra * turn.transpose();  // off-diagonal terms
  Ib.topLeftCorner<3, 3>() = Rb;
  const Eigen::Vector3d za(1.0, 0.5, 0.1), zb(1.4, 0.0, -0.2);
  std::vector<PoseGraphEdge> edges(2);
  edges[0].a = edges[1].a = 0;
  edges[0].b = edges[1].b = 1;
  edges[0].T_a_b.translation() = za;
  edges[1].T_a_b.translation() = zb;
  edges[0].information = Ia;
  edges[1].information = Ib;
  PoseGraphConfig plain;
  plain.loss = RobustLoss::None;
  const PoseGraphResult r = optimize_pose_graph({at(0, 0, 0), at(3, -2, 1)}, edges, plain);
  const Eigen::Matrix3d A = Ia.topLeftCorner<3, 3>() + Ib.topLeftCorner<3, 3>();
  const Eigen::Vector3d expected = A.ldlt().solve(Ia.topLeftCorner<3, 3>() * za + Ib.topLeftCorner<3, 3>() * zb);
  EXPECT_TRUE(r.converged) << r.message;
  EXPECT_LT((r.T_world[1].translation() - expected).norm(), 1e-6);
  EXPECT_LT(rotation_angle(r.T_world[1].linear()), 1e-6);
  EXPECT_LT((r.T_world[0].translation()).norm(), 1e-12);  // the gauge holds
  // The cost: 0.5 (e_a^T I_a e_a + e_b^T I_b e_b) at the answer.
  const Eigen::Vector3d ea = expected - za, eb = expected - zb;
  const double cost = 0.5 * (ea.dot(Ia.topLeftCorner<3, 3>() * ea) + eb.dot(Ib.topLeftCorner<3, 3>() * eb));
  EXPECT_NEAR(r.final_cost, cost, 1e-6 * cost);
  EXPECT_NEAR(r.edge_whitened_error[0], std::sqrt(ea.dot(Ia.topLeftCorner<3, 3>() * ea)), 1e-5);

  Matrix6d not_definite = Ia;
  not_definite(2, 2) = -1;
  edges[0].information = not_definite;
  EXPECT_THROW(optimize_pose_graph({at(0, 0, 0), at(3, -2, 1)}, edges, plain), Error);
  edges[0].information.reset();
  edges[0].sigma_rotation_rad = 0;
  EXPECT_THROW(optimize_pose_graph({at(0, 0, 0), at(3, -2, 1)}, edges, plain), Error);
}

// The scale target: 10,000 poses on 51 laps of a circuit, 30,994 edges (each pose to the last
// 3, and 1,000 closures to the previous lap), 5% of them replaced by wrong transforms (slid 1-5 m,
// reversed, or turned 30-180 deg), started from the truth moved by a slow 0.3 m / 0.6 deg drift and
// 2 cm / 0.1 deg of noise (0.47 m, 1.1 deg at worst). Oracles: the truth (every pose within 6 cm and 0.1 deg), least squares on the
// graph without the wrong edges (the best these measurements allow: within 2 cm of it), and least
// squares with them (metres off: the wrong edges matter). Timed by bench/bench_pose_graph.cpp.
TEST(PoseGraph, TenThousandNodesWithFivePercentWrongEdges) {
  const SyntheticGraph g = make_synthetic_pose_graph();
  ASSERT_EQ(g.T_world_true.size(), 10000u);
  EXPECT_EQ(g.sequential_edges, 29994u);
  EXPECT_EQ(g.loop_edges, 1000u);
  EXPECT_EQ(g.wrong_edges, std::size_t(std::llround(0.05 * double(g.edges.size()))));
  auto worst = [](const std::vector<Eigen::Isometry3d>& T, const std::vector<Eigen::Isometry3d>& ref, double* worst_deg) {
    double m = 0;
    *worst_deg = 0;
    for (std::size_t i = 0; i < T.size(); ++i) {
      m = std::max(m, (T[i].translation() - ref[i].translation()).norm());
      *worst_deg = std::max(*worst_deg, rotation_angle(ref[i].linear().transpose() * T[i].linear()) * 180 / M_PI);
    }
    return m;
  };
  double deg = 0;
  EXPECT_GT(worst(g.T_world_initial, g.T_world_true, &deg), 0.3);
  const PoseGraphResult r = optimize_pose_graph(g.T_world_initial, g.edges);
  EXPECT_TRUE(r.converged) << r.message;
  EXPECT_LT(worst(r.T_world, g.T_world_true, &deg), 0.06);
  EXPECT_LT(deg, 0.1);
  double worst_wrong_weight = 0, sum_good_weight = 0;
  for (std::size_t k = 0; k < g.edges.size(); ++k) {
    if (g.wrong[k]) worst_wrong_weight = std::max(worst_wrong_weight, r.edge_weights[k]);
    else sum_good_weight += r.edge_weights[k];
  }
  EXPECT_LT(worst_wrong_weight, 0.01);
  EXPECT_GT(sum_good_weight / double(g.edges.size() - g.wrong_edges), 0.3);

  PoseGraphConfig plain;
  plain.loss = RobustLoss::None;
  std::vector<PoseGraphEdge> clean;
  for (std::size_t k = 0; k < g.edges.size(); ++k)
    if (!g.wrong[k]) clean.push_back(g.edges[k]);
  const PoseGraphResult oracle = optimize_pose_graph(g.T_world_initial, clean, plain);
  EXPECT_LT(worst(r.T_world, oracle.T_world, &deg), 0.02);
  const PoseGraphResult ls = optimize_pose_graph(g.T_world_initial, g.edges, plain);
  EXPECT_GT(worst(ls.T_world, g.T_world_true, &deg), 1.0);
}

TEST(Png, ChecksumsAndLayout) {
  const std::string check = "123456789";
  EXPECT_EQ(io::crc32(reinterpret_cast<const std::uint8_t*>(check.data()), check.size()), 0xCBF43926u);
  const std::string wiki = "Wikipedia";
  EXPECT_EQ(io::adler32(reinterpret_cast<const std::uint8_t*>(wiki.data()), wiki.size()), 0x11E60398u);
  io::RgbImage img(300, 300, 7);  // 270 kB raw: several stored blocks
  const auto png = io::encode_png(img);
  ASSERT_GT(png.size(), 300u * (300u * 3u + 1u));
  EXPECT_EQ(png[1], 'P');
  EXPECT_EQ(std::string(png.end() - 8, png.end() - 4), "IEND");
  EXPECT_THROW(io::encode_png(io::RgbImage{}), Error);
}

/// `slidemap simulate tunnel ARGS` into a temporary folder: its scans' files and ground truth.
struct SimulatedFiles {
  std::string dir;
  std::vector<std::string> files;
  std::vector<Eigen::Isometry3d> gt;
};
SimulatedFiles simulate_files(const std::string& name, const std::string& args) {
  SimulatedFiles s;
  s.dir = temp_dir(name).string();
  int code = 0;
  const std::string out = run(std::string(SLIDEMAP_BINARY) + " simulate tunnel " + args + " --out " + s.dir, &code);
  EXPECT_EQ(code, 0) << out;
  for (const auto& e : fs::directory_iterator(fs::path(s.dir) / "scans")) s.files.push_back(e.path().string());
  std::sort(s.files.begin(), s.files.end());
  s.gt = io::read_poses((fs::path(s.dir) / "poses_kitti.txt").string());
  return s;
}

/// The files mapped with fusion and loop closure (the demo's settings).
MapResult map_fusion(const std::vector<std::string>& files) {
  MapConfig config;
  config.method = PairMethod::Fusion;
  config.loop_closure = true;
  return build_map(files.size(), [&](std::size_t i) { return io::read_cloud(files[i]).cloud; }, config);
}

// An up-and-back run whose robot turns round between two stops (scans 4 and 5 face opposite ways and
// share almost nothing, as the nodding scanner looks forward): the mapper must look back past the
// turn, and the map must still match the simulator's ground truth.
// The top view marks a rejected pair by an orange line between its scans and a gap by a blue ring:
// on an empty map of three poses 10 m apart, the pixel halfway between poses 0 and 2 is orange only
// when the pair (0, 2) is marked, and pose 1 has blue about it only when it is a gap.
TEST(MapRender, MarksRejectedPairsAndGaps) {
  const std::vector<Eigen::Isometry3d> T = {at(0, 0, 0), at(10, 5, 0), at(20, 0, 0)};
  PointCloud empty;
  MapImageConfig c;
  c.max_pixels = 500;
  const io::RgbImage plain = render_map(empty, T, MapView::Top, c);
  MapMarks marks;
  marks.rejected_pairs = {{0, 2}};
  marks.gap_scans = {1};
  const io::RgbImage marked = render_map(empty, T, MapView::Top, c, marks);
  ASSERT_EQ(plain.width, marked.width);
  // Pixel of a world point: the image spans x 0..20 and y 0..5 inside the margins, top row = max y.
  const double px = std::max(c.min_pixel_m, 20.0 / (c.max_pixels - 2 * c.margin_px));
  auto pixel = [&](const io::RgbImage& img, double x, double y) {
    const int u = int(c.margin_px + x / px), v = int(c.margin_px + (5.0 - y) / px);
    const std::uint8_t* p = &img.rgb[(std::size_t(v) * std::size_t(img.width) + std::size_t(u)) * 3];
    return std::array<int, 3>{p[0], p[1], p[2]};
  };
  EXPECT_EQ(pixel(plain, 10, 0), (std::array<int, 3>{255, 255, 255}));
  EXPECT_EQ(pixel(marked, 10, 0), (std::array<int, 3>{240, 140, 0}));
  const double ring = 5.5 * px;  // between the red dot (3 px) and the ring's edge (7 px)
  EXPECT_EQ(pixel(plain, 10 + ring, 5), (std::array<int, 3>{255, 255, 255}));
  EXPECT_EQ(pixel(marked, 10 + ring, 5), (std::array<int, 3>{30, 60, 220}));
}

TEST(UpAndBackTunnel, TurnaroundIsMappedAgainstGroundTruth) {
  const SimulatedFiles sim = simulate_files("upback", "--scans 10 --seed 3");
  ASSERT_EQ(sim.files.size(), 10u);
  const auto& gt = sim.gt;
  // The truth has the turn: some consecutive pair turns by more than 135 deg.
  bool turn = false;
  for (std::size_t i = 0; i + 1 < gt.size(); ++i)
    turn = turn || rotation_angle((gt[i].inverse() * gt[i + 1]).linear()) > 135.0 * M_PI / 180.0;
  ASSERT_TRUE(turn);
  const MapResult r = map_fusion(sim.files);
  const TrajectoryErrors odo = trajectory_errors(r.T_world_odometry, gt);
  const TrajectoryErrors lc = trajectory_errors(r.T_world, gt);
  std::cout << "ATE chain " << odo.ate.rmse << " m, with loop closure " << lc.ate.rmse << " m (" << r.loops_accepted << "/"
            << r.loop_candidates << " closures)\n";
  EXPECT_LT(odo.ate.rmse, 0.10);
  EXPECT_LT(lc.ate.rmse, 0.10);
  EXPECT_LE(lc.ate.rmse, odo.ate.rmse + 0.005);
  fs::remove_all(sim.dir);
}

// The demo's sequence (`slidemap simulate tunnel` defaults: 23 scans up and back, seed 1), mapped as
// `slidemap demo` maps it. A verification change once nearly shipped that left the pairs' own
// figures unchanged but broke this map (pair 17 -> 18 of the way back refused its refinement, the
// mapper took a look-back edge 5 m off: ATE 2.7 m); this holds the whole chain to the ground truth.
TEST(UpAndBackTunnel, DemoSequenceMapsAgainstGroundTruth) {
  const SimulatedFiles sim = simulate_files("demo_seq", "");
  ASSERT_EQ(sim.files.size(), 23u);
  const auto& gt = sim.gt;
  const MapResult r = map_fusion(sim.files);
  const TrajectoryErrors odo = trajectory_errors(r.T_world_odometry, gt);
  const TrajectoryErrors lc = trajectory_errors(r.T_world, gt);
  std::cout << "ATE chain " << odo.ate.rmse << " m, with loop closure " << lc.ate.rmse << " m\n";
  EXPECT_LT(odo.ate.rmse, 0.10);
  EXPECT_LT(lc.ate.rmse, 0.10);
  // Every closure used agrees with the true relative rotation (its candidates pair the way out with
  // the way back, 180 degrees apart: closures matched the wrong way round were accepted before the
  // rotation gate, 0 instead of 180 degrees).
  for (const EdgeRecord& e : r.edges) {
    if (!e.loop || !e.used) continue;
    const Eigen::Isometry3d truth = gt[e.base].inverse() * gt[e.scan];
    EXPECT_LT(Eigen::AngleAxisd(truth.linear().transpose() * e.T_base_scan.linear()).angle() * 180 / M_PI, 30.0)
        << "closure " << e.base << " -> " << e.scan;
  }
  fs::remove_all(sim.dir);
}

// The library on the short sequence: the chain reaches a low ATE; loop closure does not make it worse.
TEST_F(SimulatedTunnel, MapReachesLowAteAndLoopClosureHelps) {
  const auto files = scans();
  ASSERT_EQ(files.size(), 6u);
  const auto gt = io::read_poses((fs::path(dir_) / "poses_kitti.txt").string());
  MapConfig config;
  config.method = PairMethod::Fusion;
  config.last_k = 2;
  config.loop_closure = true;
  std::size_t progress_calls = 0, checkpoints = 0;
  MapCallbacks cb;
  cb.progress = [&](const MapProgress&) { ++progress_calls; };
  cb.checkpoint = [&](const std::vector<EdgeRecord>&) { ++checkpoints; };
  const MapResult r = build_map(files.size(), [&](std::size_t i) { return io::read_cloud(files[i]).cloud; }, config, {}, cb);
  ASSERT_EQ(r.T_world.size(), 6u);
  const TrajectoryErrors odo = trajectory_errors(r.T_world_odometry, gt);
  const TrajectoryErrors lc = trajectory_errors(r.T_world, gt);
  std::cout << "ATE chain " << odo.ate.rmse << " m, with loop closure " << lc.ate.rmse << " m (" << r.loops_accepted << "/"
            << r.loop_candidates << " closures)\n";
  EXPECT_LT(lc.ate.rmse, 0.10);
  EXPECT_LE(lc.ate.rmse, odo.ate.rmse + 0.01);
  EXPECT_EQ(checkpoints, r.edges.size());
  EXPECT_GE(progress_calls, r.edges.size());

  // Reusing every record registers nothing again and gives the same poses.
  std::size_t again = 0;
  cb.checkpoint = [&](const std::vector<EdgeRecord>&) { ++again; };
  const MapResult r2 = build_map(files.size(), [&](std::size_t i) { return io::read_cloud(files[i]).cloud; }, config, r.edges, cb);
  EXPECT_EQ(again, 0u);
  for (std::size_t i = 0; i < 6; ++i) EXPECT_LT(pose_error(r.T_world[i], r2.T_world[i]).translation_m, 1e-9);
}

// Kill the CLI after its first checkpoint, resume, and compare with an uninterrupted run.
TEST_F(SimulatedTunnel, ResumeAfterKillGivesTheSamePoses) {
  const fs::path full = temp_dir("full"), killed = temp_dir("killed");
  const std::string bin = SLIDEMAP_BINARY;
  const std::string args = " map " + (fs::path(dir_) / "scans").string() + " --method fusion --last 1 --out ";
  int code = 0;
  std::string out = run(bin + args + full.string(), &code);
  ASSERT_EQ(code, 0) << out;

  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string scans = (fs::path(dir_) / "scans").string(), o = killed.string();
    freopen("/dev/null", "w", stderr);
    execl(bin.c_str(), bin.c_str(), "map", scans.c_str(), "--method", "fusion", "--last", "1", "--out", o.c_str(), (char*)nullptr);
    _exit(127);
  }
  const fs::path cp = killed / "checkpoint.json";
  const auto t0 = std::chrono::steady_clock::now();
  while (!fs::exists(cp) && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120))
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  kill(pid, SIGKILL);
  int st = 0;
  waitpid(pid, &st, 0);
  ASSERT_TRUE(fs::exists(cp));
  ASSERT_TRUE(WIFSIGNALED(st)) << "the run finished before it could be killed";
  EXPECT_FALSE(fs::exists(killed / "poses_kitti.txt"));

  out = run(bin + args + killed.string() + " --resume", &code);
  ASSERT_EQ(code, 0) << out;
  EXPECT_NE(out.find("resuming"), std::string::npos) << out;
  const auto a = io::read_kitti_poses((full / "poses_kitti.txt").string());
  const auto b = io::read_kitti_poses((killed / "poses_kitti.txt").string());
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_LT(pose_error(a[i], b[i]).translation_m, 1e-5) << "pose " << i;
  std::ifstream rep(killed / "report.json");
  std::stringstream ss;
  ss << rep.rdbuf();
  EXPECT_EQ(ss.str().find("\"registrations_reused\": 0"), std::string::npos);
  for (const char* f : {"map.ply", "map.pcd", "map_top.png", "map_side.png", "poses_tum.txt"}) EXPECT_TRUE(fs::exists(killed / f)) << f;
  // The merged map reads back with slidemap's own reader.
  EXPECT_GT(io::read_cloud((killed / "map.pcd").string()).cloud.size(), 1000u);
  EXPECT_GT(io::read_cloud((killed / "map.ply").string()).cloud.size(), 1000u);

  // eval on the CLI: JSON with the pair table.
  out = run(bin + " eval --est " + (full / "poses_kitti.txt").string() + " --gt " + (fs::path(dir_) / "poses_kitti.txt").string() +
                " --scans " + (fs::path(dir_) / "scans").string() + " --json",
            &code);
  ASSERT_EQ(code, 0) << out;
  EXPECT_NE(out.find("\"pair_error_cm\""), std::string::npos);
  EXPECT_NE(out.find("\"ate_m\""), std::string::npos);
}

// One unusable scan in a sequence (a single point): the map goes on without it, names the file and
// the reason in report.json, places every other scan against ground truth, and exits 1 unless
// --allow-gaps. The outputs' manifest lists them; an edited checkpoint is refused on --resume.
TEST_F(SimulatedTunnel, BadScanIsAGapAndTheMapGoesOn) {
  const fs::path in = temp_dir("gap_in"), out = temp_dir("gap_out");
  const auto files = scans();
  // The bad scan's name is not UTF-8 either: the report and the checkpoint must stay valid JSON.
  for (std::size_t i = 0; i < files.size(); ++i)
    if (i != 3) fs::copy_file(files[i], in / fs::path(files[i]).filename());
  const fs::path bad = in / "scan_003_\xff.pcd";
  PointCloud one;
  one.points = {{1.0f, 2.0f, 3.0f}};
  io::write_cloud(bad.string(), one);
  const std::string bin = SLIDEMAP_BINARY;
  int code = 0;
  std::string log = run(bin + " map " + in.string() + " --out " + out.string(), &code);
  EXPECT_EQ(code, 1) << log;
  EXPECT_NE(log.find("scan_003_"), std::string::npos) << log;
  EXPECT_NE(log.find("--allow-gaps"), std::string::npos) << log;
  EXPECT_TRUE(fs::exists(out / "manifest.json"));
  log = run(bin + " map " + in.string() + " --out " + out.string() + " --allow-gaps --gt " + (fs::path(dir_) / "poses_kitti.txt").string(), &code);
  ASSERT_EQ(code, 0) << log;
  EXPECT_NE(log.find("against the ground truth"), std::string::npos) << log;
  std::ifstream rep_in(out / "report.json");
  const auto rep = nlohmann::json::parse(rep_in);
  EXPECT_EQ(rep["evaluation"]["ate_m"]["count"].get<int>(), 6);
  {  // the evaluation of the written poses against the given file
    const TrajectoryErrors t = trajectory_errors(io::read_kitti_poses((out / "poses_kitti.txt").string()),
                                                 io::read_poses((fs::path(dir_) / "poses_kitti.txt").string()));
    EXPECT_NEAR(rep["evaluation"]["ate_m"]["rmse"].get<double>(), t.ate.rmse, 1e-6);
  }
  EXPECT_EQ(rep["gaps"].get<int>(), 1);
  EXPECT_EQ(rep["scan_status"][3].get<std::string>(), "failed");
  EXPECT_NE(rep["scan_problems"]["3"]["reason"].get<std::string>().find("1 points"), std::string::npos);
  // Every other scan where the simulator put it (the map's frame is scan 0's).
  const auto gt = io::read_poses((fs::path(dir_) / "poses_kitti.txt").string());
  const auto est = io::read_kitti_poses((out / "poses_kitti.txt").string());
  for (std::size_t i = 0; i < gt.size(); ++i)
    if (i != 3) EXPECT_LT(((gt[0].inverse() * gt[i]).translation() - est[i].translation()).norm(), 0.15) << "scan " << i;
  // The manifest names every output with its size.
  std::ifstream man_in(out / "manifest.json");
  const auto man = nlohmann::json::parse(man_in);
  std::size_t listed = 0;
  for (const auto& o : man["outputs"]) {
    EXPECT_EQ(o["bytes"].get<std::uintmax_t>(), fs::file_size(out / o["file"].get<std::string>())) << o["file"];
    ++listed;
  }
  EXPECT_GE(listed, 7u);
  // An edited checkpoint (a transform changed by a kilometre) is refused, saying so.
  std::ifstream cp_in(out / "checkpoint.json");
  std::stringstream cp;
  cp << cp_in.rdbuf();
  std::string text = cp.str();
  const auto at_t = text.find("\"T_base_scan\":[");
  ASSERT_NE(at_t, std::string::npos);
  text.insert(at_t + 15, "1000");
  std::ofstream(out / "checkpoint.json") << text;
  log = run(bin + " map " + in.string() + " --out " + out.string() + " --allow-gaps --resume", &code);
  EXPECT_EQ(code, 1) << log;
  EXPECT_NE(log.find("checksum"), std::string::npos) << log;
  fs::remove_all(in);
  fs::remove_all(out);
}

TEST(MapCli, BadInputGivesCleanErrors) {
  const std::string bin = SLIDEMAP_BINARY;
  const fs::path empty = temp_dir("empty"), out = temp_dir("out_bad");
  int code = 0;
  std::string o = run(bin + " map /nonexistent/folder --out " + out.string(), &code);
  EXPECT_EQ(code, 1) << o;
  EXPECT_NE(o.find("slidemap: error: /nonexistent/folder"), std::string::npos) << o;
  o = run(bin + " map " + empty.string() + " --out " + out.string(), &code);
  EXPECT_EQ(code, 1) << o;
  EXPECT_NE(o.find("no point cloud files"), std::string::npos) << o;
  { std::ofstream(empty / "bad.pcd") << "not a pcd\n"; }
  o = run(bin + " map " + (empty / "bad.pcd").string() + " " + (empty / "bad.pcd").string() + " --out " + out.string(), &code);
  EXPECT_EQ(code, 1) << o;
  EXPECT_NE(o.find("slidemap: error:"), std::string::npos) << o;
  { std::ofstream(empty / "a.txt") << "0 0 0 1 0 0 0 1\n1 0 0 1 0 0 0 1\n"; }
  { std::ofstream(empty / "b.txt") << "0 0 0 1 0 0 0 1\n"; }
  o = run(bin + " eval --est " + (empty / "a.txt").string() + " --gt " + (empty / "b.txt").string(), &code);
  EXPECT_EQ(code, 1) << o;
  EXPECT_NE(o.find("ground truth 1"), std::string::npos) << o;
  o = run(bin + " map " + empty.string() + " --out " + out.string() + " --last 0", &code);
  EXPECT_EQ(code, 2) << o;
  EXPECT_THROW(build_map(0, [](std::size_t) { return PointCloud{}; }, MapConfig{}), Error);
}

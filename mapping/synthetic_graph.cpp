// SPDX-License-Identifier: GPL-3.0-or-later
#include "mapping/synthetic_graph.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include "geometry/error.hpp"

namespace slidemap {
namespace {

constexpr double kStraight_m = 50.0, kRadius_m = 15.0, kStep_m = 1.0;
const double kLap_m = 2 * kStraight_m + 2 * M_PI * kRadius_m;

Eigen::Isometry3d exp_se3(const Eigen::Vector3d& t, const Eigen::Vector3d& w) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  const double a = w.norm();
  if (a > 0) T.linear() = Eigen::AngleAxisd(a, w / a).toRotationMatrix();
  T.translation() = t;
  return T;
}

// The circuit at arc length s: position (x, y) and heading, lap by lap.
void circuit(double s, double& x, double& y, double& yaw) {
  double u = std::fmod(s, kLap_m);
  if (u < kStraight_m) {  // along +x at y = -R
    x = u, y = -kRadius_m, yaw = 0;
    return;
  }
  u -= kStraight_m;
  if (u < M_PI * kRadius_m) {  // bend round (L, 0)
    const double a = u / kRadius_m - M_PI / 2;
    x = kStraight_m + kRadius_m * std::cos(a), y = kRadius_m * std::sin(a), yaw = a + M_PI / 2;
    return;
  }
  u -= M_PI * kRadius_m;
  if (u < kStraight_m) {  // back along -x at y = +R
    x = kStraight_m - u, y = kRadius_m, yaw = M_PI;
    return;
  }
  u -= kStraight_m;
  const double a = u / kRadius_m + M_PI / 2;  // bend round (0, 0)
  x = kRadius_m * std::cos(a), y = kRadius_m * std::sin(a), yaw = a + M_PI / 2;
}

Eigen::Isometry3d true_pose(std::size_t i) {
  const double s = double(i) * kStep_m;
  const double lap = s / kLap_m;
  double x, y, yaw;
  circuit(s, x, y, yaw);
  // Each lap a little to the side (along the left normal) and up or down of the last.
  const double side = 0.6 * std::sin(1.3 * lap), z = 0.4 * std::sin(2 * M_PI * s / kLap_m * 3) + 0.3 * std::cos(0.7 * lap);
  x -= side * std::sin(yaw);
  y += side * std::cos(yaw);
  const double pitch = 0.03 * std::sin(2 * M_PI * s / 37.0), roll = 0.02 * std::sin(2 * M_PI * s / 23.0 + lap);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

}  // namespace

SyntheticGraph make_synthetic_pose_graph(const SyntheticGraphConfig& c) {
  if (c.nodes < 2) throw Error("synthetic graph nodes", "must be at least 2");
  if (c.last_k < 1) throw Error("synthetic graph last_k", "must be at least 1");
  if (!(c.wrong_fraction >= 0.0 && c.wrong_fraction < 1.0)) throw Error("synthetic graph wrong_fraction", "must be in [0, 1)");
  if (!(c.noise_translation_m > 0.0) || !(c.noise_rotation_rad > 0.0))
    throw Error("synthetic graph noise", "noise_translation_m and noise_rotation_rad must be positive (they are the sigmas)");
  std::mt19937_64 rng(c.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  auto gauss3 = [&](double sigma) -> Eigen::Vector3d { return Eigen::Vector3d(normal(rng), normal(rng), normal(rng)) * sigma; };

  SyntheticGraph g;
  const std::size_t n = c.nodes;
  for (std::size_t i = 0; i < n; ++i) g.T_world_true.push_back(true_pose(i));

  // A measurement: the true relative pose, perturbed on the right by the noise.
  auto measure = [&](std::size_t a, std::size_t b) {
    PoseGraphEdge e;
    e.a = a, e.b = b;
    e.T_a_b = g.T_world_true[a].inverse() * g.T_world_true[b] * exp_se3(gauss3(c.noise_translation_m), gauss3(c.noise_rotation_rad));
    e.sigma_translation_m = c.noise_translation_m;
    e.sigma_rotation_rad = c.noise_rotation_rad;
    return e;
  };
  for (std::size_t i = 1; i < n; ++i)
    for (std::size_t k = 1; k <= std::size_t(c.last_k) && k <= i; ++k) g.edges.push_back(measure(i - k, i));
  g.sequential_edges = g.edges.size();

  // Closures: a random pose i of lap >= 1 to the nearest pose, within a few steps, of the previous lap
  // (the last pass there, as a loop detector finds it). Closures to any earlier lap would join every
  // lap to every other and fill the sparse Cholesky factor: 70 times the flops measured here.
  const double per_lap = kLap_m / kStep_m;
  if (double(n) > per_lap + 10) {
    std::uniform_int_distribution<std::size_t> pick(std::size_t(per_lap) + 10, n - 1);
    for (std::size_t l = 0; l < c.loop_edges; ++l) {
      const std::size_t i = pick(rng);
      const double centre = double(i) - per_lap;
      std::size_t best = 0;
      double best_d = 1e300;
      for (long j = long(centre) - 5; j <= long(centre) + 5; ++j) {
        if (j < 0 || std::size_t(j) + std::size_t(c.last_k) >= i) continue;
        const double d = (g.T_world_true[std::size_t(j)].translation() - g.T_world_true[i].translation()).norm();
        if (d < best_d) best_d = d, best = std::size_t(j);
      }
      g.edges.push_back(measure(best, i));
      ++g.loop_edges;
    }
  }

  // Wrong edges: a share of all of them, chosen at random, keep their (confident) sigmas.
  g.wrong.assign(g.edges.size(), false);
  std::vector<std::size_t> order(g.edges.size());
  std::iota(order.begin(), order.end(), std::size_t(0));
  std::shuffle(order.begin(), order.end(), rng);
  g.wrong_edges = std::size_t(std::llround(c.wrong_fraction * double(g.edges.size())));
  for (std::size_t w = 0; w < g.wrong_edges; ++w) {
    PoseGraphEdge& e = g.edges[order[w]];
    g.wrong[order[w]] = true;
    Eigen::Isometry3d W = Eigen::Isometry3d::Identity();
    switch (w % 3) {
      case 0:  // slid along the way by 1-5 m (a repetition of a tunnel's hull)
        W.translation() = Eigen::Vector3d((uniform(rng) < 0.5 ? -1 : 1) * (1.0 + 4.0 * uniform(rng)), 0, 0);
        break;
      case 1:  // reversed: turned round, placed about right
        W = exp_se3(gauss3(0.3), Eigen::Vector3d(0, 0, M_PI - 0.2 + 0.4 * uniform(rng)));
        break;
      default: {  // anything: a random rotation of 30-180 deg and up to 3 m
        const Eigen::Vector3d axis = gauss3(1.0).normalized();
        W = exp_se3(gauss3(1.0).normalized() * 3.0 * uniform(rng), axis * (M_PI / 6 + (5 * M_PI / 6) * uniform(rng)));
      }
    }
    e.T_a_b = e.T_a_b * W;
  }

  // The start: a slow drift (sinusoids of a few hundred poses) plus per-pose noise, node 0 exact.
  const double ph[6] = {uniform(rng), uniform(rng), uniform(rng), uniform(rng), uniform(rng), uniform(rng)};
  for (std::size_t i = 0; i < n; ++i) {
    if (i == 0) {
      g.T_world_initial.push_back(g.T_world_true[0]);
      continue;
    }
    const double s = double(i);
    const double ramp = std::min(1.0, s / 200.0);  // drift grows from the gauge
    const Eigen::Vector3d drift_t(std::sin(2 * M_PI * (s / 613 + ph[0])), std::sin(2 * M_PI * (s / 457 + ph[1])),
                                  0.3 * std::sin(2 * M_PI * (s / 331 + ph[2])));
    const Eigen::Vector3d drift_w(0.2 * std::sin(2 * M_PI * (s / 389 + ph[3])), 0.2 * std::sin(2 * M_PI * (s / 521 + ph[4])),
                                  std::sin(2 * M_PI * (s / 701 + ph[5])));
    const Eigen::Isometry3d D = exp_se3(ramp * c.initial_drift_m * drift_t + gauss3(c.initial_noise_m),
                                        ramp * c.initial_drift_rad * drift_w + gauss3(c.initial_noise_rad));
    g.T_world_initial.push_back(g.T_world_true[i] * D);
  }
  return g;
}

}  // namespace slidemap

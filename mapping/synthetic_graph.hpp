// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// A synthetic pose graph with ground truth, for the pose graph's tests and bench: a robot drives laps
/// of a stadium-shaped circuit (two 50 m straights, two 15 m-radius bends, ~194 m a lap) at 1 m steps,
/// each lap a little to the side and up or down of the last, pitching and rolling gently. Edges join
/// each pose to the last k (the mapper's last-k registrations) and, as loop closures, to the pose of the
/// previous lap at the same place. Measurements are the true relative poses with Gaussian noise; a
/// fraction of them are replaced by wrong transforms (slid along the way, reversed, or random).
#include <Eigen/Geometry>
#include <cstddef>
#include <vector>

#include "mapping/pose_graph.hpp"

namespace slidemap {

struct SyntheticGraphConfig {
  std::size_t nodes = 10000;
  int last_k = 3;                         ///< sequential edges i-1 -> i ... i-k -> i
  std::size_t loop_edges = 1000;          ///< closures to the previous lap (none when there is only one lap)
  double wrong_fraction = 0.05;           ///< share of all edges replaced by a wrong transform
  double noise_translation_m = 0.005;     ///< measurement noise, per axis (standard deviation); also the edge's sigma
  double noise_rotation_rad = 1e-4;       ///< per axis of the rotation vector; also the edge's sigma
  /// The start the solver is given: the truth moved by a slow drift of this amplitude (m, rad; a
  /// chain's accumulated error, sinusoids of 300-700 poses) plus independent per-pose noise (m, rad,
  /// standard deviations; a registration's local error).
  double initial_drift_m = 0.3;
  double initial_drift_rad = 0.01;
  double initial_noise_m = 0.02;
  double initial_noise_rad = 0.002;
  unsigned seed = 1;
};

struct SyntheticGraph {
  std::vector<Eigen::Isometry3d> T_world_true;
  std::vector<Eigen::Isometry3d> T_world_initial;  ///< node 0 is its true pose (the gauge)
  std::vector<PoseGraphEdge> edges;                ///< sequential edges first, then the closures
  std::vector<bool> wrong;                         ///< per edge: its measurement was replaced
  std::size_t sequential_edges = 0, loop_edges = 0, wrong_edges = 0;
};

/// Builds the graph (deterministic for a seed). Throws slidemap::Error on an invalid config.
SyntheticGraph make_synthetic_pose_graph(const SyntheticGraphConfig& config = {});

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Whole-sequence mapping: registers each scan to the previous one (or the most trustworthy of the
/// last k), chains the transforms into T_world_i = T_world_{i-1} * T_{i-1,i}, falls back to a
/// constant-velocity prediction when no pair registers, optionally closes loops (scans close in the
/// current estimate but not neighbours, verified by fusion) and optimises a robust pose graph.
/// Pure: scans come from a callback, progress and checkpoints go out through callbacks.
#include <Eigen/Geometry>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "mapping/pose_graph.hpp"
#include "registration/register_pair.hpp"

namespace slidemap {

/// One registration between scans `base` and `scan` (base < scan): the record kept in report.json and
/// in the checkpoint, enough to rebuild the map without registering again.
struct EdgeRecord {
  std::size_t base = 0, scan = 0;
  bool loop = false;                 ///< a loop-closure candidate (not a sequential edge)
  std::string method;                ///< method_name()
  std::string status;                ///< the registration's status
  std::string message;
  bool registered = false;
  Eigen::Isometry3d T_base_scan = Eigen::Isometry3d::Identity();
  double confidence = 0.0;           ///< slide match confidence (0 for ICP)
  double quality = 0.0;              ///< verification_quality (fusion) or ICP fitness
  double icp_rmse_m = 0.0;
  bool degenerate_along_axis = false;
  std::string weak_direction = "none";
  double axis_ms = 0.0, total_ms = 0.0;
  bool used = false;                 ///< chosen for the chain (sequential) or accepted (loop)
};

enum class IcpInit {
  Identity,          ///< the thesis's baseline: ICP from the identity
  ConstantVelocity,  ///< the previous relative motion repeated
};

struct MapConfig {
  PairMethod method = PairMethod::Fusion;
  PairConfig pair;
  int last_k = 1;                       ///< register each scan to this many previous scans (>= 1)
  IcpInit icp_init = IcpInit::Identity;
  double min_quality = 0.3;             ///< an edge below this verification quality is not trusted ...
  /// ... nor below this share of the median quality of the chain's trusted edges so far (the level a
  /// sequence's good registrations reach depends on its scanner and surfaces).
  double relative_quality = 0.6;
  /// When none of the last k registrations is trusted, register to up to this many earlier scans too
  /// and keep the most trusted of all (a turnaround: the previous scan looked the other way and barely
  /// overlaps).
  int weak_lookback = 2;
  /// Fusion methods also verify the constant-velocity prediction as a hypothesis (kept when it fits as
  /// well as the slide image answer: it settles symmetric halls' flips).
  bool predict_prior = true;
  /// An edge turning scan i more than 135 deg in yaw and placing it further than this (m) from scan
  /// i - 1 is taken for a flipped slide match and not used (0 = off): a stop-and-scan robot turns in
  /// place. Among trusted candidates that disagree, a turn that fits best wins on its fit alone.
  double max_turn_translation_m = 1.5;
  double disagreement_m = 0.5;          ///< trusted last-k candidates further apart: the prediction decides
  bool loop_closure = false;
  double loop_radius_m = 2.5;           ///< candidates: scans this close in the current estimate
  int loop_min_separation = 3;          ///< ... and at least this many indices apart (beyond last_k)
  int loop_per_scan = 1;                ///< at most this many candidates per scan (the nearest)
  /// A closure needs status "ok", a verification quality of at least this share of the median of the
  /// chain's trusted edges (and at least min_quality) ...
  double loop_min_quality = 0.6;
  /// ... and must agree with the current estimate within loop_max_disagreement_m plus
  /// loop_drift_per_m times the chain's path length between the two scans (the drift it may correct).
  /// A slid closure in a tunnel is off by a repetition of the hull, metres; a true one by the drift.
  double loop_max_disagreement_m = 0.3;
  double loop_drift_per_m = 0.01;
  /// ... and in rotation within this (degrees): the chain's heading drifts by degrees, a closure
  /// matched the wrong way round (the way out against the way back) is off by 180.
  double loop_max_rotation_disagreement_deg = 30.0;
  double loop_rotation_scale = 20.0;    ///< a closure's rotation sigma is this many times looser
  PoseGraphConfig graph;
  double sigma_translation_m = 0.05;    ///< pose-graph sigmas of an edge of quality 1 (scaled by 1/quality)
  double sigma_rotation_rad = 0.01;
};

struct MapProgress {
  std::string stage;                    ///< "pairs", "loops", "graph"
  std::size_t done = 0, total = 0;
  const EdgeRecord* edge = nullptr;     ///< the registration just finished (or reused)
  bool reused = false;                  ///< taken from `finished` (resume)
};

struct MapCallbacks {
  std::function<void(const MapProgress&)> progress;
  /// Called after every new registration with every record so far (write a checkpoint here).
  std::function<void(const std::vector<EdgeRecord>&)> checkpoint;
};

struct MapResult {
  std::vector<Eigen::Isometry3d> T_world_odometry;  ///< the chain (before the pose graph)
  std::vector<Eigen::Isometry3d> T_world;           ///< final: the pose graph's if it ran, else the chain
  std::vector<EdgeRecord> edges;                    ///< every registration, sequential and loop
  std::vector<std::string> scan_status;             ///< per scan: "first", "ok", "weak", "fallback"
  std::optional<PoseGraphResult> graph;
  std::size_t loop_candidates = 0, loops_accepted = 0;
  double seconds = 0.0;
};

/// Loads scan i (in its own frame). Called several times for the same scan when it left the cache.
using ScanLoader = std::function<PointCloud(std::size_t index)>;

/// Maps `n` scans. Records in `finished` (from a checkpoint) whose (base, scan, loop) match a needed
/// registration are reused instead of registering again. Throws slidemap::Error for n == 0 or a bad
/// config; a pair that fails is recorded, never thrown.
MapResult build_map(std::size_t n, const ScanLoader& load, const MapConfig& config,
                    const std::vector<EdgeRecord>& finished = {}, const MapCallbacks& callbacks = {});

}  // namespace slidemap

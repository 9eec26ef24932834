// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Whole-sequence mapping: registers each scan to the last k scans, keeps every verified hypothesis
/// of every pair (weighted by how much its registration vouches for it), chooses the placement of
/// all scans whose consistent hypotheses weigh the most (mapping/consistent_selection.hpp: a wrong
/// link is outvoted by the links that agree with each other), optionally closes loops (scans close in
/// the placement but not neighbours, verified by fusion), and optimises a robust pose graph over the
/// consistent links. Pure: scans come from a callback, progress and checkpoints go out through
/// callbacks.
#include <Eigen/Geometry>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "mapping/consistent_selection.hpp"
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
  Eigen::Isometry3d T_base_scan = Eigen::Isometry3d::Identity();  ///< the registration's answer
  /// Every hypothesis the mapper weighs for this pair: the answer first, then the registration's
  /// other verified, mutually distinct alternatives (EdgeWeights). Empty when the pair was refused.
  std::vector<WeightedHypothesis> hypotheses;
  double confidence = 0.0;           ///< slide match confidence (0 for ICP)
  double quality = 0.0;              ///< verification_quality (fusion) or ICP fitness
  double icp_rmse_m = 0.0;
  bool degenerate_along_axis = false;
  std::string weak_direction = "none";
  double axis_ms = 0.0, total_ms = 0.0;
  bool used = false;                 ///< one of its hypotheses is in the map (sequential: consistent; loop: accepted)
  int hypothesis_used = -1;          ///< which one (index into hypotheses), -1 = none
  /// Why the edge is or is not in the map: "used", "used: the alternative ... of an ambiguous pair",
  /// "inconsistent: ...", "refused: <status>", "scan failed: ...".
  std::string decision;
};

/// How much a registration vouches for its hypotheses (the selection's weights). A hypothesis's
/// record holds its score relative to the pair's answer (1 for the answer); the selection weighs it
/// by its pair's status — 1 for "ok", `ambiguous`, or `flagged` for any other registered status (a
/// poor fit, a rejected refinement, and an "ok" whose verification quality is below
/// `relative_quality` times the median of the sequence's "ok" pairs so far: the level right pairs
/// reach depends on the scanner and the surfaces) — times `alternative` for an alternative of an
/// "ok" pair (it was chosen clearly over them), times `separation_decay` per stop between the scans
/// beyond the first. The measurements behind the defaults are in docs/decisions.md.
struct EdgeWeights {
  double ambiguous = 0.3;
  double flagged = 0.05;
  double alternative = 0.5;
  double separation_decay = 0.5;
  double relative_quality = 0.6;
  int max_alternatives = 3;      ///< per pair, the best-scored
  double min_score_ratio = 0.5;  ///< alternatives scoring below this share of the answer's are dropped
};

enum class IcpInit {
  Identity,          ///< the thesis's baseline: ICP from the identity
  ConstantVelocity,  ///< the previous relative motion repeated
};

struct MapConfig {
  PairMethod method = PairMethod::Fusion;
  PairConfig pair;
  /// Register each scan to this many previous scans (>= 1). One by default: with a forward-looking
  /// scanner, pairs further apart share little and are mostly wrong (docs/decisions.md), so they
  /// add more wrong votes than right ones; more look-back comes from `weak_lookback`.
  int last_k = 1;
  IcpInit icp_init = IcpInit::Identity;
  /// When no pair of the last k registers clearly (status "ok" at no less than
  /// weights.relative_quality times the sequence's typical "ok" quality), register to up to this many
  /// earlier scans too (a turnaround: the scans before it looked the other way and barely overlap).
  int weak_lookback = 2;
  /// Fusion methods also verify the placement's prediction (the previous motion repeated) as one
  /// more hypothesis beside their own sources: it settles pairs the scans alone leave ambiguous.
  bool predict_prior = true;
  EdgeWeights weights;
  SelectionConfig selection;
  /// A scan with fewer points than this, or whose points all lie within `min_scan_extent_m`, or with a
  /// coordinate beyond `max_coordinate_m`, is not registered: it is marked failed (with its reason) and
  /// the map goes on without it.
  std::size_t min_scan_points = 100;
  double min_scan_extent_m = 0.05;
  double max_coordinate_m = 1e5;
  double min_quality = 0.3;             ///< loop closures below this verification quality are not used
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
  std::vector<Eigen::Isometry3d> T_world_odometry;  ///< the selected placement (before the pose graph)
  std::vector<Eigen::Isometry3d> T_world;           ///< final: the pose graph's if it ran, else the chain
  std::vector<EdgeRecord> edges;                    ///< every registration, sequential and loop
  /// Per scan: "first"; "ok" (placed, an "ok" pair among its consistent links); "weak" (placed by
  /// ambiguous or flagged links only); "unplaced" (no link agrees: its pose repeats the previous
  /// motion, a gap in the map); "failed" (the scan could not be used, see scan_reason).
  std::vector<std::string> scan_status;
  std::vector<std::string> scan_reason;             ///< per scan: why it failed or is unplaced ("" otherwise)
  std::size_t gaps = 0;                             ///< scans "unplaced" or "failed"
  std::optional<PoseGraphResult> graph;
  std::size_t loop_candidates = 0, loops_accepted = 0;
  double seconds = 0.0;
};

/// Loads scan i (in its own frame). Called several times for the same scan when it left the cache.
/// A slidemap::Error it throws marks the scan failed (the map goes on without it).
using ScanLoader = std::function<PointCloud(std::size_t index)>;

/// Maps `n` scans. Records in `finished` (from a checkpoint) whose (base, scan, loop) match a needed
/// registration are reused instead of registering again. Throws slidemap::Error for n == 0 or a bad
/// config; a pair that fails is recorded, never thrown.
MapResult build_map(std::size_t n, const ScanLoader& load, const MapConfig& config,
                    const std::vector<EdgeRecord>& finished = {}, const MapCallbacks& callbacks = {});

}  // namespace slidemap

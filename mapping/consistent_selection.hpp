// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Which registrations of a sequence to believe. Every pair (base, scan) may offer several
/// hypotheses T_base_scan (the registration's answer and its verified alternatives), each with a
/// weight. A placement of the scans (T_world_i) makes a hypothesis consistent when it puts `scan`
/// where the placed `base` and the hypothesis say, within a tolerance; around every triangle
/// i-2 -> i-1 -> i that is the composed transform matching the direct one. The selection looks for
/// the placement whose consistent hypotheses weigh the most: one wrong link is outvoted by the
/// links that agree with each other, and an ambiguous pair is settled by its neighbours.
///
/// The search runs along the sequence as a beam over placements (dynamic programming over the
/// last scans' placements): each scan is placed at the candidate positions its pairs give, each
/// partial placement scored by the weight of the hypotheses consistent with it, the best
/// `beam_width` kept, partial placements that agree on the recent scans merged. No motion model
/// and no scenario rule is involved: a stop, a turn with any translation, a reversal are all
/// placements like any other.
#include <Eigen/Geometry>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

namespace slidemap {

struct WeightedHypothesis {
  Eigen::Isometry3d T_base_scan = Eigen::Isometry3d::Identity();
  double weight = 1.0;  ///< > 0; how much the registration vouches for it
  std::string source;   ///< where it came from ("answer", "slide", "features", ...), for reports only
};

struct CandidateEdge {
  std::size_t base = 0, scan = 0;       ///< base < scan
  std::vector<WeightedHypothesis> hypotheses;  ///< mutually distinct; empty = refused
};

struct SelectionConfig {
  /// Two placements of a scan agree within this translation (m) and rotation (deg). Half of what
  /// makes two hypotheses of one pair distinct (FusionConfig's 0.5 m, 5 deg), so at most one
  /// hypothesis of a pair agrees with a placement; far above the cm a right registration errs by.
  double tolerance_m = 0.25;
  double tolerance_deg = 2.5;
  int beam_width = 16;         ///< partial placements kept after each scan (>= 1)
  int branches = 4;            ///< candidate positions tried per scan and partial placement (>= 1)
  /// Partial placements whose last `merge_window` scans agree are one (the better is kept); the
  /// window covers the pairs that reach back from a scan (the mapper's last k and its look-back).
  int merge_window = 5;
};

struct SelectionResult {
  std::vector<Eigen::Isometry3d> T_world;  ///< per scan; scan 0 is the identity
  /// Per scan: placed by at least one hypothesis (false: no pair placed it; its pose repeats the
  /// previous relative motion and is a gap in the map).
  std::vector<bool> placed;
  std::vector<double> support;             ///< per scan: weight of the consistent hypotheses into it
  /// Per edge: the index of its hypothesis consistent with T_world, or -1 (none is, or refused).
  std::vector<int> chosen;
  double score = 0.0;                      ///< total weight of the consistent hypotheses
};

/// Where scan T.size() goes when nothing places it: the previous relative motion repeated (the last
/// pose itself after a single scan).
Eigen::Isometry3d repeat_last_motion(const std::vector<Eigen::Isometry3d>& T);

/// Whether T_a and T_b agree within the config's tolerance.
bool placements_agree(const Eigen::Isometry3d& T_a, const Eigen::Isometry3d& T_b, const SelectionConfig& config);

/// Selects the placement of `n` scans. Edges with base >= scan or scan >= n are an error (throws
/// slidemap::Error), as is a non-positive weight or a bad config.
SelectionResult select_consistent(std::size_t n, const std::vector<CandidateEdge>& edges, const SelectionConfig& config = {});

/// The incremental form select_consistent runs: scans are added in order with the edges into them,
/// and the best placement so far is available after every scan (the mapper predicts from it).
class ConsistentSelector {
 public:
  explicit ConsistentSelector(const SelectionConfig& config = {});
  /// Adds scan `scans()` with its edges (each edge's scan must be the new scan, its base earlier).
  void add_scan(const std::vector<CandidateEdge>& edges_into_scan);
  std::size_t scans() const { return scans_; }
  /// The best partial placement so far (T_world of every scan added).
  const std::vector<Eigen::Isometry3d>& best() const;
  /// The full result for every scan and every edge added so far (in the order added).
  SelectionResult result() const;

 private:
  struct State {
    std::vector<Eigen::Isometry3d> T;
    std::vector<bool> placed;
    double score = 0.0;
  };
  SelectionConfig config_;
  std::size_t scans_ = 0;
  std::vector<State> beam_;
  std::vector<CandidateEdge> edges_;
};

}  // namespace slidemap

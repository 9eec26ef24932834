// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// One registration of a scan pair by any method, with the axes detected as needed: the shared core
/// of `slidemap register` and `slidemap map`.
#include <Eigen/Geometry>
#include <optional>
#include <string>

#include "axis/detect_axis.hpp"
#include "registration/fusion.hpp"

namespace slidemap {

enum class PairMethod {
  Icp,        ///< ICP alone, from the initial guess (identity without one, as the thesis's baseline)
  Slide,      ///< slide image registration (Algorithm 2)
  Fusion,     ///< slide images + ICP on the overlap (Algorithm 6)
  FusionNdt,  ///< slide images + 3D-NDT on the overlap
};
const char* method_name(PairMethod m);

struct PairConfig {
  AxisMethod axis_method = AxisMethod::slices;
  AxisConfig axis;
  FusionConfig fusion;  ///< holds the slide, ICP and NDT settings too
  /// ICP alone runs on a voxel grid of this size (m); 0 = the same derivation as the fusion's.
  double icp_voxel_m = 0.0;
  /// Gravity in the scan frames (any length); sets the axis detectors' gravity reference.
  Eigen::Vector3d gravity = -Eigen::Vector3d::UnitZ();
  /// Fusion, when an axis was rejected by the tunnel assessment but a centreline exists: also run fusion
  /// on it and keep it when it fits better than the ICP fallback (status "weak_axis").
  bool weak_axis_fallback = true;
  /// Scans denser than the finest scale any stage resolves are thinned to a voxel grid of this size
  /// (centroids) before the axis, slide images and verification: closer points carry the scanner's
  /// noise, not the surface (a raw 150k-point scan has 4 mm median spacing against 5 mm noise, and its
  /// 10-point planes are then noise). 0 = derived: the slide images' finest blur (blur_min_m, 1 cm).
  /// ICP alone is not affected (it has its own grid).
  /// Fusion answers whose verification quality (registration/verification.hpp) is below this are
  /// returned unregistered (status "poor_fit", the transform kept as the best found): too little of the
  /// new scan lies on the base's surfaces to trust them. On the 66 simulated pairs (tunnel, hall, mine)
  /// every pair that registered under 10 cm verified at 0.53 or more; the tunnel's turnaround pair (under
  /// 4 % shared points) at 0.28 and a mine pair 3.5 m off at 0.15. Slide's verified answers too (its
  /// polished answer's fit per point): correct pairs 0.49-0.87 over tunnel seeds 1 and 2, hall and
  /// mine; refused the two turnarounds (0.29, 0.30) and mine pairs 12 -> 13 and 20 -> 21 (0.04, 0.20,
  /// 3-4 m off). 0 = off.
  double min_fit = 0.4;
  /// Answers whose free-space violation (registration/free_space.hpp, the mean share of both scans'
  /// points put in front of what the other scan saw) exceeds this are refused (status
  /// "free_space_conflict", exit 1).
  double max_free_space = 0.1;
  /// ICP alone is verified like fusion (fit, free space, a weakly constrained direction: "ambiguous").
  bool verify_icp = true;
  bool thin = true;
  double thin_voxel_m = 0.0;
};

struct PairResult {
  PairMethod method = PairMethod::Fusion;
  std::string status = "ok";  ///< "ok", "ambiguous", "slide_only", "no_axis", "too_little_overlap", ...
  std::string message;
  bool registered = false;    ///< a transform is returned (possibly ambiguous)
  Eigen::Isometry3d T_base_new = Eigen::Isometry3d::Identity();
  AxisResult base_axis, new_axis;            ///< filled for slide and fusion methods
  std::optional<SlideRegistrationResult> slide;
  std::optional<IcpResult> refine;
  std::optional<DegeneracyReport> degeneracy;
  bool refinement_accepted = false;
  double verification_quality = 0.0;   ///< fusion, verified slide: the answer's fit per point, [0, 1]
  std::size_t hypotheses_tried = 0;    ///< fusion: slide hypotheses refined and verified
  std::size_t hypothesis_chosen = 0;
  bool prior_chosen = false;           ///< fusion: the initial guess verified better than every slide hypothesis
  std::vector<FusionTrial> trials;     ///< fusion: every hypothesis tried (priors first), as verified
  std::optional<std::size_t> runner_up;  ///< fusion: the best trial distinct from the answer
  double free_space = -1;              ///< the answer's free-space violation, [0, 1] (-1: not computed)
  /// Wall-clock times. Both scans are thinned and their axes detected in parallel: thin_ms is the
  /// slower scan's thinning, axis_ms the rest of that block's wall time (so the stages sum to the
  /// total on one core or two); axis_timings sums the two scans' sub-steps (CPU-like).
  double axis_ms = 0.0, total_ms = 0.0;
  double thin_ms = 0.0;      ///< thinning (thin_scan), the slower of the two scans
  AxisTimings axis_timings;  ///< summed over the scans whose axis was detected here (none when passed in)
  double refine_ms = 0.0;    ///< fusion: overlap, refinement and verification of every hypothesis
  double features_ms = 0.0;  ///< fusion: the feature hypotheses (beside the slide images)
  std::string features_status;  ///< fusion: the feature source's status ("off" when disabled)
};

/// Registers `cloud_new` to `base`. Precomputed axes may be passed (mapping detects each scan's axis
/// once, with detect_pair_axis on the same clouds); otherwise they are detected here. `init` seeds ICP; fusion refines and verifies it as one
/// more hypothesis beside the slide image ones (odometry or a mapping prediction); slide ignores it.
PairResult register_pair(const PointCloud& base, const PointCloud& cloud_new, PairMethod method, const PairConfig& config,
                         const std::optional<Eigen::Isometry3d>& init = std::nullopt,
                         const AxisResult* base_axis = nullptr, const AxisResult* new_axis = nullptr);

/// The scan as the pair stages see it: thinned to `thin_voxel_m` when that merges any points, else the
/// scan itself (same points, same order).
PointCloud thin_scan(const PointCloud& cloud, const PairConfig& config);

/// The axis of a scan with the pair configuration's detector and gravity, on thin_scan(cloud) (its
/// side-branch mask is per point of the thinned scan; register_pair thins alike).
AxisResult detect_pair_axis(const PointCloud& cloud, const PairConfig& config);

}  // namespace slidemap

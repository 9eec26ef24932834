// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The Fusion algorithm (thesis Algorithm 6): slide image registration gives a global answer, which seeds
/// ICP (or 3D-NDT) on the overlapping region only; the refinement fixes the axis errors and handles
/// intersections. The slide image answer is kept when the refinement fails or fits the overlap worse.
#include <Eigen/Geometry>
#include <optional>
#include <string>

#include "axis/axis_result.hpp"
#include "geometry/point_cloud.hpp"
#include "registration/degeneracy.hpp"
#include "registration/feature_hypotheses.hpp"
#include "registration/free_space.hpp"
#include "registration/icp.hpp"
#include "registration/ndt.hpp"
#include "registration/slide_registration.hpp"
#include "registration/verification.hpp"

namespace slidemap {

enum class RefineMethod { Icp, Ndt };

enum class OverlapMode {
  None,         ///< refine on the whole scans (ablation)
  ThesisSigma,  ///< Algorithm 6: keep each scan's points inside the other's mean +- k sigma box, in the
                ///< frame whose x axis is the base's mean axis direction
  AxisRange,    ///< keep each scan's points whose position along the base axis lies inside the other's
                ///< 1st-99th percentile range, plus a margin of one tunnel radius
};

struct FusionConfig {
  SlideRegistrationConfig slide;
  RefineMethod refine = RefineMethod::Icp;
  /// The refinement's ICP: trimmed by default (10% of the worst correspondences dropped). On a partial
  /// overlap the untrimmed fit is pulled along the axis by the rim of the other scan, even from the true
  /// pose (the simulated tunnel's pair 10-12: 2.3 m untrimmed, 5 mm trimmed). Trimming more (20%) lets
  /// flipped hypotheses fit better (that tunnel's pairs 1-2 and 15-16 flip at 20%, not at 10%).
  /// At most 25 iterations per stage of the coarse-to-fine schedule (IcpConfig's own default: 60; the
  /// `icp` method uses this config too, so up to 125 over its 5 stages; PCL's default is 10 in all,
  /// Open3D's 30). A true seed
  /// converges well within it, and a wrong one slides slowly along the tube until the cap, so the cap is
  /// most of the cost of verifying hypotheses. Measured on the simulated worlds (22 pairs each): the
  /// same pairs under 10 cm (tunnel 21, hall 15, mine 20), fusion 757 -> 503 ms per tunnel pair.
  IcpConfig icp = [] {
    IcpConfig c;
    c.trim_fraction = 0.1;
    c.max_iterations = 25;
    return c;
  }();
  NdtConfig ndt;
  OverlapMode overlap = OverlapMode::ThesisSigma;
  double overlap_sigma = 4.0;  ///< k of the mean +- k sigma bounds (Algorithm 6, lines 18-19)
  /// Voxel size for the refinement (m); 0 = derived: the larger of 2 x the median point spacing and
  /// a fifteenth of the tunnel radius.
  double refine_voxel_m = 0.0;
  /// A refinement that moves the estimate farther than this (m; 0 = 2 x tunnel radius) is kept only if
  /// it verifies clearly better (by 0.05) than its seed.
  double max_correction_m = 0.0;
  /// Slide hypotheses refined, the best by their fit before refinement (0 = all). Priors are always
  /// refined. The screening fit is of each seed polished first (slide.polish_iterations, as slide
  /// verification does): unpolished, true hall seeds 42-97 cm off ranked 3rd-5th (fit 0.01-0.07 at the
  /// 3 cm scale, noise), and all 8 had to be refined. Measured at 8ee5b31, 2026-12-16 (pairs under 10 cm): all 8
  /// unpolished / best 4 polished: hall 19 / 19 of 22, tunnel seeds 1 and 2 21 / 21, mine 20 / 20;
  /// best 3 polished: hall 18. Best 4 saves a third of the refinement (150k pair 349 -> 236 ms).
  int refine_hypotheses = 4;
  /// Off by default. On: the priors and the best of those hypotheses are refined first, the rest only
  /// when the slide match was ambiguous or that round's answer was rejected or fits less than
  /// `confident_fit` of the new scan per point. On the 141 simulated pairs at full resolution the
  /// first slide seed was chosen every time (the refinement 2.5x faster, every answer the same); on the
  /// bench's 0.05 and 0.1 m grids two pairs' first seeds fitted 0.64-0.70 per point and were 1.1-2.9 m
  /// off while a later seed was right (docs/registration.md): a coarse scan's fit does not tell.
  bool refine_in_doubt_only = false;
  double confident_fit = 0.5;
  /// How the verification judges the fit (see PlaneFitOptions). Area weighting alone: the simulated
  /// hall's fusion pairs under 10 cm 15 -> 16 of 22 with 3 refined, unpolished seeds (measured at
  /// 91e0141); per point, an alignment that puts the two sensors together wins. Sparse-base hits on top (every
  /// hypothesis refined, measured at 080d52b with the thesis's point error): hall 18 -> 19 of 22 under
  /// 10 cm (pair 16 -> 17, 4.3 m -> 2 mm; mean 70.5 -> 51.1 cm), tunnel 21 and mine 20 unchanged.
  PlaneFitOptions verification{FitWeighting::Area, true};
  /// Free-space verification (registration/free_space.hpp): each refined hypothesis is judged by its
  /// surface fit less `free_space_weight` x its free-space violation (the share of either scan's points
  /// the alignment puts in front of what the other scan saw, mean of both ways).
  FreeSpaceConfig free_space;
  double free_space_weight = 1.0;
  /// Also refine and judge ICP from no motion (when no prior is given), after every other seed.
  bool identity_hypothesis = true;
  /// Feature-based hypotheses (FPFH + RANSAC, registration/feature_hypotheses.hpp), computed beside the
  /// slide images and refined and judged after the slide seeds. Its distinct_* settings are taken from
  /// this config's.
  bool feature_hypotheses = true;
  FeatureHypothesesConfig features;
  /// When the slide images give no answer (no axis, no overlap of the image sequences), refine and
  /// judge the other sources' seeds on the whole scans instead of giving up.
  bool without_slide = true;
  /// Honest status: when a refined hypothesis distinct from the answer (more than
  /// `distinct_translation_m` or `distinct_rotation_deg` away) scores within `ambiguity_margin` of it,
  /// the status is "ambiguous" and the trials list both.
  double ambiguity_margin = 0.02;
  /// ... and also when it scores within this share of the answer's score: a runner-up at 90 % of the
  /// answer's score is not clearly worse.
  double ambiguity_ratio = 0.1;
  /// The share when the answer puts the two sensors closer than the tunnel's diameter (without an
  /// axis: the new scan's median range; the near-field bias of the fit, see flag_ambiguity): measured on the simulated and survey pairs, wrong
  /// answers with a runner-up within 53 % of their score, none beyond (docs/registration.md).
  double ambiguity_ratio_near = 0.6;
  double distinct_translation_m = 0.5;
  double distinct_rotation_deg = 5.0;
  DegeneracyConfig degeneracy;
};

/// One slide hypothesis refined and scored (figure and debugging data).
struct FusionTrial {
  Eigen::Isometry3d T_init = Eigen::Isometry3d::Identity(), T_refined = Eigen::Isometry3d::Identity();
  double share_init = 0, rmse_init_m = 0, share = 0, rmse_m = 0;
  /// Point-to-plane verification score in [0, 1] before and after; quality_init is computed for the
  /// chosen trial only (-1 for the others, unless the screening knew it).
  double quality_init = -1, quality = -1;
  bool converged = false;
  std::string failure;
  double time_ms = 0.0;  ///< overlap, refinement and verification of this hypothesis
  double free_space = -1;  ///< free-space violation of the refined alignment, [0, 1] (-1: not computed)
  double point_fit = -1;   ///< the refined alignment's fit per point, [0, 1] (-1: not computed)
  double score = -1;       ///< the judge's score: quality - free_space_weight x free_space (-1: failed)
  std::string source;      ///< "prior", "slide", "identity" or "features"
};

struct FusionResult {
  Eigen::Isometry3d T_base_new = Eigen::Isometry3d::Identity();  ///< the answer
  /// The seed of the kept trial: the slide image answer, or the prior or later slide hypothesis that won.
  Eigen::Isometry3d T_base_new_slide = Eigen::Isometry3d::Identity();
  SlideRegistrationResult slide;
  IcpResult refine;                 ///< ICP, or NDT's result in the same shape
  bool refinement_accepted = false;
  std::string status = "ok";        ///< "ok", "slide_only" (refinement rejected), or the slide status
  std::string message;
  DegeneracyReport degeneracy;      ///< of the refinement's Hessian, named relative to the base axis
  Eigen::Vector3d base_axis_direction = Eigen::Vector3d::UnitX();
  std::size_t overlap_base_points = 0, overlap_new_points = 0;
  std::size_t hypotheses_tried = 0;   ///< slide hypotheses and priors refined and verified
  std::size_t hypothesis_chosen = 0;  ///< index into `trials` of the one kept
  bool prior_chosen = false;          ///< the kept hypothesis is one of the priors
  std::vector<FusionTrial> trials;
  /// The best-scoring trial distinct from the answer (FusionConfig::distinct_*), if any.
  std::optional<std::size_t> runner_up;
  double sensor_separation_m = 0.0;  ///< the distance between the two sensors under the answer
  double near_range_m = 0.0;         ///< "together": the tunnel's diameter, else the new scan's median range
  /// The answer's point-to-plane verification score per point (FitWeighting::Points), in [0, 1]: the
  /// share of the new scan that fits. The trials' qualities are the selection scores
  /// (FusionConfig::verification), comparable only within the pair.
  double verification_quality = 0.0;
  double overlap_rmse_slide_m = 0.0, overlap_rmse_refined_m = 0.0;  ///< fit of the overlap before/after
  double refine_ms = 0.0, total_ms = 0.0;
  bool answered = false;            ///< some hypothesis was refined and judged (with or without the slide's)
  std::string features_status;      ///< the feature source's status ("off" when disabled)
  double features_ms = 0.0;         ///< the feature source's time (beside the slide images)
  bool registered() const { return answered; }
};

/// `priors` are further initial guesses (odometry, a mapping prediction) refined and verified on the
/// same terms as the slide hypotheses. Trials are ordered priors, then slide hypotheses; a later trial
/// must verify clearly better (by 0.02) to win, so a prior is kept when it verifies as well.
FusionResult register_fusion(const PointCloud& base, const AxisResult& base_axis, const PointCloud& cloud_new,
                             const AxisResult& new_axis, const FusionConfig& config = {},
                             const std::vector<Eigen::Isometry3d>& priors = {});

/// The median range of a scan's points from its sensor origin (m), over about 2000 of them; 0 when empty.
double median_range(const PointCloud& cloud);

/// Whether two alignments differ by more than the config's distinct_translation_m or distinct_rotation_deg.
bool distinct_alignments(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, const FusionConfig& config);

/// Sets `result.runner_up` and, when it scores within the config's ambiguity margin or ratio of the
/// chosen trial and the status is "ok", the status "ambiguous" with a message naming both.
void flag_ambiguity(FusionResult& result, const FusionConfig& config);

/// Refines `T_base_new_init` with ICP or NDT on the given clouds (no overlap isolation), the shared
/// final step of `register_fusion` and of `slidemap register --method icp`.
IcpResult refine_registration(const PointCloud& base, const PointCloud& cloud_new, const Eigen::Isometry3d& T_base_new_init,
                              RefineMethod method, const IcpConfig& icp, const NdtConfig& ndt);

}  // namespace slidemap

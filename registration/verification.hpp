// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Verification of an alignment by the point-to-plane fit of the new scan to the base at full
/// resolution. Sliding along a tunnel keeps points on the walls (small point-to-point distances are no
/// evidence), but the wall texture then misses by its amplitude, which full-resolution planes see. Used
/// by the Fusion algorithm to choose among refined hypotheses, and by slide image registration to
/// choose among the d curve's minima.
#include <Eigen/Geometry>
#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>
#include "geometry/knn_search.hpp"
#include "geometry/point_cloud.hpp"

namespace slidemap {

/// The base side of a verification: a nearest-neighbour index over the base's points and each base
/// point's local plane (PCA of its 10 nearest points, itself included), computed on first use and
/// shared by every later query, hypothesis and thread. The polish judges a query point by the plane of
/// its nearest base point: one nearest-neighbour search per query instead of a 10-NN search and a PCA
/// (as ICP's point-to-plane targets are). Keeps a reference to `base`, which must outlive it.
class SurfacePlanes {
 public:
  explicit SurfacePlanes(const PointCloud& base);
  struct Plane {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero(), normal = Eigen::Vector3d::UnitZ();
    double rms = 0.0;       ///< RMS distance of the neighbours from the plane (m)
    double reach2 = 0.0;    ///< squared distance of the 10th neighbour (m^2)
    bool valid = false;     ///< at least 5 neighbours
  };
  const PointCloud& cloud() const { return *cloud_; }
  const KnnIndex& index() const { return index_; }
  /// The plane of base point i (computed on first use; deterministic, whichever thread computes it).
  Plane plane(std::size_t i) const;

 private:
  const PointCloud* cloud_;
  KnnIndex index_;
  /// Computed planes, packed in the order they were first asked for: left uninitialised, so only the
  /// memory of the planes the queries reach is ever touched (a 72-byte slot per base point put most
  /// planes on a page of their own; with the float box-search tree, ~6,000 -> ~4,800 page faults a run).
  struct Stored {
    double mean[3], normal[3], rms, reach2;
    bool valid;
  };
  std::unique_ptr<Stored[]> planes_;  // written through const plane(): the pointers never change
  /// Per base point: 0 not computed, kStoring while being stored, else 1 + its slot in planes_.
  std::unique_ptr<std::atomic<std::uint32_t>[]> slot_;
  mutable std::atomic<std::uint32_t> used_{0};  ///< slots taken
  static constexpr std::uint32_t kStoring = ~std::uint32_t{0};
};

/// How plane_fit_quality averages its residuals over the sample (points in the new scan's frame, whose
/// origin is the new sensor).
enum class FitWeighting {
  Points,  ///< every sample point alike: the near field dominates, as the scan's density ~ 1/range^2
  Area,    ///< each point weighted by its squared range from the new sensor: a mean over the surface
           ///< the scan saw rather than over its points (inverse sampling density)
};

/// How plane_fit_quality judges a sample point. The defaults are the plain score (slide verification);
/// fusion's verification uses both options.
struct PlaneFitOptions {
  FitWeighting weighting = FitWeighting::Points;
  /// A point whose nearest base point is farther than 3c is a miss (cost c^2) unless the base is sampled
  /// sparser than that around it: its nearest base point lies within the base's local spacing there
  /// (the 10th neighbour's distance / sqrt(10 / pi), the spacing of points spread evenly over that
  /// disc). Then it is judged by its residual to the plane of those neighbours. The base thins out far
  /// from its sensor and at grazing incidence (dropouts), exactly where the truth puts the new scan's
  /// dense near field; a gap in the base's sampling is no evidence against the alignment.
  bool sparse_base_hits = false;
  /// Judge each point by the cached plane of its nearest base point (SurfacePlanes::plane) instead of
  /// the plane of its own 10 nearest: one nearest-neighbour search per point. A spacing away from the
  /// point on a sparse base that plane misses by more (the simulated hall scores 0.04 lower), so this is
  /// for ranking candidates, not for the decisions.
  bool cached_planes = false;
};

/// For `sample` (new points) moved by T, the point-to-plane residual r against the base's local plane
/// (PCA of the 10 base points nearest to it), scored 1 - mean(min(r^2, c^2)) / c^2, in [0, 1]; a
/// point without a base point within 3c costs c^2. With FitWeighting::Area the mean is weighted by
/// each sample point's squared range from the new sensor: in a self-similar
/// corridor an alignment that puts the two sensors together lays the dense, accurate near fields on
/// each other and fits the points better than the truth, whose new near field lands on the base's
/// sparse, grazing far field; the far field's structure decides once it is weighted by the area it
/// covers.
double plane_fit_quality(const SurfacePlanes& base, const std::vector<Eigen::Vector3f>& sample,
                         const Eigen::Isometry3d& T, double c, const PlaneFitOptions& options = {});

/// Two scores of one alignment from one pass over the sample: `selection` under `options` and
/// `per_point` under the default options (the share of the new scan that fits, which min_fit and the
/// reports use). The same numbers as two plane_fit_quality calls, for the nearest-neighbour searches
/// and plane fits of one (with `options.cached_planes` the per-point score still takes each point's
/// own planes, in a second pass).
struct PlaneFitScores {
  double selection = 0.0, per_point = 0.0;
};
PlaneFitScores plane_fit_scores(const SurfacePlanes& base, const std::vector<Eigen::Vector3f>& sample,
                                const Eigen::Isometry3d& T, double c, const PlaneFitOptions& options);

/// The sums behind plane_fit_scores, so that a sample scored in parts adds up: the scores of the sums
/// of two parts are those of the two parts together (up to the order of the additions).
struct PlaneFitSums {
  double cost = 0.0, weight = 0.0, plain_cost = 0.0;
  std::size_t points = 0;
  PlaneFitSums& operator+=(const PlaneFitSums& o);
  PlaneFitScores scores(double c) const;
};
PlaneFitSums plane_fit_sums(const SurfacePlanes& base, const std::vector<Eigen::Vector3f>& sample,
                            const Eigen::Isometry3d& T, double c, const PlaneFitOptions& options);

/// `T` polished by `iterations` Gauss-Newton steps of the sample's point-to-plane residuals against
/// the base's local planes (the cached plane of the nearest base point within 3c, SurfacePlanes), each
/// residual weighted by Cauchy's loss at scale c, damped so a direction the planes leave free (along a
/// featureless tube) stays put.
/// A hypothesis half a box spacing off its alignment is scored after this as the refinement would
/// score it, at a fraction of a refinement's cost (about `iterations` verifications).
/// With `fit`: the sample's fit to those cached planes at the start of the last step taken (1 - the
/// mean of min(r^2, c^2) / c^2, a point without a plane within 3c costing 1), a by-product of the step.
/// With `converged`: whether the steps ended on the convergence test rather than the count.
Eigen::Isometry3d polish_alignment(const SurfacePlanes& base, const std::vector<Eigen::Vector3f>& sample,
                                   const Eigen::Isometry3d& T, double c, int iterations, double* fit = nullptr,
                                   bool* converged = nullptr);

/// Whether T turns the scanner round about gravity by more than 90 degrees (a horizontal direction and
/// its image, both projected onto the horizontal plane, point apart). Hypotheses that verify alike are
/// then ranked after those that do not turn round: between two stops a robot seldom turns round, and a
/// corridor whose section and walls are alike both ways matches reversed about as well as forward (the
/// simulated hall: reversed answers 4-6 m off fitting within 0.01 of the truth). A real turnaround must
/// fit clearly better (by the selection's margin) to be chosen.
bool turns_around(const Eigen::Isometry3d& T, const Eigen::Vector3d& gravity = -Eigen::Vector3d::UnitZ());

/// How much better a later candidate must fit to displace an earlier one (choose_clearly_better).
constexpr double kClearlyBetterFit = 0.02;
/// A hypothesis whose score on a quarter of the verification sample (polish_sample) lies more than this
/// below the best quarter's is not scored on the rest (slide verification). The answer scores within
/// kClearlyBetterFit of the best whole-sample score (choose_clearly_better). Measured on the 993
/// hypotheses of 141 simulated pairs: a quarter's score relative to the best moves by up to 0.15 on the
/// whole sample (99 % within 0.105; the area weighting makes the far points count most); at 0.3 half of
/// the hypotheses are cut and the closest of them scores 0.23 below the best on the whole sample.
constexpr double kPruneFit = 0.3;

/// Of candidates listed in order of preference with fits `fits`, the position of the chosen one: the
/// first, displaced by any later one that fits better by more than `margin` (and so on from it).
/// Candidates that reach the same alignment then keep the order of preference (the slide curve's,
/// forward before turnaround, a prior before the hypotheses). Empty input: 0.
std::size_t choose_clearly_better(const std::vector<double>& fits, double margin = kClearlyBetterFit);

/// The subset of a verification sample polish_alignment runs on: every 4th point (about 1000); the
/// polish needs far fewer points than the score.
std::vector<Eigen::Vector3f> polish_sample(const std::vector<Eigen::Vector3f>& sample);
/// The points of `sample` that polish_sample leaves out (the other three in four).
std::vector<Eigen::Vector3f> polish_sample_rest(const std::vector<Eigen::Vector3f>& sample);

/// The surface noise of a scan: the median, over about `n` of its points, of the RMS distance of the
/// 10 nearest points from their PCA plane (m).
double surface_noise(const SurfacePlanes& cloud, std::size_t n = 500);

/// The residual scale c from the data: three point spacings or three times the surface noise, whichever
/// is larger (the sampling and noise floor), within [1 cm, the refinement voxel]. With the spacing alone
/// a dense, noisy scan (the bench's 150k-point jittered tunnel: 5 mm noise at 2 mm spacing) is judged
/// below its noise, and the verification prefers wrong hypotheses.
double verification_scale(double point_spacing_m, double noise_m, double voxel_m);

/// The refinement voxel from the data: the larger of 2 x the point spacing and a fifteenth of the
/// tunnel radius.
double refinement_voxel(double point_spacing_m, double tunnel_radius_m);

/// A fixed subset of about `n` of the cloud's points (every k-th). (A spatially even subset, after a
/// voxel grid of 5 or 10 cm, verified worse: simulated tunnel slide pairs under 10 cm 82% -> 73%.)
std::vector<Eigen::Vector3f> verification_sample(const PointCloud& cloud, std::size_t n = 4000);

}  // namespace slidemap

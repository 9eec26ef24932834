// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Global pose hypotheses from local shape descriptors, with no initial guess: FPFH features (Rusu et
/// al. 2009) on voxel keypoints of both clouds, matched in feature space, and RANSAC over 3-point samples
/// whose edge lengths must agree before a model is fitted (Open3D's
/// RegistrationRANSACBasedOnFeatureMatching with CorrespondenceCheckerBasedOnEdgeLength; PCL's
/// SampleConsensusPrerejective). Works where the scene has corners, boxes, pillars and junctions; a
/// featureless tube gives matches all along its axis and no reliable position on it.
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "geometry/point_cloud.hpp"

namespace slidemap {

struct FeatureHypothesesConfig {
  /// Keypoint grid (m): both clouds are voxel-downsampled (centroids) at this size; 0 = derived from the
  /// data so that each cloud keeps about `target_keypoints` voxels (feature_keypoint_voxel).
  double voxel_m = 0.0;
  /// With voxel_m = 0: keypoints per cloud aimed at; a cloud of fewer than 4x as many points aims at a
  /// quarter of its points (so a voxel holds about four points, and spans about two point spacings).
  std::size_t target_keypoints = 2000;
  double normal_radius_factor = 2.0;   ///< normals by PCA of the keypoints within this x voxel
  double feature_radius_factor = 5.0;  ///< FPFH over the keypoints within this x voxel
  /// Correspondences are the mutual nearest neighbours in feature space; fewer than this many mutual
  /// pairs, and every new keypoint's nearest base keypoint is taken instead.
  std::size_t min_mutual_correspondences = 30;
  int max_iterations = 20000;  ///< RANSAC samples at most (rejected samples count)
  /// RANSAC stops early once this confidence of having drawn an all-inlier sample is reached, the
  /// inlier share estimated from the best hypothesis so far (Open3D's RANSACConvergenceCriteria); 1 =
  /// always max_iterations.
  double confidence = 0.999;
  /// A sample is fitted only if each of its three edges has the same length in both clouds up to this
  /// ratio, in (0, 1) (Open3D's CorrespondenceCheckerBasedOnEdgeLength).
  double edge_similarity = 0.9;
  double inlier_distance_factor = 1.5;  ///< inlier distance, x voxel
  int max_hypotheses = 3;               ///< distinct hypotheses returned at most, best first
  /// Two hypotheses are distinct when they differ by more than this translation (m) or rotation (deg).
  double distinct_translation_m = 0.5;
  double distinct_rotation_deg = 5.0;
  std::uint64_t seed = 1;  ///< RANSAC's random samples; the result depends on it and on nothing else
};

struct FeatureHypothesis {
  Eigen::Isometry3d T_base_new = Eigen::Isometry3d::Identity();  ///< maps points of the new cloud into the base
  std::size_t inliers = 0;                 ///< new keypoints within the inlier distance of a base keypoint
  double inlier_ratio = 0.0;               ///< inliers / new keypoints
  double rmse_m = 0.0;                     ///< RMS distance of those inliers to their nearest base keypoint (m)
  std::size_t correspondence_inliers = 0;  ///< feature correspondences within the inlier distance
};

struct FeatureHypothesesResult {
  /// "ok", "too_few_keypoints" (fewer than 3 keypoints with a feature in either cloud),
  /// "too_few_correspondences" (< 3) or "no_hypothesis" (no sample passed the checks).
  std::string status = "ok";
  std::vector<FeatureHypothesis> hypotheses;          ///< distinct, most inliers first (ties: lower rmse)
  std::size_t keypoints_base = 0, keypoints_new = 0;  ///< voxel centroids (all scored; those with a feature matched)
  std::size_t correspondences = 0;
  bool mutual = true;    ///< whether the correspondences are mutual nearest neighbours
  int iterations = 0;    ///< RANSAC samples drawn
  double voxel_m = 0.0;  ///< the keypoint grid used (m)
  /// Wall-clock times (ms) for both clouds: keypoints (the voxel search, downsampling, neighbourhoods
  /// and normals), FPFH, feature matching, RANSAC, the refinement and ranking, and the whole call.
  double time_keypoints_ms = 0.0, time_features_ms = 0.0, time_matching_ms = 0.0, time_ransac_ms = 0.0,
         time_refine_ms = 0.0, time_ms = 0.0;
};

/// Hypotheses for T_base_new, the pose of `cloud_new` in `base`'s frame, best first. Each cloud's
/// normals point towards its own sensor_origin. RANSAC scores a model by its feature correspondences
/// within the inlier distance; the best distinct models are then refitted on their inlying
/// correspondences, refined by point-to-plane Gauss-Newton steps over the new keypoints' nearest base
/// keypoints within the inlier distance (a 3-D kd-tree over the base keypoints), and ranked by those
/// keypoint inliers. Deterministic: the same output for the same input, config and seed, on any number
/// of threads. Throws slidemap::Error for an invalid config or an empty cloud.
FeatureHypothesesResult feature_hypotheses(const PointCloud& base, const PointCloud& cloud_new,
                                           const FeatureHypothesesConfig& config = {});

/// The keypoint voxel feature_hypotheses derives when voxel_m = 0 (m): for each cloud, the voxel at which
/// it keeps about min(target_keypoints, points / 4) voxels, found from a first count at a 150th of
/// its bounding box diagonal by two steps of the surface law (voxels ~ 1 / size^2); the larger of the
/// two clouds' voxels, so neither keeps much more than its target. A 4 mm object scan and a 10 cm survey
/// map both get about target_keypoints keypoints.
double feature_keypoint_voxel(const PointCloud& base, const PointCloud& cloud_new, std::size_t target_keypoints);

/// FPFH descriptors (Rusu et al. 2009, 33 bins: 11 each for alpha, phi and theta) of `points` with unit
/// `normals` (a zero normal: no feature, all zero), over the neighbours within `radius_m`. Row-major,
/// 33 floats per point. Each 11-bin block of a point's simplified histogram (SPFH) sums to 100; the
/// neighbours' SPFHs, weighted by 1 / distance, are normalised to 100 per block and added (Open3D's
/// normalisation, Rusu's weights). Exposed for tests.
std::vector<float> fpfh_features(const std::vector<Eigen::Vector3f>& points,
                                 const std::vector<Eigen::Vector3f>& normals, double radius_m);

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Iterative Closest Point (thesis Algorithm 1; Besl & McKay 1992, Chen & Medioni 1991): refines
/// T_base_new from an initial guess by alternating nearest-neighbour correspondence and a least-squares
/// update. Point-to-point uses the closed-form SVD solution (Arun et al. 1987); point-to-plane the
/// linearised least squares over the base's normals.
#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "geometry/knn_search.hpp"
#include "geometry/point_cloud.hpp"

namespace slidemap {

enum class IcpMethod { PointToPoint, PointToPlane };
enum class RobustLoss { None, Huber, Cauchy };

using Matrix6d = Eigen::Matrix<double, 6, 6>;

struct IcpConfig {
  IcpMethod method = IcpMethod::PointToPlane;
  int max_iterations = 60;                      ///< per stage of the schedule
  /// Correspondences farther than this are ignored (m). With `coarse_to_fine`, the first stage uses
  /// it and each later stage a third of the previous one, down to `min_correspondence_distance_m`.
  double max_correspondence_distance_m = 0.5;
  bool coarse_to_fine = true;
  /// Floor of the schedule (m); 0 = derived from the data: 3 x the base's median point spacing.
  double min_correspondence_distance_m = 0.0;
  double trim_fraction = 0.0;                   ///< drop this share of the worst correspondences, [0, 0.9]
  RobustLoss loss = RobustLoss::None;
  double loss_scale_m = 0.0;                    ///< Huber/Cauchy scale (m); 0 = a third of the stage's max distance
  double translation_tolerance_m = 1e-5;        ///< converged when the update moves less than this ...
  double rotation_tolerance_rad = 1e-6;         ///< ... and rotates less than this
  double relative_error_tolerance = 1e-7;       ///< ... or the mean squared error changes relatively less
  int normal_neighbors = 12;                    ///< k for the base's PCA normals (point-to-plane)
  std::size_t min_correspondences = 20;         ///< fewer inliers than this ends the run unconverged
};

struct IcpResult {
  Eigen::Isometry3d T_base_new = Eigen::Isometry3d::Identity();
  bool converged = false;
  std::string status = "ok";                    ///< "ok", "max_iterations", "too_few_correspondences"
  int iterations = 0;                           ///< summed over the stages
  std::size_t inliers = 0;                      ///< correspondences used in the final iteration
  double rmse_m = 0.0;                          ///< root mean squared point-to-point distance of the inliers
  double fitness = 0.0;                         ///< inliers / points of the new cloud
  /// Gauss-Newton Hessian J^T W J at the final pose, unknowns ordered (rotation x y z, translation x y z),
  /// a left perturbation T <- exp(delta) T in the base frame. Its weak directions are the directions the
  /// data did not constrain (see degeneracy.hpp).
  Matrix6d hessian = Matrix6d::Zero();
  double final_max_distance_m = 0.0;            ///< the last stage's correspondence distance
};

/// The base side of ICP, built once and reused across runs (several hypotheses against one base):
/// its k-d tree, its normals (point-to-plane) and its median point spacing. Keeps a reference to `base`.
struct IcpTarget {
  IcpTarget(const PointCloud& base, const IcpConfig& config);
  const PointCloud& cloud;
  KnnIndex index;
  std::vector<Eigen::Vector3f> normals;  ///< empty for point-to-point
  double spacing_m = 0.0;
};

/// Aligns `cloud_new` to `base`, starting from `T_base_new_init`. Throws slidemap::Error for an invalid
/// Config or an empty cloud; a run that does not converge returns converged = false with its status.
IcpResult align_icp(const PointCloud& base, const PointCloud& cloud_new, const Eigen::Isometry3d& T_base_new_init,
                    const IcpConfig& config = {});

/// The same against a prebuilt target; `target_mask` (empty = all) limits the correspondences to the
/// base points whose entry is non-zero (an overlap region), without rebuilding the tree.
IcpResult align_icp(const IcpTarget& target, const PointCloud& cloud_new, const Eigen::Isometry3d& T_base_new_init,
                    const IcpConfig& config = {}, const std::vector<std::uint8_t>& target_mask = {});

/// Closed-form weighted rigid fit (Arun et al. 1987 / Umeyama 1991, with the determinant fix):
/// the T minimising sum w_i |T * source_i - target_i|^2. Needs >= 3 non-collinear pairs.
Eigen::Isometry3d fit_rigid_svd(const std::vector<Eigen::Vector3d>& target, const std::vector<Eigen::Vector3d>& source,
                                const std::vector<double>& weights = {});

/// Median distance from each point to its nearest other point (m), on up to `samples` points picked
/// with a fixed stride (deterministic). Used to derive scales from the data.
double median_point_spacing(const PointCloud& cloud, std::size_t samples = 2000);

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// An SE(3) pose graph: poses T_world_i, relative measurements T_a_b between them, solved by Ceres
/// (Levenberg-Marquardt, sparse normal Cholesky), as Ceres's examples/slam/pose_graph_3d.
/// A pose is a translation and an Eigen quaternion on ceres::EigenQuaternionManifold.
/// Residual of an edge: r = S [t; w] of E = Z_ab^-1 T_a^-1 T_b (t its translation in m, w its rotation
/// vector in rad), S the upper Cholesky factor of the edge's information (S^T S = information), so |r|
/// is in sigmas; a robust loss (Huber or Cauchy, scale in sigmas) per edge, so one wrong loop closure
/// cannot pull the map apart. Derivatives: Ceres's automatic differentiation.
#include <Eigen/Geometry>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "registration/icp.hpp"  // RobustLoss and Matrix6d, shared with ICP

namespace slidemap {

struct PoseGraphEdge {
  std::size_t a = 0, b = 0;
  Eigen::Isometry3d T_a_b = Eigen::Isometry3d::Identity();  ///< the measurement
  double sigma_translation_m = 0.05;   ///< used when `information` is not set
  double sigma_rotation_rad = 0.02;
  /// The 6x6 information of [t; w] (translation first; 1/m^2, 1/rad^2), symmetric positive definite.
  /// When set it replaces the sigmas' diagonal diag(1/sigma_t^2 x3, 1/sigma_r^2 x3).
  std::optional<Matrix6d> information;
};

/// The sparse Cholesky library for Ceres's SPARSE_NORMAL_CHOLESKY. Auto: Eigen's (simplicial, no
/// threads), else SuiteSparse's, else CXSparse's, whichever this Ceres was built with. On mapping
/// graphs (chains with local loops, little fill) Eigen's measured fastest here: CHOLMOD's supernodal
/// factorisation spends more on its OpenMP hand-offs than it saves (docs/mapping.md, "Pose graph at
/// scale"); SuiteSparse wins when closures join far-apart parts of the graph and fill the factor.
enum class SparseLibrary { Auto, EigenSparse, SuiteSparse, CxSparse };

struct PoseGraphConfig {
  RobustLoss loss = RobustLoss::Cauchy;
  double loss_scale = 2.0;        ///< kernel scale, in whitened units (sigmas)
  /// Cauchy is not convex: from a drifted start it can discard the true closure. When set, the
  /// Cauchy kernel starts at graduated_start_scale and is divided by graduated_step after every
  /// accepted step down to loss_scale (graduated non-convexity). Ignored for Huber and None.
  bool graduated = true;
  double graduated_start_scale = 64.0;  ///< sigmas
  double graduated_step = 4.0;          ///< > 1
  int max_iterations = 50;        ///< Levenberg-Marquardt iterations (per Ceres solve)
  double lambda_initial = 1e-4;   ///< LM damping at the start, relative to the diagonal (1 / Ceres's trust radius)
  /// Converged (at the last scale) when an accepted step moves no pose by more than these ...
  double translation_tolerance_m = 1e-3;
  double rotation_tolerance_rad = 1e-5;
  double tolerance = 1e-6;        ///< ... or the relative cost decrease is below this (Ceres's function_tolerance)
  std::size_t fixed_node = 0;     ///< the gauge: this pose does not move
  int threads = 0;                ///< Jacobian evaluation threads; 0 = the hardware's
  SparseLibrary sparse_library = SparseLibrary::Auto;
};

struct PoseGraphResult {
  std::vector<Eigen::Isometry3d> T_world;
  double initial_cost = 0.0, final_cost = 0.0;  ///< robust cost at the configured scale, 0.5 * sum rho(|r|^2)
  int iterations = 0;                            ///< accepted and rejected LM steps, over every solve
  int solves = 0;                                ///< Ceres solves: 1, more when a tolerance was met before the last scale
  bool converged = false;                        ///< the last stage met a tolerance (not the iteration cap)
  std::string message;                           ///< why the last solve stopped (Ceres's message, or the step tolerance)
  std::string linear_solver;                     ///< e.g. "SPARSE_NORMAL_CHOLESKY (EIGEN_SPARSE)"
  double seconds = 0.0;                          ///< wall time of the whole solve
  std::vector<double> edge_weights;              ///< final weight rho'(|r|^2) per edge, 1 = fully trusted
  std::vector<double> edge_whitened_error;       ///< final |r| per edge, in sigmas
};

/// Optimises the poses; poses no edge touches keep their initial value. Throws slidemap::Error when
/// the graph is empty, the fixed node or an edge's node is out of range, a sigma is not positive, an
/// information matrix is not symmetric positive definite, a transform is not finite, the config is
/// invalid, or the requested sparse library is not in this Ceres. A failed solve is reported in the
/// result (converged = false, message), not thrown.
PoseGraphResult optimize_pose_graph(const std::vector<Eigen::Isometry3d>& T_world_initial,
                                    const std::vector<PoseGraphEdge>& edges, const PoseGraphConfig& config = {});

}  // namespace slidemap

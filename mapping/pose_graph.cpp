// SPDX-License-Identifier: GPL-3.0-or-later
#include "mapping/pose_graph.hpp"

#include <ceres/autodiff_cost_function.h>
#include <ceres/evaluation_callback.h>
#include <ceres/iteration_callback.h>
#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/problem.h>
#include <ceres/rotation.h>
#include <ceres/solver.h>
#include <ceres/types.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "geometry/error.hpp"

namespace slidemap {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;

// The relative-pose error of one edge (Ceres's pose_graph_3d PoseGraph3dErrorTerm, with the error taken
// as E = Z^-1 T_a^-1 T_b and the exact rotation vector of E instead of twice its quaternion's vector
// part, so |r| in sigmas keeps its meaning for large errors: a wrong edge 180 deg off is pi / sigma).
// Parameters: p_a (3), q_a (4, Eigen's x y z w), p_b (3), q_b (4).
class RelativePoseError {
 public:
  RelativePoseError(const Eigen::Isometry3d& T_a_b, const Matrix6d& sqrt_information)
      : q_z_inv_(Eigen::Quaterniond(T_a_b.linear()).normalized().conjugate()),
        R_z_inv_(q_z_inv_.toRotationMatrix()),
        p_z_(T_a_b.translation()),
        sqrt_information_(sqrt_information),
        diagonal_(sqrt_information.isDiagonal(0.0)) {}

  template <typename T>
  bool operator()(const T* p_a_ptr, const T* q_a_ptr, const T* p_b_ptr, const T* q_b_ptr, T* residual_ptr) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p_a(p_a_ptr), p_b(p_b_ptr);
    const Eigen::Map<const Eigen::Quaternion<T>> q_a(q_a_ptr), q_b(q_b_ptr);
    const Eigen::Quaternion<T> q_a_inv = q_a.conjugate();
    // T_a^-1 T_b, then E = Z^-1 (T_a^-1 T_b): rotation q_z^-1 q_ab, translation R_z^T (p_ab - p_z).
    const Eigen::Quaternion<T> q_ab = q_a_inv * q_b;
    const Eigen::Matrix<T, 3, 1> p_ab = q_a_inv * (p_b - p_a);
    // The measurement's terms are constants: products of doubles with Jets, not of Jets with Jets.
    const Eigen::Quaterniond& z = q_z_inv_;
    const T q_e_w = z.w() * q_ab.w() - z.x() * q_ab.x() - z.y() * q_ab.y() - z.z() * q_ab.z();
    const T q_e_x = z.w() * q_ab.x() + z.x() * q_ab.w() + z.y() * q_ab.z() - z.z() * q_ab.y();
    const T q_e_y = z.w() * q_ab.y() - z.x() * q_ab.z() + z.y() * q_ab.w() + z.z() * q_ab.x();
    const T q_e_z = z.w() * q_ab.z() + z.x() * q_ab.y() - z.y() * q_ab.x() + z.z() * q_ab.w();
    Eigen::Matrix<T, 6, 1> e;
    const Eigen::Matrix<T, 3, 1> d = p_ab - p_z_.template cast<T>();
    for (int r = 0; r < 3; ++r) e[r] = R_z_inv_(r, 0) * d[0] + R_z_inv_(r, 1) * d[1] + R_z_inv_(r, 2) * d[2];
    const T q_e_wxyz[4] = {q_e_w, q_e_x, q_e_y, q_e_z};  // Ceres's rotation.h order
    ceres::QuaternionToAngleAxis(q_e_wxyz, e.data() + 3);        // takes the shorter way round
    Eigen::Map<Eigen::Matrix<T, 6, 1>> residual(residual_ptr);
    // Sigmas give a diagonal S: 6 Jet products instead of 36.
    if (diagonal_) residual = sqrt_information_.diagonal().template cast<T>().cwiseProduct(e);
    else residual = sqrt_information_.template cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* create(const Eigen::Isometry3d& T_a_b, const Matrix6d& sqrt_information) {
    return new ceres::AutoDiffCostFunction<RelativePoseError, 6, 3, 4, 3, 4>(new RelativePoseError(T_a_b, sqrt_information));
  }

  EIGEN_MAKE_ALIGNED_OPERATOR_NEW

 private:
  Eigen::Quaterniond q_z_inv_;
  Eigen::Matrix3d R_z_inv_;
  Eigen::Vector3d p_z_;
  Matrix6d sqrt_information_;
  bool diagonal_;
};

// S with S^T S = information (the upper Cholesky factor), so |S e|^2 = e^T information e.
Matrix6d sqrt_information(const PoseGraphEdge& e, std::size_t index) {
  const std::string subject = "pose graph edge " + std::to_string(index) + " (" + std::to_string(e.a) + " -> " + std::to_string(e.b) + ")";
  if (!e.information) {
    if (!(e.sigma_translation_m > 0.0) || !(e.sigma_rotation_rad > 0.0) || !std::isfinite(e.sigma_translation_m) ||
        !std::isfinite(e.sigma_rotation_rad))
      throw Error(subject, "sigma_translation_m and sigma_rotation_rad must be positive and finite");
    Vector6d d;
    d << Eigen::Vector3d::Constant(1.0 / e.sigma_translation_m), Eigen::Vector3d::Constant(1.0 / e.sigma_rotation_rad);
    return d.asDiagonal();
  }
  const Matrix6d& I = *e.information;
  if (!I.allFinite() || !I.isApprox(I.transpose(), 1e-9)) throw Error(subject, "information matrix is not finite and symmetric");
  const Eigen::LLT<Matrix6d> llt(0.5 * (I + I.transpose()));
  if (llt.info() != Eigen::Success) throw Error(subject, "information matrix is not positive definite");
  return llt.matrixU();
}

std::unique_ptr<ceres::LossFunction> make_loss(RobustLoss loss, double scale) {
  switch (loss) {
    case RobustLoss::None: return nullptr;
    case RobustLoss::Huber: return std::make_unique<ceres::HuberLoss>(scale);
    case RobustLoss::Cauchy: return std::make_unique<ceres::CauchyLoss>(scale);
  }
  return nullptr;
}

// SPARSE_NORMAL_CHOLESKY on the requested library, or on the first one this Ceres has (see
// SparseLibrary); the iterative CGNR when it has none.
void choose_linear_solver(SparseLibrary wanted, ceres::Solver::Options& options, std::string& name) {
  const auto to_ceres = [](SparseLibrary l) {
    switch (l) {
      case SparseLibrary::SuiteSparse: return ceres::SUITE_SPARSE;
      case SparseLibrary::CxSparse: return ceres::CX_SPARSE;
      case SparseLibrary::EigenSparse:
      case SparseLibrary::Auto: break;
    }
    return ceres::EIGEN_SPARSE;
  };
  std::vector<ceres::SparseLinearAlgebraLibraryType> order = {ceres::EIGEN_SPARSE, ceres::SUITE_SPARSE, ceres::CX_SPARSE};
  if (wanted != SparseLibrary::Auto) {
    if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(to_ceres(wanted)))
      throw Error("pose graph sparse_library", std::string(ceres::SparseLinearAlgebraLibraryTypeToString(to_ceres(wanted))) +
                                                   " is not in this build of Ceres");
    order = {to_ceres(wanted)};
  }
  for (const auto lib : order) {
    if (ceres::IsSparseLinearAlgebraLibraryTypeAvailable(lib)) {
      options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
      options.sparse_linear_algebra_library_type = lib;
      name = std::string("SPARSE_NORMAL_CHOLESKY (") + ceres::SparseLinearAlgebraLibraryTypeToString(lib) + ")";
      return;
    }
  }
  options.linear_solver_type = ceres::CGNR;
  name = "CGNR";
}

// Graduated non-convexity inside one Ceres solve. The kernel's scale steps down to the next stage
// whenever Ceres evaluates the Jacobian at a point it has just accepted (the step was judged at the
// old scale), so the cost, gradient and Jacobian the next step starts from are all at the new scale
// and the trust region's bookkeeping stays consistent. One accepted step per stage: separate solves
// per stage cost a problem set-up, a symbolic factorisation and an extra Jacobian each (measured
// ~0.5 s a stage on the 10,000-pose graph, more than the steps themselves).
class GraduatedScale final : public ceres::EvaluationCallback {
 public:
  GraduatedScale(ceres::LossFunctionWrapper& loss, RobustLoss kind) : loss_(loss), kind_(kind) {}
  void start(std::vector<double> scales) {
    scales_ = std::move(scales);
    set(0);
    armed_ = true;
  }
  void stop() { armed_ = false; }
  bool at_last() const { return stage_ + 1 >= scales_.size(); }
  /// At the last scale, with at least one step accepted at it.
  bool stepped_at_last() const { return steps_at_last_ > 0; }
  void next() { set(stage_ + 1); }
  void PrepareForEvaluation(bool evaluate_jacobians, bool new_evaluation_point) override {
    if (!armed_ || !evaluate_jacobians || new_evaluation_point) return;  // only the Jacobian after an accepted step
    if (at_last()) ++steps_at_last_;
    else next();
  }

 private:
  void set(std::size_t s) {
    stage_ = s;
    steps_at_last_ = 0;
    if (kind_ != RobustLoss::None) loss_.Reset(make_loss(kind_, scales_[s]).release(), ceres::TAKE_OWNERSHIP);
  }
  ceres::LossFunctionWrapper& loss_;
  RobustLoss kind_;
  std::vector<double> scales_;
  std::size_t stage_ = 0, steps_at_last_ = 0;
  bool armed_ = false;
};

// Stops the solve (at the last scale) once an accepted step moves no pose by more than the
// tolerances: a criterion in metres and radians per pose. Ceres's own tolerances are relative to the
// whole cost or parameter vector; with a robust kernel the steps shrink only linearly (by ~2/3 each
// on the 10,000-pose graph), and a relative cost decrease of 1e-6 took 13 iterations there, the last
// ones moving no pose by more than 0.3 mm. Needs update_state_every_iteration.
class PoseStepTolerance final : public ceres::IterationCallback {
 public:
  PoseStepTolerance(const std::vector<Eigen::Vector3d>& p, const std::vector<Eigen::Quaterniond>& q, const GraduatedScale& stage,
                    double translation_m, double rotation_rad)
      : p_(p), q_(q), stage_(stage), p_last_(p), q_last_(q), translation_m_(translation_m), rotation_rad_(rotation_rad) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    if (summary.iteration == 0 || !summary.step_is_successful) return ceres::SOLVER_CONTINUE;
    double moved_m = 0, turned_rad = 0;
    for (std::size_t i = 0; i < p_.size(); ++i) {
      moved_m = std::max(moved_m, (p_[i] - p_last_[i]).norm());
      turned_rad = std::max(turned_rad, q_[i].angularDistance(q_last_[i]));
    }
    p_last_ = p_;
    q_last_ = q_;
    const bool still = moved_m <= translation_m_ && turned_rad <= rotation_rad_;
    return still && stage_.stepped_at_last() ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_CONTINUE;
  }

 private:
  const std::vector<Eigen::Vector3d>& p_;
  const std::vector<Eigen::Quaterniond>& q_;
  const GraduatedScale& stage_;
  std::vector<Eigen::Vector3d> p_last_;
  std::vector<Eigen::Quaterniond> q_last_;
  double translation_m_, rotation_rad_;
};

}  // namespace

PoseGraphResult optimize_pose_graph(const std::vector<Eigen::Isometry3d>& T_world_initial,
                                    const std::vector<PoseGraphEdge>& edges, const PoseGraphConfig& config) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::size_t n = T_world_initial.size();
  if (n == 0) throw Error("pose graph", "no poses");
  if (config.fixed_node >= n) throw Error("pose graph fixed_node", "out of range: " + std::to_string(config.fixed_node) + " of " + std::to_string(n) + " poses");
  if (config.loss != RobustLoss::None && !(config.loss_scale > 0.0 && std::isfinite(config.loss_scale)))
    throw Error("pose graph loss_scale", "must be positive and finite");
  if (config.max_iterations < 1) throw Error("pose graph max_iterations", "must be at least 1");
  if (!(config.lambda_initial > 0.0)) throw Error("pose graph lambda_initial", "must be positive");
  if (!(config.tolerance >= 0.0)) throw Error("pose graph tolerance", "must not be negative");
  if (config.threads < 0) throw Error("pose graph threads", "must not be negative");
  if (config.loss == RobustLoss::Cauchy && config.graduated &&
      (!(config.graduated_step > 1.0) || !(config.graduated_start_scale > 0.0) || !std::isfinite(config.graduated_start_scale)))
    throw Error("pose graph graduated_step", "must be above 1, with a positive finite graduated_start_scale");
  if (!(config.translation_tolerance_m >= 0.0) || !(config.rotation_tolerance_rad >= 0.0))
    throw Error("pose graph translation_tolerance_m", "and rotation_tolerance_rad must not be negative");
  for (std::size_t i = 0; i < n; ++i)
    if (!T_world_initial[i].matrix().allFinite()) throw Error("pose graph pose " + std::to_string(i), "is not finite");
  std::vector<Matrix6d, Eigen::aligned_allocator<Matrix6d>> sqrt_info;
  sqrt_info.reserve(edges.size());
  for (std::size_t k = 0; k < edges.size(); ++k) {
    const PoseGraphEdge& e = edges[k];
    const std::string subject = "pose graph edge " + std::to_string(k) + " (" + std::to_string(e.a) + " -> " + std::to_string(e.b) + ")";
    if (e.a >= n || e.b >= n) throw Error(subject, "names a node out of range (" + std::to_string(n) + " poses)");
    if (e.a == e.b) throw Error(subject, "joins a node to itself");
    if (!e.T_a_b.matrix().allFinite()) throw Error(subject, "measurement is not finite");
    sqrt_info.push_back(sqrt_information(e, k));
  }

  // The parameters: Ceres moves these in place.
  std::vector<Eigen::Vector3d> p(n);
  std::vector<Eigen::Quaterniond> q(n);
  for (std::size_t i = 0; i < n; ++i) {
    p[i] = T_world_initial[i].translation();
    q[i] = Eigen::Quaterniond(T_world_initial[i].linear()).normalized();
  }

  // One loss shared by every edge, rescaled between the graduated stages without rebuilding the problem.
  ceres::LossFunctionWrapper loss(make_loss(config.loss, config.loss_scale).release(), ceres::TAKE_OWNERSHIP);
  ceres::EigenQuaternionManifold quaternion_manifold;  // shared by every pose; both outlive the problem
  GraduatedScale graduated(loss, config.loss);
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.evaluation_callback = &graduated;
  ceres::Problem problem(problem_options);
  std::vector<ceres::ResidualBlockId> blocks;
  blocks.reserve(edges.size());
  ceres::LossFunction* edge_loss = config.loss == RobustLoss::None ? nullptr : &loss;
  for (std::size_t k = 0; k < edges.size(); ++k) {
    const PoseGraphEdge& e = edges[k];
    blocks.push_back(problem.AddResidualBlock(RelativePoseError::create(e.T_a_b, sqrt_info[k]), edge_loss, p[e.a].data(),
                                              q[e.a].coeffs().data(), p[e.b].data(), q[e.b].coeffs().data()));
  }
  for (std::size_t i = 0; i < n; ++i)
    if (problem.HasParameterBlock(q[i].coeffs().data())) problem.SetManifold(q[i].coeffs().data(), &quaternion_manifold);
  // The gauge.
  const std::size_t g = config.fixed_node;
  if (problem.HasParameterBlock(p[g].data())) {
    problem.SetParameterBlockConstant(p[g].data());
    problem.SetParameterBlockConstant(q[g].coeffs().data());
  }

  PoseGraphResult out;
  ceres::Solver::Options options;
  choose_linear_solver(config.sparse_library, options, out.linear_solver);
  options.minimizer_type = ceres::TRUST_REGION;
  options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  options.initial_trust_region_radius = 1.0 / config.lambda_initial;
  options.max_num_iterations = config.max_iterations;
  options.function_tolerance = config.tolerance;
  options.num_threads = config.threads > 0 ? config.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  options.logging_type = ceres::SILENT;
  options.minimizer_progress_to_stdout = false;
  options.update_state_every_iteration = true;  // for PoseStepTolerance

  ceres::Problem::EvaluateOptions evaluate;
  evaluate.num_threads = options.num_threads;
  auto cost_now = [&] {
    double c = 0.0;
    problem.Evaluate(evaluate, &c, nullptr, nullptr, nullptr);
    return c;
  };
  out.initial_cost = blocks.empty() ? 0.0 : cost_now();

  std::vector<double> scales;  // the graduated stages, widest first, then the configured scale
  if (config.loss == RobustLoss::Cauchy && config.graduated)
    for (double k = config.graduated_start_scale; k > config.loss_scale; k /= config.graduated_step) scales.push_back(k);
  scales.push_back(config.loss_scale);
  if (blocks.empty()) {
    out.converged = true;
    out.message = "no edges";
  } else {
    graduated.start(scales);
    PoseStepTolerance still(p, q, graduated, config.translation_tolerance_m, config.rotation_tolerance_rad);
    options.callbacks.push_back(&still);
    // Ceres may meet a tolerance before the last scale: go on from the next one, in a new solve.
    for (;;) {
      ceres::Solver::Summary summary;
      ceres::Solve(options, &problem, &summary);
      out.iterations += int(summary.iterations.size()) - 1;  // Ceres counts the initial evaluation as iteration 0
      ++out.solves;
      out.converged = summary.termination_type == ceres::CONVERGENCE || summary.termination_type == ceres::USER_SUCCESS;
      out.message = summary.termination_type == ceres::USER_SUCCESS ? "no pose moved more than the step tolerances" : summary.message;
      if (summary.termination_type == ceres::FAILURE || graduated.at_last()) break;  // a failed linear solve: reported
      graduated.next();
    }
    graduated.stop();
    loss.Reset(make_loss(config.loss, config.loss_scale).release(), ceres::TAKE_OWNERSHIP);
  }
  if (!blocks.empty()) out.final_cost = cost_now();

  out.T_world.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    out.T_world[i] = Eigen::Isometry3d::Identity();
    out.T_world[i].linear() = q[i].normalized().toRotationMatrix();
    out.T_world[i].translation() = p[i];
  }
  const std::unique_ptr<ceres::LossFunction> final_loss = make_loss(config.loss, config.loss_scale);
  out.edge_weights.reserve(edges.size());
  out.edge_whitened_error.reserve(edges.size());
  for (std::size_t k = 0; k < edges.size(); ++k) {
    const PoseGraphEdge& e = edges[k];
    const RelativePoseError f(e.T_a_b, sqrt_info[k]);
    Vector6d r;
    f(p[e.a].data(), q[e.a].coeffs().data(), p[e.b].data(), q[e.b].coeffs().data(), r.data());
    const double s2 = r.squaredNorm();
    double rho[3] = {s2, 1.0, 0.0};
    if (final_loss) final_loss->Evaluate(s2, rho);
    out.edge_weights.push_back(rho[1]);
    out.edge_whitened_error.push_back(std::sqrt(s2));
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace slidemap

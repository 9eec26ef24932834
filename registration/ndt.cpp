// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/ndt.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <map>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tuple>

#include "geometry/error.hpp"
#include "geometry/knn_search.hpp"

namespace slidemap {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;

struct Cell {
  Eigen::Vector3d mean;
  Eigen::Matrix3d inv_cov;
};

struct Grid {
  std::vector<Cell> cells;
  std::vector<Eigen::Vector3f> means;  // for the radius search over cells
};

Grid build_grid(const PointCloud& base, double res, std::size_t min_points) {
  std::map<std::tuple<long, long, long>, std::vector<std::size_t>> voxels;
  for (std::size_t i = 0; i < base.size(); ++i) {
    const Eigen::Vector3d p = base.points[i].cast<double>();
    voxels[{long(std::floor(p.x() / res)), long(std::floor(p.y() / res)), long(std::floor(p.z() / res))}].push_back(i);
  }
  Grid g;
  for (const auto& [key, idx] : voxels) {
    if (idx.size() < min_points) continue;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (auto i : idx) mean += base.points[i].cast<double>();
    mean /= double(idx.size());
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (auto i : idx) {
      const Eigen::Vector3d d = base.points[i].cast<double>() - mean;
      C += d * d.transpose();
    }
    C /= double(idx.size() - 1);
    // Magnusson's regularisation: inflate eigenvalues below 1/100 of the largest (planar cells).
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    Eigen::Vector3d ev = es.eigenvalues();
    if (!(ev[2] > 0)) continue;
    for (int k = 0; k < 3; ++k) ev[k] = std::max(ev[k], 0.01 * ev[2]);
    const Eigen::Matrix3d reg = es.eigenvectors() * ev.asDiagonal() * es.eigenvectors().transpose();
    g.cells.push_back({mean, reg.inverse()});
    g.means.push_back(mean.cast<float>());
  }
  return g;
}

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

Eigen::Isometry3d exp_small(const Vector6d& d) {
  Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
  const double a = d.head<3>().norm();
  if (a > 0) D.linear() = Eigen::AngleAxisd(a, d.head<3>() / a).toRotationMatrix();
  D.translation() = d.tail<3>();
  return D;
}

constexpr std::size_t kChunk = 1024;

}  // namespace

IcpResult align_ndt(const PointCloud& base, const PointCloud& cloud_new, const Eigen::Isometry3d& T_init,
                    const NdtConfig& config) {
  if (config.resolution_m < 0) throw Error("ndt config", "resolution_m must be >= 0");
  if (!(config.outlier_ratio > 0 && config.outlier_ratio < 1)) throw Error("ndt config", "outlier_ratio must be in (0, 1)");
  if (config.max_iterations < 1 || !(config.max_step_m > 0)) throw Error("ndt config", "max_iterations and max_step_m must be positive");
  if (base.size() < 10 || cloud_new.size() < 10) throw Error("ndt", "both clouds need at least 10 points");

  const double res = config.resolution_m > 0 ? config.resolution_m
                                             : std::clamp(8.0 * median_point_spacing(base), 0.1, 2.0);
  const Grid grid = build_grid(base, res, std::max<std::size_t>(config.min_points_per_cell, 4));
  IcpResult result;
  result.final_max_distance_m = res;
  if (grid.cells.size() < 3) {
    result.T_base_new = T_init;
    result.status = "too_few_correspondences";
    return result;
  }
  const KnnIndex cell_index(grid.means);

  // Magnusson 2007, eq. 6.8: the Gaussian approximation of the mixed normal + uniform score.
  const double c1 = 10.0 * (1.0 - config.outlier_ratio);
  const double c2 = config.outlier_ratio / (res * res * res);
  const double d3 = -std::log(c2);
  const double d1 = -std::log(c1 + c2) - d3;
  const double d2 = -2.0 * std::log((-std::log(c1 * std::exp(-0.5) + c2) - d3) / d1);

  const std::size_t n = cloud_new.size();
  const std::size_t chunks = (n + kChunk - 1) / kChunk;

  struct Eval {
    double score = 0.0;
    Vector6d g = Vector6d::Zero();
    Matrix6d H = Matrix6d::Zero();
    std::size_t matched = 0;
  };
  // Score (to minimise: d1 < 0 times the Gaussian terms, PCL's score negated), gradient and Hessian
  // at pose T for a left perturbation.
  auto evaluate = [&](const Eigen::Isometry3d& T, bool derivatives) {
    std::vector<Eval> part(chunks);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chunks, 1), [&](const auto& r) {
      for (std::size_t c = r.begin(); c != r.end(); ++c) {
        Eval e;
        for (std::size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i) {
          const Eigen::Vector3d x = T * cloud_new.points[i].cast<double>();
          const auto near = cell_index.radius(x, res);
          if (!near.empty()) ++e.matched;
          Eigen::Matrix<double, 3, 6> J;
          if (derivatives) J << -skew(x), Eigen::Matrix3d::Identity();
          for (const auto& nb : near) {
            const Cell& cell = grid.cells[nb.index];
            const Eigen::Vector3d q = x - cell.mean;
            const Eigen::Vector3d Cq = cell.inv_cov * q;
            const double ex = std::exp(-0.5 * d2 * q.dot(Cq));
            e.score += d1 * ex;  // d1 < 0: a well-matched point lowers the score
            if (!derivatives) continue;
            const Eigen::Matrix<double, 1, 6> qCJ = Cq.transpose() * J;
            const double f = -d1 * d2 * ex;  // > 0
            e.g += f * qCJ.transpose();
            // Eq. 6.13 with the second derivative of the rotated point (rotation block only).
            Matrix6d h = -d2 * qCJ.transpose() * qCJ + J.transpose() * cell.inv_cov * J;
            for (int a = 0; a < 3; ++a)
              for (int b = a; b < 3; ++b) {
                const Eigen::Vector3d ea = Eigen::Vector3d::Unit(a), eb = Eigen::Vector3d::Unit(b);
                const Eigen::Vector3d dd = 0.5 * (ea.cross(eb.cross(x)) + eb.cross(ea.cross(x)));
                const double v = Cq.dot(dd);
                h(a, b) += v;
                if (a != b) h(b, a) += v;
              }
            e.H += f * h;
          }
        }
        part[c] = e;
      }
    });
    Eval total;
    for (const auto& p : part) {
      total.score += p.score;
      total.g += p.g;
      total.H += p.H;
      total.matched += p.matched;
    }
    return total;
  };

  Eigen::Isometry3d T = T_init;
  Eval cur = evaluate(T, true);
  bool converged = false;
  for (int it = 0; it < config.max_iterations; ++it) {
    ++result.iterations;
    if (cur.matched < 10) break;
    // Newton step on a positive definite Hessian (Levenberg damping where it is not).
    Matrix6d H = cur.H;
    double lambda = 0.0;
    Eigen::LLT<Matrix6d> llt(H);
    while (llt.info() != Eigen::Success && lambda < 1e12) {
      lambda = lambda == 0.0 ? 1e-6 * std::max(1.0, H.diagonal().cwiseAbs().maxCoeff()) : lambda * 10;
      llt.compute(H + lambda * Matrix6d::Identity());
    }
    Vector6d step = -llt.solve(cur.g);
    if (!step.allFinite()) break;
    const double tn = step.tail<3>().norm();
    if (tn > config.max_step_m) step *= config.max_step_m / tn;
    if (step.head<3>().norm() > 0.1) step *= 0.1 / step.head<3>().norm();
    // Backtracking line search on the score.
    double alpha = 1.0;
    Eigen::Isometry3d T_next = T;
    Eval next;
    bool improved = false;
    for (int ls = 0; ls < 10; ++ls, alpha *= 0.5) {
      T_next = exp_small(alpha * step) * T;
      next = evaluate(T_next, false);
      if (next.score < cur.score) {
        improved = true;
        break;
      }
    }
    if (!improved) {
      converged = true;  // no descent left along the Newton direction: a minimum within tolerance
      break;
    }
    T = T_next;
    T.linear() = Eigen::Quaterniond(T.linear()).normalized().toRotationMatrix();
    cur = evaluate(T, true);
    if ((alpha * step).norm() < config.transformation_epsilon) {
      converged = true;
      break;
    }
  }

  result.T_base_new = T;
  result.hessian = cur.H;
  result.inliers = cur.matched;
  result.fitness = double(cur.matched) / double(n);
  // The same fit figure as ICP: nearest-neighbour RMSE of the new points within one cell size.
  const KnnIndex index(base.points);
  double sq = 0.0;
  std::size_t used = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (const auto nb = index.nearest_within(T * cloud_new.points[i].cast<double>(), res))
      sq += nb->squared_distance_m2, ++used;
  }
  result.rmse_m = used ? std::sqrt(sq / double(used)) : 0.0;
  result.converged = converged && cur.matched >= 10;
  result.status = result.converged ? "ok" : (cur.matched < 10 ? "too_few_correspondences" : "max_iterations");
  return result;
}

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/verification.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace slidemap {

namespace {

/// The PCA plane of the points `nn` of `cloud`: their mean, the unit normal (smallest eigenvector) and
/// the RMS distance of the points from the plane.
struct LocalPlane {
  Eigen::Vector3d mean, normal;
  double rms = 0.0;
};
LocalPlane local_plane(const PointCloud& cloud, const std::vector<Neighbor>& nn) {
  LocalPlane plane;
  plane.mean = Eigen::Vector3d::Zero();
  for (const auto& q : nn) plane.mean += cloud.points[q.index].cast<double>();
  plane.mean /= double(nn.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const auto& q : nn) {
    const Eigen::Vector3d d = cloud.points[q.index].cast<double>() - plane.mean;
    C += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  plane.normal = es.eigenvectors().col(0);
  plane.rms = std::sqrt(std::max(es.eigenvalues()(0), 0.0) / double(nn.size()));
  return plane;
}

}  // namespace

double plane_fit_quality(const KnnIndex& index, const PointCloud& base, const std::vector<Eigen::Vector3f>& sample,
                         const Eigen::Isometry3d& T, double c, const PlaneFitOptions& options) {
  if (sample.empty()) return 0.0;
  double cost = 0.0, weight_sum = 0.0;
  for (const auto& pf : sample) {
    double w = 1.0;
    switch (options.weighting) {
      case FitWeighting::Points: break;
      case FitWeighting::Area: w = double(pf.squaredNorm()); break;  // the new sensor is the frame origin
    }
    const Eigen::Vector3d p = T * pf.cast<double>();
    const auto nn = index.knn(p, 10);
    double r2 = c * c;
    bool hit = nn.size() >= 5 && nn.front().squared_distance_m2 <= 9.0 * c * c;
    if (!hit && options.sparse_base_hits && nn.size() >= 5) {
      // The base's local spacing: k points spread evenly over the disc of the k-th neighbour's radius.
      const double spacing2 = nn.back().squared_distance_m2 / (double(nn.size()) / M_PI);
      hit = nn.front().squared_distance_m2 <= spacing2;
    }
    if (hit) {
      const LocalPlane plane = local_plane(base, nn);
      const double r = plane.normal.dot(p - plane.mean);
      r2 = std::min(r * r, c * c);
    }
    cost += w * r2;
    weight_sum += w;
  }
  return weight_sum > 0.0 ? 1.0 - cost / (c * c * weight_sum) : 0.0;
}

Eigen::Isometry3d polish_alignment(const KnnIndex& index, const PointCloud& base,
                                   const std::vector<Eigen::Vector3f>& sample, const Eigen::Isometry3d& T0, double c,
                                   int iterations) {
  Eigen::Isometry3d T = T0;
  for (int it = 0; it < iterations; ++it) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    std::size_t used = 0;
    for (const auto& pf : sample) {
      const Eigen::Vector3d q = T * pf.cast<double>();
      const auto nn = index.knn(q, 10);
      if (nn.size() < 5 || nn.front().squared_distance_m2 > 9.0 * c * c) continue;
      const LocalPlane plane = local_plane(base, nn);
      const double r = plane.normal.dot(q - plane.mean);
      const double w = 1.0 / (1.0 + (r * r) / (c * c));
      // Left perturbation q -> q + w x q + t: dr = n . t + (q x n) . w.
      Eigen::Matrix<double, 6, 1> J;
      J << q.cross(plane.normal), plane.normal;
      H += w * J * J.transpose();
      g += w * J * r;
      ++used;
    }
    if (used < 6) break;
    // Levenberg damping relative to the problem's scale: a free direction gets no step.
    const double lambda = 1e-3 * H.trace() / 6.0;
    const Eigen::Matrix<double, 6, 1> dx = -(H + lambda * Eigen::Matrix<double, 6, 6>::Identity()).ldlt().solve(g);
    if (!dx.allFinite()) break;
    Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
    const double angle = dx.head<3>().norm();
    if (angle > 0) D.linear() = Eigen::AngleAxisd(angle, dx.head<3>() / angle).toRotationMatrix();
    D.translation() = dx.tail<3>();
    T = D * T;
    if (dx.tail<3>().norm() < 1e-4 && angle < 1e-5) break;
  }
  return T;
}

bool turns_around(const Eigen::Isometry3d& T, const Eigen::Vector3d& gravity) {
  const Eigen::Vector3d g = gravity.normalized();
  // A horizontal direction: the axis least aligned with gravity, made orthogonal to it.
  Eigen::Index i = 0;
  g.cwiseAbs().minCoeff(&i);
  const Eigen::Vector3d h = (Eigen::Vector3d::Unit(i) - g[i] * g).normalized();
  const Eigen::Vector3d v = T.linear() * h;
  return (v - v.dot(g) * g).dot(h) < 0;
}

std::vector<Eigen::Vector3f> polish_sample(const std::vector<Eigen::Vector3f>& sample) {
  std::vector<Eigen::Vector3f> out;
  for (std::size_t i = 0; i < sample.size(); i += 4) out.push_back(sample[i]);
  return out;
}

double surface_noise(const KnnIndex& index, const PointCloud& cloud, std::size_t n) {
  std::vector<double> rms;
  for (const auto& pf : verification_sample(cloud, n)) {
    const auto nn = index.knn(pf.cast<double>(), 10);
    if (nn.size() >= 5) rms.push_back(local_plane(cloud, nn).rms);
  }
  if (rms.empty()) return 0.0;
  std::nth_element(rms.begin(), rms.begin() + static_cast<std::ptrdiff_t>(rms.size() / 2), rms.end());
  return rms[rms.size() / 2];
}

double verification_scale(double point_spacing_m, double noise_m, double voxel_m) {
  return std::clamp(3.0 * std::max({point_spacing_m, noise_m, 0.0}), 0.01, std::max(0.01, voxel_m));
}

double refinement_voxel(double point_spacing_m, double tunnel_radius_m) {
  return std::max(2.0 * std::max(point_spacing_m, 0.0), tunnel_radius_m / 15.0);
}

std::vector<Eigen::Vector3f> verification_sample(const PointCloud& cloud, std::size_t n) {
  std::vector<Eigen::Vector3f> sample;
  const std::size_t stride = std::max<std::size_t>(1, cloud.size() / std::max<std::size_t>(1, n));
  for (std::size_t i = 0; i < cloud.size(); i += stride) sample.push_back(cloud.points[i]);
  return sample;
}

}  // namespace slidemap

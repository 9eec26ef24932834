// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/verification.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "geometry/error.hpp"

namespace slidemap {

namespace {
constexpr std::size_t kPlaneNeighbours = 10;
/// The PCA plane of the base points `nn`, as SurfacePlanes::plane computes it.
SurfacePlanes::Plane local_plane(const PointCloud& cloud, const std::vector<Neighbor>& nn) {
  SurfacePlanes::Plane plane;
  plane.valid = nn.size() >= 5;
  if (!nn.empty()) plane.reach2 = nn.back().squared_distance_m2;
  if (!plane.valid) return plane;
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

SurfacePlanes::SurfacePlanes(const PointCloud& base)
    : cloud_(&base),
      index_(base.points),
      planes_(new Stored[base.size()]),
      slot_(new std::atomic<std::uint32_t>[base.size()]()) {
  if (base.size() >= kStoring) throw Error("SurfacePlanes", "more than 2^32 - 2 base points");
}

SurfacePlanes::Plane SurfacePlanes::plane(std::size_t i) const {
  const std::uint32_t slot = slot_[i].load(std::memory_order_acquire);
  if (slot != 0 && slot != kStoring) {
    const Stored& s = planes_[slot - 1];
    Plane p;
    p.mean = Eigen::Vector3d(s.mean[0], s.mean[1], s.mean[2]);
    p.normal = Eigen::Vector3d(s.normal[0], s.normal[1], s.normal[2]);
    p.rms = s.rms;
    p.reach2 = s.reach2;
    p.valid = s.valid;
    return p;
  }
  // A pure function of i: a thread that loses the race to store it returns its own copy, the same numbers.
  const Plane plane = local_plane(*cloud_, index_.knn(cloud_->points[i].cast<double>(), kPlaneNeighbours));
  std::uint32_t expected = 0;
  if (slot_[i].compare_exchange_strong(expected, kStoring, std::memory_order_acq_rel)) {
    const std::uint32_t k = used_.fetch_add(1, std::memory_order_relaxed);  // at most one per base point
    planes_[k] = Stored{{plane.mean.x(), plane.mean.y(), plane.mean.z()},
                        {plane.normal.x(), plane.normal.y(), plane.normal.z()},
                        plane.rms,
                        plane.reach2,
                        plane.valid};
    slot_[i].store(k + 1, std::memory_order_release);
  }
  return plane;
}

namespace {
/// Points per task of the per-point loops below: each point's terms are computed side by side and
/// then summed in the sample's order, so the sums are the same on any number of threads.
constexpr std::size_t kPointGrain = 128;

/// The sums of plane_fit_quality under `options` and, with `plain`, of the default options' score:
/// each accumulator sees the additions a call of its own would make, in the same order.
PlaneFitSums fit_sums(const SurfacePlanes& base, const std::vector<Eigen::Vector3f>& sample, const Eigen::Isometry3d& T,
                      double c, const PlaneFitOptions& options, bool plain) {
  PlaneFitSums sums;
  if (sample.empty() || base.cloud().empty()) return sums;
  // Per point: its weight, its cost and its plain cost.
  struct Terms {
    double w, r2, plain_r2;
  };
  std::vector<Terms> terms(sample.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, sample.size(), kPointGrain), [&](const auto& range) {
    for (std::size_t m = range.begin(); m != range.end(); ++m) {
      const Eigen::Vector3f& pf = sample[m];
      double w = 1.0;
      switch (options.weighting) {
        case FitWeighting::Points: break;
        case FitWeighting::Area: w = double(pf.squaredNorm()); break;  // the new sensor is the frame origin
      }
      const Eigen::Vector3d p = T * pf.cast<double>();
      if (options.cached_planes) {
        const Neighbor nb = base.index().nearest(p);
        const SurfacePlanes::Plane plane = base.plane(nb.index);
        bool hit = plane.valid && nb.squared_distance_m2 <= 9.0 * c * c;
        if (!hit && options.sparse_base_hits && plane.valid)
          hit = nb.squared_distance_m2 <= plane.reach2 / (double(kPlaneNeighbours) / M_PI);
        const double r = hit ? plane.normal.dot(p - plane.mean) : c;
        terms[m] = {w, std::min(r * r, c * c), 0.0};
        continue;
      }
      // The score's planes are the query's own (its 10 nearest base points): the nearest base point's
      // cached plane is as good for the polish's steps but, a spacing away on a sparse base, scores
      // lower and separates hypotheses less (simulated hall: fits 0.04 lower, pair 16 -> 17 reversed).
      const auto nn = base.index().knn(p, kPlaneNeighbours);
      double r2 = c * c, plain_r2 = c * c;
      const bool near_hit = nn.size() >= 5 && nn.front().squared_distance_m2 <= 9.0 * c * c;
      bool hit = near_hit;
      if (!hit && options.sparse_base_hits && nn.size() >= 5) {
        // The base's local spacing: k points spread evenly over the disc of the k-th neighbour's radius.
        const double spacing2 = nn.back().squared_distance_m2 / (double(nn.size()) / M_PI);
        hit = nn.front().squared_distance_m2 <= spacing2;
      }
      if (hit || (plain && near_hit)) {
        const SurfacePlanes::Plane plane = local_plane(base.cloud(), nn);
        const double r = plane.normal.dot(p - plane.mean);
        const double fitted = std::min(r * r, c * c);
        if (hit) r2 = fitted;
        if (near_hit) plain_r2 = fitted;
      }
      terms[m] = {w, r2, plain_r2};
    }
  });
  double cost = 0.0, weight_sum = 0.0, plain_cost = 0.0;
  for (const Terms& t : terms) {
    cost += t.w * t.r2;
    weight_sum += t.w;
    plain_cost += t.plain_r2;
  }
  sums.cost = cost;
  sums.weight = weight_sum;
  sums.points = sample.size();
  if (plain) sums.plain_cost = options.cached_planes ? fit_sums(base, sample, T, c, {}, false).cost : plain_cost;
  return sums;
}
}  // namespace

PlaneFitSums& PlaneFitSums::operator+=(const PlaneFitSums& o) {
  cost += o.cost;
  weight += o.weight;
  plain_cost += o.plain_cost;
  points += o.points;
  return *this;
}

PlaneFitScores PlaneFitSums::scores(double c) const {
  PlaneFitScores s;
  s.selection = weight > 0.0 ? 1.0 - cost / (c * c * weight) : 0.0;
  s.per_point = points > 0 ? 1.0 - plain_cost / (c * c * double(points)) : 0.0;
  return s;
}

double plane_fit_quality(const SurfacePlanes& base, const std::vector<Eigen::Vector3f>& sample,
                         const Eigen::Isometry3d& T, double c, const PlaneFitOptions& options) {
  return fit_sums(base, sample, T, c, options, false).scores(c).selection;
}

PlaneFitSums plane_fit_sums(const SurfacePlanes& base, const std::vector<Eigen::Vector3f>& sample,
                            const Eigen::Isometry3d& T, double c, const PlaneFitOptions& options) {
  return fit_sums(base, sample, T, c, options, true);
}

PlaneFitScores plane_fit_scores(const SurfacePlanes& base, const std::vector<Eigen::Vector3f>& sample,
                                const Eigen::Isometry3d& T, double c, const PlaneFitOptions& options) {
  return plane_fit_sums(base, sample, T, c, options).scores(c);
}

Eigen::Isometry3d polish_alignment(const SurfacePlanes& base, const std::vector<Eigen::Vector3f>& sample,
                                   const Eigen::Isometry3d& T0, double c, int iterations, double* fit,
                                   bool* converged) {
  Eigen::Isometry3d T = T0;
  if (fit) *fit = 0.0;
  if (converged) *converged = false;
  if (base.cloud().empty()) return T;
  // Each sample point's neighbour of the previous step: a step moves the points little, so the search
  // starts from its distance (the same neighbours, found sooner).
  std::vector<std::size_t> last(sample.size(), base.cloud().size());
  // Per point and step: its Jacobian row, residual and weight; `used` false when no plane lies within 3c.
  struct Term {
    Eigen::Matrix<double, 6, 1> J;
    double r, w;
    bool used;
  };
  std::vector<Term> terms(sample.size());
  for (int it = 0; it < iterations; ++it) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, sample.size(), kPointGrain), [&](const auto& range) {
      for (std::size_t m = range.begin(); m != range.end(); ++m) {
        Term& t = terms[m];
        t.used = false;
        const Eigen::Vector3d q = T * sample[m].cast<double>();
        const auto nb = base.index().nearest_within(q, 3.0 * c, last[m]);
        if (!nb) continue;
        last[m] = nb->index;
        const SurfacePlanes::Plane plane = base.plane(nb->index);
        if (!plane.valid) continue;
        t.r = plane.normal.dot(q - plane.mean);
        t.w = 1.0 / (1.0 + (t.r * t.r) / (c * c));
        // Left perturbation q -> q + w x q + t: dr = n . t + (q x n) . w.
        t.J << q.cross(plane.normal), plane.normal;
        t.used = true;
      }
    });
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    std::size_t used = 0;
    double cost = 0.0;  // of the fit: the misses' below
    for (const Term& t : terms) {
      if (!t.used) continue;
      cost += std::min(t.r * t.r, c * c);
      H += t.w * t.J * t.J.transpose();
      g += t.w * t.J * t.r;
      ++used;
    }
    if (fit && !sample.empty())
      *fit = 1.0 - (cost + double(sample.size() - used) * c * c) / (c * c * double(sample.size()));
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
    if (dx.tail<3>().norm() < 1e-4 && angle < 1e-5) {
      if (converged) *converged = true;
      break;
    }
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

std::size_t choose_clearly_better(const std::vector<double>& fits, double margin) {
  std::size_t best = 0;
  for (std::size_t k = 1; k < fits.size(); ++k)
    if (fits[k] > fits[best] + margin) best = k;
  return best;
}

namespace {
constexpr std::size_t kPolishStride = 4;  ///< polish_sample takes every 4th point of the sample
}  // namespace

std::vector<Eigen::Vector3f> polish_sample(const std::vector<Eigen::Vector3f>& sample) {
  std::vector<Eigen::Vector3f> out;
  for (std::size_t i = 0; i < sample.size(); i += kPolishStride) out.push_back(sample[i]);
  return out;
}

std::vector<Eigen::Vector3f> polish_sample_rest(const std::vector<Eigen::Vector3f>& sample) {
  std::vector<Eigen::Vector3f> out;
  for (std::size_t i = 0; i < sample.size(); ++i)
    if (i % kPolishStride != 0) out.push_back(sample[i]);
  return out;
}

double surface_noise(const SurfacePlanes& cloud, std::size_t n) {
  const std::size_t size = cloud.cloud().size();
  const std::size_t stride = std::max<std::size_t>(1, size / std::max<std::size_t>(1, n));  // verification_sample's
  // The planes side by side (each is a pure function of its point), collected in order.
  const std::size_t count = (size + stride - 1) / stride;
  std::vector<double> each(count, -1.0);
  tbb::parallel_for(std::size_t{0}, count, [&](std::size_t k) {
    if (const auto plane = cloud.plane(k * stride); plane.valid) each[k] = plane.rms;
  });
  std::vector<double> rms;
  for (double v : each)
    if (v >= 0.0) rms.push_back(v);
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

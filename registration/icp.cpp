// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/icp.hpp"

#include <Eigen/Cholesky>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "geometry/error.hpp"
#include "geometry/knn_search.hpp"
#include "geometry/normals.hpp"

namespace slidemap {
namespace {
/// A coarse stage of the schedule ends when a step moves the points less than this share of the next
/// stage's correspondence distance.
constexpr double kCoarseStageStep = 0.01;

using Vector6d = Eigen::Matrix<double, 6, 1>;

struct Correspondence {
  bool valid = false;
  std::size_t base_index = 0;
  double squared_distance = 0.0;
};

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

double robust_weight(RobustLoss loss, double residual, double scale) {
  const double r = std::abs(residual);
  switch (loss) {
    case RobustLoss::None: return 1.0;
    case RobustLoss::Huber: return r <= scale ? 1.0 : scale / r;
    case RobustLoss::Cauchy: return 1.0 / (1.0 + (r / scale) * (r / scale));
  }
  return 1.0;
}

/// The left perturbation exp(delta) for delta = (rotation vector, translation).
Eigen::Isometry3d exp_se3_small(const Vector6d& delta) {
  Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d w = delta.head<3>();
  const double angle = w.norm();
  if (angle > 0) D.linear() = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
  D.translation() = delta.tail<3>();
  return D;
}

// Sums per-point terms in fixed-size chunks, then adds the chunks in order: the result does not depend
// on how TBB schedules the chunks.
constexpr std::size_t kChunk = 1024;

struct NormalEquations {
  Matrix6d H = Matrix6d::Zero();
  Vector6d b = Vector6d::Zero();
  double weighted_sq = 0.0;
  double weight_sum = 0.0;
};

void validate(const IcpConfig& c) {
  if (c.max_iterations < 1) throw Error("icp config", "max_iterations must be >= 1");
  if (!(c.max_correspondence_distance_m > 0)) throw Error("icp config", "max_correspondence_distance_m must be > 0");
  if (!(c.trim_fraction >= 0.0 && c.trim_fraction <= 0.9)) throw Error("icp config", "trim_fraction must be in [0, 0.9]");
  if (c.min_correspondence_distance_m < 0) throw Error("icp config", "min_correspondence_distance_m must be >= 0");
  if (c.loss_scale_m < 0) throw Error("icp config", "loss_scale_m must be >= 0");
  if (c.normal_neighbors < 3) throw Error("icp config", "normal_neighbors must be >= 3");
}

double median_spacing(const KnnIndex& index, const PointCloud& cloud, std::size_t samples) {
  if (cloud.size() < 2) return 0.0;
  const std::size_t stride = std::max<std::size_t>(1, cloud.size() / std::max<std::size_t>(1, samples));
  std::vector<double> d;
  for (std::size_t i = 0; i < cloud.size(); i += stride) {
    const auto nn = index.knn(cloud.points[i].cast<double>(), 2);
    if (nn.size() == 2) d.push_back(std::sqrt(nn[1].squared_distance_m2));
  }
  std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
  return d[d.size() / 2];
}

}  // namespace

double median_point_spacing(const PointCloud& cloud, std::size_t samples) {
  if (cloud.size() < 2) return 0.0;
  return median_spacing(KnnIndex(cloud.points), cloud, samples);
}

Eigen::Isometry3d fit_rigid_svd(const std::vector<Eigen::Vector3d>& target, const std::vector<Eigen::Vector3d>& source,
                                const std::vector<double>& weights) {
  if (target.size() != source.size() || target.size() < 3)
    throw Error("rigid fit", "needs at least 3 matched point pairs");
  if (!weights.empty() && weights.size() != target.size()) throw Error("rigid fit", "one weight per pair expected");
  double wsum = 0.0;
  Eigen::Vector3d mt = Eigen::Vector3d::Zero(), ms = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < target.size(); ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    mt += w * target[i];
    ms += w * source[i];
    wsum += w;
  }
  if (!(wsum > 0)) throw Error("rigid fit", "weights sum to zero");
  mt /= wsum;
  ms /= wsum;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < target.size(); ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    C.noalias() += w * (source[i] - ms) * (target[i] - mt).transpose();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(C, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  // Arun et al.'s determinant fix: a reflection is turned into the nearest proper rotation.
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) D(2, 2) = -1;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = svd.matrixV() * D * svd.matrixU().transpose();
  T.translation() = mt - T.linear() * ms;
  return T;
}


IcpTarget::IcpTarget(const PointCloud& base, const IcpConfig& config) : cloud(base), index(base.points) {
  validate(config);
  if (base.size() < 3) throw Error("icp", "base cloud has fewer than 3 points");
  if (config.method == IcpMethod::PointToPlane)
    normals = estimate_normals(base, {config.normal_neighbors, Eigen::Vector3d::Zero()}).normals;
  spacing_m = median_spacing(index, base, 2000);
}

IcpResult align_icp(const PointCloud& base, const PointCloud& cloud_new, const Eigen::Isometry3d& T_base_new_init,
                    const IcpConfig& config) {
  validate(config);
  if (base.size() < 3) throw Error("icp", "base cloud has fewer than 3 points");
  if (cloud_new.size() < 3) throw Error("icp", "new cloud has fewer than 3 points");
  return align_icp(IcpTarget(base, config), cloud_new, T_base_new_init, config);
}

IcpResult align_icp(const IcpTarget& target, const PointCloud& cloud_new, const Eigen::Isometry3d& T_base_new_init,
                    const IcpConfig& config, const std::vector<std::uint8_t>& target_mask) {
  validate(config);
  if (cloud_new.size() < 3) throw Error("icp", "new cloud has fewer than 3 points");
  const PointCloud& base = target.cloud;
  const KnnIndex& index = target.index;
  const std::vector<Eigen::Vector3f>& normals = target.normals;
  if (config.method == IcpMethod::PointToPlane && normals.size() != base.size())
    throw Error("icp", "the target was built for point-to-point: no normals");
  if (!target_mask.empty() && target_mask.size() != base.size()) throw Error("icp", "one mask entry per target point expected");

  // The distance schedule: coarse to fine, each stage a third of the previous.
  std::vector<double> schedule{config.max_correspondence_distance_m};
  if (config.coarse_to_fine) {
    const double floor_m = config.min_correspondence_distance_m > 0 ? config.min_correspondence_distance_m
                                                                     : 3.0 * target.spacing_m;
    while (schedule.back() / 3.0 >= floor_m && schedule.size() < 8) schedule.push_back(schedule.back() / 3.0);
  }

  const std::size_t n = cloud_new.size();
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  std::vector<Correspondence> corr(n);
  std::vector<Eigen::Vector3d> moved(n);
  // Each point's nearest base point at the previous linearisation: the pose moves little between
  // iterations, so the search starts from its distance (KnnIndex::nearest_within's hint: the same
  // answer, fewer subtrees visited; kNone is no hint).
  constexpr std::size_t kNone = std::numeric_limits<std::size_t>::max();
  std::vector<std::size_t> previous_nn(n, kNone);
  std::vector<NormalEquations> partial(chunks);

  IcpResult result;
  Eigen::Isometry3d T = T_base_new_init;
  NormalEquations total;
  std::size_t used = 0;

  // One linearisation at pose T with correspondence distance max_d: fills `total` and `used`.
  auto linearise = [&](double max_d, double scale) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 512), [&](const auto& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        moved[i] = T * cloud_new.points[i].cast<double>();
        const std::optional<Neighbor> nb = index.nearest_within(moved[i], max_d, previous_nn[i]);
        previous_nn[i] = nb ? nb->index : kNone;
        const bool ok = nb && (config.method == IcpMethod::PointToPoint || !normals[nb->index].isZero()) &&
                        (target_mask.empty() || target_mask[nb->index] != 0);
        corr[i] = ok ? Correspondence{true, nb->index, nb->squared_distance_m2}
                     : Correspondence{false, 0, std::numeric_limits<double>::infinity()};
      }
    });
    // Trimming: keep the best (1 - trim) share of the valid correspondences.
    double trim_limit = max_d * max_d;
    if (config.trim_fraction > 0) {
      std::vector<double> d2;
      for (const auto& c : corr)
        if (c.valid) d2.push_back(c.squared_distance);
      if (!d2.empty()) {
        const auto keep = static_cast<std::size_t>(std::ceil((1.0 - config.trim_fraction) * double(d2.size())));
        std::nth_element(d2.begin(), d2.begin() + static_cast<long>(keep - 1), d2.end());
        trim_limit = d2[keep - 1];
      }
    }
    std::vector<std::size_t> chunk_used(chunks, 0);
    std::vector<double> chunk_sq(chunks, 0.0);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, chunks, 1), [&](const auto& r) {
      for (std::size_t c = r.begin(); c != r.end(); ++c) {
        NormalEquations eq;
        for (std::size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i) {
          if (!corr[i].valid || corr[i].squared_distance > trim_limit) continue;
          const Eigen::Vector3d q = base.points[corr[i].base_index].cast<double>();
          const Eigen::Vector3d& p = moved[i];
          double w = 1.0;
          if (config.method == IcpMethod::PointToPlane) {
            const Eigen::Vector3d nq = normals[corr[i].base_index].cast<double>();
            const double res = nq.dot(p - q);
            w = robust_weight(config.loss, res, scale);
            Vector6d J;
            J << p.cross(nq), nq;  // d(res)/d(rotation, translation) for a left perturbation
            eq.H.noalias() += w * J * J.transpose();
            eq.b.noalias() += w * J * res;
            eq.weighted_sq += w * res * res;
          } else {
            const Eigen::Vector3d res = p - q;
            w = robust_weight(config.loss, res.norm(), scale);
            Eigen::Matrix<double, 3, 6> J;
            J << -skew(p), Eigen::Matrix3d::Identity();
            eq.H.noalias() += w * J.transpose() * J;
            eq.b.noalias() += w * J.transpose() * res;
            eq.weighted_sq += w * res.squaredNorm();
          }
          eq.weight_sum += w;
          chunk_used[c] += 1;
          chunk_sq[c] += corr[i].squared_distance;
        }
        partial[c] = eq;
      }
    });
    total = NormalEquations{};
    used = 0;
    double sq = 0.0;
    for (std::size_t c = 0; c < chunks; ++c) {
      total.H += partial[c].H;
      total.b += partial[c].b;
      total.weighted_sq += partial[c].weighted_sq;
      total.weight_sum += partial[c].weight_sum;
      used += chunk_used[c];
      sq += chunk_sq[c];
    }
    return used ? sq / double(used) : 0.0;
  };

  // A stage before the last only has to bring the correspondences within the next stage's distance:
  // it ends once a step moves the points less than kCoarseStageStep of that distance (rotations
  // measured at the new cloud's RMS radius); the last stage keeps the configured tolerances.
  double rms_radius = 0.0;
  for (const auto& p : cloud_new.points) rms_radius += double(p.squaredNorm());
  rms_radius = std::sqrt(rms_radius / double(n));
  bool all_converged = true;
  for (std::size_t stage = 0; stage < schedule.size(); ++stage) {
    const double max_d = schedule[stage];
    double translation_tolerance = config.translation_tolerance_m, rotation_tolerance = config.rotation_tolerance_rad;
    if (stage + 1 < schedule.size()) {
      translation_tolerance = std::max(translation_tolerance, kCoarseStageStep * schedule[stage + 1]);
      rotation_tolerance = std::max(rotation_tolerance, kCoarseStageStep * schedule[stage + 1] / std::max(rms_radius, 1.0));
    }
    const double scale = config.loss_scale_m > 0 ? config.loss_scale_m : max_d / 3.0;
    double previous_mse = -1.0;
    bool stage_converged = false;
    for (int it = 0; it < config.max_iterations; ++it) {
      ++result.iterations;
      const double mse = linearise(max_d, scale);
      if (used < config.min_correspondences) {
        result.status = "too_few_correspondences";
        result.T_base_new = T;
        result.inliers = used;
        result.converged = false;
        result.final_max_distance_m = max_d;
        return result;
      }
      Vector6d delta;
      if (config.method == IcpMethod::PointToPoint) {
        // Closed-form SVD step on the current correspondences (Algorithm 1, Arun et al.).
        std::vector<Eigen::Vector3d> tgt, src;
        std::vector<double> w;
        tgt.reserve(used);
        src.reserve(used);
        for (std::size_t i = 0; i < n; ++i) {
          if (!corr[i].valid) continue;
          tgt.push_back(base.points[corr[i].base_index].cast<double>());
          src.push_back(moved[i]);
          w.push_back(robust_weight(config.loss, std::sqrt(corr[i].squared_distance), scale));
        }
        if (config.trim_fraction > 0) {
          // Keep the same trimmed subset as the linearisation: the `used` closest pairs.
          std::vector<std::size_t> order(tgt.size());
          for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
          std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
            return (tgt[a] - src[a]).squaredNorm() < (tgt[b] - src[b]).squaredNorm();
          });
          order.resize(std::min(order.size(), used));
          std::sort(order.begin(), order.end());
          std::vector<Eigen::Vector3d> t2, s2;
          std::vector<double> w2;
          for (auto k : order) t2.push_back(tgt[k]), s2.push_back(src[k]), w2.push_back(w[k]);
          tgt.swap(t2), src.swap(s2), w.swap(w2);
        }
        const Eigen::Isometry3d step = fit_rigid_svd(tgt, src, w);
        const Eigen::AngleAxisd aa(step.linear());
        delta << aa.angle() * aa.axis(), step.translation();
        T = step * T;
      } else {
        // Gauss-Newton step; a tiny damping keeps a degenerate direction (a tube's axis) from blowing up.
        Matrix6d H = total.H;
        H.diagonal().array() += 1e-9 * std::max(1.0, H.diagonal().maxCoeff());
        delta = -H.ldlt().solve(total.b);
        if (!delta.allFinite()) {
          result.status = "numerical_failure";
          all_converged = false;
          break;
        }
        T = exp_se3_small(delta) * T;
      }
      T.linear() = Eigen::Quaterniond(T.linear()).normalized().toRotationMatrix();
      const bool small_step =
          delta.tail<3>().norm() < translation_tolerance && delta.head<3>().norm() < rotation_tolerance;
      const bool flat_error =
          previous_mse >= 0 && std::abs(previous_mse - mse) <= config.relative_error_tolerance * std::max(mse, 1e-30);
      previous_mse = mse;
      if (small_step || flat_error) {
        stage_converged = true;
        break;
      }
    }
    all_converged = all_converged && stage_converged;
    result.final_max_distance_m = max_d;
  }

  // Report the fit and the Hessian at the final pose with the finest distance.
  const double final_scale = config.loss_scale_m > 0 ? config.loss_scale_m : result.final_max_distance_m / 3.0;
  const double mse = linearise(result.final_max_distance_m, final_scale);
  result.T_base_new = T;
  result.inliers = used;
  result.rmse_m = std::sqrt(mse);
  result.fitness = double(used) / double(n);
  result.hessian = total.H;
  result.converged = all_converged && used >= config.min_correspondences;
  if (result.status == "ok" && !all_converged) result.status = "max_iterations";
  if (used < config.min_correspondences) result.status = "too_few_correspondences";
  return result;
}

}  // namespace slidemap

// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/feature_hypotheses.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <limits>
#include <span>
#include <string>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "geometry/error.hpp"
#include "geometry/knn_search.hpp"
#include "geometry/stopwatch.hpp"
#include "geometry/transform.hpp"
#include "geometry/voxel_grid.hpp"

namespace slidemap {
namespace {

constexpr std::size_t kBins = 11, kDim = 3 * kBins;
/// RANSAC samples per task: each chunk draws from its own seed (config.seed, chunk number), so the
/// samples do not depend on which thread runs which chunk.
constexpr int kChunk = 256;
/// Chunks run between two checks of the confidence: the early stop falls on a wave's end, whatever the
/// scheduling.
constexpr int kWave = 8;
/// RANSAC keeps this many models of different alignments per hypothesis asked for, to be refined and
/// ranked by their keypoint inliers (the correspondence count that ranks them in RANSAC is the cruder
/// score).
constexpr std::size_t kCandidatesPerHypothesis = 2;
/// Point-to-plane steps of the final refit; it stops earlier once a step moves less than
/// kRefineTolerance x the voxel.
constexpr int kRefineIterations = 10;
constexpr double kRefineTolerance = 1e-4;

void validate(const FeatureHypothesesConfig& c) {
  const std::string s = "feature hypotheses config";
  if (!(c.voxel_m >= 0.0) || !std::isfinite(c.voxel_m)) throw Error(s, "voxel_m must be >= 0 (0 = derived)");
  if (c.target_keypoints < 10) throw Error(s, "target_keypoints must be >= 10");
  if (!(c.normal_radius_factor > 0.0) || !std::isfinite(c.normal_radius_factor))
    throw Error(s, "normal_radius_factor must be > 0");
  if (!(c.feature_radius_factor > 0.0) || !std::isfinite(c.feature_radius_factor))
    throw Error(s, "feature_radius_factor must be > 0");
  if (c.min_mutual_correspondences < 3) throw Error(s, "min_mutual_correspondences must be >= 3");
  if (c.max_iterations < 1) throw Error(s, "max_iterations must be >= 1");
  if (!(c.confidence > 0.0 && c.confidence <= 1.0)) throw Error(s, "confidence must be in (0, 1]");
  if (!(c.edge_similarity > 0.0 && c.edge_similarity < 1.0)) throw Error(s, "edge_similarity must be in (0, 1)");
  if (!(c.inlier_distance_factor > 0.0) || !std::isfinite(c.inlier_distance_factor))
    throw Error(s, "inlier_distance_factor must be > 0");
  if (c.max_hypotheses < 1) throw Error(s, "max_hypotheses must be >= 1");
  if (!(c.distinct_translation_m >= 0.0) || !(c.distinct_rotation_deg >= 0.0))
    throw Error(s, "distinct_translation_m and distinct_rotation_deg must be >= 0");
}

bool distinct(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, const FeatureHypothesesConfig& c) {
  const PoseError e = pose_error(a, b);
  return e.translation_m > c.distinct_translation_m || e.rotation_rad > c.distinct_rotation_deg * M_PI / 180.0;
}

// ---- random numbers: splitmix64 (Steele et al. 2014), the same sequence on every platform ----
std::uint64_t next_random(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}
/// Uniform in [0, n) by Lemire's multiply-shift (the bias, n / 2^64, is negligible).
std::size_t random_index(std::uint64_t& state, std::size_t n) {
  return static_cast<std::size_t>((static_cast<unsigned __int128>(next_random(state)) * n) >> 64);
}

// ---- keypoints and normals ----

/// The voxel at which `cloud` keeps about min(target, n / 4) voxels (feature_keypoint_voxel); 0 for a
/// cloud without extent.
double cloud_keypoint_voxel(const PointCloud& cloud, std::size_t target) {
  const double diagonal = bounding_box(cloud).extent().norm();
  if (!(diagonal > 0.0) || !std::isfinite(diagonal)) return 0.0;
  const double goal = std::max(1.0, std::min(double(target), double(cloud.size()) / 4.0));
  double voxel = diagonal / 150.0;
  // A surface of area A covers ~A / v^2 voxels of size v: two steps of that law from the first count.
  for (int step = 0; step < 2; ++step) {
    const double kept = double(voxel_downsample(cloud, {voxel, VoxelMode::Center}).size());
    voxel *= std::clamp(std::sqrt(kept / goal), 0.125, 8.0);
  }
  return voxel;
}

using Neighborhoods = std::vector<std::vector<Neighbor>>;

/// Each point's neighbours within `radius` (itself included), sorted by distance.
Neighborhoods neighborhoods(const std::vector<Eigen::Vector3f>& points, double radius) {
  Neighborhoods out(points.size());
  if (points.empty()) return out;
  const KnnIndex index(points);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, points.size(), 64), [&](const auto& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) out[i] = index.radius(points[i].cast<double>(), radius);
  });
  return out;
}

struct Keypoints {
  std::vector<Eigen::Vector3f> points, normals;  ///< normal zero where the neighbourhood is no plane
  Neighborhoods neighbors;                       ///< within max(normal radius, feature radius)
};

/// Voxel centroids of `cloud` and their normals: PCA of the centroids within `normal_radius`, the
/// eigenvector of the smallest eigenvalue, pointing towards the cloud's sensor. One radius search per
/// keypoint serves the normals and the features (its sorted list's prefix is the normal's).
Keypoints make_keypoints(const PointCloud& cloud, double voxel, double normal_radius, double feature_radius) {
  Keypoints k;
  k.points = voxel_downsample(cloud, {voxel, VoxelMode::Centroid}).points;
  k.normals.assign(k.points.size(), Eigen::Vector3f::Zero());
  k.neighbors = neighborhoods(k.points, std::max(normal_radius, feature_radius));
  const Eigen::Vector3d sensor = cloud.sensor_origin.cast<double>();
  const double r2 = normal_radius * normal_radius;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, k.points.size(), 128), [&](const auto& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      const Eigen::Vector3d p = k.points[i].cast<double>();
      const auto& all = k.neighbors[i];
      const auto nn_end =
          std::find_if(all.begin(), all.end(), [&](const Neighbor& n) { return n.squared_distance_m2 > r2; });
      const auto count = static_cast<std::size_t>(nn_end - all.begin());
      if (count < 3) continue;
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (auto n = all.begin(); n != nn_end; ++n) mean += k.points[n->index].cast<double>();
      mean /= double(count);
      Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
      for (auto n = all.begin(); n != nn_end; ++n) {
        const Eigen::Vector3d d = k.points[n->index].cast<double>() - mean;
        C.noalias() += d * d.transpose();
      }
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(C);
      const Eigen::Vector3d lambda = eig.eigenvalues().cwiseMax(0.0);
      if (!(lambda.sum() > 0.0) || lambda[1] <= 1e-6 * lambda.sum()) continue;  // a point or a line
      Eigen::Vector3d normal = eig.eigenvectors().col(0);
      if (normal.dot(sensor - p) < 0.0) normal = -normal;
      k.normals[i] = normal.normalized().cast<float>();
    }
  });
  return k;
}

// ---- FPFH ----

/// Rusu et al. 2009's pair features of (p1, n1) and (p2, n2) in the Darboux frame of the point whose
/// normal makes the smaller angle with the line joining them (Open3D's ComputePairFeatures): theta (the
/// atan2 angle, in [-pi, pi]), alpha = v . n2 and phi = n1 . d / |d| (both in [-1, 1]). False when the
/// points coincide or a normal lies along the line.
bool pair_features(const Eigen::Vector3d& p1, const Eigen::Vector3d& n1, const Eigen::Vector3d& p2,
                   const Eigen::Vector3d& n2, double& theta, double& alpha, double& phi) {
  Eigen::Vector3d d = p2 - p1;
  const double length = d.norm();
  if (!(length > 0.0)) return false;
  const double a1 = n1.dot(d) / length, a2 = n2.dot(d) / length;
  Eigen::Vector3d u = n1, n_other = n2;
  phi = a1;
  if (std::abs(a1) < std::abs(a2)) {  // acos|a1| > acos|a2|: the frame at the second point
    u = n2;
    n_other = n1;
    d = -d;
    phi = -a2;
  }
  Eigen::Vector3d v = d.cross(u);
  const double v_norm = v.norm();
  if (!(v_norm > 0.0)) return false;
  v /= v_norm;
  const Eigen::Vector3d w = u.cross(v);
  alpha = v.dot(n_other);
  theta = std::atan2(w.dot(n_other), u.dot(n_other));
  return true;
}

std::size_t bin(double unit) {  // unit in [0, 1]
  return std::min(kBins - 1, static_cast<std::size_t>(std::max(0.0, std::floor(double(kBins) * unit))));
}

using Histogram = Eigen::Matrix<float, int(kDim), 1>;

bool has_normal(const Eigen::Vector3f& n) { return n.squaredNorm() > 0.5f; }

/// A zero feature (no pairs): the point is left out of the matching.
bool has_feature(const float* f) {
  return std::any_of(f, f + kDim, [](float x) { return x != 0.0f; });
}

/// FPFH over the neighbours within radius_m of each point's (sorted) list `all`.
std::vector<float> fpfh_of(const std::vector<Eigen::Vector3f>& points, const std::vector<Eigen::Vector3f>& normals,
                           const Neighborhoods& all, double radius_m) {
  const std::size_t n = points.size();
  std::vector<float> fpfh(n * kDim, 0.0f);
  if (n < 2) return fpfh;
  const double r2 = radius_m * radius_m;
  std::vector<std::span<const Neighbor>> neighbors(n);
  std::vector<float> spfh(n * kDim, 0.0f);
  // Step 1: each point's simplified histogram over its own neighbours with a normal.
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 64), [&](const auto& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      if (!has_normal(normals[i])) continue;
      const auto end =
          std::find_if(all[i].begin(), all[i].end(), [&](const Neighbor& nb) { return nb.squared_distance_m2 > r2; });
      neighbors[i] = std::span<const Neighbor>(all[i].data(), static_cast<std::size_t>(end - all[i].begin()));
      const Eigen::Vector3d p1 = points[i].cast<double>(), n1 = normals[i].cast<double>();
      std::array<double, kDim> h{};
      std::size_t pairs = 0;
      for (const auto& nb : neighbors[i]) {
        if (nb.index == i || !has_normal(normals[nb.index])) continue;
        double theta, alpha, phi;
        if (!pair_features(p1, n1, points[nb.index].cast<double>(), normals[nb.index].cast<double>(), theta, alpha,
                           phi))
          continue;
        h[bin((theta + M_PI) / (2.0 * M_PI))] += 1.0;
        h[kBins + bin(0.5 * (alpha + 1.0))] += 1.0;
        h[2 * kBins + bin(0.5 * (phi + 1.0))] += 1.0;
        ++pairs;
      }
      if (pairs == 0) continue;
      for (std::size_t j = 0; j < kDim; ++j) spfh[i * kDim + j] = static_cast<float>(100.0 * h[j] / double(pairs));
    }
  });
  // Step 2: FPFH(p) = SPFH(p) + the neighbours' SPFHs weighted by 1 / distance (Rusu et al. 2009, eq. 4),
  // each 11-bin block of that sum normalised to 100 as SPFH's blocks are (Open3D).
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 64), [&](const auto& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      const Histogram::ConstMapType own(&spfh[i * kDim]);
      if (!has_feature(own.data())) continue;
      Histogram sum = Histogram::Zero();
      for (const auto& nb : neighbors[i]) {
        if (nb.index == i || !(nb.squared_distance_m2 > 0.0)) continue;
        sum += static_cast<float>(1.0 / std::sqrt(nb.squared_distance_m2)) *
               Histogram::ConstMapType(&spfh[nb.index * kDim]);
      }
      Histogram::MapType out(&fpfh[i * kDim]);
      for (std::size_t b = 0; b < 3; ++b) {
        const float block = sum.segment<kBins>(b * kBins).sum();
        out.segment<kBins>(b * kBins) =
            own.segment<kBins>(b * kBins) + (block > 0.0f ? 100.0f / block : 0.0f) * sum.segment<kBins>(b * kBins);
      }
    }
  });
  return fpfh;
}

// ---- RANSAC ----

struct Candidate {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  std::size_t count = 0;               ///< correspondences within the inlier distance
  double sse = 0.0;                    ///< their summed squared distances (m^2)
  std::vector<std::uint64_t> inliers;  ///< which correspondences those are, a bit each
};

bool better(const Candidate& a, const Candidate& b) { return a.count != b.count ? a.count > b.count : a.sse < b.sse; }

/// Whether two models explain mostly the same correspondences: at least half of the smaller inlier set
/// is shared. A pose threshold cannot tell one alignment's variants apart here: at an inlier distance of
/// 1.5 voxels, models up to 12 degrees and 0.6 m off the truth keep most of its correspondences (the box
/// room: every one of the six best models by correspondence count was the truth's, and the keypoint
/// refinement took each to it), and they would fill every slot.
bool same_alignment(const Candidate& a, const Candidate& b) {
  std::size_t shared = 0;
  for (std::size_t w = 0; w < a.inliers.size(); ++w) shared += std::size_t(std::popcount(a.inliers[w] & b.inliers[w]));
  return 2 * shared >= std::min(a.count, b.count);
}

/// The best `capacity` candidates offered that explain different correspondences (same_alignment), best
/// first. A candidate of the same alignment as one kept replaces it if better and is dropped otherwise,
/// so one alignment found many times keeps one slot. The same offers in the same order give the same
/// list.
class TopCandidates {
 public:
  explicit TopCandidates(std::size_t capacity) : capacity_(capacity) {}
  /// Whether `c` could change the list (if it is near a kept one but worse than the last, it is worse
  /// than that one too).
  bool could_enter(const Candidate& c) const { return items_.size() < capacity_ || better(c, items_.back()); }
  void offer(const Candidate& c) {
    if (!could_enter(c)) return;
    for (auto& kept : items_)
      if (same_alignment(kept, c)) {
        if (better(c, kept)) {
          kept = c;
          std::stable_sort(items_.begin(), items_.end(), better);
        }
        return;
      }
    if (items_.size() == capacity_) items_.pop_back();
    items_.push_back(c);
    std::stable_sort(items_.begin(), items_.end(), better);
  }
  const std::vector<Candidate>& items() const { return items_; }

 private:
  std::size_t capacity_;
  std::vector<Candidate> items_;
};

struct Matches {
  std::vector<Eigen::Vector3d> base, moved;  ///< pair k: base keypoint base[k], new keypoint moved[k]
};

/// Correspondences of `m` within sqrt(d2) under T: their count and summed squared distance, and with
/// `which` the set of them.
Candidate score_matches(const Matches& m, const Eigen::Isometry3d& T, double d2, bool which = false) {
  Candidate c;
  c.T = T;
  if (which) c.inliers.assign((m.base.size() + 63) / 64, 0);
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d t = T.translation();
  for (std::size_t k = 0; k < m.base.size(); ++k) {
    const double e = (R * m.moved[k] + t - m.base[k]).squaredNorm();
    if (e <= d2) {
      ++c.count, c.sse += e;
      if (which) c.inliers[k / 64] |= std::uint64_t{1} << (k % 64);
    }
  }
  return c;
}

/// `n` samples of chunk `chunk`; candidates into `top`.
void ransac_chunk(const Matches& m, int chunk, int n, double inlier_d, const FeatureHypothesesConfig& config,
                  TopCandidates& top) {
  std::uint64_t state = config.seed ^ (0xd1b54a32d192ed03ULL * std::uint64_t(chunk + 1));
  next_random(state);
  const std::size_t count = m.base.size();
  const double sim = config.edge_similarity, d2 = inlier_d * inlier_d;
  for (int it = 0; it < n; ++it) {
    const std::size_t s[3] = {random_index(state, count), random_index(state, count), random_index(state, count)};
    if (s[0] == s[1] || s[0] == s[2] || s[1] == s[2]) continue;
    // Edge-length prerejection (Open3D's CorrespondenceCheckerBasedOnEdgeLength): a rigid motion keeps
    // distances, so each edge must be as long in the base as in the new cloud, up to the ratio. Edges
    // shorter than the inlier distance fix no rotation.
    bool ok = true;
    double longest = 0.0;
    for (int a = 0; a < 3 && ok; ++a) {
      const int b = (a + 1) % 3;
      const double dp = (m.base[s[a]] - m.base[s[b]]).norm(), dq = (m.moved[s[a]] - m.moved[s[b]]).norm();
      ok = dp >= sim * dq && dq >= sim * dp && dp >= inlier_d;
      longest = std::max(longest, dp);
    }
    if (!ok) continue;
    // A near-collinear triple leaves the rotation about its line free: its smallest height (twice its
    // area over its longest edge) must reach half the inlier distance.
    if ((m.base[s[1]] - m.base[s[0]]).cross(m.base[s[2]] - m.base[s[0]]).norm() < 0.5 * inlier_d * longest) continue;
    Eigen::Matrix3d src, dst;
    for (int a = 0; a < 3; ++a) src.col(a) = m.moved[s[a]], dst.col(a) = m.base[s[a]];
    Eigen::Isometry3d T(Eigen::umeyama(src, dst, false));
    // Open3D's CorrespondenceCheckerBasedOnDistance: the sample itself must fit.
    bool fits = true;
    for (int a = 0; a < 3 && fits; ++a) fits = (T * m.moved[s[a]] - m.base[s[a]]).squaredNorm() <= d2;
    if (!fits) continue;
    Candidate c = score_matches(m, T, d2);
    if (top.could_enter(c)) top.offer(score_matches(m, T, d2, true));
  }
}

// ---- refit and scoring against the base keypoints ----

struct BaseTarget {
  const Keypoints& keys;
  KnnIndex index;
  explicit BaseTarget(const Keypoints& k) : keys(k), index(k.points) {}
};

/// The new keypoints within `d` of a base keypoint under T: count and RMS distance. `hints`: per new
/// keypoint, the base keypoint last found nearest (or base size), updated (the search starts there).
void keypoint_inliers(const BaseTarget& base, const std::vector<Eigen::Vector3f>& moved, const Eigen::Isometry3d& T,
                      double d, std::vector<std::size_t>& hints, FeatureHypothesis& h) {
  std::size_t n = 0;
  double sum = 0.0;
  for (std::size_t i = 0; i < moved.size(); ++i) {
    const auto nb = base.index.nearest_within(T * moved[i].cast<double>(), d, hints[i]);
    if (nb) ++n, sum += nb->squared_distance_m2, hints[i] = nb->index;
  }
  h.inliers = n;
  h.inlier_ratio = moved.empty() ? 0.0 : double(n) / double(moved.size());
  h.rmse_m = n > 0 ? std::sqrt(sum / double(n)) : 0.0;
}

/// Gauss-Newton steps of the point-to-plane residuals of the new keypoints against the normals of their
/// nearest base keypoints within `d` (left perturbation, rotation then translation), damped so that a
/// direction the planes leave free stays put.
Eigen::Isometry3d refine_point_to_plane(const BaseTarget& base, const std::vector<Eigen::Vector3f>& moved,
                                        Eigen::Isometry3d T, double d, double voxel, std::vector<std::size_t>& hints) {
  using Vector6d = Eigen::Matrix<double, 6, 1>;
  using Matrix6d = Eigen::Matrix<double, 6, 6>;
  for (int it = 0; it < kRefineIterations; ++it) {
    Matrix6d H = Matrix6d::Zero();
    Vector6d b = Vector6d::Zero();
    std::size_t used = 0;
    for (std::size_t i = 0; i < moved.size(); ++i) {
      const Eigen::Vector3d x = T * moved[i].cast<double>();
      const auto nb = base.index.nearest_within(x, d, hints[i]);
      if (!nb) continue;
      hints[i] = nb->index;
      if (!has_normal(base.keys.normals[nb->index])) continue;
      const Eigen::Vector3d n = base.keys.normals[nb->index].cast<double>();
      const double r = n.dot(x - base.keys.points[nb->index].cast<double>());
      Vector6d J;
      J << x.cross(n), n;
      H.noalias() += J * J.transpose();
      b.noalias() += J * r;
      ++used;
    }
    if (used < 6) break;
    H.diagonal().array() += 1e-6 * std::max(1.0, H.diagonal().maxCoeff());
    const Vector6d delta = -H.ldlt().solve(b);
    if (!delta.allFinite()) break;
    Eigen::Isometry3d D = Eigen::Isometry3d::Identity();
    const double angle = delta.head<3>().norm();
    if (angle > 0.0) D.linear() = Eigen::AngleAxisd(angle, delta.head<3>() / angle).toRotationMatrix();
    D.translation() = delta.tail<3>();
    T = D * T;
    T.linear() = Eigen::Quaterniond(T.linear()).normalized().toRotationMatrix();
    if (delta.tail<3>().norm() < kRefineTolerance * voxel && angle < kRefineTolerance) break;
  }
  return T;
}

}  // namespace

double feature_keypoint_voxel(const PointCloud& base, const PointCloud& cloud_new, std::size_t target_keypoints) {
  return std::max(cloud_keypoint_voxel(base, target_keypoints), cloud_keypoint_voxel(cloud_new, target_keypoints));
}

std::vector<float> fpfh_features(const std::vector<Eigen::Vector3f>& points,
                                 const std::vector<Eigen::Vector3f>& normals, double radius_m) {
  if (normals.size() != points.size()) throw Error("fpfh", "one normal per point expected");
  if (!(radius_m > 0.0) || !std::isfinite(radius_m)) throw Error("fpfh", "radius must be > 0");
  return fpfh_of(points, normals, neighborhoods(points, radius_m), radius_m);
}

FeatureHypothesesResult feature_hypotheses(const PointCloud& base, const PointCloud& cloud_new,
                                           const FeatureHypothesesConfig& config) {
  validate(config);
  if (base.empty() || cloud_new.empty()) throw Error("feature hypotheses", "empty cloud");
  const auto t0 = Clock::now();
  FeatureHypothesesResult result;
  auto finish = [&](const char* status) {
    result.status = status;
    result.time_ms = ms_since(t0);
    return result;
  };

  // Keypoints: voxel centroids of both clouds on one grid (features are scale-dependent).
  auto t = Clock::now();
  const double voxel =
      config.voxel_m > 0.0 ? config.voxel_m : feature_keypoint_voxel(base, cloud_new, config.target_keypoints);
  result.voxel_m = voxel;
  if (!(voxel > 0.0)) return finish("too_few_keypoints");
  const double normal_r = config.normal_radius_factor * voxel, feature_r = config.feature_radius_factor * voxel;
  const double inlier_d = config.inlier_distance_factor * voxel;
  const Keypoints kb = make_keypoints(base, voxel, normal_r, feature_r);
  const Keypoints kn = make_keypoints(cloud_new, voxel, normal_r, feature_r);
  result.keypoints_base = kb.points.size();
  result.keypoints_new = kn.points.size();
  result.time_keypoints_ms = ms_since(t);

  t = Clock::now();
  const std::vector<float> fb = fpfh_of(kb.points, kb.normals, kb.neighbors, feature_r);
  const std::vector<float> fn = fpfh_of(kn.points, kn.normals, kn.neighbors, feature_r);
  // Only keypoints with a feature are matched; packed so the feature index holds just those.
  auto pack = [](const std::vector<float>& f, std::vector<std::size_t>& ids) {
    std::vector<float> packed;
    for (std::size_t i = 0; i * kDim < f.size(); ++i)
      if (has_feature(&f[i * kDim])) ids.push_back(i), packed.insert(packed.end(), &f[i * kDim], &f[i * kDim] + kDim);
    return packed;
  };
  std::vector<std::size_t> ids_b, ids_n;
  const std::vector<float> pb = pack(fb, ids_b), pn = pack(fn, ids_n);
  result.time_features_ms = ms_since(t);
  if (ids_b.size() < 3 || ids_n.size() < 3) return finish("too_few_keypoints");

  // Correspondences: mutual nearest neighbours in feature space, else each new keypoint's nearest.
  t = Clock::now();
  std::vector<std::size_t> new_to_base(ids_n.size()), base_to_new(ids_b.size());
  {
    const FeatureIndex index_b(pb.data(), ids_b.size(), kDim), index_n(pn.data(), ids_n.size(), kDim);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, ids_n.size(), 64), [&](const auto& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) new_to_base[i] = index_b.nearest(&pn[i * kDim]).index;
    });
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, ids_b.size(), 64), [&](const auto& r) {
      for (std::size_t j = r.begin(); j != r.end(); ++j) base_to_new[j] = index_n.nearest(&pb[j * kDim]).index;
    });
  }
  Matches matches;
  auto add = [&](std::size_t j, std::size_t i) {
    matches.base.push_back(kb.points[ids_b[j]].cast<double>());
    matches.moved.push_back(kn.points[ids_n[i]].cast<double>());
  };
  for (std::size_t i = 0; i < ids_n.size(); ++i)
    if (base_to_new[new_to_base[i]] == i) add(new_to_base[i], i);
  if (matches.base.size() < config.min_mutual_correspondences) {
    result.mutual = false;
    matches = {};
    for (std::size_t i = 0; i < ids_n.size(); ++i) add(new_to_base[i], i);
  }
  result.correspondences = matches.base.size();
  result.time_matching_ms = ms_since(t);
  if (matches.base.size() < 3) return finish("too_few_correspondences");

  // RANSAC in waves of chunks; each chunk's candidates are merged in chunk order.
  t = Clock::now();
  const std::size_t capacity = kCandidatesPerHypothesis * static_cast<std::size_t>(config.max_hypotheses);
  TopCandidates top(capacity);
  const int chunks = (config.max_iterations + kChunk - 1) / kChunk;
  for (int first = 0; first < chunks; first += kWave) {
    const int last = std::min(chunks, first + kWave);
    std::vector<TopCandidates> wave(static_cast<std::size_t>(last - first), TopCandidates(capacity));
    tbb::parallel_for(tbb::blocked_range<int>(first, last, 1), [&](const auto& r) {
      for (int c = r.begin(); c != r.end(); ++c)
        ransac_chunk(matches, c, std::min(kChunk, config.max_iterations - c * kChunk), inlier_d, config,
                     wave[std::size_t(c - first)]);
    });
    for (const auto& w : wave)
      for (const auto& c : w.items()) top.offer(c);
    result.iterations = std::min(config.max_iterations, last * kChunk);
    if (top.items().empty() || config.confidence >= 1.0) continue;
    // Samples needed to draw an all-inlier triple with the confidence, at the best model's inlier share.
    const double w = double(top.items().front().count) / double(matches.base.size());
    if (w >= 1.0) break;
    const double needed = std::log(1.0 - config.confidence) / std::log(1.0 - w * w * w);
    if (double(result.iterations) >= needed) break;
  }
  result.time_ransac_ms = ms_since(t);
  if (top.items().empty()) return finish("no_hypothesis");

  // Refine each kept model point-to-plane on the keypoints, and rank by keypoint inliers; the answers
  // must then be distinct in pose.
  t = Clock::now();
  const BaseTarget target(kb);
  const auto& cands = top.items();
  std::vector<FeatureHypothesis> refined(cands.size());
  const double d2 = inlier_d * inlier_d;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cands.size(), 1), [&](const auto& r) {
    for (std::size_t k = r.begin(); k != r.end(); ++k) {
      std::vector<std::size_t> hints(kn.points.size(), kb.points.size());
      const Eigen::Isometry3d T = refine_point_to_plane(target, kn.points, cands[k].T, inlier_d, voxel, hints);
      FeatureHypothesis& h = refined[k];
      h.T_base_new = T;
      keypoint_inliers(target, kn.points, T, inlier_d, hints, h);
      h.correspondence_inliers = score_matches(matches, T, d2).count;
    }
  });
  std::vector<std::size_t> order(refined.size());
  for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return refined[a].inliers != refined[b].inliers ? refined[a].inliers > refined[b].inliers
                                                    : refined[a].rmse_m < refined[b].rmse_m;
  });
  for (const std::size_t k : order) {
    if (result.hypotheses.size() == static_cast<std::size_t>(config.max_hypotheses)) break;
    const bool is_new = std::all_of(result.hypotheses.begin(), result.hypotheses.end(), [&](const auto& h) {
      return distinct(h.T_base_new, refined[k].T_base_new, config);
    });
    if (is_new) result.hypotheses.push_back(refined[k]);
  }
  result.time_refine_ms = ms_since(t);
  return finish("ok");
}

}  // namespace slidemap

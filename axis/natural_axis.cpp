// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/natural_axis.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "geometry/error.hpp"

namespace slidemap {

Eigen::Matrix3d AxisFrame::rotation() const {
  Eigen::Matrix3d R;
  R.col(0) = lateral;
  R.col(1) = gravity_ref;
  R.col(2) = tangent;
  return R;
}

Eigen::Vector3d gravity_reference(const Eigen::Vector3d& tangent, const Eigen::Vector3d& gravity) {
  const Eigen::Vector3d t = tangent.normalized();
  // Algorithm 3, line 7: t x g x t is g minus its component along t.
  for (const Eigen::Vector3d& v : {Eigen::Vector3d(gravity.normalized()), Eigen::Vector3d::UnitX().eval(),
                                   Eigen::Vector3d::UnitY().eval()}) {
    const Eigen::Vector3d g = v - v.dot(t) * t;
    if (g.norm() > 1e-3) return g.normalized();
  }
  return Eigen::Vector3d::UnitZ();  // unreachable for a unit tangent
}

NaturalAxis::NaturalAxis(std::vector<Eigen::Vector3d> points, std::vector<double> confidence,
                         const Eigen::Vector3d& gravity)
    : gravity_(gravity) {
  if (!gravity.allFinite() || gravity.norm() == 0.0) throw Error("NaturalAxis", "gravity must be non-zero");
  if (!confidence.empty() && confidence.size() != points.size())
    throw Error("NaturalAxis", "confidence must be empty or one value per point");
  if (confidence.empty()) confidence.assign(points.size(), 1.0);
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite() || !std::isfinite(confidence[i]))
      throw Error("NaturalAxis", "point or confidence is not finite");
    if (!points_.empty() && (points[i] - points_.back()).norm() < 1e-9) continue;
    points_.push_back(points[i]);
    confidence_.push_back(std::clamp(confidence[i], 0.0, 1.0));
  }
  if (points_.size() < 2) throw Error("NaturalAxis", "needs at least 2 distinct points");
  const std::size_t n = points_.size();
  arc_length_.assign(n, 0.0);
  for (std::size_t i = 1; i < n; ++i) arc_length_[i] = arc_length_[i - 1] + (points_[i] - points_[i - 1]).norm();
  segment_mid_.resize(n - 1);
  segment_half_.resize(n - 1);
  for (std::size_t i = 0; i + 1 < n; ++i) {
    segment_mid_[i] = 0.5 * (points_[i] + points_[i + 1]);
    segment_half_[i] = 0.5 * (points_[i + 1] - points_[i]).norm();
  }
  tangents_.resize(n);
  gravity_refs_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t a = i == 0 ? 0 : i - 1, b = i + 1 == n ? n - 1 : i + 1;
    Eigen::Vector3d t = points_[b] - points_[a];
    tangents_[i] = t.normalized();
    gravity_refs_[i] = gravity_reference(tangents_[i], gravity_);
  }
}

std::size_t NaturalAxis::segment_at(double s) const {
  const auto it = std::upper_bound(arc_length_.begin(), arc_length_.end(), s);
  std::size_t i = it == arc_length_.begin() ? 0 : static_cast<std::size_t>(it - arc_length_.begin()) - 1;
  return std::min(i, points_.size() - 2);
}

AxisProjection NaturalAxis::project(const Eigen::Vector3d& p, std::size_t hint) const {
  AxisProjection best;
  if (points_.size() < 2) throw Error("NaturalAxis", "project() on an empty axis");
  const std::size_t segments = points_.size() - 1;
  double best_d2 = std::numeric_limits<double>::infinity(), best_d = best_d2;
  // The distance to segment i, exactly as a plain scan over the segments measures it; a tie goes to
  // the lower index, as the scan's first strict minimum does.
  auto measure = [&](std::size_t i) {
    const Eigen::Vector3d a = points_[i], d = points_[i + 1] - a;
    const double len2 = d.squaredNorm();
    const double u_raw = (p - a).dot(d) / len2;
    const double u = std::clamp(u_raw, 0.0, 1.0);
    const Eigen::Vector3d c = a + u * d;
    const double d2 = (p - c).squaredNorm();
    if (d2 < best_d2 || (d2 == best_d2 && i < best.segment)) {
      best_d2 = d2;
      best_d = std::sqrt(d2);
      best.segment = i;
      best.closest = c;
      best.s_m = arc_length_[i] + u * std::sqrt(len2);
      best.beyond_ends = (i == 0 && u_raw < 0.0) || (i + 2 == points_.size() && u_raw > 1.0);
    }
  };
  if (hint >= segments) hint = 0;
  measure(hint);
  for (std::size_t i = 0; i < segments; ++i) {
    if (i == hint) continue;
    // Every point of segment i lies within its half length of its midpoint: it cannot be nearer than
    // |p - mid| - half. Skipped only when that bound beats the best by far more than rounding.
    const double reach = best_d + segment_half_[i];
    if ((p - segment_mid_[i]).squaredNorm() > reach * reach * (1.0 + 1e-9) + 1e-18) continue;
    measure(i);
  }
  best.distance_m = std::sqrt(best_d2);
  return best;
}

Eigen::Vector3d NaturalAxis::point_at(double s) const {
  s = std::clamp(s, 0.0, length());
  const std::size_t i = segment_at(s);
  const double len = arc_length_[i + 1] - arc_length_[i];
  const double u = len > 0 ? (s - arc_length_[i]) / len : 0.0;
  return points_[i] + u * (points_[i + 1] - points_[i]);
}

double NaturalAxis::confidence_at(double s) const {
  s = std::clamp(s, 0.0, length());
  const std::size_t i = segment_at(s);
  const double len = arc_length_[i + 1] - arc_length_[i];
  const double u = len > 0 ? (s - arc_length_[i]) / len : 0.0;
  return confidence_[i] + u * (confidence_[i + 1] - confidence_[i]);
}

AxisFrame NaturalAxis::frame_at(double s) const {
  s = std::clamp(s, 0.0, length());
  const std::size_t i = segment_at(s);
  const double len = arc_length_[i + 1] - arc_length_[i];
  const double u = len > 0 ? (s - arc_length_[i]) / len : 0.0;
  AxisFrame f;
  f.s_m = s;
  f.origin = points_[i] + u * (points_[i + 1] - points_[i]);
  Eigen::Vector3d t = (1.0 - u) * tangents_[i] + u * tangents_[i + 1];
  if (t.norm() < 1e-9) t = points_[i + 1] - points_[i];
  f.tangent = t.normalized();
  f.gravity_ref = gravity_reference(f.tangent, gravity_);
  f.lateral = f.gravity_ref.cross(f.tangent);
  return f;
}

NaturalAxis NaturalAxis::resampled(double spacing) const {
  if (!(spacing > 0.0) || !std::isfinite(spacing)) throw Error("NaturalAxis::resampled", "spacing must be > 0");
  const double L = length();
  const std::size_t segments = std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil(L / spacing - 1e-9)));
  std::vector<Eigen::Vector3d> pts;
  std::vector<double> conf;
  for (std::size_t k = 0; k <= segments; ++k) {
    const double s = L * static_cast<double>(k) / static_cast<double>(segments);
    pts.push_back(point_at(s));
    conf.push_back(confidence_at(s));
  }
  return NaturalAxis(std::move(pts), std::move(conf), gravity_);
}

NaturalAxis NaturalAxis::reversed() const {
  std::vector<Eigen::Vector3d> pts(points_.rbegin(), points_.rend());
  std::vector<double> conf(confidence_.rbegin(), confidence_.rend());
  return NaturalAxis(std::move(pts), std::move(conf), gravity_);
}

AxisDistance axis_distance(const NaturalAxis& estimate, const NaturalAxis& truth) {
  AxisDistance d;
  if (estimate.size() < 2 || truth.size() < 2) return d;
  // Compare at a fine spacing so a coarse estimate is judged along its whole length.
  const NaturalAxis fine = estimate.resampled(std::min(0.1, std::max(estimate.length() / 1000.0, 1e-3)));
  double sum = 0.0;
  for (const Eigen::Vector3d& p : fine.points()) {
    const AxisProjection pr = truth.project(p);
    if (pr.beyond_ends) continue;
    sum += pr.distance_m;
    d.max_m = std::max(d.max_m, pr.distance_m);
    ++d.compared;
  }
  d.mean_m = d.compared ? sum / static_cast<double>(d.compared) : 0.0;
  return d;
}

}  // namespace slidemap

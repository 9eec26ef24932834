// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/assess.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <sstream>

#include "geometry/error.hpp"
#include "geometry/knn_search.hpp"

namespace slidemap {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

double median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

struct PolarPoint {
  double s = 0, r = 0;
  int sector = 0;
  bool inside = false;  ///< projects inside the axis (not past an end)
  double past = 0;      ///< distance past the nearer end along its tangent (m), when not inside
};

std::vector<PolarPoint> polar_coordinates(const PointCloud& cloud, const NaturalAxis& axis, int sectors) {
  std::vector<PolarPoint> out(cloud.size());
  // In blocks side by side (the projection is the same from any hint segment: NaturalAxis::project).
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cloud.size(), 2048), [&](const auto& range) {
    std::size_t segment = 0;  // the previous point's: the cloud comes in voxel order, so mostly the same
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      const Eigen::Vector3d p = cloud.points[i].cast<double>();
      const AxisProjection pr = axis.project(p, segment);
      segment = pr.segment;
      const AxisFrame f = axis.frame_at(pr.s_m);
      const Eigen::Vector3d d = p - f.origin;
      const double x = d.dot(f.lateral), y = d.dot(f.gravity_ref);
      // Angle from the gravity reference, counter-clockwise looking along +t.
      const double phi = std::atan2(-x, y) + M_PI;
      out[i].s = pr.s_m;
      out[i].r = std::hypot(x, y);
      out[i].sector = std::min(sectors - 1, static_cast<int>(phi / (2 * M_PI) * sectors));
      out[i].inside = !pr.beyond_ends;
      if (pr.beyond_ends) out[i].past = std::abs(d.dot(f.tangent));
    }
  });
  return out;
}

/// The assessment proper, on the working cloud; `labels` gets 0 or the 1-based branch index per point.
void assess_impl(const PointCloud& cloud, const AxisAssessConfig& cfg, double radius_m, double voxel_m,
                 AxisResult& result, std::vector<int>& labels, std::pair<double, double>* closed_range = nullptr) {
  labels.assign(cloud.size(), 0);
  result.branches.clear();
  const NaturalAxis& axis = result.axis;
  if (axis.size() < 2) return;
  const int S = cfg.sectors;
  const double L = axis.length();
  const double step = std::max(radius_m / 2.0, 1e-3);
  const int stations = std::max(1, static_cast<int>(std::ceil(L / step)));
  const std::vector<PolarPoint> pp = polar_coordinates(cloud, axis, S);

  std::vector<std::vector<std::size_t>> members(static_cast<std::size_t>(stations));
  for (std::size_t i = 0; i < pp.size(); ++i) {
    if (!pp[i].inside) continue;
    const int k = std::clamp(static_cast<int>(pp[i].s / step), 0, stations - 1);
    members[static_cast<std::size_t>(k)].push_back(i);
  }
  // Per-station sector profile (median radius per sector), coverage and hollowness.
  std::vector<std::vector<double>> profile(static_cast<std::size_t>(stations), std::vector<double>(S, NAN));
  std::vector<double> coverage(stations, 0.0), inner(stations, 1.0);
  for (int k = 0; k < stations; ++k) {
    const auto& m = members[static_cast<std::size_t>(k)];
    if (m.size() < 20) continue;
    std::vector<std::vector<double>> by_sector(S);
    std::vector<double> all;
    for (std::size_t i : m) by_sector[pp[i].sector].push_back(pp[i].r), all.push_back(pp[i].r);
    int occupied = 0;
    for (int q = 0; q < S; ++q) {
      if (!by_sector[q].empty()) ++occupied;
      if (by_sector[q].size() >= 3) profile[k][q] = median(by_sector[q]);
    }
    coverage[k] = static_cast<double>(occupied) / S;
    const double med = median(all);
    std::size_t near = 0;
    for (double r : all) near += r < 0.5 * med;
    inner[k] = static_cast<double>(near) / static_cast<double>(all.size());
  }
  // Typical hull: the median over stations of each sector's radius.
  std::vector<double> typical(S, NAN);
  for (int q = 0; q < S; ++q) {
    std::vector<double> v;
    for (int k = 0; k < stations; ++k)
      if (std::isfinite(profile[k][q])) v.push_back(profile[k][q]);
    if (!v.empty()) typical[q] = median(v);
  }
  std::vector<double> typ_valid;
  for (double t : typical)
    if (std::isfinite(t)) typ_valid.push_back(t);
  const double hull_r = typ_valid.empty() ? radius_m : median(typ_valid);
  result.tunnel_radius_m = hull_r;
  for (double& t : typical)
    if (!std::isfinite(t)) t = hull_r;

  auto beyond = [&](const PolarPoint& p) {
    return p.r > (1.0 + cfg.branch_margin) * typical[p.sector] + 2.0 * voxel_m;
  };
  // A station is observed when it holds at least 20 points and a tenth of the median station's: far from
  // the scanner the hull thins out to grazing returns that can neither confirm nor deny a tunnel.
  std::vector<double> counts;
  for (const auto& m : members)
    if (!m.empty()) counts.push_back(static_cast<double>(m.size()));
  const double median_count = counts.empty() ? 0.0 : median(counts);
  std::vector<char> valid(stations, 0), open(stations, 0);
  int n_valid = 0, n_observed = 0;
  for (int k = 0; k < stations; ++k) {
    const auto& m = members[static_cast<std::size_t>(k)];
    const bool observed = m.size() >= 20 && static_cast<double>(m.size()) >= 0.1 * median_count;
    n_observed += observed;
    valid[k] = observed && coverage[k] >= cfg.min_coverage && inner[k] <= cfg.max_inner_fraction;
    n_valid += valid[k];
    if (m.size() < 20) continue;
    std::size_t out = 0;
    for (std::size_t i : m) out += beyond(pp[i]);
    open[k] = static_cast<double>(out) / static_cast<double>(m.size()) > cfg.open_fraction;
  }

  // Confidence of each axis point from its station.
  auto& conf = result.axis.confidence();
  for (std::size_t i = 0; i < axis.size(); ++i) {
    const int k = std::clamp(static_cast<int>(axis.arc_length()[i] / step), 0, stations - 1);
    double c = valid[k] ? std::min(1.0, coverage[k] / 0.9) : 0.1;
    if (open[k]) c *= 0.3;
    conf[i] = std::clamp(c, 0.0, 1.0);
  }

  const double valid_share = static_cast<double>(n_valid) / std::max(1, n_observed);
  if (closed_range) {
    int k0 = 0, k1 = stations - 1;
    while (k0 < stations && !valid[k0]) ++k0;
    while (k1 >= 0 && !valid[k1]) --k1;
    *closed_range = k0 <= k1 ? std::make_pair(k0 * step, std::min(L, (k1 + 1) * step)) : std::make_pair(0.0, L);
  }
  const double diameters = L / (2.0 * hull_r);
  std::ostringstream msg;
  if (valid_share < cfg.min_valid_stations || diameters < cfg.min_length_diameters) {
    result.status = AxisStatus::no_axis_found;
    msg << "not a tunnel: " << static_cast<int>(std::round(100 * valid_share))
        << "% of observed cross-sections look like a closed hull (need " << static_cast<int>(100 * cfg.min_valid_stations)
        << "%), length " << diameters << " diameters (need " << cfg.min_length_diameters << ")";
    result.message = msg.str();
    return;
  }
  result.status = AxisStatus::ok;
  msg << static_cast<int>(std::round(100 * valid_share)) << "% of cross-sections closed, radius " << hull_r
      << " m, length " << L << " m";
  result.message = msg.str();
  if (!cfg.detect_branches) return;

  // Runs of open stations (one closed station inside a run does not split it) are intersections.
  std::vector<std::pair<int, int>> runs;
  for (int k = 0; k < stations; ++k) {
    if (!open[k]) continue;
    if (!runs.empty() && k - runs.back().second <= 2)
      runs.back().second = k;
    else
      runs.emplace_back(k, k);
  }
  // Ends: the axis is trimmed to closed cross-sections, so an intersection at a scan end (the axis ends
  // where the hull opens) has no open station. Past each end, within 2 radii along the end tangent, the
  // points beyond the hull (laterally, about the end's extended line) make it open the same way.
  struct Window {
    double s0, s1;
    int end;  ///< 0: inside the axis; -1: past the start; +1: past the end
  };
  std::vector<Window> windows;
  for (const auto& [k0, k1] : runs) windows.push_back({k0 * step, (k1 + 1) * step, 0});
  const double end_reach = 2.0 * hull_r;
  for (int end : {-1, 1}) {
    if (!runs.empty() && (end < 0 ? runs.front().first <= 1 : runs.back().second >= stations - 2)) continue;
    std::size_t n = 0, out = 0;
    for (const PolarPoint& p : pp) {
      if (p.inside || p.past > end_reach || (end < 0) != (p.s < 0.5 * L)) continue;
      ++n;
      out += beyond(p);
    }
    if (out >= 20 && static_cast<double>(out) > cfg.open_fraction * static_cast<double>(n))
      windows.push_back({end < 0 ? 0.0 : L, end < 0 ? 0.0 : L, end});
  }
  if (windows.empty()) return;
  // Side-branch points: points beyond the hull, grown by connectivity from the open stations.
  std::vector<std::size_t> out_idx;
  std::vector<int> out_pos(cloud.size(), -1);
  for (std::size_t i = 0; i < pp.size(); ++i)
    if (beyond(pp[i]) || (!pp[i].inside && pp[i].r > (1.0 + cfg.branch_margin) * hull_r)) {
      out_pos[i] = static_cast<int>(out_idx.size());
      out_idx.push_back(i);
    }
  if (out_idx.empty()) return;
  std::vector<Eigen::Vector3f> out_pts;
  for (std::size_t i : out_idx) out_pts.push_back(cloud.points[i]);
  const KnnIndex index(out_pts);
  const double link = 3.0 * voxel_m;
  std::vector<int> comp(out_idx.size(), 0);
  int next_label = 0;
  for (const Window& win : windows) {
    const double s0 = win.s0, s1 = win.s1;
    // Seeds: outside points of the open stations.
    std::deque<std::size_t> queue;
    const int label_base = next_label;
    for (std::size_t j = 0; j < out_idx.size(); ++j) {
      const PolarPoint& p = pp[out_idx[j]];
      const bool seed = win.end == 0 ? p.inside && p.s >= s0 - step && p.s <= s1 + step
                                     : !p.inside && p.past <= end_reach && (win.end < 0) == (p.s < 0.5 * L);
      if (comp[j] == 0 && seed) {
        // Each seed starts its own component unless reached already; components are merged by BFS.
        comp[j] = ++next_label;
        queue.push_back(j);
        while (!queue.empty()) {
          const std::size_t a = queue.front();
          queue.pop_front();
          for (const Neighbor& nb : index.radius(out_pts[a].cast<double>(), link))
            if (comp[nb.index] == 0) comp[nb.index] = comp[j], queue.push_back(nb.index);
        }
      }
    }
    BranchPoint bp;
    bp.s_begin_m = s0;
    bp.s_end_m = std::min(s1, L);
    bp.s_m = 0.5 * (bp.s_begin_m + bp.s_end_m);
    const AxisFrame f = axis.frame_at(bp.s_m);
    bp.position = f.origin;
    bp.through = f.tangent;
    if (win.end != 0) {
      // Past an end: the junction is where the seeds lie along the extended axis (their median).
      std::vector<double> past;
      for (std::size_t j = 0; j < out_idx.size(); ++j)
        if (comp[j] > label_base) past.push_back(pp[out_idx[j]].past);
      if (!past.empty()) bp.position += win.end * median(past) * f.tangent;
    }
    const std::size_t min_size = std::max<std::size_t>(30, cloud.size() / 500);
    for (int c = label_base + 1; c <= next_label; ++c) {
      std::vector<std::size_t> sel;
      for (std::size_t j = 0; j < out_idx.size(); ++j)
        if (comp[j] == c) sel.push_back(j);
      if (sel.size() < min_size) {
        for (std::size_t j : sel) comp[j] = -1;  // too small to be a branch: clutter behind an opening
        continue;
      }
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (std::size_t j : sel) mean += out_pts[j].cast<double>();
      mean /= static_cast<double>(sel.size());
      Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
      for (std::size_t j : sel) {
        const Eigen::Vector3d d = out_pts[j].cast<double>() - mean;
        C += d * d.transpose();
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(C);
      Eigen::Vector3d dir = eig.eigenvectors().col(2);
      // A short stub (a niche, a door) has no clear long direction: use the offset from the axis.
      if (eig.eigenvalues()(2) < 2.0 * eig.eigenvalues()(1)) dir = mean - bp.position;
      if (dir.dot(mean - bp.position) < 0) dir = -dir;
      bp.directions.push_back(dir.normalized());
      bp.branch_points_count.push_back(sel.size());
      const int branch_label = static_cast<int>(result.branches.size()) + 1;
      for (std::size_t j : sel) labels[out_idx[j]] = branch_label;
    }
    if (!bp.directions.empty()) result.branches.push_back(bp);
  }
  (void)out_pos;
}


/// Thesis III.2.3: "the surrounding natural axis values can be used to define the natural axis" where
/// the hull is missing. Inside each intersection (widened by max(2 radii, its length) on each side) the axis is replaced
/// by a quadratic fitted to the axis on both sides: the through path, most collinear with the incoming
/// axis. With one side only (an intersection at a scan end), a line fitted to that side.
bool repair_through_path(AxisResult& result, double radius_m) {
  const NaturalAxis& a = result.axis;
  if (a.size() < 4 || result.branches.empty()) return false;
  const auto& s = a.arc_length();
  std::vector<Eigen::Vector3d> pts = a.points();
  std::vector<double> conf = a.confidence();
  bool changed = false;
  for (const BranchPoint& b : result.branches) {
    // Widen the open window: a detector's smoothing spreads the pull of a branch beyond it.
    const double widen = std::max(2.0 * radius_m, b.s_end_m - b.s_begin_m);
    const double s0 = b.s_begin_m - widen, s1 = b.s_end_m + widen;
    const double reach = std::max(2.0 * radius_m, s1 - s0);
    std::vector<std::size_t> anchors;
    bool lo = false, hi = false;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if ((s[i] < s0 && s[i] >= s0 - reach) || (s[i] > s1 && s[i] <= s1 + reach)) {
        anchors.push_back(i);
        (s[i] < s0 ? lo : hi) = true;
      }
    }
    const int order = lo && hi ? 3 : 2;
    if (anchors.size() < static_cast<std::size_t>(order) + 1) continue;
    const double sc = 0.5 * (s0 + s1), h = std::max(1e-6, reach);
    Eigen::MatrixXd A(static_cast<Eigen::Index>(anchors.size()), order);
    Eigen::MatrixXd Y(static_cast<Eigen::Index>(anchors.size()), 3);
    for (std::size_t k = 0; k < anchors.size(); ++k) {
      const double x = (s[anchors[k]] - sc) / h;
      for (int o = 0; o < order; ++o) A(static_cast<Eigen::Index>(k), o) = std::pow(x, o);
      Y.row(static_cast<Eigen::Index>(k)) = pts[anchors[k]].transpose();
    }
    const Eigen::MatrixXd C = A.colPivHouseholderQr().solve(Y);
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (s[i] < s0 || s[i] > s1) continue;
      const double x = (s[i] - sc) / h;
      Eigen::RowVectorXd phi(order);
      for (int o = 0; o < order; ++o) phi(o) = std::pow(x, o);
      pts[i] = (phi * C).transpose();
      changed = true;
    }
  }
  if (!changed) return false;
  const double spacing = a.length() / static_cast<double>(a.size() - 1);
  try {
    result.axis = NaturalAxis(std::move(pts), std::move(conf), a.gravity()).resampled(spacing);
  } catch (const Error&) {
    return false;
  }
  return true;
}


/// A straight piece of the axis beside an intersection: its centroid and its unit direction, pointing
/// away from the intersection.
struct Arm {
  Eigen::Vector3d anchor = Eigen::Vector3d::Zero(), out = Eigen::Vector3d::UnitX();
  double s_near = 0.0;  ///< arc length of the arm's end next to the intersection
  bool ok = false;
};

Arm fit_arm(const NaturalAxis& a, double s_near, double s_far, double min_length) {
  Arm arm;
  const double lo = std::max(0.0, std::min(s_near, s_far)), hi = std::min(a.length(), std::max(s_near, s_far));
  if (hi - lo < min_length) return arm;
  std::vector<Eigen::Vector3d> pts{a.point_at(lo)};
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a.arc_length()[i] > lo && a.arc_length()[i] < hi) pts.push_back(a.points()[i]);
  pts.push_back(a.point_at(hi));
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) C += (p - mean) * (p - mean).transpose();
  Eigen::Vector3d dir = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(C).eigenvectors().col(2);
  if (dir.dot(a.point_at(s_far) - a.point_at(s_near)) < 0) dir = -dir;
  arm.anchor = mean;
  arm.out = dir.normalized();
  arm.s_near = s_near;
  arm.ok = true;
  return arm;
}

/// The side arm cut off an axis that turned at an intersection, with the working points it holds.
struct ArmCut {
  BranchPoint record;
  std::vector<std::size_t> side;
};

/// Thesis IV.1.2: at an intersection the axis must follow the through tunnel. A detector can instead
/// turn from one passage into another (its first curve cuts the corner, and re-slicing then follows
/// the side passage). Here the axis on either side of each branch window is fitted by a line; where the
/// two arms meet at more than `max_through_turn_deg`, they are different passages and one is cut off.
/// The through arm is the one the scanner stands in (the origin lies in its tube, past the junction);
/// at the junction itself, the one whose collinear continuation beyond the junction holds points (a
/// bend has none: the outer wall closes it). The axis is cut at the junction (the arms' meeting point)
/// and the side arm's points are returned; a detector re-run without them can then follow the through
/// continuation if it was observed, or the axis ends at the junction.
std::optional<ArmCut> cut_turned_arm(const PointCloud& cloud, const AxisAssessConfig& cfg, AxisResult& result,
                                     double spacing) {
  const NaturalAxis& a = result.axis;
  const double R = result.tunnel_radius_m;
  if (!result.ok() || a.size() < 4 || !(R > 0) || result.branches.empty()) return std::nullopt;
  const double cos_max = std::cos(cfg.max_through_turn_deg * M_PI / 180.0);
  const double gap = 0.5 * R, reach = 4.0 * R, min_length = 2.0 * R;
  const std::size_t min_points = std::max<std::size_t>(30, cloud.size() / 500);
  const Eigen::Vector3d o = cfg.sensor_origin;
  for (const BranchPoint& b : result.branches) {
    const Arm lo = fit_arm(a, b.s_begin_m - gap, b.s_begin_m - gap - reach, min_length);
    const Arm hi = fit_arm(a, b.s_end_m + gap, b.s_end_m + gap + reach, min_length);
    if (!lo.ok || !hi.ok || -lo.out.dot(hi.out) > cos_max) continue;
    // The junction: where the two arms' lines pass closest (they are far from parallel here).
    const Eigen::Vector3d w0 = lo.anchor - hi.anchor;
    const double bb = lo.out.dot(hi.out), den = 1.0 - bb * bb, d = lo.out.dot(w0), e = hi.out.dot(w0);
    const Eigen::Vector3d J =
        0.5 * (lo.anchor + (bb * e - d) / den * lo.out + hi.anchor + (e - bb * d) / den * hi.out);
    // Both arms must leave the junction (not a crossing of lines far from the branch).
    if ((lo.anchor - J).dot(lo.out) <= 0 || (hi.anchor - J).dot(hi.out) <= 0) continue;
    auto sensor_in = [&](const Arm& x) {
      const Eigen::Vector3d v = o - J;
      const double along = v.dot(x.out);
      return along > R && (v - along * x.out).norm() < R;
    };
    auto lateral = [&](const Arm& x, const Eigen::Vector3d& p) {
      const Eigen::Vector3d v = p - J;
      return (v - v.dot(x.out) * x.out).norm();
    };
    // A wall right past the junction, across the arm's straight continuation: the arm is a stem that
    // ends there (a T's side passage, or either arm of a bend). The through tunnel's continuation is
    // free space, whether or not the scanner saw the tunnel beyond.
    // A wall across it gathers at one distance; a wall along it (the cylinder grazing the other
    // tunnel's side wall) spreads over all of them.
    auto blocked = [&](const Arm& x) {
      const Eigen::Vector3d Jx = x.anchor + (J - x.anchor).dot(x.out) * x.out;  // J on the arm's line
      std::vector<std::size_t> bins(8, 0);
      std::size_t n = 0;
      for (const auto& q : cloud.points) {
        const Eigen::Vector3d v = q.cast<double>() - Jx;
        const double along = -v.dot(x.out);
        if (along > 0 && along < 2.0 * R && (v + along * x.out).norm() < 0.5 * R)
          ++bins[std::min<std::size_t>(7, static_cast<std::size_t>(along / (0.25 * R)))], ++n;
      }
      const std::size_t peak = *std::max_element(bins.begin(), bins.end());
      return peak >= min_points && static_cast<double>(peak) > 0.4 * static_cast<double>(n);
    };
    int through = -1;  // 0: the arm before the window (lower s), 1: the arm after it
    const bool in_lo = sensor_in(lo), in_hi = sensor_in(hi);
    const bool b_lo = blocked(lo), b_hi = blocked(hi);
    if (in_lo != in_hi)
      through = in_lo ? 0 : 1;  // the scanner stands in one arm
    else if (b_lo != b_hi)
      through = b_lo ? 1 : 0;   // one arm is a stem closed by the other tunnel's wall
    else if (!b_lo)             // a crossing (or both unobserved): the arm the sensor is further into
      through = (o - J).dot(lo.out) >= (o - J).dot(hi.out) ? 0 : 1;
    if (through < 0) continue;  // a bend: neither arm continues past the other
    const Arm& T = through == 0 ? lo : hi;
    const Arm& S = through == 0 ? hi : lo;
    // The through axis up to the junction (J projected onto its line).
    const Eigen::Vector3d Jt = T.anchor + (J - T.anchor).dot(T.out) * T.out;
    std::vector<Eigen::Vector3d> kept, side_line{J};
    for (std::size_t i = 0; i < a.size(); ++i) {
      const double si = a.arc_length()[i];
      if (through == 0 ? si <= T.s_near : si >= T.s_near) kept.push_back(a.points()[i]);
      if (through == 0 ? si >= S.s_near : si <= S.s_near) side_line.push_back(a.points()[i]);
    }
    if (kept.empty()) continue;
    if (through == 0 && (Jt - kept.back()).dot(-T.out) > 0) kept.push_back(Jt);
    if (through == 1 && (Jt - kept.front()).dot(-T.out) > 0) kept.insert(kept.begin(), Jt);
    if (through == 1) std::reverse(side_line.begin() + 1, side_line.end());  // ordered away from J
    if (kept.size() < 2 || side_line.size() < 2) continue;
    ArmCut cut;
    try {
      const NaturalAxis side_axis(side_line, {}, a.gravity());
      for (std::size_t i = 0; i < cloud.size(); ++i) {
        const Eigen::Vector3d p = cloud.points[i].cast<double>();
        // Past the through tunnel's wall, and nearer the side arm than the through tunnel's line.
        if ((p - J).dot(S.out) > R && side_axis.project(p).distance_m < lateral(T, p)) cut.side.push_back(i);
      }
      result.axis = NaturalAxis(std::move(kept), {}, a.gravity()).resampled(spacing);
    } catch (const Error&) {
      continue;
    }
    cut.record.position = Jt;
    cut.record.through = through == 0 ? -T.out : T.out;
    cut.record.directions.push_back(S.out);
    cut.record.branch_points_count.push_back(cut.side.size());
    return cut;
  }
  return std::nullopt;
}

}  // namespace

void assess_axis(const PointCloud& cloud, const AxisAssessConfig& config, double radius_m, AxisResult& result) {
  std::vector<int> labels;
  assess_impl(cloud, config, radius_m, 0.0, result, labels);
  result.side_branch.assign(cloud.size(), 0);
  for (std::size_t i = 0; i < labels.size(); ++i) result.side_branch[i] = labels[i] > 0;
}

namespace detail {

AxisResult run_detector(const PointCloud& cloud, const AxisAssessConfig& cfg, const AxisCore& core) {
  const auto t0 = Clock::now();
  cloud.check_consistent();
  if (cfg.sectors < 8) throw Error("assess.sectors", "must be >= 8");
  if (!(cfg.branch_margin > 0)) throw Error("assess.branch_margin", "must be > 0");
  if (!cfg.gravity.allFinite() || cfg.gravity.norm() == 0) throw Error("assess.gravity", "must be non-zero");
  if (cfg.output_spacing_m && !(*cfg.output_spacing_m > 0)) throw Error("assess.output_spacing_m", "must be > 0");
  AxisResult result;
  result.side_branch.assign(cloud.size(), 0);
  if (cloud.size() < 100) {
    result.status = AxisStatus::too_few_points;
    result.message = "needs at least 100 points, got " + std::to_string(cloud.size());
    return result;
  }
  const SceneScale scale = estimate_scene_scale(cloud);
  double voxel = 0;
  const PointCloud working = working_cloud(cloud, scale, cfg.voxel_m, &voxel);
  result.point_spacing_m = scale.spacing_m;
  result.tunnel_radius_m = scale.radius_m;
  result.used_points = working.size();
  result.timings.prepare_ms = ms_since(t0);
  if (working.size() < 100) {
    result.status = AxisStatus::too_few_points;
    result.message = "only " + std::to_string(working.size()) + " points after downsampling";
    return result;
  }
  const double spacing = cfg.output_spacing_m ? *cfg.output_spacing_m : scale.radius_m / 4.0;

  auto run_core = [&](const PointCloud& input) -> bool {
    const auto t1 = Clock::now();
    std::string msg;
    auto pts = core(input, scale, voxel, msg);
    result.timings.detect_ms += ms_since(t1);
    if (!pts || pts->size() < 2) {
      result.status = AxisStatus::no_axis_found;
      result.message = msg.empty() ? "the detector found no axis" : msg;
      result.axis = NaturalAxis();
      return false;
    }
    try {
      result.axis = NaturalAxis(std::move(*pts), {}, cfg.gravity).resampled(spacing);
    } catch (const Error& e) {
      result.status = AxisStatus::failed;
      result.message = std::string("degenerate axis: ") + e.what();
      result.axis = NaturalAxis();
      return false;
    }
    return true;
  };

  std::vector<int> labels;
  if (!run_core(working)) {
    result.timings.total_ms = ms_since(t0);
    return result;
  }
  auto t2 = Clock::now();
  // Assess, and where intersections were found, bridge them with the surrounding axis and assess again
  // (the hull is then measured about the through path, so the side branches are marked cleanly).
  auto assess_and_repair = [&] {
    // Thesis III.2.3: the axis cannot be detected where the hull is missing. Trim the ends to the first
    // and last closed cross-sections, then assess the trimmed axis.
    std::pair<double, double> closed{0.0, 0.0};
    assess_impl(working, cfg, scale.radius_m, voxel, result, labels, &closed);
    const double tol = 0.25 * scale.radius_m;
    if (result.ok() && (closed.first > tol || closed.second < result.axis.length() - tol) &&
        closed.second - closed.first > 2 * tol) {
      std::vector<Eigen::Vector3d> pts;
      const NaturalAxis& a = result.axis;
      pts.push_back(a.point_at(closed.first));
      for (std::size_t i = 0; i < a.size(); ++i)
        if (a.arc_length()[i] > closed.first && a.arc_length()[i] < closed.second) pts.push_back(a.points()[i]);
      pts.push_back(a.point_at(closed.second));
      result.axis = NaturalAxis(std::move(pts), {}, cfg.gravity).resampled(spacing);
      assess_impl(working, cfg, scale.radius_m, voxel, result, labels);
    }
    if (result.ok() && !result.branches.empty() && repair_through_path(result, result.tunnel_radius_m)) {
      const auto before = result.branches;
      assess_impl(working, cfg, scale.radius_m, voxel, result, labels);
      if (result.branches.empty()) result.branches = before;  // keep what the first look found
    }
  };
  assess_and_repair();
  // Arms that turn into each other at an intersection: keep the through one, mark the other's points.
  std::vector<char> arm_side(working.size(), 0);
  std::vector<BranchPoint> arm_records;
  auto cut_turned_arms = [&] {
    for (int k = 0; k < 3 && result.ok(); ++k) {
      auto cut = cut_turned_arm(working, cfg, result, spacing);
      if (!cut) break;
      for (std::size_t i : cut->side) arm_side[i] = 1;
      arm_records.push_back(std::move(cut->record));
      assess_and_repair();
    }
    if (!result.ok() || result.axis.size() < 2) return;
    // Report each cut at the junction on the final axis: merged into an intersection found there, or
    // as its own.
    for (const BranchPoint& rec : arm_records) {
      const AxisProjection pr = result.axis.project(rec.position);
      auto near = std::find_if(result.branches.begin(), result.branches.end(), [&](const BranchPoint& b) {
        return (b.position - rec.position).norm() < 2.0 * result.tunnel_radius_m;
      });
      if (near == result.branches.end()) {
        BranchPoint b = rec;
        b.s_m = b.s_begin_m = b.s_end_m = pr.s_m;
        result.branches.push_back(b);
        near = result.branches.end() - 1;
      } else {
        // The same side arm, seen by both: keep the larger point count.
        for (std::size_t k = 0; k < rec.directions.size(); ++k) {
          std::size_t m = 0;
          while (m < near->directions.size() && near->directions[m].dot(rec.directions[k]) < 0.9) ++m;
          if (m == near->directions.size()) {
            near->directions.push_back(rec.directions[k]);
            near->branch_points_count.push_back(rec.branch_points_count[k]);
          } else {
            near->branch_points_count[m] = std::max(near->branch_points_count[m], rec.branch_points_count[k]);
          }
        }
      }
      near->through = result.axis.frame_at(near->s_m).tangent;
    }
    std::sort(result.branches.begin(), result.branches.end(),
              [](const BranchPoint& x, const BranchPoint& y) { return x.s_m < y.s_m; });
  };
  cut_turned_arms();
  result.timings.assess_ms += ms_since(t2);

  // Thesis IV.1.2: side branches' points pull the axis. Re-run without them (the through path), up to
  // twice more: each pass's axis is closer to the through path, so its hull marks the branches better.
  std::vector<char> excluded(working.size(), 0);
  for (int pass = 2; pass <= 3 && result.ok() && !result.branches.empty() && cfg.exclude_side_branches; ++pass) {
    bool grew = false;
    for (std::size_t i = 0; i < working.size(); ++i)
      if ((labels[i] > 0 || arm_side[i]) && !excluded[i]) excluded[i] = 1, grew = true;
    if (!grew) break;
    std::vector<std::size_t> keep;
    for (std::size_t i = 0; i < working.size(); ++i)
      if (!excluded[i]) keep.push_back(i);
    const AxisResult before = result;
    const std::vector<int> before_labels = labels;
    const std::vector<char> before_arm_side = arm_side;
    const std::vector<BranchPoint> before_arm_records = arm_records;
    bool ran = keep.size() >= 100 && run_core(select(working, keep));
    if (ran) {
      result.passes = pass;
      t2 = Clock::now();
      assess_and_repair();
      cut_turned_arms();
      result.timings.assess_ms += ms_since(t2);
    }
    if (!ran || !result.ok()) {  // keep the previous pass if this one lost the tunnel
      const AxisTimings timings = result.timings;
      result = before;
      result.timings = timings;
      labels = before_labels;
      arm_side = before_arm_side;
      arm_records = before_arm_records;
      break;
    }
  }
  // Side-branch mask on the input cloud: each input point takes the label of its working point.
  t2 = Clock::now();
  if (!result.branches.empty() || std::find(arm_side.begin(), arm_side.end(), 1) != arm_side.end()) {
    const KnnIndex index(working.points);
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      const std::size_t j = index.nearest(cloud.points[i].cast<double>()).index;
      result.side_branch[i] = labels[j] > 0 || arm_side[j];
    }
  }
  result.timings.assess_ms += ms_since(t2);
  result.timings.total_ms = ms_since(t0);
  return result;
}

}  // namespace detail
}  // namespace slidemap

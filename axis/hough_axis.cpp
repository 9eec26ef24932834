// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/hough_axis.hpp"

#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <optional>
#include <cmath>

#include "axis/major_bins.hpp"
#include "axis/smoothing.hpp"
#include "geometry/box_search.hpp"
#include "geometry/error.hpp"
#include "geometry/normals.hpp"

namespace slidemap {
namespace {

std::vector<Eigen::Vector3d> fibonacci_hemisphere(int n) {
  std::vector<Eigen::Vector3d> d;
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (i + 0.5) / n;  // z in (0, 1): one hemisphere, directions are unsigned
    const double r = std::sqrt(1 - z * z), a = golden * i;
    d.emplace_back(r * std::cos(a), r * std::sin(a), z);
  }
  return d;
}

double quantile(std::vector<double> v, double q) {
  const auto k = static_cast<std::ptrdiff_t>(std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[static_cast<std::size_t>(k)];
}

/// What the in-plane normals of one station voted for.
struct StationVote {
  enum class Kind { none, walled, round } kind = Kind::none;
  /// Walled: up to two dominant normal directions u, each with the wall on its -u side (normals along
  /// +u, position `lo` along u) and on its +u side (normals along -u, `hi`), if voted for.
  struct Direction {
    Eigen::Vector2d u = Eigen::Vector2d::UnitX();
    std::optional<double> lo, hi;
    std::size_t n_lo = 0, n_hi = 0;
    bool lateral() const { return std::abs(u.x()) >= std::abs(u.y()); }
  };
  Direction dir[2];
  double share = 0.0;  ///< walled: share of the normals along the two directions; round: lines meeting at the centre
  Eigen::Vector2d round_centre = Eigen::Vector2d::Zero();
};

/// A station's votes from in-plane points and unit normals (inward, towards the origin).
StationVote hough_vote(const std::vector<Eigen::Vector2d>& p, const std::vector<Eigen::Vector2d>& n, double r,
                       double cell, std::size_t min_wall) {
  StationVote out;
  if (p.size() < 20) return out;
  // Vote 1: normal angles modulo 180 deg, 36 bins of 5 deg (3-bin smoothed).
  const int B = 36;
  std::vector<double> h(B, 0.0);
  auto bin_of = [&](const Eigen::Vector2d& v) {
    double a = std::atan2(v.y(), v.x());
    if (a < 0) a += M_PI;
    return std::min(B - 1, static_cast<int>(a / M_PI * B));
  };
  for (const auto& v : n) h[bin_of(v)] += 1.0;
  std::vector<double> hs(B, 0.0);
  for (int b = 0; b < B; ++b) hs[b] = h[(b + B - 1) % B] + h[b] + h[(b + 1) % B];
  const int a1 = static_cast<int>(std::max_element(hs.begin(), hs.end()) - hs.begin());
  int a2 = -1;
  for (int b = 0; b < B; ++b) {
    const int sep = std::min(std::abs(b - a1), B - std::abs(b - a1));
    if (sep >= 12 && (a2 < 0 || hs[b] > hs[a2])) a2 = b;  // at least 60 deg from the first
  }
  const double total = static_cast<double>(n.size());
  if (a2 >= 0 && (hs[a1] + hs[a2]) >= 0.5 * total && hs[a2] >= 0.1 * total) {
    // Walled section: for each dominant direction u, the two wall groups (normals along +u and -u), each
    // at the median position of its points. A group may be missing (the floor lost to grazing incidence
    // far ahead, the ceiling above the scanner): the caller completes it from the tunnel's typical size.
    const double cos10 = std::cos(10.0 * M_PI / 180);
    for (int k = 0; k < 2; ++k) {
      const double ang = ((k == 0 ? a1 : a2) + 0.5) * M_PI / B;
      Eigen::Vector2d u(std::cos(ang), std::sin(ang));
      // Refine u as the mean normal (sign-aligned) of its group.
      Eigen::Vector2d m = Eigen::Vector2d::Zero();
      for (const auto& v : n)
        if (std::abs(v.dot(u)) > cos10) m += v.dot(u) > 0 ? v : Eigen::Vector2d(-v);
      if (m.norm() > 0) u = m.normalized();
      if (std::abs(u.x()) >= std::abs(u.y()) ? u.x() < 0 : u.y() < 0) u = -u;  // +x or +y: roles by sign
      std::vector<double> plus, minus;
      for (std::size_t i = 0; i < p.size(); ++i) {
        const double c = n[i].dot(u);
        if (c > cos10) plus.push_back(p[i].dot(u));
        if (c < -cos10) minus.push_back(p[i].dot(u));
      }
      StationVote::Direction& d = out.dir[k];
      d.u = u;
      d.n_lo = plus.size();
      d.n_hi = minus.size();
      if (plus.size() >= min_wall) d.lo = quantile(plus, 0.5);
      if (minus.size() >= min_wall) d.hi = quantile(minus, 0.5);
    }
    if (std::abs(out.dir[0].u.x() * out.dir[1].u.y() - out.dir[0].u.y() * out.dir[1].u.x()) < 0.3) return out;
    if (out.dir[0].lateral() == out.dir[1].lateral()) return out;
    out.kind = StationVote::Kind::walled;
    out.share = std::min(1.0, (hs[a1] + hs[a2]) / total);
    return out;
  }
  // Round section: every normal line votes for the cells along it, between 0.3 r and 3 r inwards.
  const int G = static_cast<int>(std::ceil(6.0 * r / cell));
  std::vector<float> acc(static_cast<std::size_t>(G) * G, 0.f);
  for (std::size_t i = 0; i < p.size(); ++i)
    for (double t = 0.3 * r; t <= 3.0 * r; t += 0.5 * cell) {
      const Eigen::Vector2d q = p[i] + t * n[i];
      const int ix = static_cast<int>((q.x() + 3 * r) / cell), iy = static_cast<int>((q.y() + 3 * r) / cell);
      if (ix >= 0 && iy >= 0 && ix < G && iy < G) acc[static_cast<std::size_t>(iy) * G + ix] += 1.f;
    }
  const std::size_t k = static_cast<std::size_t>(std::max_element(acc.begin(), acc.end()) - acc.begin());
  Eigen::Vector2d peak((static_cast<double>(k % G) + 0.5) * cell - 3 * r, (static_cast<double>(k / G) + 0.5) * cell - 3 * r);
  // Refine: least-squares meeting point of the normal lines passing within 2 cells of the peak.
  double share = 0.0;
  for (int it = 0; it < 3; ++it) {
    Eigen::Matrix2d M = Eigen::Matrix2d::Zero();
    Eigen::Vector2d b = Eigen::Vector2d::Zero();
    std::size_t used = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      const Eigen::Matrix2d P = Eigen::Matrix2d::Identity() - n[i] * n[i].transpose();
      if ((P * (peak - p[i])).norm() > 2.0 * cell) continue;
      M += P;
      b += P * p[i];
      ++used;
    }
    if (used < 10 || std::abs(M.determinant()) < 1e-9) break;
    peak = M.ldlt().solve(b);
    share = static_cast<double>(used) / total;
  }
  // The lines of a round bore meet at its centre; where most do not (a walled section whose walls are
  // too rough or too sparse to dominate the normal histogram), the peak is noise, not a centre.
  if (share < 0.5) return out;
  out.kind = StationVote::Kind::round;
  out.round_centre = peak;
  out.share = share;
  return out;
}

/// A station's centre from its vote, completing missing or inconsistent walls from the typical wall
/// spacing (lateral, vertical) measured on the other stations, as the slices detector does.
struct Centre {
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  double weight = 0.0;
};
Centre resolve(const StationVote& v, const std::optional<double> typical[2]) {
  Centre out;
  if (v.kind == StationVote::Kind::round) return {v.round_centre, v.share};
  if (v.kind != StationVote::Kind::walled) return out;
  Eigen::Matrix2d A;
  Eigen::Vector2d rhs;
  bool prior = false;
  for (int k = 0; k < 2; ++k) {
    const StationVote::Direction& d = v.dir[k];
    const std::optional<double>& typ = typical[d.lateral() ? 0 : 1];
    double c;
    if (d.lo && d.hi && (!typ || std::abs((*d.hi - *d.lo) - *typ) <= 0.15 * *typ)) {
      c = 0.5 * (*d.lo + *d.hi);
    } else if (typ && (d.lo || d.hi)) {
      // One wall missing, or the pair off the typical spacing (one of them is clutter): keep the
      // stronger wall, the centre half a typical spacing from it.
      const bool use_lo = d.lo && (!d.hi || d.n_lo >= d.n_hi);
      c = use_lo ? *d.lo + 0.5 * *typ : *d.hi - 0.5 * *typ;
      prior = true;
    } else {
      return out;
    }
    A.row(k) = d.u.transpose();
    rhs(k) = c;
  }
  out.c = A.inverse() * rhs;
  out.weight = v.share * (prior ? 0.25 : 1.0);
  return out;
}

/// Median wall spacing per role (0 lateral, 1 vertical) over the stations with both walls voted for;
/// unset with fewer than 3 such stations.
void typical_spacing(const std::vector<StationVote>& votes, std::optional<double> typical[2]) {
  for (int role = 0; role < 2; ++role) {
    std::vector<double> sep;
    for (const StationVote& v : votes)
      if (v.kind == StationVote::Kind::walled)
        for (const auto& d : v.dir)
          if ((d.lateral() ? 0 : 1) == role && d.lo && d.hi) sep.push_back(*d.hi - *d.lo);
    typical[role] = sep.size() >= 3 ? std::optional<double>(quantile(sep, 0.5)) : std::nullopt;
  }
}

}  // namespace

AxisResult detect_axis_hough(const PointCloud& cloud, const HoughAxisConfig& cfg) {
  if (cfg.station_spacing_m && !(*cfg.station_spacing_m > 0)) throw Error("hough.station_spacing_m", "must be > 0");
  if (cfg.window_m && !(*cfg.window_m > 0)) throw Error("hough.window_m", "must be > 0");
  if (!(cfg.sphere_tolerance_deg > 0 && cfg.sphere_tolerance_deg < 45)) throw Error("hough.sphere_tolerance_deg", "must be in (0, 45)");
  if (cfg.sphere_directions < 100) throw Error("hough.sphere_directions", "must be >= 100");
  if (cfg.normal_neighbours < 3) throw Error("hough.normal_neighbours", "must be >= 3");
  if (cfg.iterations < 1) throw Error("hough.iterations", "must be >= 1");
  return detail::run_detector(
      cloud, cfg.assess,
      [&](const PointCloud& working, const SceneScale& scale, double voxel, std::string& msg)
          -> std::optional<std::vector<Eigen::Vector3d>> {
        const double r = scale.radius_m;
        const double spacing = cfg.station_spacing_m ? *cfg.station_spacing_m : r / 2.0;
        const double window = cfg.window_m ? *cfg.window_m : 2.0 * r;
        auto curve = detail::projection_curve(working, ProjectionAxisConfig{}, msg);
        if (!curve) return std::nullopt;
        NormalConfig nc;
        nc.k = cfg.normal_neighbours;
        nc.viewpoint = scale.centroid;
        const std::vector<Eigen::Vector3f> normals = estimate_normals(working, nc).normals;
        const std::vector<Eigen::Vector3d> dirs = fibonacci_hemisphere(cfg.sphere_directions);
        const double sin_tol = std::sin(cfg.sphere_tolerance_deg * M_PI / 180.0);
        const BoxSearch search(working.points);
        const double inlier = std::max(voxel, r / 50.0);  // as in slices
        for (int it = 0; it < cfg.iterations; ++it) {
          // One station past each end along the end tangents, so the curve can grow to the data's ends
          // (stations past the data get no vote and are trimmed below).
          std::vector<Eigen::Vector3d> ext = *curve;
          const Eigen::Vector3d t0 = (ext[1] - ext[0]).normalized(), t1 = (ext.back() - ext[ext.size() - 2]).normalized();
          ext.insert(ext.begin(), ext.front() - spacing * t0);
          ext.push_back(ext.back() + spacing * t1);
          const NaturalAxis axis = NaturalAxis(ext, {}, cfg.assess.gravity).resampled(spacing);
          const int n = static_cast<int>(axis.size());
          std::vector<StationVote> vote(n);
          std::vector<Eigen::Vector3d> origin(n), lat(n), down(n);
          const std::vector<double>& t = axis.arc_length();
          tbb::parallel_for(0, n, [&](int k) {
            const AxisFrame f = axis.frame_at(t[k]);
            origin[k] = f.origin;
            OrientedBox box;
            box.center = f.origin;
            box.rotation = f.rotation();
            box.half_extent_m = Eigen::Vector3d(3 * r, 3 * r, 0.5 * window);
            const auto idx = search.query(box);
            if (idx.size() < 30) return;
            // Gaussian sphere: vote for directions within 30 deg of the current tangent.
            int best = -1, best_votes = 0;
            for (int j = 0; j < static_cast<int>(dirs.size()); ++j) {
              if (std::abs(dirs[j].dot(f.tangent)) < std::cos(M_PI / 6)) continue;
              int votes = 0;
              for (std::size_t i : idx) votes += std::abs(normals[i].cast<double>().dot(dirs[j])) < sin_tol;
              if (votes > best_votes) best_votes = votes, best = j;
            }
            if (best < 0) return;
            // Refine: the pole of the inliers' great circle, the least eigenvector of sum n n^T.
            Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
            for (std::size_t i : idx) {
              const Eigen::Vector3d nn = normals[i].cast<double>();
              if (std::abs(nn.dot(dirs[best])) < 2 * sin_tol) S += nn * nn.transpose();
            }
            Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(S);
            Eigen::Vector3d d = eig.eigenvectors().col(0);
            if (d.dot(f.tangent) < 0) d = -d;
            const Eigen::Vector3d g = gravity_reference(d, cfg.assess.gravity), l = g.cross(d);
            lat[k] = l;
            down[k] = g;
            std::vector<Eigen::Vector2d> p2, n2;
            for (std::size_t i : idx) {
              const Eigen::Vector3d q = working.points[i].cast<double>() - f.origin;
              if (std::abs(q.dot(d)) > 0.5 * spacing) continue;
              Eigen::Vector3d nn = normals[i].cast<double>();
              nn -= nn.dot(d) * d;
              if (nn.norm() < 0.8) continue;  // normal mostly along the axis: end faces, clutter
              Eigen::Vector2d pp(q.dot(l), q.dot(g)), v(nn.dot(l), nn.dot(g));
              v.normalize();
              if (v.dot(-pp) < 0) v = -v;  // inwards
              p2.push_back(pp);
              n2.push_back(v);
            }
            vote[k] = hough_vote(p2, n2, r, std::max(voxel, r / 25.0), 10);
          });
          std::optional<double> typical[2];
          typical_spacing(vote, typical);
          Eigen::MatrixXd Y(n, 3);
          std::vector<double> weight(n, 0.0);
          int used = 0, first = -1, last = -1;
          for (int k = 0; k < n; ++k) {
            const Centre c = resolve(vote[k], typical);
            Y.row(k) = origin[k].transpose();
            if (c.weight <= 0) continue;
            Y.row(k) = (origin[k] + c.c.x() * lat[k] + c.c.y() * down[k]).transpose();
            weight[k] = c.weight;
            ++used, last = k, first = first < 0 ? k : first;
          }
          if (used < 3) {
            msg = "fewer than 3 stations with a Hough centre";
            return std::nullopt;
          }
          const std::vector<double> t_out(t.begin() + first, t.begin() + last + 1);
          Eigen::MatrixXd sm = local_quadratic_smooth(t, Y, weight, r, t_out);
          // A centre voted for by clutter (a wall pair that passed the size test, a stray round peak) lies
          // off the smoothed curve: drop centres more than 3 robust sigmas (and more than 2 inlier
          // distances) off it and smooth again.
          std::vector<double> res;
          for (int k = first; k <= last; ++k)
            if (weight[k] > 0 && sm.row(k - first).allFinite()) res.push_back((Y.row(k) - sm.row(k - first)).norm());
          if (res.size() >= 3) {
            const double cut = std::max(3.0 * 1.4826 * quantile(res, 0.5), 2.0 * inlier);
            bool dropped = false;
            for (int k = first; k <= last; ++k)
              if (weight[k] > 0 && sm.row(k - first).allFinite() && (Y.row(k) - sm.row(k - first)).norm() > cut)
                weight[k] = 0.0, dropped = true;
            if (dropped) {
              while (first <= last && weight[first] <= 0) ++first;
              while (last >= first && weight[last] <= 0) --last;
              if (last - first < 2) {
                msg = "fewer than 3 stations with a Hough centre";
                return std::nullopt;
              }
              sm = local_quadratic_smooth(t, Y, weight, r, std::vector<double>(t.begin() + first, t.begin() + last + 1));
            }
          }
          std::vector<Eigen::Vector3d> next;
          for (Eigen::Index i = 0; i < sm.rows(); ++i)
            if (sm.row(i).allFinite()) next.push_back(sm.row(i).transpose());
          if (next.size() < 2) {
            msg = "Hough centres do not form a curve";
            return std::nullopt;
          }
          curve = std::move(next);
        }
        return curve;
      });
}

}  // namespace slidemap

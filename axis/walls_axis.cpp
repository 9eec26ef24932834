// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/walls_axis.hpp"

#include <tbb/parallel_for.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "axis/cross_section.hpp"
#include "axis/major_bins.hpp"
#include "axis/station_refine.hpp"
#include "geometry/box_search.hpp"
#include "geometry/error.hpp"

namespace slidemap {
namespace {

constexpr double kSqrt2Pi = 2.5066282746310002;

double gauss(double d, double sigma) { return std::exp(-0.5 * d * d / (sigma * sigma)) / (kSqrt2Pi * sigma); }

double median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

struct Bounds {
  double area = 1.0;
  double ex = 1.0, ey = 1.0;  ///< extents of the slice along x (lateral) and y (gravity)
};

/// Four walls: x = pos[0] (one side wall), x = pos[1] (the other), y = pos[2], y = pos[3] (ceiling and
/// floor, in the gravity direction), each a Gaussian residual over a uniform position along its line,
/// plus one uniform outlier component over the slice's bounding box.
struct WallsModel {
  double pos[4] = {0, 0, 0, 0};
  double sigma[4] = {0, 0, 0, 0};
  double pi[5] = {0.2, 0.2, 0.2, 0.2, 0.2};  ///< mixture weights; [4] = outliers
  double mass[4] = {0, 0, 0, 0};             ///< sum of the inlier probabilities of each wall
  double loglik = -std::numeric_limits<double>::infinity();
};

struct RingModel {
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  double R = 1.0, sigma = 0.01;
  double pi = 0.5;  ///< ring weight; outliers 1 - pi
  double loglik = -std::numeric_limits<double>::infinity();
};

void em_walls(const std::vector<Eigen::Vector2d>& p, const Bounds& b, double smin, double smax, int iters,
              WallsModel& m) {
  const double len[4] = {b.ey, b.ey, b.ex, b.ex};
  const double N = static_cast<double>(p.size());
  double prev = -std::numeric_limits<double>::infinity();
  for (int it = 0; it < iters; ++it) {
    double s0[5] = {0, 0, 0, 0, 0}, s1[4] = {0, 0, 0, 0}, s2[4] = {0, 0, 0, 0};
    double ll = 0;
    for (const auto& q : p) {
      const double c[4] = {q.x(), q.x(), q.y(), q.y()};
      double l[5], sum = 0;
      for (int k = 0; k < 4; ++k) sum += l[k] = m.pi[k] * gauss(c[k] - m.pos[k], m.sigma[k]) / len[k];
      sum += l[4] = m.pi[4] / b.area;
      ll += std::log(sum);
      for (int k = 0; k < 4; ++k) {
        const double r = l[k] / sum;
        s0[k] += r, s1[k] += r * c[k], s2[k] += r * c[k] * c[k];
      }
      s0[4] += l[4] / sum;
    }
    m.loglik = ll;
    // M-step: each wall's position is the probability-weighted mean of its coordinate.
    for (int k = 0; k < 4; ++k) {
      m.mass[k] = s0[k];
      if (s0[k] > 1e-9) {
        m.pos[k] = s1[k] / s0[k];
        const double var = std::max(0.0, s2[k] / s0[k] - m.pos[k] * m.pos[k]);
        m.sigma[k] = std::clamp(std::sqrt(var), smin, smax);
      }
    }
    for (int k = 0; k < 5; ++k) m.pi[k] = std::max(1e-4, s0[k] / N);
    if (std::abs(ll - prev) < 1e-6 * N) break;
    prev = ll;
  }
}

void em_ring(const std::vector<Eigen::Vector2d>& p, const Bounds& b, double smin, double smax, int iters,
             RingModel& m) {
  const double N = static_cast<double>(p.size());
  std::vector<double> r(p.size());
  double prev = -std::numeric_limits<double>::infinity();
  for (int it = 0; it < iters; ++it) {
    double ll = 0, sr = 0, sd2 = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      const double d = (p[i] - m.c).norm() - m.R;
      const double l = m.pi * gauss(d, m.sigma) / (2 * M_PI * m.R), lo = (1 - m.pi) / b.area;
      ll += std::log(l + lo);
      r[i] = l / (l + lo);
      sr += r[i], sd2 += r[i] * d * d;
    }
    m.loglik = ll;
    if (sr < 3) return;
    // M-step: weighted Gauss-Newton on the geometric circle distance.
    for (int gn = 0; gn < 3; ++gn) {
      Eigen::Matrix3d JtJ = Eigen::Matrix3d::Zero();
      Eigen::Vector3d Jte = Eigen::Vector3d::Zero();
      for (std::size_t i = 0; i < p.size(); ++i) {
        if (r[i] < 1e-6) continue;
        const Eigen::Vector2d d = p[i] - m.c;
        const double n = d.norm();
        if (n < 1e-9) continue;
        const Eigen::Vector3d J(-d.x() / n, -d.y() / n, -1.0);
        JtJ += r[i] * J * J.transpose();
        Jte += r[i] * J * (n - m.R);
      }
      const Eigen::Vector3d step = JtJ.ldlt().solve(-Jte);
      if (!step.allFinite()) break;
      m.c += step.head<2>();
      m.R += step(2);
      if (step.norm() < 1e-7) break;
    }
    m.sigma = std::clamp(std::sqrt(sd2 / sr), smin, smax);
    m.pi = std::clamp(sr / N, 1e-4, 1.0 - 1e-4);
    if (std::abs(ll - prev) < 1e-6 * N) break;
    prev = ll;
  }
}

/// Upper bound of a wall's residual spread: twice the initial one (rough rock stays under it).
double wall_sigma_max(double sigma0) { return 2.0 * sigma0; }

/// One slice's mixture fit, before the typical size is known.
struct SliceFit {
  bool ok = false;
  bool ring = false;
  WallsModel walls;
  RingModel circle;
  std::size_t n = 0;
  double inlier_share = 0.0;
};

SliceFit fit_slice(std::vector<Eigen::Vector2d> pts, double sigma0, double radius, const WallsAxisConfig& cfg) {
  SliceFit out;
  if (pts.size() < 30) return out;
  if (pts.size() > 1200) {  // an even subsample: EM cost is linear in the points
    std::vector<Eigen::Vector2d> sub;
    const double stride = static_cast<double>(pts.size()) / 1200.0;
    for (int i = 0; i < 1200; ++i) sub.push_back(pts[static_cast<std::size_t>(i * stride)]);
    pts = std::move(sub);
  }
  out.n = pts.size();
  Bounds b;
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& q : pts) x0 = std::min(x0, q.x()), x1 = std::max(x1, q.x()), y0 = std::min(y0, q.y()), y1 = std::max(y1, q.y());
  b.ex = std::max(x1 - x0, sigma0);
  b.ey = std::max(y1 - y0, sigma0);
  b.area = b.ex * b.ey;
  const double smin = 0.2 * sigma0, smax = wall_sigma_max(sigma0);
  const double lnN = std::log(static_cast<double>(pts.size()));
  double best_bic = std::numeric_limits<double>::infinity();
  // Walls, started from the outermost wall peaks (the rectangle fit), else the trimmed extremes.
  {
    WallsModel m;
    if (const auto r = fit_rectangle(pts, sigma0)) {
      m.pos[0] = r->centre.x() - r->half_size_m.x(), m.pos[1] = r->centre.x() + r->half_size_m.x();
      m.pos[2] = r->centre.y() - r->half_size_m.y(), m.pos[3] = r->centre.y() + r->half_size_m.y();
    } else {
      std::vector<double> xs, ys;
      for (const auto& q : pts) xs.push_back(q.x()), ys.push_back(q.y());
      std::sort(xs.begin(), xs.end());
      std::sort(ys.begin(), ys.end());
      const std::size_t lo = pts.size() / 50, hi = pts.size() - 1 - lo;
      m.pos[0] = xs[lo], m.pos[1] = xs[hi], m.pos[2] = ys[lo], m.pos[3] = ys[hi];
    }
    for (double& s : m.sigma) s = sigma0;
    em_walls(pts, b, smin, smax, cfg.em_iterations, m);
    const double bic = -2 * m.loglik + 12 * lnN;
    if (std::isfinite(bic) && m.pos[1] > m.pos[0] && m.pos[3] > m.pos[2]) {
      best_bic = bic;
      out.ok = true;
      out.walls = m;
      out.inlier_share = 1.0 - m.pi[4];
    }
  }
  if (const auto c = fit_circle_ransac(pts, sigma0, 0.3 * radius, 3.0 * radius)) {
    RingModel m;
    m.c = c->centre;
    m.R = c->radius_m;
    m.sigma = sigma0;
    em_ring(pts, b, smin, smax, cfg.em_iterations, m);
    const double bic = -2 * m.loglik + 5 * lnN;
    // A ring must close: its inliers must surround the centre (an arc of a corner is not a bore).
    std::vector<Eigen::Vector2d> in;
    for (const auto& q : pts)
      if (std::abs((q - m.c).norm() - m.R) < 2.0 * m.sigma) in.push_back(q);
    if (bic < best_bic && m.R > 0.3 * radius && m.R < 3.0 * radius && m.c.allFinite() &&
        angular_coverage(in, m.c, 36) >= 0.6) {
      out.ok = true;
      out.ring = true;
      out.circle = m;
      out.inlier_share = m.pi;
    }
  }
  return out;
}

}  // namespace

AxisResult detect_axis_walls(const PointCloud& cloud, const WallsAxisConfig& cfg) {
  for (const auto& [v, name] : {std::pair{cfg.slice_spacing_m, "walls.slice_spacing_m"},
                                {cfg.slice_thickness_m, "walls.slice_thickness_m"},
                                {cfg.sigma_m, "walls.sigma_m"},
                                {cfg.smoothing_m, "walls.smoothing_m"}})
    if (v && !(*v > 0)) throw Error(name, "must be > 0");
  if (cfg.em_iterations < 1) throw Error("walls.em_iterations", "must be >= 1");
  if (cfg.iterations < 1) throw Error("walls.iterations", "must be >= 1");
  if (!(cfg.min_wall_share > 0 && cfg.min_wall_share < 1)) throw Error("walls.min_wall_share", "must be in (0, 1)");
  if (!(cfg.size_tolerance > 0 && cfg.size_tolerance < 1)) throw Error("walls.size_tolerance", "must be in (0, 1)");
  return detail::run_detector(
      cloud, cfg.assess,
      [&](const PointCloud& working, const SceneScale& scale, double voxel, std::string& msg)
          -> std::optional<std::vector<Eigen::Vector3d>> {
        const double r = scale.radius_m;
        const double spacing = cfg.slice_spacing_m ? *cfg.slice_spacing_m : r / 2.0;
        const double thickness = cfg.slice_thickness_m ? *cfg.slice_thickness_m : std::max(spacing, 4.0 * voxel);
        const double sigma0 = cfg.sigma_m ? *cfg.sigma_m : std::max(voxel, r / 50.0);
        const double smax = wall_sigma_max(sigma0);
        auto curve = detail::projection_curve(working, ProjectionAxisConfig{}, msg);
        if (!curve) return std::nullopt;
        const BoxSearch search(working.points);
        detail::StationRefineConfig rc;
        rc.spacing_m = spacing;
        rc.smoothing_m = cfg.smoothing_m ? *cfg.smoothing_m : r;
        rc.iterations = cfg.iterations;
        rc.stop_shift_m = sigma0 / 20.0;
        rc.gravity = cfg.assess.gravity;
        auto fitter = [&](const NaturalAxis& axis, int) {
          const int n = static_cast<int>(axis.size());
          std::vector<SliceFit> fits(static_cast<std::size_t>(n));
          std::vector<AxisFrame> frames(static_cast<std::size_t>(n));
          tbb::parallel_for(0, n, [&](int k) {
            const AxisFrame f = axis.frame_at(axis.arc_length()[static_cast<std::size_t>(k)]);
            frames[static_cast<std::size_t>(k)] = f;
            OrientedBox box;
            box.center = f.origin;
            box.rotation = f.rotation();
            box.half_extent_m = Eigen::Vector3d(3.0 * r, 3.0 * r, 0.5 * thickness);
            std::vector<Eigen::Vector2d> pts;
            for (std::size_t i : search.query(box)) {
              const Eigen::Vector3d d = working.points[i].cast<double>() - f.origin;
              pts.emplace_back(d.dot(f.lateral), d.dot(f.gravity_ref));
            }
            fits[static_cast<std::size_t>(k)] = fit_slice(std::move(pts), sigma0, r, cfg);
          });
          // The typical half size of each axis: the median over slices whose two walls on it were detected.
          // A wall is detected when it carries a share of the points and is sharp: a component whose
          // spread reaches the upper bound is a blob of clutter or an opening, not a surface.
          auto detected = [&](const SliceFit& s, int k) {
            return s.walls.mass[k] >= std::max(8.0, cfg.min_wall_share * static_cast<double>(s.n)) &&
                   s.walls.sigma[k] < 0.8 * smax;
          };
          // Slices far from the scanner hold few points and often a single grazing wall: weight by count.
          std::vector<double> counts;
          for (const auto& s : fits)
            if (s.ok) counts.push_back(static_cast<double>(s.n));
          const double median_n = counts.empty() ? 1.0 : median(counts);
          std::optional<double> typical[2];
          for (int j = 0; j < 2; ++j) {
            std::vector<double> h;
            for (const auto& s : fits)
              if (s.ok && !s.ring && detected(s, 2 * j) && detected(s, 2 * j + 1))
                h.push_back(0.5 * (s.walls.pos[2 * j + 1] - s.walls.pos[2 * j]));
            if (h.size() >= 3) typical[j] = median(h);
          }
          std::vector<detail::StationCentre> out(static_cast<std::size_t>(n));
          for (int k = 0; k < n; ++k) {
            const SliceFit& s = fits[static_cast<std::size_t>(k)];
            const AxisFrame& f = frames[static_cast<std::size_t>(k)];
            auto& o = out[static_cast<std::size_t>(k)];
            o.centre = f.origin;
            if (!s.ok) continue;
            Eigen::Vector2d c;
            double weight = s.inlier_share * std::min(1.0, static_cast<double>(s.n) / (0.5 * median_n));
            if (s.ring) {
              c = s.circle.c;
            } else {
              bool ok = true;
              for (int j = 0; j < 2 && ok; ++j) {
                const bool lo = detected(s, 2 * j), hi = detected(s, 2 * j + 1);
                const double plo = s.walls.pos[2 * j], phi = s.walls.pos[2 * j + 1];
                const double half = 0.5 * (phi - plo);
                if (lo && hi && (!typical[j] || std::abs(half - *typical[j]) <= cfg.size_tolerance * *typical[j])) {
                  c(j) = 0.5 * (plo + phi);
                } else if ((lo || hi) && typical[j]) {
                  // One wall missing (lost to grazing incidence) or wrong (clutter taken for it): the
                  // stronger wall and the typical size place the centre, known less well.
                  const bool use_lo = lo && (!hi || s.walls.mass[2 * j] >= s.walls.mass[2 * j + 1]);
                  c(j) = use_lo ? plo + *typical[j] : phi - *typical[j];
                  weight *= 0.25;
                } else {
                  ok = false;
                }
              }
              if (!ok) continue;
            }
            o.centre = f.origin + c.x() * f.lateral + c.y() * f.gravity_ref;
            o.weight = weight;
          }
          return out;
        };
        return detail::refine_by_stations(std::move(*curve), rc, fitter, msg);
      });
}

}  // namespace slidemap

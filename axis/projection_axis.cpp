// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/projection_axis.hpp"

#include <algorithm>
#include <cmath>

#include "axis/major_bins.hpp"
#include "axis/smoothing.hpp"
#include "geometry/error.hpp"

namespace slidemap {
namespace detail {
namespace {

double quantile(std::vector<double>& v, double q) {
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

double bin_centre(std::vector<double>& v, BinCentre c, double trim) {
  if (c == BinCentre::mean) {
    double s = 0;
    for (double x : v) s += x;
    return s / static_cast<double>(v.size());
  }
  return 0.5 * (quantile(v, trim) + quantile(v, 1.0 - trim));
}

}  // namespace

std::vector<MajorBin> major_axis_bins(const PointCloud& cloud, const SceneScale& s, double bin_m, BinCentre centre,
                                      double trim, std::size_t min_count) {
  const double lo = s.major_min_m;
  const int nb = std::max(1, static_cast<int>(std::ceil((s.major_max_m - lo) / bin_m)));
  std::vector<std::vector<double>> us(nb), vs(nb), ws(nb);
  for (const auto& pf : cloud.points) {
    const Eigen::Vector3d d = pf.cast<double>() - s.centroid;
    const double u = d.dot(s.axes.col(0));
    const int b = std::clamp(static_cast<int>((u - lo) / bin_m), 0, nb - 1);
    // The two orthogonal projections: onto the (major, second) and the (major, third) planes.
    us[b].push_back(u);
    vs[b].push_back(d.dot(s.axes.col(1)));
    ws[b].push_back(d.dot(s.axes.col(2)));
  }
  std::vector<MajorBin> out;
  for (int b = 0; b < nb; ++b) {
    if (us[b].size() < min_count) continue;
    MajorBin m;
    m.count = us[b].size();
    double su = 0;
    for (double u : us[b]) su += u;
    m.u = su / static_cast<double>(m.count);
    m.v = bin_centre(vs[b], centre, trim);
    m.w = bin_centre(ws[b], centre, trim);
    m.width_v = quantile(vs[b], 1.0 - trim) - quantile(vs[b], trim);
    m.width_w = quantile(ws[b], 1.0 - trim) - quantile(ws[b], trim);
    out.push_back(m);
  }
  return out;
}

}  // namespace detail

namespace {

/// Linear interpolation of y(x) at xq over sorted samples, clamped at the ends.
double interp(const std::vector<double>& x, const std::vector<double>& y, double xq) {
  if (xq <= x.front()) return y.front();
  if (xq >= x.back()) return y.back();
  const auto it = std::upper_bound(x.begin(), x.end(), xq);
  const std::size_t i = static_cast<std::size_t>(it - x.begin());
  const double a = (xq - x[i - 1]) / (x[i] - x[i - 1]);
  return y[i - 1] + a * (y[i] - y[i - 1]);
}

}  // namespace

namespace detail {

std::optional<std::vector<Eigen::Vector3d>> projection_curve(const PointCloud& working,
                                                             const ProjectionAxisConfig& cfg, std::string& msg)
{
        // The principal frame of the working cloud itself (the second pass excludes side branches).
        const SceneScale s = estimate_scene_scale(working, /*measure_spacing=*/false);  // only its shape is used
        const double r = s.radius_m;
        const double bin = cfg.bin_m ? *cfg.bin_m : r / 2.0;
        auto bins = detail::major_axis_bins(working, s, bin, cfg.centre, cfg.trim);
        // Where the scan ends obliquely to the major axis (a bend, a tilted end), the end bins hold a
        // wedge of the tube whose centre is biased: drop end bins narrower than 0.8 x the median band
        // (on a bend the oblique cut makes full bins only wider than the middle ones).
        bool dropped_front = false, dropped_back = false;
        if (bins.size() >= 5) {
          std::vector<double> wv, ww;
          for (const auto& b : bins) wv.push_back(b.width_v), ww.push_back(b.width_w);
          std::nth_element(wv.begin(), wv.begin() + static_cast<std::ptrdiff_t>(wv.size() / 2), wv.end());
          std::nth_element(ww.begin(), ww.begin() + static_cast<std::ptrdiff_t>(ww.size() / 2), ww.end());
          const double mv = wv[wv.size() / 2], mw = ww[ww.size() / 2];
          auto narrow = [&](const detail::MajorBin& b) { return b.width_v < 0.8 * mv || b.width_w < 0.8 * mw; };
          while (bins.size() > 3 && narrow(bins.front())) bins.erase(bins.begin()), dropped_front = true;
          while (bins.size() > 3 && narrow(bins.back())) bins.pop_back(), dropped_back = true;
        }
        // A tube end cut normal to a tangent at angle a to the major axis spans 2 r sin(a) along it: the
        // bins there hold part of the end. Estimate a from the end slopes of the projected axes.
        if (bins.size() >= 6) {
          auto partial_span = [&](std::size_t i0, std::size_t i1) {
            const auto &a = bins[i0], &b = bins[i1];
            const double du = std::abs(b.u - a.u);
            if (du <= 0) return 0.0;
            const double m = std::hypot(b.v - a.v, b.w - a.w) / du;
            return 2.0 * r * m / std::sqrt(1.0 + m * m);
          };
          const double front = partial_span(0, 2), back = partial_span(bins.size() - 3, bins.size() - 1);
          const double lo_end = s.major_min_m + front - 0.05 * bin, hi_end = s.major_max_m - back + 0.05 * bin;
          while (bins.size() > 3 && bins.front().u - 0.5 * bin < lo_end) bins.erase(bins.begin()), dropped_front = true;
          while (bins.size() > 3 && bins.back().u + 0.5 * bin > hi_end) bins.pop_back(), dropped_back = true;
        }
        if (bins.size() < 3) {
          msg = "fewer than 3 populated bins along the major axis";
          return std::nullopt;
        }
        // The two projected axes: (u, v) in the (major, second) plane and (u, w) in the (major, third)
        // plane. Fuse: sort by u, and fill each one's missing coordinate by linear interpolation of the
        // opposite projected axis (here both come from the same bins, so the fill is exact at shared u).
        std::vector<double> ua, va, ub, wb;
        for (const auto& b : bins) ua.push_back(b.u), va.push_back(b.v), ub.push_back(b.u), wb.push_back(b.w);
        std::vector<double> uf;
        std::merge(ua.begin(), ua.end(), ub.begin(), ub.end(), std::back_inserter(uf));
        uf.erase(std::unique(uf.begin(), uf.end(), [](double a, double b) { return std::abs(a - b) < 1e-9; }),
                 uf.end());
        Eigen::MatrixXd vw(static_cast<Eigen::Index>(uf.size()), 2);
        // Each fused sample is weighted by its bin's point count, so a sliver bin at an end counts little.
        std::vector<double> weight(uf.size(), 1.0);
        for (std::size_t i = 0; i < uf.size(); ++i) {
          vw(static_cast<Eigen::Index>(i), 0) = interp(ua, va, uf[i]);
          vw(static_cast<Eigen::Index>(i), 1) = interp(ub, wb, uf[i]);
          weight[i] = static_cast<double>(bins[std::min(i, bins.size() - 1)].count);
        }
        // Low-pass along the major axis: a local quadratic filter, so bends are not flattened.
        const double sigma = cfg.smoothing_m ? *cfg.smoothing_m : r;
        std::vector<double> u_out;
        // The axis ends at the outer kept bins, or half a bin past them when no end bin was dropped (not at
        // the extreme point, which on a bend is a corner of the outer wall).
        const double u0 = dropped_front ? uf.front() : std::max(s.major_min_m, uf.front() - bin / 2);
        const double u1 = dropped_back ? uf.back() : std::min(s.major_max_m, uf.back() + bin / 2);
        u_out.push_back(u0);
        for (double u : uf)
          if (u > u0 && u < u1) u_out.push_back(u);
        u_out.push_back(u1);
        const Eigen::MatrixXd sm = local_quadratic_smooth(uf, vw, weight, sigma, u_out);
        std::vector<Eigen::Vector3d> pts;
        for (std::size_t i = 0; i < u_out.size(); ++i)
          if (sm.row(static_cast<Eigen::Index>(i)).allFinite())
            pts.push_back(detail::from_principal(s, u_out[i], sm(static_cast<Eigen::Index>(i), 0),
                                                 sm(static_cast<Eigen::Index>(i), 1)));
        return pts;
      }

}  // namespace detail

AxisResult detect_axis_projection(const PointCloud& cloud, const ProjectionAxisConfig& cfg) {
  if (cfg.bin_m && !(*cfg.bin_m > 0)) throw Error("projection.bin_m", "must be > 0");
  if (cfg.smoothing_m && !(*cfg.smoothing_m > 0)) throw Error("projection.smoothing_m", "must be > 0");
  if (!(cfg.trim >= 0 && cfg.trim <= 0.25)) throw Error("projection.trim", "must be in [0, 0.25]");
  return detail::run_detector(cloud, cfg.assess,
                              [&](const PointCloud& working, const SceneScale&, double, std::string& msg) {
                                return detail::projection_curve(working, cfg, msg);
                              });
}

}  // namespace slidemap

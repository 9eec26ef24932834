// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/features_axis.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "axis/slicing.hpp"
#include "axis/smoothing.hpp"
#include "geometry/normals.hpp"
#include "geometry/error.hpp"

namespace slidemap {
namespace {

double median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

struct Local {
  int station = -1;  ///< -1: past the ends of the first centreline
  double s = 0, x = 0, y = 0;
};

}  // namespace

AxisResult detect_axis_features(const PointCloud& cloud, const FeaturesAxisConfig& cfg) {
  for (const auto& [v, name] : {std::pair{cfg.station_spacing_m, "features.station_spacing_m"},
                                {cfg.feature_width_m, "features.feature_width_m"},
                                {cfg.smoothing_m, "features.smoothing_m"}})
    if (v && !(*v > 0)) throw Error(name, "must be > 0");
  if (!(cfg.intensity_mads > 0)) throw Error("features.intensity_mads", "must be > 0");
  if (!(cfg.min_span > 0 && cfg.min_span <= 1)) throw Error("features.min_span", "must be in (0, 1]");
  return detail::run_detector(
      cloud, cfg.assess,
      [&](const PointCloud& working, const SceneScale& scale, double voxel, std::string& msg)
          -> std::optional<std::vector<Eigen::Vector3d>> {
        if (!working.has_intensity()) {
          msg = "no usable linear feature: the scan has no intensity channel";
          return std::nullopt;
        }
        const double r = scale.radius_m;
        const double spacing = cfg.station_spacing_m ? *cfg.station_spacing_m : r / 2.0;
        const double width = cfg.feature_width_m ? *cfg.feature_width_m : r / 10.0;
        const double sigma = cfg.smoothing_m ? *cfg.smoothing_m : 2.0 * r;
        // The hull's robust centreline: the frame the feature is found in, and its offset's reference.
        SlicesAxisConfig sc;
        sc.assess = cfg.assess;
        auto hull = detail::slices_curve(working, scale, voxel, sc, msg, nullptr);
        if (!hull) return std::nullopt;
        const NaturalAxis axis = NaturalAxis(*hull, {}, cfg.assess.gravity).resampled(spacing);
        const int stations = std::max(1, static_cast<int>(std::ceil(axis.length() / spacing)));
        std::vector<Local> loc(working.size());
        std::vector<std::vector<std::size_t>> members(static_cast<std::size_t>(stations));
        for (std::size_t i = 0; i < working.size(); ++i) {
          const Eigen::Vector3d p = working.points[i].cast<double>();
          const AxisProjection pr = axis.project(p);
          if (pr.beyond_ends) continue;
          const AxisFrame f = axis.frame_at(pr.s_m);
          const Eigen::Vector3d d = p - f.origin;
          const int k = std::clamp(static_cast<int>(pr.s_m / spacing), 0, stations - 1);
          loc[i] = {k, pr.s_m, d.dot(f.lateral), d.dot(f.gravity_ref)};
          members[static_cast<std::size_t>(k)].push_back(i);
        }
        // Reflectance: intensity over the cosine of incidence (the cloud is in the sensor frame, so the
        // ray runs from the origin; PCA normals), so a wall seen at grazing incidence is not darker than
        // one seen square on. Range changes slowly along the scan, so a station's own median and MAD of
        // log reflectance set its outlier threshold.
        NormalConfig nc;
        nc.k = 16;
        const std::vector<Eigen::Vector3f> normals = estimate_normals(working, nc).normals;
        std::vector<double> refl(working.size());
        for (std::size_t i = 0; i < working.size(); ++i) {
          const Eigen::Vector3f p = working.points[i];
          const double cos_i = p.norm() > 0 ? std::abs(normals[i].dot(p.normalized())) : 1.0;
          refl[i] = std::log1p(std::max(0.0f, working.intensity[i]) / std::max(0.2, cos_i));
        }
        std::vector<std::size_t> cand;
        std::vector<double> station_median(members.size(), 0.0);
        int observed = 0;
        for (std::size_t k = 0; k < members.size(); ++k) {
          const auto& m = members[k];
          if (m.size() < 20) continue;
          ++observed;
          std::vector<double> li;
          for (std::size_t i : m) li.push_back(refl[i]);
          const double med = median(li);
          station_median[k] = med;
          std::vector<double> dev;
          for (double v : li) dev.push_back(std::abs(v - med));
          const double mad = std::max(1.4826 * median(dev), 1e-6);
          for (std::size_t j = 0; j < m.size(); ++j)
            if ((li[j] - med) / mad > cfg.intensity_mads) cand.push_back(m[j]);
        }
        if (observed == 0 || cand.size() < 10) {
          msg = "no usable linear feature: " + std::to_string(cand.size()) + " intensity outliers in the scan";
          return std::nullopt;
        }
        // The densest cluster of candidates in the cross-section frame (cells of one feature width,
        // 3x3 smoothed), refined to the median of its points.
        const double ext = 3.0 * r;
        const int G = static_cast<int>(std::ceil(2 * ext / width));
        std::vector<double> h(static_cast<std::size_t>(G) * G, 0.0);
        auto cell = [&](double v) { return static_cast<int>(std::floor((v + ext) / width)); };
        for (std::size_t i : cand) {
          const int cx = cell(loc[i].x), cy = cell(loc[i].y);
          for (int dx = -1; dx <= 1; ++dx)
            for (int dy = -1; dy <= 1; ++dy)
              if (cx + dx >= 0 && cy + dy >= 0 && cx + dx < G && cy + dy < G)
                h[static_cast<std::size_t>(cy + dy) * G + cx + dx] += 1.0;
        }
        const std::size_t best = static_cast<std::size_t>(std::max_element(h.begin(), h.end()) - h.begin());
        Eigen::Vector2d c((static_cast<double>(best % G) + 0.5) * width - ext, (static_cast<double>(best / G) + 0.5) * width - ext);
        std::vector<std::size_t> feat;
        for (int it = 0; it < 3; ++it) {
          feat.clear();
          std::vector<double> xs, ys;
          for (std::size_t i : cand)
            if ((Eigen::Vector2d(loc[i].x, loc[i].y) - c).norm() <= width) feat.push_back(i), xs.push_back(loc[i].x), ys.push_back(loc[i].y);
          if (feat.empty()) break;
          c = Eigen::Vector2d(median(xs), median(ys));
        }
        // The feature must run along the scan: seen in most observed stations.
        std::vector<std::vector<std::size_t>> per(static_cast<std::size_t>(stations));
        for (std::size_t i : feat) per[static_cast<std::size_t>(loc[i].station)].push_back(i);
        int seen = 0;
        for (int k = 0; k < stations; ++k) seen += members[static_cast<std::size_t>(k)].size() >= 20 && !per[static_cast<std::size_t>(k)].empty();
        const double span = static_cast<double>(seen) / observed;
        if (span < cfg.min_span) {
          std::ostringstream os;
          os << "no usable linear feature: the strongest intensity mark appears in " << static_cast<int>(std::round(100 * span))
             << "% of the cross-sections (need " << static_cast<int>(std::round(100 * cfg.min_span)) << "%)";
          msg = os.str();
          return std::nullopt;
        }
        // Per station, the feature's position in the hull frame; the axis follows the feature's
        // deviation from its median offset, so its shape is the feature's.
        std::vector<double> t, w, ox, oy;
        std::vector<Eigen::Vector2d> off;
        for (int k = 0; k < stations; ++k) {
          const auto& m = per[static_cast<std::size_t>(k)];
          if (m.empty()) continue;
          std::vector<double> ss;
          for (std::size_t i : m) ss.push_back(loc[i].s);
          t.push_back(median(ss));
          // Sub-voxel position: the feature is often narrower than a working voxel, so its voxels' centres
          // snap to the grid (measured: a tape's station positions jumped between two values 2.3 cm apart).
          // A voxel's intensity is the mean of its points', so its excess over the station's median
          // says how much of it is feature: the excess-weighted mean of the voxels near the cluster
          // interpolates between grid positions.
          Eigen::Vector2d sum = Eigen::Vector2d::Zero();
          double wsum = 0.0;
          for (std::size_t i : members[static_cast<std::size_t>(k)]) {
            const Eigen::Vector2d q(loc[i].x, loc[i].y);
            const double e = refl[i] - station_median[static_cast<std::size_t>(k)];
            if (e > 0 && (q - c).norm() <= width) sum += e * q, wsum += e;
          }
          off.push_back(sum / wsum);  // the station's candidates lie within width of c: wsum > 0
          ox.push_back(off.back().x());
          oy.push_back(off.back().y());
          w.push_back(std::min<double>(1.0, static_cast<double>(m.size()) / 3.0));
        }
        const Eigen::Vector2d o(median(ox), median(oy));
        std::vector<std::size_t> order(t.size());
        for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
        std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return t[a] < t[b]; });
        std::vector<double> ts, ws;
        Eigen::MatrixXd D(static_cast<Eigen::Index>(order.size()), 2);
        for (std::size_t j = 0; j < order.size(); ++j) {
          const std::size_t i = order[j];
          D.row(static_cast<Eigen::Index>(j)) = (off[i] - o).transpose();
          ts.push_back(t[i]);
          ws.push_back(w[i]);
        }
        // The feature's deviation from its median offset, smoothed along the hull curve; where the
        // feature is unseen (no weight within reach) the hull curve stands.
        std::vector<double> t_out;
        const int n_out = std::max(2, static_cast<int>(std::ceil(axis.length() / (spacing / 2))) + 1);
        for (int k = 0; k < n_out; ++k) t_out.push_back(axis.length() * k / (n_out - 1));
        const Eigen::MatrixXd dev = local_quadratic_smooth(ts, D, ws, sigma, t_out);
        std::vector<Eigen::Vector3d> curve;
        for (std::size_t k = 0; k < t_out.size(); ++k) {
          const AxisFrame f = axis.frame_at(t_out[k]);
          const auto row = dev.row(static_cast<Eigen::Index>(k));
          const Eigen::Vector2d d = row.allFinite() ? Eigen::Vector2d(row(0), row(1)) : Eigen::Vector2d::Zero();
          curve.push_back(f.origin + d.x() * f.lateral + d.y() * f.gravity_ref);
        }
        return curve;
      });
}

}  // namespace slidemap

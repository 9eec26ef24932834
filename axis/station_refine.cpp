// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/station_refine.hpp"

#include <algorithm>

#include "axis/smoothing.hpp"

namespace slidemap::detail {

std::optional<std::vector<Eigen::Vector3d>> refine_by_stations(std::vector<Eigen::Vector3d> curve,
                                                               const StationRefineConfig& cfg,
                                                               const StationFitter& fit, std::string& msg) {
  for (int pass = 0; pass < cfg.iterations; ++pass) {
    std::vector<Eigen::Vector3d> ext = curve;
    if (ext.size() >= 2) {
      const Eigen::Vector3d t0 = (ext[1] - ext[0]).normalized(), t1 = (ext.back() - ext[ext.size() - 2]).normalized();
      ext.insert(ext.begin(), ext.front() - cfg.spacing_m * t0);
      ext.push_back(ext.back() + cfg.spacing_m * t1);
    }
    const NaturalAxis axis = NaturalAxis(ext, {}, cfg.gravity).resampled(cfg.spacing_m);
    const std::vector<StationCentre> sc = fit(axis, pass);
    const auto n = static_cast<Eigen::Index>(sc.size());
    std::vector<double> w(sc.size());
    Eigen::MatrixXd Y(n, 3);
    int first = -1, last = -1, used = 0;
    for (Eigen::Index i = 0; i < n; ++i) {
      w[i] = sc[i].weight;
      Y.row(i) = sc[i].centre.transpose();
      if (w[i] > 0) ++used, last = static_cast<int>(i), first = first < 0 ? static_cast<int>(i) : first;
    }
    if (used < 3) {
      msg = "fewer than 3 stations with a fit";
      return std::nullopt;
    }
    const std::vector<double>& t = axis.arc_length();
    const std::vector<double> t_out(t.begin() + first, t.begin() + last + 1);
    const Eigen::MatrixXd sm = local_quadratic_smooth(t, Y, w, cfg.smoothing_m, t_out);
    std::vector<Eigen::Vector3d> next;
    for (Eigen::Index i = 0; i < sm.rows(); ++i)
      if (sm.row(i).allFinite()) next.push_back(sm.row(i).transpose());
    if (next.size() < 2) {
      msg = "station centres do not form a curve";
      return std::nullopt;
    }
    double shift = 0;
    for (const auto& p : next) shift = std::max(shift, axis.project(p).distance_m);
    curve = std::move(next);
    if (shift < cfg.stop_shift_m) break;
  }
  return curve;
}

}  // namespace slidemap::detail

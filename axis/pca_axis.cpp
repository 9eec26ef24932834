// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/pca_axis.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>

#include "axis/major_bins.hpp"
#include "geometry/error.hpp"

namespace slidemap {

AxisResult detect_axis_pca(const PointCloud& cloud, const PcaAxisConfig& cfg) {
  if (cfg.bin_m && !(*cfg.bin_m > 0)) throw Error("pca.bin_m", "must be > 0");
  if (!(cfg.trim >= 0 && cfg.trim <= 0.25)) throw Error("pca.trim", "must be in [0, 0.25]");
  return detail::run_detector(
      cloud, cfg.assess,
      [&](const PointCloud& working, const SceneScale&, double, std::string& msg)
          -> std::optional<std::vector<Eigen::Vector3d>> {
        const SceneScale s = estimate_scene_scale(working, /*measure_spacing=*/false);  // only its shape is used
        const auto bins = detail::major_axis_bins(working, s, cfg.bin_m ? *cfg.bin_m : s.radius_m / 2.0,
                                                  BinCentre::midrange, cfg.trim);
        if (bins.size() < 2) {
          msg = "fewer than 2 populated slabs along the major axis";
          return std::nullopt;
        }
        // Bradley et al.: covariance decomposition of the slab centres gives one straight axis.
        std::vector<Eigen::Vector3d> c;
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        for (const auto& b : bins) c.push_back(detail::from_principal(s, b.u, b.v, b.w)), mean += c.back();
        mean /= static_cast<double>(c.size());
        Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
        for (const auto& p : c) C += (p - mean) * (p - mean).transpose();
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(C);
        Eigen::Vector3d dir = eig.eigenvectors().col(2);
        if (dir.dot(s.axes.col(0)) < 0) dir = -dir;
        double lo = 1e300, hi = -1e300;
        for (const auto& p : working.points) {
          const double t = (p.cast<double>() - mean).dot(dir);
          lo = std::min(lo, t), hi = std::max(hi, t);
        }
        return std::vector<Eigen::Vector3d>{mean + lo * dir, mean + hi * dir};
      });
}

}  // namespace slidemap

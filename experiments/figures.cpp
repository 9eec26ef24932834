// SPDX-License-Identifier: GPL-3.0-or-later
// The figures experiment's jobs: data for the thesis's method figures (III.3-III.9 and the d score
// curve), written as CSV for scripts/plot_experiments.py.
#include <algorithm>
#include <chrono>
#include <cmath>

#include "experiments/detail.hpp"
#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "registration/slide_image.hpp"

namespace slidemap::experiments::detail {
namespace {

std::string xyz(const Eigen::Vector3d& p) { return num(p.x(), 3) + "," + num(p.y(), 3) + "," + num(p.z(), 3); }

/// The true main centerline in the scan's frame, within `reach_m` of the sensor.
std::vector<Eigen::Vector3d> truth_in_scan(const Dataset& d, std::size_t scan, double reach_m) {
  std::vector<Eigen::Vector3d> out;
  for (const auto& l : d.centerlines)
    if (l.branch_id == 0)
      for (const auto& p : l.points) {
        const Eigen::Vector3d q = d.T_world_scan[scan].inverse() * p;
        if (q.norm() <= reach_m) out.push_back(q);
      }
  return out;
}

double axis_error_cm(const Dataset& d, std::size_t scan, const AxisResult& a) {
  if (!a.ok() || a.axis.size() < 2) return std::nan("");
  for (const auto& l : d.centerlines)
    if (l.branch_id == 0 && l.points.size() >= 2) {
      std::vector<Eigen::Vector3d> world;
      for (const auto& p : a.axis.points()) world.push_back(d.T_world_scan[scan] * p);
      try {
        const AxisDistance ad = axis_distance(NaturalAxis(world), NaturalAxis(l.points));
        return ad.compared ? 100.0 * ad.mean_m : std::nan("");
      } catch (const Error&) {
        return std::nan("");
      }
    }
  return std::nan("");
}

}  // namespace

std::vector<Row> figure_axes_job(const Dataset& d, std::size_t scan, const Variant& v, const fs::path& data_dir) {
  const PointCloud& c = d.scans[scan];
  std::string pts = "x,y,z\n";
  const std::size_t stride = std::max<std::size_t>(1, c.size() / 15000);
  for (std::size_t i = 0; i < c.size(); i += stride) pts += xyz(c.points[i].cast<double>()) + "\n";
  std::string axes = "detector,x,y,z\n";
  std::vector<Row> rows;
  for (AxisMethod m : kAxisMethods) {
    PairConfig pc = v.pair;
    pc.axis_method = m;
    const auto t0 = std::chrono::steady_clock::now();
    const AxisResult a = detect_pair_axis(c, pc);
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (a.ok())
      for (const auto& p : a.axis.points()) axes += std::string(method_name(m)) + "," + xyz(p) + "\n";
    Row r(kColumns);
    r[kMethod] = std::string("axis/") + method_name(m);
    r[kStatus] = status_name(a.status);
    r[kAxisErrorNewCm] = num(axis_error_cm(d, scan, a));
    r[kTimeMs] = num(ms, 1);
    rows.push_back(r);
  }
  for (const auto& p : truth_in_scan(d, scan, 15.0)) axes += "truth," + xyz(p) + "\n";
  io::write_text_atomically((data_dir / ("fig_points_" + d.name + ".csv")).string(), pts);
  io::write_text_atomically((data_dir / ("fig_axes_" + d.name + ".csv")).string(), axes);
  return rows;
}

std::vector<Row> figure_images_job(const Dataset& d, std::size_t scan, const Variant& v, const fs::path& data_dir) {
  const PointCloud& c = d.scans[scan];
  const auto t0 = std::chrono::steady_clock::now();
  const AxisResult a = detect_pair_axis(c, v.pair);
  Row r(kColumns);
  r[kMethod] = "slide_images";
  r[kStatus] = status_name(a.status);
  if (!a.ok()) return {r};
  SlideImageConfig raw = v.pair.fusion.slide.images, blurred = raw;
  raw.blur = SlideImageConfig::Blur::None;
  blurred.blur = SlideImageConfig::Blur::PerPoint;  // the thesis's Gaussian splat (Figure III.8)
  const SlideImageSet rs = make_slide_images(c, a, raw);
  // At the default gain a near wall's sigma (a few cm) is below one radial bin and the figure would
  // look unblurred: draw it with sigma of at least two radial bins, as the thesis's figure shows.
  blurred.blur_min_m = std::max(blurred.blur_min_m, 2.0 * rs.max_radius_m / std::max(1, rs.rad_bins));
  blurred.blur_max_m = std::max(blurred.blur_max_m, blurred.blur_min_m);
  const SlideImageSet bs = make_slide_images(c, a, blurred);
  std::string boxes = "s_m,cx,cy,cz,tx,ty,tz,lx,ly,lz,length_m,radius_m,valid,points\n";
  for (const auto& im : rs.images) {
    const AxisFrame f = rs.axis.frame_at(im.s_m);
    boxes += num(im.s_m, 3) + "," + xyz(f.origin) + "," + xyz(f.tangent) + "," + xyz(f.lateral) + "," + num(rs.box_length_m, 3) + "," +
             num(rs.max_radius_m, 3) + "," + (im.valid ? "1" : "0") + "," + std::to_string(im.point_count) + "\n";
  }
  // The image of the valid box with the most points ahead of the sensor (a well-seen wall section).
  std::size_t pick = 0, best = 0;
  for (std::size_t i = 0; i < rs.images.size(); ++i) {
    const Eigen::Vector3d o = rs.axis.frame_at(rs.images[i].s_m).origin;
    if (rs.images[i].valid && o.x() > 1.0 && rs.images[i].point_count > best) best = rs.images[i].point_count, pick = i;
  }
  std::string img = "kind,rot,rad,value\n";
  auto emit = [&](const std::string& kind, const SlideImageSet& set) {
    if (pick >= set.images.size()) return;
    const auto& h = set.images[pick].histogram;
    for (int t = 0; t < set.rot_bins; ++t)
      for (int k = 0; k < set.rad_bins; ++k) {
        const std::size_t i = std::size_t(t) * std::size_t(set.rad_bins) + std::size_t(k);
        img += kind + "," + std::to_string(t) + "," + std::to_string(k) + "," + num(i < h.size() ? h[i] : 0.0f, 6) + "\n";
      }
  };
  emit("raw", rs);
  emit("blurred", bs);
  img += "meta,-1,-1," + num(rs.max_radius_m, 4) + "\n";  // the binned radius, for the axis labels
  io::write_text_atomically((data_dir / ("fig_boxes_" + d.name + ".csv")).string(), boxes);
  io::write_text_atomically((data_dir / ("fig_slide_image_" + d.name + ".csv")).string(), img);
  r[kTimeMs] = num(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count(), 1);
  return {r};
}

std::vector<Row> figure_match_job(const Dataset& d, std::size_t base, std::size_t nw, const Variant& v, const fs::path& data_dir) {
  const PairResult r = register_pair(d.scans[base], d.scans[nw], v.fusion_method, v.pair);
  const Eigen::Isometry3d T_gt = d.T_world_scan[base].inverse() * d.T_world_scan[nw];
  Row slide(kColumns), fusion(kColumns);
  slide[kMethod] = "slide";
  fusion[kMethod] = "fusion";
  fusion[kStatus] = r.status;
  fusion[kTimeMs] = num(r.total_ms, 1);
  fill_errors(fusion, r.T_base_new, T_gt, d.scans[nw]);
  std::string curve = "d_m,score,chosen\n", theta = "group,new_first,new_last,s_m,theta_deg,score\n";
  if (r.slide) {
    const SlideRegistrationResult& s = *r.slide;
    slide[kStatus] = status_name(s.status);
    slide[kTimeMs] = num(s.total_ms, 1);
    fill_errors(slide, s.registered() ? s.T_base_new : Eigen::Isometry3d::Identity(), T_gt, d.scans[nw]);
    for (std::size_t i = 0; i < s.match.curve_d_m.size() && i < s.match.curve_score.size(); ++i)
      curve += num(s.match.curve_d_m[i], 3) + "," + num(s.match.curve_score[i], 5) + "," +
               (std::abs(s.match.curve_d_m[i] - s.match.d_m) < 1e-9 ? "1" : "0") + "\n";
    curve += num(s.match.d_m, 4) + ",,chosen_d\n";
    const double spacing = v.pair.fusion.slide.images.box_spacing_m;
    for (std::size_t g = 0; g < s.match.groups.size(); ++g) {
      const ThetaGroup& tg = s.match.groups[g];
      theta += std::to_string(g) + "," + std::to_string(tg.new_first) + "," + std::to_string(tg.new_last) + "," +
               num(0.5 * double(tg.new_first + tg.new_last) * spacing, 3) + "," + num(tg.theta_rad * 180.0 / M_PI, 3) + "," +
               num(tg.score, 5) + "\n";
    }
  } else {
    slide[kStatus] = "no_axis";
  }
  io::write_text_atomically((data_dir / ("fig_d_curve_" + d.name + ".csv")).string(), curve);
  io::write_text_atomically((data_dir / ("fig_theta_" + d.name + ".csv")).string(), theta);
  return {slide, fusion};
}

}  // namespace slidemap::experiments::detail

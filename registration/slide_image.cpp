// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/slide_image.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "geometry/box_search.hpp"
#include "geometry/error.hpp"

namespace slidemap {
namespace {

constexpr double kTwoPi = 2.0 * M_PI;

void validate(const SlideImageConfig& c) {
  auto fail = [](const std::string& what) { throw Error("slide image config", what); };
  if (!(c.box_spacing_m > 0)) fail("box_spacing_m must be > 0");
  if (c.box_length_m < 0) fail("box_length_m must be >= 0");
  if (c.max_radius_m < 0) fail("max_radius_m must be >= 0");
  if (c.rot_bins < 4 || c.rot_bins > 3600) fail("rot_bins must be in [4, 3600]");
  if (c.rad_bins < 1 || c.rad_bins > 1000) fail("rad_bins must be in [1, 1000]");
  if (c.blur_per_range < 0 || c.blur_min_m < 0 || c.blur_max_m < c.blur_min_m) fail("blur parameters out of range");
  if (c.side_branch_weight < 0 || c.side_branch_weight > 1) fail("side_branch_weight must be in [0, 1]");
}

constexpr double kNarrowerThanABin = 0.35;  ///< a kernel sigma (in bins) below this is a plain histogram bin

/// 1D Gaussian weights for a continuous coordinate x (in bins), centred kernel truncated at 3 sigma.
/// Fills `first` (bin index of weights[0]) and `weights` (normalised to sum 1 over the full kernel).
void gaussian_1d(double x, double sigma_bins, int& first, std::vector<double>& weights) {
  weights.clear();
  if (sigma_bins < kNarrowerThanABin) {  // narrower than a bin: plain histogram
    first = static_cast<int>(std::floor(x));
    weights.push_back(1.0);
    return;
  }
  const int half = static_cast<int>(std::ceil(3.0 * sigma_bins));
  const int centre = static_cast<int>(std::floor(x));
  first = centre - half;
  double sum = 0.0;
  for (int b = centre - half; b <= centre + half; ++b) {
    const double d = (b + 0.5 - x) / sigma_bins;
    const double w = std::exp(-0.5 * d * d);
    weights.push_back(w);
    sum += w;
  }
  for (double& w : weights) w /= sum;
}

/// The kernels of a separable Gaussian blur with sigma_m on the surface over a rot x rad histogram:
/// circular along the rotation bins (sigma in bins grows as 1/r, one kernel per radial bin), truncated
/// along the radius. The same for every image of a set, so computed once per blur level.
struct BlurKernels {
  std::vector<int> rot_first;                  ///< per radial bin
  std::vector<std::vector<double>> rot_weights;  ///< per radial bin
  int rad_first = 0;
  std::vector<double> rad_weights;
};

BlurKernels blur_kernels(double sigma_m, int rot, int rad, double dr, double dtheta) {
  BlurKernels k;
  k.rot_first.resize(static_cast<std::size_t>(rad));
  k.rot_weights.resize(static_cast<std::size_t>(rad));
  for (int rb = 0; rb < rad; ++rb) {
    const double r_mid = std::max((rb + 0.5) * dr, dr);
    gaussian_1d(0.5, std::min(sigma_m / (r_mid * dtheta), double(rot)), k.rot_first[static_cast<std::size_t>(rb)],
                k.rot_weights[static_cast<std::size_t>(rb)]);
  }
  gaussian_1d(0.5, sigma_m / dr, k.rad_first, k.rad_weights);
  return k;
}

/// The histogram blurred with `k` (blur_kernels of its rot and rad).
std::vector<double> blur_image(const std::vector<double>& hist, const BlurKernels& k, int rot, int rad) {
  const std::size_t bins = hist.size();
  std::vector<double> tmp(bins, 0.0), out(bins, 0.0);
  for (int rb = 0; rb < rad; ++rb) {
    const int first = k.rot_first[static_cast<std::size_t>(rb)];
    const std::vector<double>& w = k.rot_weights[static_cast<std::size_t>(rb)];
    for (int tb = 0; tb < rot; ++tb) {
      const double v = hist[static_cast<std::size_t>(tb) * rad + rb];
      if (v == 0.0) continue;
      // The destination row, wrapped round as often as the kernel needs: the same rows as a modulo.
      int dst = tb + first;
      while (dst < 0) dst += rot;
      while (dst >= rot) dst -= rot;
      for (std::size_t a = 0; a < w.size(); ++a) {
        tmp[static_cast<std::size_t>(dst) * rad + rb] += w[a] * v;
        if (++dst == rot) dst = 0;
      }
    }
  }
  const int first = k.rad_first;
  const std::vector<double>& w = k.rad_weights;
  for (int tb = 0; tb < rot; ++tb)
    for (int rb = 0; rb < rad; ++rb) {
      const double v = tmp[static_cast<std::size_t>(tb) * rad + rb];
      if (v == 0.0) continue;
      for (std::size_t b = 0; b < w.size(); ++b) {
        const int dst = rb + first + static_cast<int>(b);
        if (dst < 0 || dst >= rad) continue;
        out[static_cast<std::size_t>(tb) * rad + dst] += w[b] * v;
      }
    }
  return out;
}

std::vector<float> normalized(const std::vector<double>& h, bool normalize) {
  double total = 0.0;
  for (double v : h) total += v;
  const double scale = normalize && total > 0 ? 1.0 / total : 1.0;
  std::vector<float> out(h.size());
  for (std::size_t b = 0; b < h.size(); ++b) out[b] = static_cast<float>(h[b] * scale);
  return out;
}

double derive_max_radius(const PointCloud& cloud, const NaturalAxis& axis, double tunnel_radius) {
  if (tunnel_radius > 0) return 2.5 * tunnel_radius;
  std::vector<double> d;
  const std::size_t stride = std::max<std::size_t>(1, cloud.size() / 4000);
  for (std::size_t i = 0; i < cloud.size(); i += stride) d.push_back(axis.project(cloud.points[i].cast<double>()).distance_m);
  if (d.empty()) return 1.0;
  std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
  return std::max(0.05, 2.5 * d[d.size() / 2]);
}

}  // namespace

NaturalAxis extend_axis_to_data(const NaturalAxis& axis, const PointCloud& cloud, double max_radius_m,
                                double box_length_m, std::size_t min_points, double max_extension_m) {
  const double L = axis.length();
  if (axis.size() < 2 || L <= 0 || max_extension_m <= 0) return axis;
  const double chord = std::min(1.0, L);
  const double step = std::max(box_length_m, 0.05);
  double extension[2] = {0.0, 0.0};
  Eigen::Vector3d origin[2], direction[2];
  origin[0] = axis.point_at(0.0);
  direction[0] = (axis.point_at(0.0) - axis.point_at(chord)).normalized();
  origin[1] = axis.point_at(L);
  direction[1] = (axis.point_at(L) - axis.point_at(L - chord)).normalized();
  const auto n_bins = static_cast<std::size_t>(std::ceil(max_extension_m / step));
  for (int end = 0; end < 2; ++end) {
    // Points past this end, within the binned radius of the extended line, counted per box length.
    std::vector<std::size_t> count(n_bins, 0);
    for (const auto& pf : cloud.points) {
      const Eigen::Vector3d v = pf.cast<double>() - origin[end];
      const double t = v.dot(direction[end]);
      if (t <= 0 || t >= max_extension_m) continue;
      if ((v - t * direction[end]).norm() >= max_radius_m) continue;
      ++count[static_cast<std::size_t>(t / step)];
    }
    // Extend to the last bin with enough points for an image, bridging gaps of up to 1 m.
    const auto max_gap = static_cast<std::size_t>(std::ceil(1.0 / step));
    std::size_t last = 0, gap = 0;
    bool any = false;
    for (std::size_t b = 0; b < n_bins; ++b) {
      if (count[b] >= min_points) {
        last = b, gap = 0, any = true;
      } else if (++gap > max_gap) {
        break;
      }
    }
    if (any) extension[end] = (static_cast<double>(last) + 1.0) * step;
  }
  if (extension[0] <= 0 && extension[1] <= 0) return axis;
  std::vector<Eigen::Vector3d> pts;
  std::vector<double> conf;
  const double spacing = std::max(0.1, L / std::max<std::size_t>(1, axis.size() - 1));
  const double c0 = axis.confidence().empty() ? 1.0 : axis.confidence().front();
  const double c1 = axis.confidence().empty() ? 1.0 : axis.confidence().back();
  for (double t = extension[0]; t > 1e-9; t -= spacing) pts.push_back(origin[0] + t * direction[0]), conf.push_back(0.5 * c0);
  for (std::size_t i = 0; i < axis.size(); ++i) {
    pts.push_back(axis.points()[i]);
    conf.push_back(axis.confidence().empty() ? 1.0 : axis.confidence()[i]);
  }
  std::vector<double> tail;
  for (double t = spacing; t <= extension[1] + 1e-9; t += spacing) tail.push_back(t);
  if (!tail.empty() && tail.back() < extension[1] - 1e-6) tail.push_back(extension[1]);
  for (double t : tail) pts.push_back(origin[1] + t * direction[1]), conf.push_back(0.5 * c1);
  return NaturalAxis(pts, conf, axis.gravity());
}

SlideImageSet reversed_slide_images(const SlideImageSet& set) {
  SlideImageSet out = set;
  out.axis = set.axis.reversed();
  const std::size_t n = set.images.size();
  const int rot = set.rot_bins, rad = set.rad_bins;
  // Reversing the tangent turns theta into -theta: rotation bin t becomes rot - 1 - t.
  auto mirror = [&](const std::vector<float>& h) {
    std::vector<float> m(h.size());
    if (h.empty()) return m;
    for (int t = 0; t < rot; ++t)
      for (int r = 0; r < rad; ++r)
        m[static_cast<std::size_t>(rot - 1 - t) * rad + r] = h[static_cast<std::size_t>(t) * rad + r];
    return m;
  };
  for (std::size_t k = 0; k < n; ++k) {
    const SlideImage& src = set.images[n - 1 - k];
    SlideImage& dst = out.images[k];
    dst = src;
    dst.s_m = set.axis.length() - src.s_m;
    dst.histogram = mirror(src.histogram);
    dst.intensity = mirror(src.intensity);
    for (std::size_t l = 0; l < src.levels.size(); ++l) dst.levels[l] = mirror(src.levels[l]);
  }
  out.first_s_m = n ? out.images.front().s_m : 0.0;
  out.build_ms = 0.0;
  return out;
}

PolarCoordinates polar_about_axis(const NaturalAxis& axis, double s_m, const Eigen::Vector3d& p) {
  const AxisFrame f = axis.frame_at(s_m);
  const Eigen::Vector3d v = p - f.origin;
  const double along_g = v.dot(f.gravity_ref);
  const double along_l = v.dot(f.tangent.cross(f.gravity_ref));
  double theta = std::atan2(along_l, along_g);
  if (theta < 0) theta += kTwoPi;
  if (theta >= kTwoPi) theta -= kTwoPi;
  return {theta, std::hypot(along_g, along_l)};
}

double slide_image_radius(const PointCloud& cloud, const AxisResult& axis_result, const SlideImageConfig& config) {
  return config.max_radius_m > 0 ? config.max_radius_m
                                 : derive_max_radius(cloud, axis_result.axis, axis_result.tunnel_radius_m);
}

SlideImageSet make_slide_images(const PointCloud& cloud, const AxisResult& axis_result, const SlideImageConfig& config) {
  const auto t0 = std::chrono::steady_clock::now();
  validate(config);
  if (axis_result.axis.size() < 2) throw Error("slide images", "the scan has no natural axis");
  cloud.check_consistent();
  const bool use_mask = axis_result.side_branch.size() == cloud.size();

  SlideImageSet set;
  set.axis = axis_result.axis;
  set.rot_bins = config.rot_bins;
  set.rad_bins = config.rad_bins;
  set.box_spacing_m = config.box_spacing_m;
  set.box_length_m = config.box_length_m > 0 ? config.box_length_m : 2.0 * config.box_spacing_m;
  set.max_radius_m = slide_image_radius(cloud, axis_result, config);
  set.reference_radius_m = axis_result.tunnel_radius_m > 0 ? axis_result.tunnel_radius_m : set.max_radius_m / 2.5;
  if (config.extend_axis_m != 0) {
    const double max_ext = config.extend_axis_m > 0 ? config.extend_axis_m : 30.0;
    set.axis = extend_axis_to_data(axis_result.axis, cloud, set.max_radius_m, set.box_length_m,
                                   config.min_points_per_image, max_ext);
  }

  const double L = set.axis.length();
  const auto count = static_cast<std::size_t>(std::floor(L / config.box_spacing_m)) + 1;
  // Box centres symmetric about the axis's middle, so the reversed axis has the same boxes (mirrored).
  const double s0 = 0.5 * (L - static_cast<double>(count - 1) * config.box_spacing_m);
  set.first_s_m = s0;
  set.images.resize(count);
  const double dr = set.max_radius_m / config.rad_bins;
  const double dtheta = kTwoPi / config.rot_bins;
  const std::size_t bins = static_cast<std::size_t>(config.rot_bins) * static_cast<std::size_t>(config.rad_bins);

  // Intensity is compared relative to the scan's median, so scanners with other units still match.
  double intensity_scale = 1.0;
  const bool with_intensity = config.intensity_channel && cloud.has_intensity();
  if (with_intensity) {
    std::vector<float> tmp = cloud.intensity;
    std::nth_element(tmp.begin(), tmp.begin() + static_cast<long>(tmp.size() / 2), tmp.end());
    intensity_scale = tmp[tmp.size() / 2] > 0 ? 1.0 / tmp[tmp.size() / 2] : 1.0;
  }

  // Matched blur levels: blur_min_m * 2^l for l = 0 .. n-1, the last one reaching blur_max_m.
  int n_blur_levels = 1;
  if (config.blur_min_m > 0)
    while (n_blur_levels < 12 && config.blur_min_m * std::pow(2.0, n_blur_levels - 1) < config.blur_max_m - 1e-12) ++n_blur_levels;

  std::vector<BlurKernels> level_kernels;
  if (config.blur == SlideImageConfig::Blur::Matched && config.blur_per_range > 0)
    for (int l = 0; l < n_blur_levels; ++l)
      level_kernels.push_back(
          blur_kernels(config.blur_min_m * std::pow(2.0, l), config.rot_bins, config.rad_bins, dr, dtheta));
  const BoxSearch search(cloud.points);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, 1), [&](const auto& range) {
    std::vector<double> wr, wt;
    std::vector<double> hist(bins), ihist, wsum;
    for (std::size_t k = range.begin(); k != range.end(); ++k) {
      SlideImage& image = set.images[k];
      image.s_m = std::min(L, s0 + static_cast<double>(k) * config.box_spacing_m);
      const AxisFrame f = set.axis.frame_at(image.s_m);
      OrientedBox box;
      box.center = f.origin;
      box.rotation.col(0) = f.tangent.cross(f.gravity_ref);
      box.rotation.col(1) = f.gravity_ref;
      box.rotation.col(2) = f.tangent;
      box.half_extent_m = Eigen::Vector3d(set.max_radius_m, set.max_radius_m, 0.5 * set.box_length_m);
      std::vector<std::size_t> members;
      if (config.search == PartitionSearch::OrientedBox3d) {
        members = search.query(box);
      } else {
        // Thesis variant: a 2D oriented rectangle in the horizontal plane holding the box's footprint
        // (an unbounded vertical extent), then the exact check on each candidate.
        Eigen::Vector3d th(f.tangent.x(), f.tangent.y(), 0.0);
        if (th.norm() < 1e-6) th = Eigen::Vector3d::UnitX();
        th.normalize();
        OrientedBox rect;
        rect.center = box.center;
        rect.rotation.col(0) = th;
        rect.rotation.col(1) = Eigen::Vector3d::UnitZ().cross(th);
        rect.rotation.col(2) = Eigen::Vector3d::UnitZ();
        const Eigen::Matrix3d in_rect = rect.rotation.transpose() * box.rotation;
        const Eigen::Vector3d reach = in_rect.cwiseAbs() * box.half_extent_m;
        rect.half_extent_m = Eigen::Vector3d(reach.x(), reach.y(), 1e9);
        for (std::size_t i : search.query(rect))
          if (box.contains(cloud.points[i].cast<double>())) members.push_back(i);
      }

      std::fill(hist.begin(), hist.end(), 0.0);
      if (with_intensity) ihist.assign(bins, 0.0), wsum.assign(bins, 0.0);
      std::size_t used = 0;
      const double box_range = (f.origin - config.sensor_origin).norm();
      for (std::size_t i : members) {
        double w = 1.0;
        if (use_mask && axis_result.side_branch[i]) w = config.side_branch_weight;
        if (w <= 0) continue;
        const Eigen::Vector3d p = cloud.points[i].cast<double>();
        const Eigen::Vector3d v = p - f.origin;
        const double along_g = v.dot(box.rotation.col(1)), along_l = v.dot(box.rotation.col(0));
        const double r = std::hypot(along_g, along_l);
        if (r >= set.max_radius_m) continue;
        double theta = std::atan2(along_l, along_g);
        if (theta < 0) theta += kTwoPi;
        ++used;
        const double xr = r / dr, xt = theta / dtheta;
        double sigma_m = 0.0;
        if (config.blur == SlideImageConfig::Blur::PerPoint && config.blur_per_range > 0)
          sigma_m = std::clamp(config.blur_per_range * (p - config.sensor_origin).norm(), config.blur_min_m,
                               config.blur_max_m);
        const double inten = with_intensity ? cloud.intensity[i] * intensity_scale : 0.0;
        // Weight ww into bin (tb, rb): rotation bins wrap round, radial bins past either end are lost.
        auto add = [&, rot = config.rot_bins, rad = config.rad_bins, h = hist.data()](int tb, int rb, double ww) {
          tb %= rot;
          if (tb < 0) tb += rot;
          if (rb < 0 || rb >= rad) return;
          const std::size_t idx = static_cast<std::size_t>(tb) * rad + static_cast<std::size_t>(rb);
          h[idx] += ww;
          if (with_intensity) ihist[idx] += ww * inten, wsum[idx] += ww;
        };
        if (sigma_m / dr < kNarrowerThanABin && sigma_m / (std::max(r, dr) * dtheta) < kNarrowerThanABin) {
          // Both kernels a single bin (every blur but PerPoint's): gaussian_1d's weights would be 1.
          add(static_cast<int>(std::floor(xt)), static_cast<int>(std::floor(xr)), w);
          continue;
        }
        int fr = 0, ft = 0;
        gaussian_1d(xr, sigma_m / dr, fr, wr);
        gaussian_1d(xt, sigma_m / (std::max(r, dr) * dtheta), ft, wt);
        for (std::size_t a = 0; a < wt.size(); ++a)
          for (std::size_t b = 0; b < wr.size(); ++b)
            add(ft + static_cast<int>(a), fr + static_cast<int>(b), w * wt[a] * wr[b]);
      }
      image.point_count = used;
      image.valid = used >= config.min_points_per_image;
      const double sigma_here = std::clamp(config.blur_per_range * box_range, config.blur_min_m, config.blur_max_m);
      if (config.blur == SlideImageConfig::Blur::PerImage && config.blur_per_range > 0) {
        image.histogram = normalized(
            blur_image(hist, blur_kernels(sigma_here, config.rot_bins, config.rad_bins, dr, dtheta), config.rot_bins,
                       config.rad_bins),
            config.normalize);
      } else if (config.blur == SlideImageConfig::Blur::Matched && config.blur_per_range > 0) {
        const int n_levels = n_blur_levels;
        int level = 0;
        while (level + 1 < n_levels && config.blur_min_m * std::pow(2.0, level) < sigma_here - 1e-12) ++level;
        image.level = level;
        image.levels.assign(static_cast<std::size_t>(n_levels), {});
        for (int l = level; l < n_levels; ++l)
          image.levels[static_cast<std::size_t>(l)] =
              normalized(blur_image(hist, level_kernels[static_cast<std::size_t>(l)], config.rot_bins, config.rad_bins),
                         config.normalize);
        image.histogram = image.levels[static_cast<std::size_t>(level)];
      } else {
        image.histogram = normalized(hist, config.normalize);
      }
      if (with_intensity) {
        image.intensity.resize(bins);
        for (std::size_t b = 0; b < bins; ++b)
          image.intensity[b] = wsum[b] > 1e-9 ? static_cast<float>(ihist[b] / wsum[b]) : 0.0f;
      }
    }
  });
  set.build_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return set;
}

}  // namespace slidemap

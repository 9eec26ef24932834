// SPDX-License-Identifier: GPL-3.0-or-later
#include "registration/slide_compare.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "geometry/error.hpp"

namespace slidemap {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// Parabolic refinement of a minimum at i from its neighbours: an offset in (-0.5, 0.5).
double parabolic_offset(double left, double mid, double right) {
  const double denom = left - 2 * mid + right;
  if (!(denom > 0) || !std::isfinite(left) || !std::isfinite(right)) return 0.0;
  return std::clamp(0.5 * (left - right) / denom, -0.5, 0.5);
}

double wrap_angle(double a) {
  while (a > M_PI) a -= 2 * M_PI;
  while (a <= -M_PI) a += 2 * M_PI;
  return a;
}

}  // namespace

std::vector<double> hull_profile(const std::vector<float>& image, int rot_bins, int rad_bins) {
  const auto rows = static_cast<std::size_t>(rot_bins);
  std::vector<double> p(rows, std::numeric_limits<double>::quiet_NaN());
  if (image.size() < rows * static_cast<std::size_t>(rad_bins)) return p;
  // Per row (rotation bin): its mass and first moment.
  std::vector<double> mass(rows), moment(rows);
  for (std::size_t t = 0; t < rows; ++t) {
    const float* row = image.data() + t * static_cast<std::size_t>(rad_bins);
    double m = 0, mr = 0;
    for (int r = 0; r < rad_bins; ++r) m += row[r], mr += row[r] * (r + 0.5);
    mass[t] = m, moment[t] = mr;
  }
  // Mirrored rows summed pairwise: the same total, to the bit, for the image with its rows mirrored.
  double total = 0;
  for (std::size_t t = 0; t < rows / 2; ++t) total += mass[t] + mass[rows - 1 - t];
  if (rows % 2 == 1) total += mass[rows / 2];
  if (!(total > 0)) return p;
  // A row is occupied when it holds a quarter of a uniform row's mass.
  const double min_mass = 0.25 * total / rot_bins;
  for (std::size_t t = 0; t < rows; ++t)
    if (mass[t] >= min_mass) p[t] = moment[t] / mass[t];
  return p;
}

int compared_levels(const SlideImageSet& a, const SlideImageSet& b) {
  int n = 1;
  for (const auto* set : {&a, &b})
    for (const auto& im : set->images) n = std::max(n, static_cast<int>(im.levels.size()));
  return n;
}

HullProfiles hull_profiles(const SlideImageSet& set, int levels) {
  HullProfiles out;
  out.levels = levels;
  out.of.resize(set.images.size());
  const int rot = set.rot_bins, rad = set.rad_bins;
  tbb::parallel_for(std::size_t{0}, set.images.size(), [&](std::size_t i) {
    const SlideImage& im = set.images[i];
    if (!im.valid) return;
    auto& p = out.of[i];
    p.resize(static_cast<std::size_t>(levels));
    // Below its own level an image is compared at its own level (at_level): the same profile.
    for (int l = 0; l < levels; ++l)
      p[static_cast<std::size_t>(l)] = l > 0 && &im.at_level(l) == &im.at_level(l - 1)
                                           ? p[static_cast<std::size_t>(l - 1)]
                                           : hull_profile(im.at_level(l), rot, rad);
  });
  return out;
}

HullProfiles reversed_hull_profiles(const HullProfiles& profiles) {
  HullProfiles out;
  out.levels = profiles.levels;
  out.of.assign(profiles.of.rbegin(), profiles.of.rend());
  for (auto& image : out.of)
    for (auto& p : image) std::reverse(p.begin(), p.end());
  return out;
}

double profile_difference(const std::vector<double>& a, const std::vector<double>& b, int shift) {
  const int rot = static_cast<int>(a.size());
  shift %= rot;
  if (shift < 0) shift += rot;
  constexpr double cap = 4.0;
  double acc = 0.0;
  int common = 0;
  for (int t = 0; t < rot; ++t) {
    const int ta = t - shift < 0 ? t - shift + rot : t - shift;
    const double pa = a[static_cast<std::size_t>(ta)], pb = b[static_cast<std::size_t>(t)];
    if (std::isnan(pa) || std::isnan(pb)) continue;
    acc += std::min(std::abs(pa - pb), cap);
    ++common;
  }
  if (common < rot / 4) return std::numeric_limits<double>::quiet_NaN();
  return acc / (cap * common);
}

double image_difference(const std::vector<float>& a, const std::vector<float>& b, int rot_bins, int rad_bins,
                        SlideMetric metric, int shift) {
  shift %= rot_bins;
  if (shift < 0) shift += rot_bins;
  if (metric == SlideMetric::Profile)
    return profile_difference(hull_profile(a, rot_bins, rad_bins), hull_profile(b, rot_bins, rad_bins), shift);
  double acc = 0.0, sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
  for (int t = 0; t < rot_bins; ++t) {
    int ta = t - shift;
    if (ta < 0) ta += rot_bins;
    const float* pa = a.data() + static_cast<std::size_t>(ta) * rad_bins;
    const float* pb = b.data() + static_cast<std::size_t>(t) * rad_bins;
    switch (metric) {
      case SlideMetric::MeanAbsolute:
      case SlideMetric::Profile:
        for (int r = 0; r < rad_bins; ++r) acc += std::abs(double(pa[r]) - pb[r]);
        break;
      case SlideMetric::ChiSquare:
        for (int r = 0; r < rad_bins; ++r) {
          const double s = double(pa[r]) + pb[r];
          if (s > 0) acc += (double(pa[r]) - pb[r]) * (double(pa[r]) - pb[r]) / s;
        }
        break;
      case SlideMetric::Correlation:
        for (int r = 0; r < rad_bins; ++r) {
          sa += pa[r], sb += pb[r], saa += double(pa[r]) * pa[r], sbb += double(pb[r]) * pb[r], sab += double(pa[r]) * pb[r];
        }
        break;
    }
  }
  switch (metric) {
    case SlideMetric::MeanAbsolute: return acc;
    case SlideMetric::Profile: return acc;
    case SlideMetric::ChiSquare: return 0.5 * acc;
    case SlideMetric::Correlation: {
      const double n = double(rot_bins) * rad_bins;
      const double va = saa - sa * sa / n, vb = sbb - sb * sb / n;
      if (va <= 0 || vb <= 0) return 1.0;
      return 1.0 - (sab - sa * sb / n) / std::sqrt(va * vb);
    }
  }
  return acc;
}

std::optional<Eigen::Vector2d> profile_offset(const std::vector<float>& a, const std::vector<float>& b, int rot, int rad,
                                              int shift, double dr) {
  shift %= rot;
  if (shift < 0) shift += rot;
  const std::vector<double> pa = hull_profile(a, rot, rad), pb = hull_profile(b, rot, rad);
  std::vector<double> res, cth, sth;
  for (int t = 0; t < rot; ++t) {
    const int ta = t - shift < 0 ? t - shift + rot : t - shift;
    const double ra = pa[static_cast<std::size_t>(ta)], rb = pb[static_cast<std::size_t>(t)];
    if (std::isnan(ra) || std::isnan(rb)) continue;
    const double th = (t + 0.5) * 2 * M_PI / rot;
    res.push_back((rb - ra) * dr);
    cth.push_back(std::cos(th));
    sth.push_back(std::sin(th));
  }
  if (static_cast<int>(res.size()) < rot / 4) return std::nullopt;
  // Iteratively reweighted least squares, Tukey's biweight at 4.685 robust sigmas (MAD, at least two
  // radial bins' worth at the start so the first pass does not reject real structure).
  Eigen::Vector2d delta = Eigen::Vector2d::Zero();
  std::vector<double> w(res.size(), 1.0), e(res.size());
  for (int it = 0; it < 8; ++it) {
    Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
    Eigen::Vector2d rhs = Eigen::Vector2d::Zero();
    for (std::size_t k = 0; k < res.size(); ++k) {
      const Eigen::Vector2d u(cth[k], sth[k]);
      A += w[k] * u * u.transpose();
      rhs += w[k] * res[k] * u;
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(A);
    if (!(es.eigenvalues()(0) > 0.1 * A.trace())) return std::nullopt;  // rows in one direction only
    delta = A.ldlt().solve(rhs);
    for (std::size_t k = 0; k < res.size(); ++k) e[k] = std::abs(res[k] - delta.dot(Eigen::Vector2d(cth[k], sth[k])));
    std::vector<double> sorted = e;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
    const double sigma = std::max(1.4826 * sorted[sorted.size() / 2], it == 0 ? 2.0 * dr : 0.1 * dr);
    const double c = 4.685 * sigma;
    for (std::size_t k = 0; k < res.size(); ++k) {
      const double q = e[k] / c;
      w[k] = q < 1 ? (1 - q * q) * (1 - q * q) : 0.0;
    }
  }
  if (!delta.allFinite()) return std::nullopt;
  return delta;
}

SlideMatch compare_slide_images(const SlideImageSet& base, const SlideImageSet& nw, const SlideCompareConfig& config,
                                const HullProfiles* base_profiles, const HullProfiles* new_profiles) {
  const auto t0 = std::chrono::steady_clock::now();
  if (config.compression < 1) throw Error("slide compare config", "compression must be >= 1");
  if (config.min_overlap_m < 0 || config.separation_m < 0) throw Error("slide compare config", "distances must be >= 0");
  if (base.rot_bins != nw.rot_bins || base.rad_bins != nw.rad_bins ||
      std::abs(base.box_spacing_m - nw.box_spacing_m) > 1e-12 || std::abs(base.max_radius_m - nw.max_radius_m) > 1e-9)
    throw Error("slide compare", "the two image sets were built with different bins, spacing or radius");

  SlideMatch m;
  const int nb = static_cast<int>(base.images.size()), nn = static_cast<int>(nw.images.size());
  if (nb == 0 || nn == 0) return m;
  const int rot = base.rot_bins, rad = base.rad_bins;
  const double spacing = base.box_spacing_m;
  const double shorter_m = std::min(nb, nn) * spacing;
  double min_overlap_m = config.min_overlap_m > 0 ? config.min_overlap_m : std::max(1.0, base.max_radius_m / 1.25);
  if (config.min_overlap_m <= 0) min_overlap_m = std::min(min_overlap_m, 0.5 * shorter_m);
  const int min_pairs = std::max(3, static_cast<int>(std::ceil(min_overlap_m / spacing)));
  const bool use_intensity = config.intensity_weight > 0 && !base.images.front().intensity.empty() &&
                             !nw.images.front().intensity.empty();

  // The intensity channel's share of a pair's difference (0 without the channel).
  auto intensity_term = [&](const SlideImage& a, const SlideImage& b, int shift) {
    if (!use_intensity) return 0.0;
    return config.intensity_weight * image_difference(a.intensity, b.intensity, rot, rad, SlideMetric::MeanAbsolute, shift) /
           (double(rot) * rad);
  };
  auto pair_difference = [&](const SlideImage& a, const SlideImage& b, int shift) {
    // Matched blur: both images at the coarser of their two blur levels.
    return image_difference(a.at_level(b.level), b.at_level(a.level), rot, rad, config.metric, shift) +
           intensity_term(a, b, shift);
  };

  // Offsets j: new image i meets base image i + j.
  const int j_lo = -(nn - 1), j_hi = nb - 1;
  const int n_off = j_hi - j_lo + 1;
  const int n_levels = compared_levels(base, nw);
  // The Profile metric compares hull profiles: each image's, at each blur level, computed once rather
  // than for every offset and shift it meets (the same numbers, rot_bins times fewer operations).
  const bool by_profile = config.metric == SlideMetric::Profile;
  HullProfiles computed_new, computed_base;
  auto profiles_of = [&](const SlideImageSet& set, const HullProfiles* given,
                         HullProfiles& computed) -> const HullProfiles* {
    if (!by_profile) return &computed;  // empty, never read
    if (!given) return &(computed = hull_profiles(set, n_levels));
    if (given->levels != n_levels || given->of.size() != set.images.size())
      throw Error("slide compare", "the hull profiles given were not computed for these image sets");
    return given;
  };
  const auto& profiles_new = profiles_of(nw, new_profiles, computed_new)->of;
  const auto& profiles_base = profiles_of(base, base_profiles, computed_base)->of;
  // The difference of new image i and base image bi (both valid) at their matched level l.
  auto indexed_difference = [&](int i, int bi, int l, int shift) {
    if (!by_profile) return pair_difference(nw.images[i], base.images[bi], shift);
    return profile_difference(profiles_new[i][l], profiles_base[bi][l], shift) +
           intensity_term(nw.images[i], base.images[bi], shift);
  };
  // A global roll first: the best circular shift between the sums of all images of each scan. The
  // thesis assumes the roll between scans is small and searches d at theta = 0; pre-aligning the roll
  // keeps the d search sharp when the robot rolled more than a bin or two.
  if (!(config.max_roll_deg > 0)) throw Error("slide compare", "max_roll_deg must be > 0");
  // The roll window in rotation bins: signed shifts -max_shift..max_shift (180 degrees or more: all).
  const int max_shift = std::min(rot / 2, static_cast<int>(std::floor(config.max_roll_deg / 360.0 * rot + 1e-9)));
  auto in_window = [&](int k) {  // k in [0, rot): is its signed shift inside the window?
    return std::abs(k <= rot / 2 ? k : k - rot) <= max_shift;
  };
  int roll0 = 0;
  if (config.prealign_roll) {
    const std::size_t bins = static_cast<std::size_t>(rot) * rad;
    std::vector<float> xs(bins, 0.0f), ys(bins, 0.0f);
    for (const auto& im : nw.images)
      if (im.valid) for (std::size_t b = 0; b < bins; ++b) xs[b] += im.histogram[b];
    for (const auto& im : base.images)
      if (im.valid) for (std::size_t b = 0; b < bins; ++b) ys[b] += im.histogram[b];
    double best = kInf;
    for (int k = 0; k < rot; ++k) {
      if (!in_window(k)) continue;
      const double d = image_difference(xs, ys, rot, rad, SlideMetric::MeanAbsolute, k);
      if (d < best) best = d, roll0 = k <= rot / 2 ? k : k - rot;
    }
  }
  m.prealign_roll_rad = roll0 * 2 * M_PI / rot;
  // Pass 1 (Algorithm 4 line 9, at the pre-aligned roll): per offset, the summed pair differences per
  // blur level.
  std::vector<double> level_sum(static_cast<std::size_t>(n_off) * n_levels, 0.0);
  std::vector<int> level_cnt(static_cast<std::size_t>(n_off) * n_levels, 0);
  std::vector<int> pairs(n_off, 0);
  // fn(new index, base index, matched blur level) for every valid pair at offset index o.
  auto for_pairs = [&](int o, auto&& fn) {
    const int j = j_lo + o;
    const int i0 = std::max(0, -j), i1 = std::min(nn - 1, nb - 1 - j);
    for (int i = i0; i <= i1; ++i)
      if (nw.images[i].valid && base.images[i + j].valid)
        fn(i, i + j, std::max(nw.images[i].level, base.images[i + j].level));
  };
  tbb::parallel_for(tbb::blocked_range<int>(0, n_off, 4), [&](const auto& range) {
    for (int o = range.begin(); o != range.end(); ++o) {
      int candidates = 0;
      for_pairs(o, [&](int, int, int) { ++candidates; });
      if (candidates < min_pairs) continue;
      int valid = 0;
      for_pairs(o, [&](int i, int bi, int l) {
        const double d = indexed_difference(i, bi, l, roll0);
        if (!std::isfinite(d)) return;  // nothing comparable in this pair (Profile: no common rows)
        level_sum[static_cast<std::size_t>(o) * n_levels + l] += d;
        level_cnt[static_cast<std::size_t>(o) * n_levels + l] += 1;
        ++valid;
      });
      pairs[o] = valid;
    }
  });
  // Coarser blur levels give smaller differences for any pair, matched or not. Dividing each pair's
  // difference by the mean difference of all pairs at its level makes the offsets comparable: 1.0 is a
  // typical unrelated pair, and a flat curve at 1.0 means the data do not fix d.
  std::vector<double> background(n_levels, 0.0);
  for (int l = 0; l < n_levels; ++l) {
    double sum = 0.0;
    long cnt = 0;
    for (int o = 0; o < n_off; ++o) {
      sum += level_sum[static_cast<std::size_t>(o) * n_levels + l];
      cnt += level_cnt[static_cast<std::size_t>(o) * n_levels + l];
    }
    background[l] = cnt > 0 && sum > 0 ? sum / double(cnt) : 1.0;
  }
  std::vector<double> score(n_off, kInf);
  for (int o = 0; o < n_off; ++o) {
    if (pairs[o] < min_pairs) continue;
    double acc = 0.0;
    for (int l = 0; l < n_levels; ++l) acc += level_sum[static_cast<std::size_t>(o) * n_levels + l] / background[l];
    score[o] = acc / pairs[o];
  }
  if (config.search == SlideSearch::Joint) {
    // Pass 2: every roll with the same d (the ablation of the decoupling).
    tbb::parallel_for(tbb::blocked_range<int>(0, n_off, 4), [&](const auto& range) {
      for (int o = range.begin(); o != range.end(); ++o) {
        if (pairs[o] < min_pairs) continue;
        for (int k = 1; k < rot; ++k) {
          if (!in_window(k)) continue;
          const int shift = k <= rot / 2 ? k : k - rot;
          double acc = 0.0;
          int valid = 0;
          for_pairs(o, [&](int i, int bi, int l) {
            const double d = indexed_difference(i, bi, l, shift);
            if (std::isfinite(d)) acc += d / background[l], ++valid;
          });
          if (valid >= min_pairs) score[o] = std::min(score[o], acc / valid);
        }
      }
    });
  }

  std::vector<double> selection(n_off, kInf);
  for (int o = 0; o < n_off; ++o)
    if (std::isfinite(score[o])) selection[o] = score[o] + config.overlap_penalty / std::sqrt(double(pairs[o]));
  int best_o = -1;
  for (int o = 0; o < n_off; ++o)
    if (std::isfinite(selection[o]) && (best_o < 0 || selection[o] < selection[best_o])) best_o = o;
  for (int o = 0; o < n_off; ++o)
    if (std::isfinite(score[o])) {
      const int j = j_lo + o;
      m.curve_d_m.push_back(base.first_s_m + j * spacing - nw.first_s_m);
      m.curve_score.push_back(score[o]);
    }
  if (best_o < 0) {
    m.compare_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return m;
  }
  const double separation = config.separation_m > 0 ? config.separation_m : base.max_radius_m;
  const int sep = std::max(1, static_cast<int>(std::ceil(separation / spacing)));
  const std::size_t bins = static_cast<std::size_t>(rot) * rad;

  // One candidate match at offset index o: sub-image d, and theta per group of m matched images
  // (Algorithm 4, lines 11-17), each group summed ("compressed") first.
  auto make_candidate = [&](int o) {
    SlideCandidate c;
    c.offset = j_lo + o;
    c.score = score[o];
    c.selection = selection[o];
    c.overlap_images = static_cast<std::size_t>(pairs[o]);
    const double left = o > 0 ? score[o - 1] : kInf, right = o + 1 < n_off ? score[o + 1] : kInf;
    c.offset_refined = c.offset + parabolic_offset(left, c.score, right);
    c.d_m = base.first_s_m + c.offset_refined * spacing - nw.first_s_m;
    const int j = c.offset;
    const int i0 = std::max(0, -j), i1 = std::min(nn - 1, nb - 1 - j);
    for (int g0 = i0; g0 <= i1; g0 += config.compression) {
      const int g1 = std::min(i1, g0 + config.compression - 1);
      SlideImage xc, yc;
      xc.histogram.assign(bins, 0.0f);
      yc.histogram.assign(bins, 0.0f);
      if (use_intensity) xc.intensity.assign(bins, 0.0f), yc.intensity.assign(bins, 0.0f);
      int count = 0;
      for (int i = g0; i <= g1; ++i) {
        if (!nw.images[i].valid || !base.images[i + j].valid) continue;
        ++count;
        const std::vector<float>& hx = nw.images[i].at_level(base.images[i + j].level);
        const std::vector<float>& hy = base.images[i + j].at_level(nw.images[i].level);
        for (std::size_t b = 0; b < bins; ++b) {
          xc.histogram[b] += hx[b];
          yc.histogram[b] += hy[b];
          if (use_intensity) xc.intensity[b] += nw.images[i].intensity[b], yc.intensity[b] += base.images[i + j].intensity[b];
        }
      }
      if (count == 0) continue;
      std::vector<double> sk(rot, kInf);
      for (int k = 0; k < rot; ++k) {
        if (!in_window(k)) continue;
        sk[k] = pair_difference(xc, yc, k);
        if (!std::isfinite(sk[k])) sk[k] = kInf;
      }
      if (!std::isfinite(*std::min_element(sk.begin(), sk.end()))) continue;
      const int k_best = static_cast<int>(std::min_element(sk.begin(), sk.end()) - sk.begin());
      const double refine = parabolic_offset(sk[(k_best + rot - 1) % rot], sk[k_best], sk[(k_best + 1) % rot]);
      ThetaGroup group;
      group.new_first = static_cast<std::size_t>(g0);
      group.new_last = static_cast<std::size_t>(g1);
      group.theta_rad = wrap_angle((k_best + refine) * 2 * M_PI / rot);
      group.score = sk[k_best] / count;
      c.groups.push_back(group);
    }
    return c;
  };

  // Candidates: the lowest local minima of the selection curve, at least a separation apart.
  std::vector<int> order;
  for (int o = 0; o < n_off; ++o) {
    if (!std::isfinite(selection[o])) continue;
    const bool left_ok = o == 0 || !(selection[o - 1] < selection[o]);
    const bool right_ok = o + 1 == n_off || !(selection[o + 1] < selection[o]);
    if (left_ok && right_ok) order.push_back(o);
  }
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return selection[a] < selection[b]; });
  if (order.empty() || order.front() != best_o) order.insert(order.begin(), best_o);
  std::vector<int> picked;
  for (int o : order) {
    if (static_cast<int>(picked.size()) >= std::max(1, config.candidates)) break;
    bool far = true;
    for (int p : picked) far = far && std::abs(o - p) >= sep;
    if (far) picked.push_back(o);
  }
  for (int o : picked) m.candidates.push_back(make_candidate(o));

  const SlideCandidate& best = m.candidates.front();
  m.found = true;
  m.offset = best.offset;
  m.offset_refined = best.offset_refined;
  m.d_m = best.d_m;
  m.score = best.score;
  m.overlap_images = best.overlap_images;
  m.groups = best.groups;

  // Confidence: the best minimum against the best value at least a separation away.
  double second = kInf;
  for (int o = 0; o < n_off; ++o)
    if (std::abs(o - best_o) >= sep && std::isfinite(selection[o])) second = std::min(second, selection[o]);
  m.selection = selection[best_o];
  m.second_selection = second;
  m.second_score = std::isfinite(second) ? second - (selection[best_o] - m.score) : second;  // on the score's scale
  m.confidence = std::isfinite(second) && second > 0 ? std::clamp(1.0 - selection[best_o] / second, 0.0, 1.0) : 0.0;
  m.ambiguous = m.confidence < config.min_confidence;
  m.compare_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return m;
}

}  // namespace slidemap

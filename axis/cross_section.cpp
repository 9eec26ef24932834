// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/cross_section.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <random>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace slidemap {
namespace {

std::optional<Eigen::Vector3d> circle_from_3(const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                                             const Eigen::Vector2d& c) {
  const double d = 2.0 * (a.x() * (b.y() - c.y()) + b.x() * (c.y() - a.y()) + c.x() * (a.y() - b.y()));
  const double scale = std::max({(b - a).squaredNorm(), (c - a).squaredNorm(), 1e-12});
  if (std::abs(d) < 1e-9 * scale) return std::nullopt;
  const double a2 = a.squaredNorm(), b2 = b.squaredNorm(), c2 = c.squaredNorm();
  const double ux = (a2 * (b.y() - c.y()) + b2 * (c.y() - a.y()) + c2 * (a.y() - b.y())) / d;
  const double uy = (a2 * (c.x() - b.x()) + b2 * (a.x() - c.x()) + c2 * (b.x() - a.x())) / d;
  const Eigen::Vector2d u(ux, uy);
  return Eigen::Vector3d(ux, uy, (a - u).norm());
}

double rect_distance(const Eigen::Vector2d& p, const Eigen::Vector2d& c, const Eigen::Vector2d& h) {
  const double dx = std::abs(p.x() - c.x()) - h.x(), dy = std::abs(p.y() - c.y()) - h.y();
  if (dx <= 0 && dy <= 0) return std::min(-dx, -dy);
  return std::hypot(std::max(dx, 0.0), std::max(dy, 0.0));
}

/// fit_section: how much more of a slice the circle must explain than the rectangle to be chosen.
constexpr double kCircleMargin = 0.15;
/// fit_section: how far below its refined fraction a sampled circle may score.
constexpr double kCircleSampleSlack = 0.2;

std::size_t quantile_rank(std::size_t n, double q) {
  return std::min(n - 1, static_cast<std::size_t>(q * static_cast<double>(n - 1) + 0.5));
}

double quantile(std::vector<double>& v, double q) {
  if (v.empty()) return 0.0;
  const std::size_t k = quantile_rank(v.size(), q);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

/// quantile() at each of `q`, selected in ascending order of rank, each over what the previous
/// selection left above its rank: the same order statistics in less work.
template <std::size_t N>
std::array<double, N> quantiles(std::vector<double>& v, const std::array<double, N>& q) {
  std::array<double, N> out{};
  if (v.empty()) return out;
  std::array<std::size_t, N> rank{}, order{};
  for (std::size_t j = 0; j < N; ++j) rank[j] = quantile_rank(v.size(), q[j]), order[j] = j;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return rank[a] < rank[b]; });
  std::size_t from = 0;
  for (std::size_t j : order) {
    std::nth_element(v.begin() + static_cast<std::ptrdiff_t>(from), v.begin() + static_cast<std::ptrdiff_t>(rank[j]), v.end());
    out[j] = v[rank[j]];
    from = rank[j];
  }
  return out;
}

/// The value of rank k (0-based, ascending; quantile_rank's) of v for a rank near either end: a
/// bounded heap of the k + 1 smallest (or the n - k largest), one pass over v and no copy of it.
double end_rank_value(const std::vector<double>& v, std::size_t k) {
  const std::size_t n = v.size();
  const bool low = k < n / 2;
  const std::size_t keep = low ? k + 1 : n - k;
  std::vector<double> heap;
  heap.reserve(keep);
  // A max-heap of the smallest for the low end, a min-heap of the largest for the high end.
  auto worse = [low](double a, double b) { return low ? a < b : a > b; };
  for (double x : v) {
    if (heap.size() < keep) {
      heap.push_back(x);
      std::push_heap(heap.begin(), heap.end(), worse);
    } else if (worse(x, heap.front())) {
      std::pop_heap(heap.begin(), heap.end(), worse);
      heap.back() = x;
      std::push_heap(heap.begin(), heap.end(), worse);
    }
  }
  return heap.front();
}

/// The dominant peak of a 1D histogram on each side of the median, refined to the mean of its points.
struct Peaks {
  double lo = 0, hi = 0;          ///< refined positions of the two walls
  double n_lo = 0, n_hi = 0;      ///< points in each peak (3-bin window)
};

std::optional<Peaks> side_peaks(const std::vector<double>& x, double bin) {
  // The two end quantiles from bounded heaps (a few points each): the same order statistics as
  // selecting them (that took most of the rectangle fit's time).
  const double lo = end_rank_value(x, quantile_rank(x.size(), 0.002));
  const double hi = end_rank_value(x, quantile_rank(x.size(), 0.998));
  if (!(hi - lo > 4 * bin)) return std::nullopt;
  const int nb = static_cast<int>(std::ceil((hi - lo) / bin)) + 1;
  auto bin_of = [&](double v) { return static_cast<int>(std::floor((v - lo) / bin)); };
  // The values sorted by bin (counting sort, stable): bucket 0 holds those below the bins, 1 .. nb the
  // bins, nb + 1 those above. The median and the peaks' windows below are order statistics of runs of
  // buckets (bin_of is monotone in v), so they are selected there instead of from all of x.
  const std::size_t n = x.size(), buckets = static_cast<std::size_t>(nb) + 2;
  std::vector<int> bucket(n);
  std::vector<std::size_t> start(buckets + 1, 0);
  for (std::size_t m = 0; m < n; ++m) {
    const int b = bin_of(x[m]);
    bucket[m] = b < 0 ? 0 : (b < nb ? b + 1 : nb + 1);
    ++start[static_cast<std::size_t>(bucket[m]) + 1];
  }
  for (std::size_t k = 0; k < buckets; ++k) start[k + 1] += start[k];
  std::vector<double> by_bin(n);
  {
    std::vector<std::size_t> next(start.begin(), start.end() - 1);
    for (std::size_t m = 0; m < n; ++m) by_bin[next[static_cast<std::size_t>(bucket[m])]++] = x[m];
  }
  std::vector<double> h(static_cast<std::size_t>(nb), 0.0);
  for (std::size_t b = 0; b < static_cast<std::size_t>(nb); ++b) h[b] = double(start[b + 2] - start[b + 1]);
  // The median (quantile()'s rank): the bucket that holds its rank, selected among that bucket's values.
  double med = 0.0;
  {
    const std::size_t k = quantile_rank(n, 0.5);
    std::size_t in = 0;
    while (start[in + 1] <= k) ++in;
    std::vector<double> s(by_bin.begin() + static_cast<std::ptrdiff_t>(start[in]),
                          by_bin.begin() + static_cast<std::ptrdiff_t>(start[in + 1]));
    const auto kth = s.begin() + static_cast<std::ptrdiff_t>(k - start[in]);
    std::nth_element(s.begin(), kth, s.end());
    med = *kth;
  }
  std::vector<double> hs(h.size(), 0.0);  // 3-bin box smoothing so a wall split over two bins counts whole
  for (int b = 0; b < nb; ++b)
    for (int d = -1; d <= 1; ++d)
      if (b + d >= 0 && b + d < nb) hs[static_cast<std::size_t>(b)] += h[static_cast<std::size_t>(b + d)];
  int best_lo = -1, best_hi = -1;
  for (int b = 0; b < nb; ++b) {
    const double centre = lo + (b + 0.5) * bin;
    if (centre < med && (best_lo < 0 || hs[static_cast<std::size_t>(b)] > hs[static_cast<std::size_t>(best_lo)])) best_lo = b;
    if (centre > med && (best_hi < 0 || hs[static_cast<std::size_t>(b)] >= hs[static_cast<std::size_t>(best_hi)])) best_hi = b;
  }
  if (best_lo < 0 || best_hi < 0) return std::nullopt;
  // The hull is the outer boundary of the free space and clutter (a cable on the wall, boards on the
  // floor, posts) lies inside it: take the outermost local peak holding at least 30% of the side's
  // largest, not the largest itself.
  auto local_max = [&](int b) {
    const double v = hs[static_cast<std::size_t>(b)];
    return (b == 0 || v >= hs[static_cast<std::size_t>(b - 1)]) && (b + 1 == nb || v >= hs[static_cast<std::size_t>(b + 1)]);
  };
  for (int b = 0; b < best_lo; ++b)
    if (local_max(b) && hs[static_cast<std::size_t>(b)] >= 0.3 * hs[static_cast<std::size_t>(best_lo)]) {
      best_lo = b;
      break;
    }
  for (int b = nb - 1; b > best_hi; --b)
    if (local_max(b) && hs[static_cast<std::size_t>(b)] >= 0.3 * hs[static_cast<std::size_t>(best_hi)]) {
      best_hi = b;
      break;
    }
  if (best_lo < 0 || best_hi < 0) return std::nullopt;
  // Refine to the median of the points near the peak, re-centred twice: the median ignores the few
  // floor points that reach into a wall's bin, which would pull a mean inwards.
  auto refine = [&](int b) {
    // The smoothed peak may sit one bin off the wall: start from the raw maximum next to it.
    int braw = b;
    for (int d = -1; d <= 1; ++d)
      if (b + d >= 0 && b + d < nb && h[static_cast<std::size_t>(b + d)] > h[static_cast<std::size_t>(braw)]) braw = b + d;
    double c = lo + (braw + 0.5) * bin;
    // Each step's centre is a point of its window, so every window lies within 2 + 1.5 + 1.5 bins of
    // the first centre: the points there are gathered once, from the buckets that can hold them.
    const double reach = 5.5 * bin;
    auto bucket_of = [&](double v) {
      const int q = bin_of(v);
      return static_cast<std::size_t>(q < 0 ? 0 : (q < nb ? q + 1 : nb + 1));
    };
    // One bucket more on each side: the window's bounds are rounded, the test below is exact.
    const std::size_t first = bucket_of(c - reach), last = std::min(bucket_of(c + reach) + 1, buckets - 1);
    std::vector<double> pool;
    for (std::size_t m = start[first > 0 ? first - 1 : 0], e = start[last + 1]; m < e; ++m)
      if (std::abs(by_bin[m] - c) <= reach) pool.push_back(by_bin[m]);
    for (int it = 0; it < 3; ++it) {
      std::vector<double> near;
      for (double v : pool)
        if (std::abs(v - c) <= (it == 0 ? 2.0 : 1.5) * bin) near.push_back(v);
      if (near.empty()) break;
      c = quantile(near, 0.5);
    }
    return c;
  };
  return Peaks{refine(best_lo), refine(best_hi), hs[static_cast<std::size_t>(best_lo)], hs[static_cast<std::size_t>(best_hi)]};
}

/// With a typical half size: a wall pair whose spacing is off by more than 15% has one wrong wall (a
/// missing ceiling above the scanner, the duct taken for it): keep the stronger wall and place the
/// centre a typical half size from it.
double centre_with_prior(const Peaks& p, std::optional<double> typical_half, double* half) {
  *half = 0.5 * (p.hi - p.lo);
  if (!typical_half || std::abs(*half - *typical_half) <= 0.15 * *typical_half) return 0.5 * (p.lo + p.hi);
  *half = *typical_half;
  return p.n_lo >= p.n_hi ? p.lo + *typical_half : p.hi - *typical_half;
}

void finish_fit(SectionFit& f, const std::vector<Eigen::Vector2d>& pts, double threshold) {
  std::vector<Eigen::Vector2d> in;
  for (const auto& p : pts) {
    const double d = f.model == SectionModel::circle ? std::abs((p - f.centre).norm() - f.radius_m)
                                                     : rect_distance(p, f.centre, f.half_size_m);
    if (d <= threshold) in.push_back(p);
  }
  f.inliers = in.size();
  f.inlier_fraction = pts.empty() ? 0.0 : static_cast<double>(in.size()) / static_cast<double>(pts.size());
  f.coverage = angular_coverage(in, f.centre, 36);
}

}  // namespace

namespace detail {
/// The points m in [begin, end) of (xs, ys) with |(x - cx, y - cy).norm() - r| <= t, counted as that
/// expression counts them, without its square root: squared distances are compared with the ring's
/// bounds narrowed and widened by a margin far above the rounding of either form, and the few blocks
/// where the two disagree (a point on the boundary) are counted by the expression itself. With
/// `stop_at`: counting ends early once `count + left <= stop_at` at a block's start (the count can no
/// longer exceed stop_at), as a caller that only asks "more than stop_at?" needs.
std::size_t count_ring_inliers(const std::vector<double>& xs, const std::vector<double>& ys, std::size_t begin,
                               std::size_t end, double cx, double cy, double r, double t,
                               std::size_t stop_at) {
  const double margin = 1e-9 * (r + t);
  auto sq_lo = [](double v) { return v > 0 ? v * v : 0.0; };
  // Inside the narrowed ring: surely an inlier. Outside the widened ring: surely not.
  const double in_lo = sq_lo(r - t + margin), in_hi = (r + t - margin) * (r + t - margin);
  const double out_lo = sq_lo(r - t - margin), out_hi = (r + t + margin) * (r + t + margin);
  constexpr std::size_t kBlock = 16;
  std::size_t count = 0;
  for (std::size_t b = begin; b < end; b += kBlock) {
    if (stop_at > 0 && count + (end - b) <= stop_at) break;
    const std::size_t e = std::min(end, b + kBlock);
    std::size_t in = 0, maybe = 0, m = b;
#if defined(__SSE2__)
    // Two points at a time, the same IEEE operations as the loop below (the compiler leaves it scalar).
    {
      const __m128d vcx = _mm_set1_pd(cx), vcy = _mm_set1_pd(cy);
      const __m128d vil = _mm_set1_pd(in_lo), vih = _mm_set1_pd(in_hi);
      const __m128d vol = _mm_set1_pd(out_lo), voh = _mm_set1_pd(out_hi);
      __m128i cin = _mm_setzero_si128(), cmaybe = _mm_setzero_si128();
      for (; m + 2 <= e; m += 2) {
        const __m128d dx = _mm_sub_pd(_mm_loadu_pd(xs.data() + m), vcx);
        const __m128d dy = _mm_sub_pd(_mm_loadu_pd(ys.data() + m), vcy);
        const __m128d d2 = _mm_add_pd(_mm_mul_pd(dx, dx), _mm_mul_pd(dy, dy));
        // All-ones lanes where the test holds: subtracting them counts.
        cin = _mm_sub_epi64(cin, _mm_castpd_si128(_mm_and_pd(_mm_cmpge_pd(d2, vil), _mm_cmple_pd(d2, vih))));
        cmaybe = _mm_sub_epi64(cmaybe, _mm_castpd_si128(_mm_and_pd(_mm_cmpge_pd(d2, vol), _mm_cmple_pd(d2, voh))));
      }
      alignas(16) std::int64_t lanes[4];
      _mm_store_si128(reinterpret_cast<__m128i*>(lanes), cin);
      _mm_store_si128(reinterpret_cast<__m128i*>(lanes + 2), cmaybe);
      in = static_cast<std::size_t>(lanes[0] + lanes[1]);
      maybe = static_cast<std::size_t>(lanes[2] + lanes[3]);
    }
#endif
    for (; m < e; ++m) {
      const double dx = xs[m] - cx, dy = ys[m] - cy, d2 = dx * dx + dy * dy;
      in += (d2 >= in_lo) & (d2 <= in_hi);
      maybe += (d2 >= out_lo) & (d2 <= out_hi);
    }
    if (in == maybe) {
      count += in;
      continue;
    }
    for (std::size_t k = b; k < e; ++k)
      count += std::abs(Eigen::Vector2d(xs[k] - cx, ys[k] - cy).norm() - r) <= t;
  }
  return count;
}

}  // namespace detail

double angular_coverage(const std::vector<Eigen::Vector2d>& pts, const Eigen::Vector2d& centre, int sectors) {
  if (sectors < 1) return 0.0;
  std::vector<char> hit(static_cast<std::size_t>(sectors), 0);
  for (const auto& p : pts) {
    const Eigen::Vector2d d = p - centre;
    if (d.squaredNorm() == 0) continue;
    const double a = std::atan2(d.y(), d.x()) + M_PI;
    hit[static_cast<std::size_t>(std::min(sectors - 1, static_cast<int>(a / (2 * M_PI) * sectors)))] = 1;
  }
  return static_cast<double>(std::count(hit.begin(), hit.end(), 1)) / sectors;
}

Eigen::Vector2d robust_midrange(const std::vector<Eigen::Vector2d>& pts, double trim) {
  if (pts.empty()) return Eigen::Vector2d::Zero();
  std::vector<double> x, y;
  x.reserve(pts.size());
  y.reserve(pts.size());
  for (const auto& p : pts) x.push_back(p.x()), y.push_back(p.y());
  const auto [x0, x1] = quantiles<2>(x, {trim, 1 - trim});
  const auto [y0, y1] = quantiles<2>(y, {trim, 1 - trim});
  return Eigen::Vector2d(0.5 * (x0 + x1), 0.5 * (y0 + y1));
}

std::optional<SectionFit> fit_circle_ransac(const std::vector<Eigen::Vector2d>& pts, double threshold,
                                            double min_radius, double max_radius, int iterations,
                                            std::uint32_t seed, double min_fraction) {
  const std::size_t n = pts.size();
  if (n < 10 || !(threshold > 0)) return std::nullopt;
  std::mt19937 rng(seed);
  std::uniform_int_distribution<std::size_t> pick(0, n - 1);
  // Score on an even subsample: the inlier count of a few hundred points ranks hypotheses well enough.
  // The subsample is laid out as coordinate arrays for count_ring_inliers.
  const std::size_t stride = std::max<std::size_t>(1, n / 600);
  std::vector<double> sx, sy;
  for (std::size_t m = 0; m < n; m += stride) sx.push_back(pts[m].x()), sy.push_back(pts[m].y());
  std::optional<Eigen::Vector3d> best;
  std::size_t best_score = 0;
  // Iterations needed so that a circle with inlier fraction e is drawn from three of its inliers at
  // least once with probability kCircleConfidence: log(1 - p) / log(1 - e^3).
  auto needed = [](double e) { return std::log(1.0 - kCircleConfidence) / std::log1p(-e * e * e); };
  const double limit = min_fraction > 0.0 && min_fraction < 1.0 ? needed(min_fraction) : double(iterations);
  for (int it = 0; it < iterations && double(it) < limit; ++it) {
    const std::size_t i = pick(rng), j = pick(rng), k = pick(rng);
    if (i == j || j == k || i == k) continue;
    const auto c = circle_from_3(pts[i], pts[j], pts[k]);
    if (!c || (*c)(2) < min_radius || (*c)(2) > max_radius) continue;
    // Scored until it can no longer beat the best (the same choice, sooner).
    const std::size_t score =
        detail::count_ring_inliers(sx, sy, 0, sx.size(), (*c)(0), (*c)(1), (*c)(2), threshold, best_score);
    if (score > best_score) best_score = score, best = c;
  }
  if (!best) return std::nullopt;
  if (min_fraction > 0.0 && min_fraction < 1.0) {
    // A circle that holds less than min_fraction of the points before its refinement is of no use to
    // the caller either: the refinement (10 passes over every point) is skipped.
    std::vector<double> ax(n), ay(n);
    for (std::size_t m = 0; m < n; ++m) ax[m] = pts[m].x(), ay[m] = pts[m].y();
    const std::size_t in = detail::count_ring_inliers(ax, ay, 0, n, (*best)(0), (*best)(1), (*best)(2), threshold);
    if (double(in) < min_fraction * double(n)) return std::nullopt;
  }
  // Gauss-Newton on the geometric distance over the current inliers; inliers re-selected each step.
  Eigen::Vector3d q = *best;
  for (int it = 0; it < 10; ++it) {
    Eigen::Matrix3d JtJ = Eigen::Matrix3d::Zero();
    Eigen::Vector3d Jte = Eigen::Vector3d::Zero();
    std::size_t used = 0;
    for (const auto& p : pts) {
      const Eigen::Vector2d d = p - q.head<2>();
      const double r = d.norm();
      if (r < 1e-9) continue;
      const double e = r - q(2);
      if (std::abs(e) > threshold) continue;
      const Eigen::Vector3d J(-d.x() / r, -d.y() / r, -1.0);
      JtJ += J * J.transpose();
      Jte += J * e;
      ++used;
    }
    if (used < 5) break;
    const Eigen::Vector3d step = JtJ.ldlt().solve(-Jte);
    if (!step.allFinite()) break;
    q += step;
    if (step.norm() < 1e-6 * std::max(1.0, q(2))) break;
  }
  if (q(2) < min_radius || q(2) > max_radius || !q.allFinite()) return std::nullopt;
  SectionFit f;
  f.model = SectionModel::circle;
  f.centre = q.head<2>();
  f.radius_m = q(2);
  finish_fit(f, pts, threshold);
  return f;
}

std::optional<SectionFit> fit_rectangle(const std::vector<Eigen::Vector2d>& pts, double threshold,
                                        const std::optional<Eigen::Vector2d>& typical_half) {
  if (pts.size() < 10 || !(threshold > 0)) return std::nullopt;
  std::vector<double> x, y;
  x.reserve(pts.size());
  y.reserve(pts.size());
  for (const auto& p : pts) x.push_back(p.x()), y.push_back(p.y());
  const auto px = side_peaks(x, threshold), py = side_peaks(y, threshold);
  if (!px || !py) return std::nullopt;
  SectionFit f;
  f.model = SectionModel::rectangle;
  double hx = 0, hy = 0;
  const double cx = centre_with_prior(*px, typical_half ? std::optional<double>(typical_half->x()) : std::nullopt, &hx);
  const double cy = centre_with_prior(*py, typical_half ? std::optional<double>(typical_half->y()) : std::nullopt, &hy);
  f.centre = Eigen::Vector2d(cx, cy);
  f.half_size_m = Eigen::Vector2d(hx, hy);
  if (typical_half) {
    f.sides_from_prior = (hx == typical_half->x() && std::abs(0.5 * (px->hi - px->lo) - hx) > 0.15 * hx) +
                         (hy == typical_half->y() && std::abs(0.5 * (py->hi - py->lo) - hy) > 0.15 * hy);
  }
  f.radius_m = 0.5 * f.half_size_m.norm();
  finish_fit(f, pts, threshold);
  return f;
}

std::optional<SectionFit> fit_section(const std::vector<Eigen::Vector2d>& pts, double threshold,
                                      double min_radius, double max_radius,
                                      const std::optional<Eigen::Vector2d>& typical_half) {
  const auto rect = fit_rectangle(pts, threshold, typical_half);
  // The circle is only chosen when it explains kCircleMargin more of the slice than the rectangle, so
  // the sampling need only be sure not to miss such a circle (kCircleSampleSlack below that, as a
  // circle through three inliers holds fewer points than the refined one).
  const double min_fraction = rect ? std::max(0.0, rect->inlier_fraction + kCircleMargin - kCircleSampleSlack) : 0.0;
  const auto circ = fit_circle_ransac(pts, threshold, min_radius, max_radius, 200, 1, min_fraction);
  if (!rect) return circ;
  if (!circ) return rect;
  // The rectangle's centre is the bounding centre (right for rectangles, arches and circles alike); the
  // circle wins only when it explains clearly more of the slice (a round tunnel with part of the hull
  // missing, where extents are one-sided).
  return circ->inlier_fraction > rect->inlier_fraction + kCircleMargin ? circ : rect;
}

}  // namespace slidemap

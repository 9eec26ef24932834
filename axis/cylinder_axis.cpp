// SPDX-License-Identifier: GPL-3.0-or-later
// The only translation unit that includes CGAL's shape detection and point set processing (slow to
// compile): keep it that way.
#include "axis/cylinder_axis.hpp"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Random.h>
#include <CGAL/Shape_detection/Efficient_RANSAC.h>
#include <CGAL/jet_estimate_normals.h>
#include <CGAL/property_map.h>
#include <Eigen/Eigenvalues>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "axis/major_bins.hpp"
#include "axis/station_refine.hpp"
#include "geometry/box_search.hpp"
#include "geometry/error.hpp"

namespace slidemap {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Pwn = std::pair<Kernel::Point_3, Kernel::Vector_3>;
using PointMap = CGAL::First_of_pair_property_map<Pwn>;
using NormalMap = CGAL::Second_of_pair_property_map<Pwn>;
using Traits = CGAL::Shape_detection::Efficient_RANSAC_traits<Kernel, std::vector<Pwn>, PointMap, NormalMap>;
using Ransac = CGAL::Shape_detection::Efficient_RANSAC<Traits>;
using CgalCylinder = CGAL::Shape_detection::Cylinder<Traits>;
using CgalPlane = CGAL::Shape_detection::Plane<Traits>;

Eigen::Vector3d to_eigen(const Kernel::Vector_3& v) { return {v.x(), v.y(), v.z()}; }
Eigen::Vector3d to_eigen(const Kernel::Point_3& p) { return {p.x(), p.y(), p.z()}; }

/// Efficient_RANSAC keeps the cylinder of its minimal sample (two points and normals). Refit it on its
/// assigned points: the direction is the pole of their normals' great circle (least eigenvector of
/// sum n n^T), then a geometric circle fit (Gauss-Newton) in the plane normal to it. Returns a point on
/// the refined axis, its direction and radius.
struct CylinderFit {
  Eigen::Vector3d point, direction;
  double radius;
};
CylinderFit refine_cylinder(const std::vector<Pwn>& seg, const std::vector<std::size_t>& idx, CylinderFit c,
                            const Eigen::Vector3d& lateral) {
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (std::size_t i : idx) {
    const Eigen::Vector3d n = to_eigen(seg[i].second).normalized();
    if (n.allFinite()) S += n * n.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(S);
  Eigen::Vector3d d = eig.eigenvectors().col(0);
  if (d.dot(c.direction) < 0) d = -d;
  if (d.allFinite() && d.dot(c.direction) > 0.9) c.direction = d;
  const Eigen::Vector3d u = (lateral - lateral.dot(c.direction) * c.direction).normalized();
  const Eigen::Vector3d v = c.direction.cross(u);
  std::vector<Eigen::Vector2d> q;
  q.reserve(idx.size());
  for (std::size_t i : idx) {
    const Eigen::Vector3d e = to_eigen(seg[i].first) - c.point;
    q.emplace_back(e.dot(u), e.dot(v));
  }
  Eigen::Vector3d x(0, 0, c.radius);  // circle centre (in u, v about c.point) and radius
  for (int it = 0; it < 10; ++it) {
    Eigen::Matrix3d JtJ = Eigen::Matrix3d::Zero();
    Eigen::Vector3d Jte = Eigen::Vector3d::Zero();
    for (const auto& p : q) {
      const Eigen::Vector2d e = p - x.head<2>();
      const double rr = e.norm();
      if (rr < 1e-9) continue;
      const Eigen::Vector3d J(-e.x() / rr, -e.y() / rr, -1.0);
      JtJ += J * J.transpose();
      Jte += J * (rr - x(2));
    }
    const Eigen::Vector3d step = JtJ.ldlt().solve(-Jte);
    if (!step.allFinite()) break;
    x += step;
    if (step.norm() < 1e-7) break;
  }
  if (x.allFinite()) {
    c.point += x(0) * u + x(1) * v;
    c.radius = x(2);
  }
  return c;
}

/// Share of 36 sectors about the cylinder's axis that hold its points.
double angular_coverage_about(const std::vector<Pwn>& seg, const std::vector<std::size_t>& idx, const CylinderFit& c) {
  const Eigen::Vector3d u = c.direction.unitOrthogonal(), v = c.direction.cross(u);
  std::vector<char> hit(36, 0);
  for (std::size_t i : idx) {
    const Eigen::Vector3d e = to_eigen(seg[i].first) - c.point;
    const double a = std::atan2(e.dot(v), e.dot(u)) + M_PI;
    hit[static_cast<std::size_t>(std::min(35, static_cast<int>(a / (2 * M_PI) * 36)))] = 1;
  }
  return static_cast<double>(std::count(hit.begin(), hit.end(), 1)) / 36.0;
}

/// Normal of the least-squares plane through the points.
Eigen::Vector3d pca_normal(const std::vector<Pwn>& seg, const std::vector<std::size_t>& idx) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::size_t i : idx) mean += to_eigen(seg[i].first);
  mean /= static_cast<double>(idx.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (std::size_t i : idx) {
    const Eigen::Vector3d d = to_eigen(seg[i].first) - mean;
    C += d * d.transpose();
  }
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(C).eigenvectors().col(0);
}

struct PlaneShape {
  Eigen::Vector2d n;   ///< unit normal in the station's (lateral, gravity) plane
  double offset;       ///< signed distance of the plane from the station origin along n (m)
  std::size_t points;
};

/// Centre offset (in the station plane) from planes parallel to the tangent: midway between the
/// strongest pair of opposite planes, and between a second, non-parallel pair if there is one.
struct PlaneCentre {
  Eigen::Vector2d centre;
  std::size_t points;
  bool both_pairs;  ///< two non-parallel pairs fixed the centre; one pair fixes it along its normal only
};
std::optional<PlaneCentre> centre_from_planes(std::vector<PlaneShape> planes, double min_gap) {
  // Orient each normal so the origin (the current centre estimate) lies on its positive side.
  for (auto& p : planes)
    if (p.offset > 0) p.n = -p.n, p.offset = -p.offset;
  struct Pair {
    Eigen::Vector2d n;
    double mid;
    std::size_t points;
  };
  std::vector<Pair> pairs;
  for (std::size_t i = 0; i < planes.size(); ++i)
    for (std::size_t j = i + 1; j < planes.size(); ++j) {
      const double c = planes[i].n.dot(planes[j].n);
      if (c > -std::cos(10.0 * M_PI / 180.0)) continue;  // opposite walls face each other
      const Eigen::Vector2d n = (planes[i].n - planes[j].n).normalized();
      // Along n, plane i sits at offset_i, plane j at -offset_j.
      const double mid = 0.5 * (planes[i].offset - planes[j].offset);
      // Opposite walls of a tunnel are at least a radius apart (clutter planes such as a duct's face
      // or a board's edge are close to a wall), and at most four.
      const double gap = -(planes[i].offset + planes[j].offset);
      if (gap < min_gap || gap > 4.0 * min_gap) continue;  // nor more than a side passage's far wall away
      pairs.push_back({n, mid, planes[i].points + planes[j].points});
    }
  if (pairs.empty()) return std::nullopt;
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.points > b.points; });
  const Pair& a = pairs[0];
  for (std::size_t k = 1; k < pairs.size(); ++k) {
    const Pair& b = pairs[k];
    if (std::abs(a.n.dot(b.n)) > std::cos(45.0 * M_PI / 180.0)) continue;  // the same walls again
    Eigen::Matrix2d A;
    A << a.n.transpose(), b.n.transpose();
    return PlaneCentre{A.inverse() * Eigen::Vector2d(a.mid, b.mid), a.points + b.points, true};
  }
  return PlaneCentre{a.mid * a.n, a.points, false};
}

}  // namespace

AxisResult detect_axis_cylinder(const PointCloud& cloud, const CylinderAxisConfig& cfg) {
  for (const auto& [v, name] : {std::pair{cfg.station_spacing_m, "cylinder.station_spacing_m"},
                                {cfg.segment_length_m, "cylinder.segment_length_m"},
                                {cfg.epsilon_m, "cylinder.epsilon_m"},
                                {cfg.voxel_m, "cylinder.voxel_m"},
                                {cfg.smoothing_m, "cylinder.smoothing_m"}})
    if (v && !(*v > 0)) throw Error(name, "must be > 0");
  if (cfg.jet_neighbours < 6) throw Error("cylinder.jet_neighbours", "must be >= 6 (a degree-2 jet)");
  for (const auto& [v, name] : {std::pair{cfg.normal_threshold, "cylinder.normal_threshold"},
                                {cfg.probability, "cylinder.probability"},
                                {cfg.min_shape_share, "cylinder.min_shape_share"}})
    if (!(v > 0 && v < 1)) throw Error(name, "must be in (0, 1)");
  if (!(cfg.max_tilt_deg > 0 && cfg.max_tilt_deg < 60)) throw Error("cylinder.max_tilt_deg", "must be in (0, 60)");
  if (cfg.iterations < 1) throw Error("cylinder.iterations", "must be >= 1");
  return detail::run_detector(
      cloud, cfg.assess,
      [&](const PointCloud& working, const SceneScale& scale, double voxel, std::string& msg)
          -> std::optional<std::vector<Eigen::Vector3d>> {
        const double r = scale.radius_m;
        const double spacing = cfg.station_spacing_m ? *cfg.station_spacing_m : r / 2.0;
        const double seg_len = cfg.segment_length_m ? *cfg.segment_length_m : r;
        const double eps = cfg.epsilon_m ? *cfg.epsilon_m : std::max(voxel, r / 50.0);
        auto curve = detail::projection_curve(working, ProjectionAxisConfig{}, msg);
        if (!curve) return std::nullopt;
        // Shapes need far fewer points than slices: a coarser cloud keeps the jet fits (the cost here)
        // affordable. Jet normals (Cazals & Pouget), once per cloud.
        double shape_voxel = 0;
        const PointCloud coarse =
            working_cloud(working, scale, cfg.voxel_m ? *cfg.voxel_m : 2.0 * voxel, &shape_voxel);
        std::vector<Pwn> pwn(coarse.size());
        for (std::size_t i = 0; i < coarse.size(); ++i) {
          const Eigen::Vector3f& p = coarse.points[i];
          pwn[i].first = Kernel::Point_3(p.x(), p.y(), p.z());
        }
        CGAL::jet_estimate_normals<CGAL::Parallel_if_available_tag>(
            pwn, static_cast<unsigned int>(cfg.jet_neighbours),
            CGAL::parameters::point_map(PointMap()).normal_map(NormalMap()));
        const BoxSearch search(coarse.points);
        const double cos_tilt = std::cos(cfg.max_tilt_deg * M_PI / 180.0);
        const double sin_tilt = std::sin(cfg.max_tilt_deg * M_PI / 180.0);
        detail::StationRefineConfig rc;
        rc.spacing_m = spacing;
        rc.smoothing_m = cfg.smoothing_m ? *cfg.smoothing_m : r;
        rc.iterations = cfg.iterations;
        rc.stop_shift_m = eps / 20.0;
        rc.gravity = cfg.assess.gravity;
        auto fitter = [&](const NaturalAxis& axis, int) {
          const int n = static_cast<int>(axis.size());
          std::vector<detail::StationCentre> out(static_cast<std::size_t>(n));
          tbb::parallel_for(0, n, [&](int k) {
            const AxisFrame f = axis.frame_at(axis.arc_length()[static_cast<std::size_t>(k)]);
            auto& o = out[static_cast<std::size_t>(k)];
            o.centre = f.origin;
            OrientedBox box;
            box.center = f.origin;
            box.rotation = f.rotation();
            box.half_extent_m = Eigen::Vector3d(3.0 * r, 3.0 * r, 0.5 * seg_len);
            const std::vector<std::size_t> idx = search.query(box);
            if (idx.size() < 50) return;
            // An even subsample bounds the RANSAC cost; a segment's shapes need far fewer points.
            std::vector<Pwn> seg;
            const std::size_t stride = std::max<std::size_t>(1, idx.size() / 2000);
            for (std::size_t j = 0; j < idx.size(); j += stride) seg.push_back(pwn[idx[j]]);
            // Deterministic: CGAL's shape detection draws from the thread's default random generator.
            CGAL::get_default_random() = CGAL::Random(static_cast<unsigned int>(cfg.seed + static_cast<std::uint32_t>(k)));
            Ransac ransac;
            ransac.set_input(seg);
            ransac.add_shape_factory<CgalCylinder>();
            if (cfg.planes) ransac.add_shape_factory<CgalPlane>();
            Ransac::Parameters par;
            par.probability = cfg.probability;
            par.min_points = std::max<std::size_t>(30, static_cast<std::size_t>(cfg.min_shape_share * static_cast<double>(seg.size())));
            par.epsilon = eps;
            par.cluster_epsilon = 3.0 * shape_voxel;
            par.normal_threshold = cfg.normal_threshold;
            if (!ransac.detect(par)) return;
            std::optional<Eigen::Vector2d> cyl_centre;
            std::size_t cyl_points = 0;
            std::vector<PlaneShape> planes;
            auto add_plane = [&](const Eigen::Vector3d& nn, const std::vector<std::size_t>& members) {
              if (std::abs(nn.dot(f.tangent)) > sin_tilt) return;  // end faces, timber sets, steps: not walls
              Eigen::Vector2d n2(nn.dot(f.lateral), nn.dot(f.gravity_ref));
              if (n2.norm() < 1e-6) return;
              n2.normalize();
              double off = 0;
              for (std::size_t i : members) {
                const Eigen::Vector3d q = to_eigen(seg[i].first) - f.origin;
                off += Eigen::Vector2d(q.dot(f.lateral), q.dot(f.gravity_ref)).dot(n2);
              }
              planes.push_back({n2, off / static_cast<double>(members.size()), members.size()});
            };
            for (const auto& shape : ransac.shapes()) {
              const std::size_t np = shape->indices_of_assigned_points().size();
              const auto* c = dynamic_cast<const CgalCylinder*>(shape.get());
              if (c && c->radius() > 3.0 * r) {
                // A cylinder much wider than the tunnel is a flat wall that won the score against the
                // plane hypotheses: use it as the plane through its points.
                add_plane(pca_normal(seg, shape->indices_of_assigned_points()), shape->indices_of_assigned_points());
                continue;
              }
              if (c) {
                Eigen::Vector3d d = to_eigen(c->axis().to_vector()).normalized();
                if (d.dot(f.tangent) < 0) d = -d;
                if (d.dot(f.tangent) < cos_tilt || c->radius() < 0.3 * r || c->radius() > 3.0 * r) continue;
                if (np <= cyl_points) continue;
                const CylinderFit fit = refine_cylinder(seg, shape->indices_of_assigned_points(),
                                                        {to_eigen(c->axis().point(0)), d, c->radius()}, f.lateral);
                const Eigen::Vector3d a = fit.point;
                d = fit.direction;
                if (d.dot(f.tangent) < cos_tilt || fit.radius < 0.3 * r || fit.radius > 3.0 * r) continue;
                // A bore surrounds its axis: a large cylinder laid against one flat wall does not.
                if (angular_coverage_about(seg, shape->indices_of_assigned_points(), fit) < 0.5) continue;
                // Where the cylinder's axis crosses the station's normal plane.
                const Eigen::Vector3d x = a + d * ((f.origin - a).dot(f.tangent) / d.dot(f.tangent));
                const Eigen::Vector3d e = x - f.origin;
                cyl_centre = Eigen::Vector2d(e.dot(f.lateral), e.dot(f.gravity_ref));
                cyl_points = np;
              } else if (const auto* p = dynamic_cast<const CgalPlane*>(shape.get())) {
                add_plane(to_eigen(p->plane_normal()).normalized(), shape->indices_of_assigned_points());
              }
            }
            const double total = static_cast<double>(seg.size());
            // The segment was cut about the current estimate, which is within a fraction of a radius of
            // the centre: a shape that moves it further explains something else (a side passage).
            auto plausible = [&](const Eigen::Vector2d& c) { return c.norm() < 0.5 * r; };
            if (cyl_centre && !plausible(*cyl_centre)) cyl_centre.reset();
            auto from_planes = centre_from_planes(planes, r);
            if (from_planes && !plausible(from_planes->centre)) from_planes.reset();
            if (cyl_centre && (!from_planes || cyl_points >= from_planes->points)) {
              o.centre = f.origin + cyl_centre->x() * f.lateral + cyl_centre->y() * f.gravity_ref;
              o.weight = static_cast<double>(cyl_points) / total;
            } else if (from_planes) {
              o.centre = f.origin + from_planes->centre.x() * f.lateral + from_planes->centre.y() * f.gravity_ref;
              o.weight = static_cast<double>(from_planes->points) / total * (from_planes->both_pairs ? 1.0 : 0.5);
            }
          });
          return out;
        };
        return detail::refine_by_stations(std::move(*curve), rc, fitter, msg);
      });
}

}  // namespace slidemap

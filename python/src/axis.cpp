// SPDX-License-Identifier: GPL-3.0-or-later
// detect_axis (axis/detect_axis.hpp), the AxisResult it returns, slide_images
// (registration/slide_image.hpp) and axis_distance (axis/natural_axis.hpp).
#include "axis/detect_axis.hpp"

#include "common.hpp"
#include "geometry/error.hpp"
#include "registration/slide_image.hpp"

namespace slidemap::python {

namespace {

NaturalAxis axis_from_rows(const py::handle& curve, const char* what) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(curve);
  if (!a || a.ndim() != 2 || a.shape(1) != 3) throw Error(what, "expected an (M, 3) array of axis points");
  std::vector<Eigen::Vector3d> pts(static_cast<std::size_t>(a.shape(0)));
  for (std::size_t i = 0; i < pts.size(); ++i) pts[i] = {a.at(i, 0), a.at(i, 1), a.at(i, 2)};
  return NaturalAxis(std::move(pts));
}

py::dict slide_images_dict(const SlideImageSet& set) {
  const std::size_t n = set.images.size();
  const py::ssize_t rot = set.rot_bins, rad = set.rad_bins;
  // The library's layout is [rot][rad]; the array is boxes x r x theta (rows r, columns theta).
  py::array_t<float> images({static_cast<py::ssize_t>(n), rad, rot});
  auto im = images.mutable_unchecked<3>();
  bool with_intensity = false;
  for (const auto& s : set.images) with_intensity |= !s.intensity.empty();
  py::array_t<float> intensity({with_intensity ? static_cast<py::ssize_t>(n) : 0, rad, rot});
  auto in = intensity.mutable_unchecked<3>();
  py::array_t<double> s_m(static_cast<py::ssize_t>(n));
  py::array_t<bool> valid(static_cast<py::ssize_t>(n));
  py::array_t<std::uint64_t> count(static_cast<py::ssize_t>(n));
  py::array_t<int> level(static_cast<py::ssize_t>(n));
  for (std::size_t b = 0; b < n; ++b) {
    const SlideImage& s = set.images[b];
    const auto ib = static_cast<py::ssize_t>(b);
    s_m.mutable_at(ib) = s.s_m;
    valid.mutable_at(ib) = s.valid;
    count.mutable_at(ib) = s.point_count;
    level.mutable_at(ib) = s.level;
    for (py::ssize_t t = 0; t < rot; ++t)
      for (py::ssize_t r = 0; r < rad; ++r) {
        const auto k = static_cast<std::size_t>(t * rad + r);
        im(ib, r, t) = k < s.histogram.size() ? s.histogram[k] : 0.0f;
        if (with_intensity) in(ib, r, t) = k < s.intensity.size() ? s.intensity[k] : 0.0f;
      }
  }
  py::dict d;
  d["images"] = images;
  d["intensity"] = with_intensity ? py::object(intensity) : py::object(py::none());
  d["s_m"] = s_m;
  d["valid"] = valid;
  d["point_count"] = count;
  d["level"] = level;
  d["axis_curve"] = rows3(set.axis.points());
  std::vector<Eigen::Vector3d> centres, tangents, gravity;
  for (const SlideImage& s : set.images) {
    const AxisFrame f = set.axis.frame_at(s.s_m);
    centres.push_back(f.origin);
    tangents.push_back(f.tangent);
    gravity.push_back(f.gravity_ref);
  }
  d["centres"] = rows3(centres);
  d["tangents"] = rows3(tangents);
  d["gravity_refs"] = rows3(gravity);
  d["rot_bins"] = set.rot_bins;
  d["rad_bins"] = set.rad_bins;
  d["box_spacing_m"] = set.box_spacing_m;
  d["box_length_m"] = set.box_length_m;
  d["max_radius_m"] = set.max_radius_m;
  d["first_s_m"] = set.first_s_m;
  d["build_ms"] = set.build_ms;
  return d;
}

}  // namespace

void bind_axis(py::module_& m) {
  py::class_<BranchPoint>(m, "BranchPoint", "An intersection on the axis (C++: slidemap::BranchPoint, axis/axis_result.hpp)")
      .def_readonly("s_m", &BranchPoint::s_m, "arc length of the branch point on the axis (m)")
      .def_readonly("s_begin_m", &BranchPoint::s_begin_m, "start of the open cross-sections along the axis (m)")
      .def_readonly("s_end_m", &BranchPoint::s_end_m, "end of the open cross-sections along the axis (m)")
      .def_readonly("position", &BranchPoint::position, "on the axis (m, scan frame)")
      .def_readonly("through", &BranchPoint::through, "direction of the through path (the axis tangent)")
      .def_property_readonly("directions", [](const BranchPoint& b) { return rows3(b.directions); },
                             "(K, 3) unit directions of the side branches, away from the axis")
      .def_property_readonly("branch_points_count", [](const BranchPoint& b) { return array1(b.branch_points_count); },
                             "scan points assigned to each side branch");

  py::class_<AxisResult>(m, "AxisResult", R"doc(A detected natural axis (C++: slidemap::AxisResult, axis/axis_result.hpp).

The curve is an ordered polyline down the tunnel's centre, with one tangent, gravity reference,
confidence and arc length per point (axis/natural_axis.hpp states the conventions).)doc")
      .def_property_readonly("status", [](const AxisResult& r) { return std::string(status_name(r.status)); },
                             "ok, no_axis_found, too_few_points or failed")
      .def_readonly("message", &AxisResult::message, "human-readable reason for the status")
      .def_property_readonly("ok", &AxisResult::ok)
      .def_property_readonly("curve", [](const AxisResult& r) { return rows3(r.axis.points()); }, "(M, 3) axis points (m)")
      .def_property_readonly("tangents", [](const AxisResult& r) { return rows3(r.axis.tangents()); }, "(M, 3) unit tangents")
      .def_property_readonly("gravity_refs", [](const AxisResult& r) { return rows3(r.axis.gravity_refs()); },
                             "(M, 3) gravity projected normal to the tangent (unit)")
      .def_property_readonly("confidence", [](const AxisResult& r) { return array1(r.axis.confidence()); },
                             "(M,) confidence in [0, 1] per axis point")
      .def_property_readonly("arc_length", [](const AxisResult& r) { return array1(r.axis.arc_length()); },
                             "(M,) cumulative arc length s per point (m)")
      .def_property_readonly("length_m", [](const AxisResult& r) { return r.axis.length(); })
      .def_readonly("branches", &AxisResult::branches, "the intersections found (BranchPoint)")
      .def_property_readonly(
          "branch_positions",
          [](const AxisResult& r) {
            std::vector<Eigen::Vector3d> p;
            for (const auto& b : r.branches) p.push_back(b.position);
            return rows3(p);
          },
          "(B, 3) positions of the branch points on the axis (m)")
      .def_property_readonly(
          "branch_s",
          [](const AxisResult& r) {
            std::vector<double> s;
            for (const auto& b : r.branches) s.push_back(b.s_m);
            return array1(s);
          },
          "(B,) arc lengths of the branch points (m)")
      .def_property_readonly("side_branch", [](const AxisResult& r) { return array1(r.side_branch); },
                             "(N,) uint8 per input point: 1 if it belongs to a side branch")
      .def_readonly("tunnel_radius_m", &AxisResult::tunnel_radius_m, "median distance of the hull from the axis")
      .def_readonly("point_spacing_m", &AxisResult::point_spacing_m, "median nearest-neighbour spacing of the input")
      .def_readonly("used_points", &AxisResult::used_points, "points the detector worked on (after downsampling)")
      .def_readonly("passes", &AxisResult::passes, "2 when the detector was re-run without side-branch points")
      .def_property_readonly(
          "timings",
          [](const AxisResult& r) {
            py::dict d;
            d["prepare_ms"] = r.timings.prepare_ms;
            d["detect_ms"] = r.timings.detect_ms;
            d["assess_ms"] = r.timings.assess_ms;
            d["total_ms"] = r.timings.total_ms;
            return d;
          },
          "stage times (ms)")
      .def(
          "project",
          [](const AxisResult& r, const py::array_t<double, py::array::c_style | py::array::forcecast>& pts) {
            if (r.axis.empty()) throw Error("project", "the axis is empty");
            if (pts.ndim() != 2 || pts.shape(1) != 3) throw Error("project", "expected an (N, 3) array");
            const auto n = pts.shape(0);
            py::array_t<double> s(n), dist(n);
            std::size_t hint = 0;
            for (py::ssize_t i = 0; i < n; ++i) {
              const AxisProjection p = r.axis.project({pts.at(i, 0), pts.at(i, 1), pts.at(i, 2)}, hint);
              hint = p.segment;
              s.mutable_at(i) = p.s_m;
              dist.mutable_at(i) = p.distance_m;
            }
            return py::make_tuple(s, dist);
          },
          py::arg("points"), "Arc length s (m) and distance (m) of each point's closest axis point")
      .def("__repr__", [](const AxisResult& r) {
        return "AxisResult(status=" + std::string(status_name(r.status)) + ", points=" + std::to_string(r.axis.size()) +
               ", length_m=" + std::to_string(r.axis.length()) + ", branches=" + std::to_string(r.branches.size()) + ")";
      });

  m.attr("axis_methods") = [] {
    py::list l;
    for (AxisMethod a : kAxisMethods) l.append(method_name(a));
    return l;
  }();

  m.def(
      "_detect_axis",
      [](const py::handle& points, const std::string& method, const AxisConfig& config) {
        py::object keep;
        const PointCloud& cloud = cloud_arg(points, keep, "points");
        const auto which = axis_method_from_name(method);
        if (!which) throw Error("method", "unknown axis method '" + method + "'");
        py::gil_scoped_release release;
        return detect_axis(cloud, *which, config);
      },
      py::arg("points"), py::arg("method"), py::arg("config"));

  m.def(
      "_slide_images",
      [](const py::handle& points, const AxisResult& axis, const SlideImageConfig& config) {
        py::object keep;
        const PointCloud& cloud = cloud_arg(points, keep, "points");
        SlideImageSet set;
        {
          py::gil_scoped_release release;
          set = make_slide_images(cloud, axis, config);
        }
        return slide_images_dict(set);
      },
      py::arg("points"), py::arg("axis"), py::arg("config"));

  m.def(
      "axis_distance",
      [](const py::handle& estimate, const py::handle& truth) {
        const NaturalAxis e = py::isinstance<AxisResult>(estimate) ? estimate.cast<const AxisResult&>().axis
                                                                   : axis_from_rows(estimate, "estimate");
        const NaturalAxis t = axis_from_rows(truth, "truth");
        const AxisDistance d = axis_distance(e, t);
        py::dict out;
        out["mean_m"] = d.mean_m;
        out["max_m"] = d.max_m;
        out["compared"] = d.compared;
        return out;
      },
      py::arg("estimate"), py::arg("truth"),
      "Distance statistics from an estimated axis (an AxisResult or an (M, 3) curve) to a reference curve: "
      "for each estimate point whose projection falls inside the truth, its distance to it "
      "(C++: slidemap::axis_distance). Returns a dict: mean_m, max_m, compared.");
}

}  // namespace slidemap::python

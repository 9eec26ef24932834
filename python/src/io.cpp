// SPDX-License-Identifier: GPL-3.0-or-later
// slidemap.Cloud (the library's PointCloud), read_cloud and write_cloud.
#include <cmath>
#include <cstring>

#include "common.hpp"
#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/transform.hpp"

namespace slidemap::python {

namespace {

PointCloud cloud_from_arrays(const py::handle& points_arg, const py::object& intensity_arg, const char* what) {
  auto points = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(points_arg);
  if (!points) throw Error(what, "expected an (N, 3) array of points");
  if (points.ndim() != 2 || points.shape(1) != 3)
    throw Error(what, "expected an (N, 3) array of points, got shape " + std::string(py::str(py::make_tuple(points.request().shape))));
  const std::size_t n = static_cast<std::size_t>(points.shape(0));
  PointCloud cloud;
  cloud.points.resize(n);
  if (n) std::memcpy(static_cast<void*>(cloud.points.data()), points.data(), n * 3 * sizeof(float));  // Vector3f is 3 packed floats
  std::size_t bad = 0;
  for (const auto& p : cloud.points) bad += !p.allFinite();
  if (bad) throw Error(what, std::to_string(bad) + " of " + std::to_string(n) + " points are not finite (NaN or inf)");
  if (!intensity_arg.is_none()) {
    auto intensity = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(intensity_arg);
    if (!intensity || intensity.ndim() != 1 || static_cast<std::size_t>(intensity.shape(0)) != n)
      throw Error(what, "intensity: expected one value per point (" + std::to_string(n) + ")");
    cloud.intensity.assign(intensity.data(), intensity.data() + n);
  }
  return cloud;
}

/// A vector handed to numpy without a copy: the array owns it through a capsule.
template <class T>
py::array_t<T> adopt(std::vector<T>&& v, std::vector<py::ssize_t> shape) {
  auto* owned = new std::vector<T>(std::move(v));
  py::capsule free_it(owned, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>(std::move(shape), owned->data(), free_it);
}

py::dict info_dict(const io::CloudFileInfo& info) {
  py::dict d;
  d["format"] = io::format_name(info.format);
  d["encoding"] = info.encoding;
  d["fields"] = info.fields;
  d["declared_points"] = info.declared_points;
  d["width"] = info.width;
  d["height"] = info.height;
  d["organized"] = info.organized();
  d["dropped_nonfinite"] = info.dropped_nonfinite;
  d["T_world_scan"] = info.T_world_scan ? py::object(matrix4(*info.T_world_scan)) : py::object(py::none());
  return d;
}

}  // namespace

Eigen::Isometry3d isometry_arg(const py::handle& matrix, const char* what) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(matrix);
  if (!a || a.ndim() != 2 || a.shape(0) != 4 || a.shape(1) != 4) throw Error(what, "expected a 4x4 matrix");
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = a.at(r, c);
  return isometry_from_matrix(M, what);
}

const PointCloud& cloud_arg(const py::handle& arg, py::object& keep, const char* what) {
  if (py::isinstance<PointCloud>(arg)) {
    keep = py::reinterpret_borrow<py::object>(arg);
    return keep.cast<const PointCloud&>();
  }
  keep = py::cast(cloud_from_arrays(arg, py::none(), what));
  return keep.cast<const PointCloud&>();
}

py::object wrap_cloud(PointCloud&& cloud) { return py::cast(std::move(cloud)); }

}  // namespace slidemap::python

bool pybind11::detail::type_caster<Eigen::Isometry3d>::load(handle src, bool convert) {
  if (!convert && !isinstance<array_t<double>>(src)) return false;
  auto a = array_t<double, array::c_style | array::forcecast>::ensure(src);
  if (!a || a.ndim() != 2 || a.shape(0) != 4 || a.shape(1) != 4) return false;
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = a.at(r, c);
  value = slidemap::isometry_from_matrix(M, "transform");
  return true;
}

namespace slidemap::python {

void bind_io(py::module_& m) {
  py::class_<PointCloud>(m, "Cloud", py::dynamic_attr(), R"doc(A point cloud (C++: slidemap::PointCloud, geometry/point_cloud.hpp).

`points` is an (N, 3) float32 array in metres and `intensity` an (N,) float32 array or None; both are
views of the cloud's own storage (no copy; writing to them changes the cloud). `fields` holds every
per-point field other than the positions by name. Clouds returned by read_cloud also carry `info`,
what the reader learned about the file.)doc")
      .def(py::init([](const py::handle& points, const py::object& intensity, const py::object& sensor_origin) {
             PointCloud c = cloud_from_arrays(points, intensity, "points");
             if (!sensor_origin.is_none()) c.sensor_origin = sensor_origin.cast<Eigen::Vector3f>();
             return c;
           }),
           py::arg("points"), py::arg("intensity") = py::none(), py::arg("sensor_origin") = py::none(),
           "Copies (N, 3) points (any float dtype) and optional (N,) intensity into a new cloud. Raises "
           "slidemap.Error for another shape or a point that is not finite.")
      .def_property_readonly(
          "points",
          [](py::object self) {
            auto& c = self.cast<PointCloud&>();
            return py::array_t<float>({static_cast<py::ssize_t>(c.size()), py::ssize_t{3}},
                                      {py::ssize_t(sizeof(Eigen::Vector3f)), py::ssize_t(sizeof(float))},
                                      c.points.empty() ? nullptr : c.points.front().data(), self);
          },
          "(N, 3) float32 view of the positions (m)")
      .def_property_readonly(
          "intensity",
          [](py::object self) -> py::object {
            auto& c = self.cast<PointCloud&>();
            if (!c.has_intensity()) return py::none();
            return py::array_t<float>({static_cast<py::ssize_t>(c.intensity.size())}, {py::ssize_t(sizeof(float))},
                                      c.intensity.data(), self);
          },
          "(N,) float32 view of the intensity (sensor units), or None")
      .def_property_readonly(
          "fields",
          [](py::object self) {
            py::dict d;
            if (self.cast<PointCloud&>().has_intensity()) d["intensity"] = self.attr("intensity");
            if (py::hasattr(self, "_file_fields"))
              for (auto item : self.attr("_file_fields").cast<py::dict>()) d[item.first] = item.second;
            return d;
          },
          "The per-point fields besides the positions, by name (no copies): intensity, and the ones a reader "
          "kept besides (LAS extra bytes: (N,) or (N, components) float64, scaled as the file says). Only "
          "positions and intensity are written back by write_cloud.")
      .def_readwrite("sensor_origin", &PointCloud::sensor_origin,
                     "Where the sensor was, in the points' frame (m): the origin of every ray")
      .def("__len__", &PointCloud::size)
      .def("__repr__", [](const PointCloud& c) {
        return "Cloud(" + std::to_string(c.size()) + " points" + (c.has_intensity() ? ", intensity" : "") + ")";
      });

  m.def(
      "_read_cloud",
      [](const std::string& path) {
        io::LoadedCloud loaded;
        {
          py::gil_scoped_release release;
          loaded = io::read_cloud(path);
        }
        const auto n = static_cast<py::ssize_t>(loaded.cloud.size());
        py::object cloud = wrap_cloud(std::move(loaded.cloud));
        cloud.attr("info") = info_dict(loaded.info);
        py::dict extra;
        for (auto& a : loaded.attributes) {
          const auto k = static_cast<py::ssize_t>(a.components);
          std::vector<py::ssize_t> shape = k == 1 ? std::vector<py::ssize_t>{n} : std::vector<py::ssize_t>{n, k};
          if (static_cast<py::ssize_t>(a.values.size()) != n * k) throw Error(path, "field " + a.name + ": size mismatch");
          extra[py::str(a.name)] = adopt(std::move(a.values), std::move(shape));
        }
        if (!extra.empty()) cloud.attr("_file_fields") = extra;
        return cloud;
      },
      py::arg("path"));
  m.def(
      "_write_cloud",
      [](const std::string& path, const PointCloud& cloud, const io::WriteOptions& options) {
        py::gil_scoped_release release;
        cloud.check_consistent();
        io::write_cloud(path, cloud, options);
      },
      py::arg("path"), py::arg("cloud"), py::arg("options"));
}

}  // namespace slidemap::python

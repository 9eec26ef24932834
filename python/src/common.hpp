// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Shared conversions of the Python module: numpy arrays of the library's vectors and transforms.
/// The bindings only convert types and call the library; no algorithm lives here.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "geometry/point_cloud.hpp"

namespace slidemap::python {

namespace py = pybind11;

/// An (N, 3) float64 array copied from a list of vectors.
inline py::array_t<double> rows3(const std::vector<Eigen::Vector3d>& v) {
  py::array_t<double> a({static_cast<py::ssize_t>(v.size()), py::ssize_t{3}});
  auto m = a.mutable_unchecked<2>();
  for (std::size_t i = 0; i < v.size(); ++i)
    for (int k = 0; k < 3; ++k) m(static_cast<py::ssize_t>(i), k) = v[i][k];
  return a;
}

template <class T>
py::array_t<T> array1(const std::vector<T>& v) {
  return py::array_t<T>(static_cast<py::ssize_t>(v.size()), v.data());
}

/// A 4x4 float64 array of a transform.
inline py::array_t<double> matrix4(const Eigen::Isometry3d& T) {
  py::array_t<double> a({4, 4});
  auto m = a.mutable_unchecked<2>();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = T.matrix()(r, c);
  return a;
}

}  // namespace slidemap::python

namespace pybind11::detail {
/// Rigid transforms cross as 4x4 float64 arrays (copied both ways); a matrix that is not close to rigid
/// is refused (isometry_from_matrix re-orthonormalises the rotation).
template <>
struct type_caster<Eigen::Isometry3d> {
  PYBIND11_TYPE_CASTER(Eigen::Isometry3d, const_name("numpy.ndarray[float64[4, 4]]"));
  bool load(handle src, bool convert);
  static handle cast(const Eigen::Isometry3d& T, return_value_policy, handle) {
    return slidemap::python::matrix4(T).release();
  }
};
}  // namespace pybind11::detail

namespace slidemap::python {

/// An (n, 4, 4) float64 array of transforms.
inline py::array_t<double> matrices4(const std::vector<Eigen::Isometry3d>& Ts) {
  py::array_t<double> a({static_cast<py::ssize_t>(Ts.size()), py::ssize_t{4}, py::ssize_t{4}});
  auto m = a.mutable_unchecked<3>();
  for (std::size_t i = 0; i < Ts.size(); ++i)
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) m(static_cast<py::ssize_t>(i), r, c) = Ts[i].matrix()(r, c);
  return a;
}

/// A transform from a 4x4 array-like; throws slidemap::Error (subject `what`) unless it is rigid.
Eigen::Isometry3d isometry_arg(const py::handle& matrix, const char* what);

/// The cloud an argument names: a slidemap.Cloud is used as it is (no copy); anything else is taken
/// as an (N, 3) array of points and copied into a new cloud kept alive by `keep`.
const PointCloud& cloud_arg(const py::handle& arg, py::object& keep, const char* what);

/// Wraps a cloud moved out of the library as a Python slidemap.Cloud (no copy of its points).
py::object wrap_cloud(PointCloud&& cloud);

void bind_configs(py::module_& m);
void bind_io(py::module_& m);
void bind_axis(py::module_& m);
void bind_registration(py::module_& m);
void bind_simulation(py::module_& m);
void bind_mapping(py::module_& m);

}  // namespace slidemap::python

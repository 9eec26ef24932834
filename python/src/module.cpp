// SPDX-License-Identifier: GPL-3.0-or-later
// The extension module slidemap._slidemap: the library's configs, clouds and entry points. The
// package's __init__.py wraps these with keyword settings and their checks.
#include "common.hpp"
#include "geometry/error.hpp"
#include "slidemap_version.hpp"

using namespace slidemap;
using namespace slidemap::python;

PYBIND11_MODULE(_slidemap, m) {
  m.doc() = "slidemap's C++ library (the bindings behind the slidemap package)";
  m.attr("__version__") = SLIDEMAP_VERSION;

  // slidemap::Error -> slidemap.Error, a ValueError carrying the C++ message, its subject (a file
  // path or a setting) and its reason.
  static py::exception<Error> error_type(m, "Error", PyExc_ValueError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      py::object instance = py::reinterpret_borrow<py::object>(error_type.ptr())(e.what());
      instance.attr("subject") = e.subject();
      instance.attr("reason") = e.reason();
      PyErr_SetObject(error_type.ptr(), instance.ptr());
    }
  });

  bind_configs(m);
  bind_io(m);
#ifdef SLIDEMAP_PY_AXIS
  bind_axis(m);
#endif
#ifdef SLIDEMAP_PY_REGISTRATION
  bind_registration(m);
#endif
#ifdef SLIDEMAP_PY_SIMULATION
  bind_simulation(m);
#endif
#ifdef SLIDEMAP_PY_MAPPING
  bind_mapping(m);
#endif
}

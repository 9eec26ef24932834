# The Python module `slidemap` (docs/python.md): the package python/slidemap/ (pure Python: keyword
# settings and their checks) around the extension slidemap._slidemap (pybind11, src/: conversions
# only). Built into ${CMAKE_CURRENT_BINARY_DIR}/slidemap, so PYTHONPATH=<build>/python imports it.

set(SLIDEMAP_PY_PACKAGE_DIR ${CMAKE_CURRENT_BINARY_DIR}/slidemap)
set(SLIDEMAP_PY_SOURCES src/module.cpp src/io.cpp)
set(SLIDEMAP_PY_LIBS slidemap_io slidemap_geometry)
set(SLIDEMAP_PY_DEFINITIONS "")
# The configs of every module built are bound; so are its entry points.
set(SLIDEMAP_PY_HEADER_GLOBS ${SLIDEMAP_INCLUDE_ROOT}/geometry/*.hpp ${SLIDEMAP_INCLUDE_ROOT}/geometry/io/*.hpp)
foreach(module axis registration simulation mapping)
  if(TARGET slidemap_${module})
    list(APPEND SLIDEMAP_PY_HEADER_GLOBS ${SLIDEMAP_INCLUDE_ROOT}/${module}/*.hpp)
    list(APPEND SLIDEMAP_PY_SOURCES src/${module}.cpp)
    list(APPEND SLIDEMAP_PY_LIBS slidemap_${module})
    string(TOUPPER ${module} upper)
    list(APPEND SLIDEMAP_PY_DEFINITIONS SLIDEMAP_PY_${upper})
  endif()
endforeach()
file(GLOB SLIDEMAP_PY_HEADERS CONFIGURE_DEPENDS ${SLIDEMAP_PY_HEADER_GLOBS})

# The config classes are generated from the headers at build time (gen_config_bindings.py), so a
# field added to a Config struct is in Python with the next build, its comment as its docstring.
set(SLIDEMAP_PY_CONFIGS ${CMAKE_CURRENT_BINARY_DIR}/config_bindings.cpp)
add_custom_command(
  OUTPUT ${SLIDEMAP_PY_CONFIGS}
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/gen_config_bindings.py ${SLIDEMAP_PY_CONFIGS}
          ${SLIDEMAP_INCLUDE_ROOT} ${SLIDEMAP_PY_HEADERS}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/gen_config_bindings.py ${SLIDEMAP_PY_HEADERS}
  COMMENT "Generating the Python config bindings"
  VERBATIM)

# NO_EXTRAS: no link-time optimisation (the libraries are not compiled for it; it only costs minutes).
pybind11_add_module(slidemap_python MODULE NO_EXTRAS ${SLIDEMAP_PY_SOURCES} ${SLIDEMAP_PY_CONFIGS})
set_target_properties(slidemap_python PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_include_directories(slidemap_python PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(slidemap_python PRIVATE ${SLIDEMAP_PY_LIBS})
target_compile_definitions(slidemap_python PRIVATE ${SLIDEMAP_PY_DEFINITIONS})
set_target_properties(slidemap_python PROPERTIES OUTPUT_NAME _slidemap LIBRARY_OUTPUT_DIRECTORY ${SLIDEMAP_PY_PACKAGE_DIR})

# The pure-Python part, copied next to the extension on every build.
file(GLOB SLIDEMAP_PY_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/slidemap/*.py)
set(SLIDEMAP_PY_COPIES "")
foreach(f ${SLIDEMAP_PY_FILES})
  get_filename_component(name ${f} NAME)
  add_custom_command(OUTPUT ${SLIDEMAP_PY_PACKAGE_DIR}/${name} COMMAND ${CMAKE_COMMAND} -E copy ${f} ${SLIDEMAP_PY_PACKAGE_DIR}/${name}
                     DEPENDS ${f} VERBATIM)
  list(APPEND SLIDEMAP_PY_COPIES ${SLIDEMAP_PY_PACKAGE_DIR}/${name})
endforeach()
add_custom_target(slidemap_python_files ALL DEPENDS ${SLIDEMAP_PY_COPIES})
add_dependencies(slidemap_python slidemap_python_files)

# cmake --install: into the interpreter's site-packages under the install prefix (Debian:
# <prefix>/lib/python3/dist-packages), or SLIDEMAP_PYTHON_INSTALL_DIR.
execute_process(
  COMMAND ${Python3_EXECUTABLE} -c
          "import sysconfig; s = 'deb_system' if 'deb_system' in sysconfig.get_scheme_names() else 'posix_prefix'; print(sysconfig.get_path('platlib', s, {'platbase': '', 'base': ''}).lstrip('/'))"
  OUTPUT_VARIABLE SLIDEMAP_PY_SITE OUTPUT_STRIP_TRAILING_WHITESPACE)
set(SLIDEMAP_PYTHON_INSTALL_DIR "${SLIDEMAP_PY_SITE}" CACHE STRING "Where cmake --install puts the slidemap package (relative: under the prefix)")
install(TARGETS slidemap_python LIBRARY DESTINATION ${SLIDEMAP_PYTHON_INSTALL_DIR}/slidemap COMPONENT python)
install(FILES ${SLIDEMAP_PY_FILES} DESTINATION ${SLIDEMAP_PYTHON_INSTALL_DIR}/slidemap COMPONENT python)

# The pytest suite (python/tests, examples/), run by ctest with the package imported from this tree.
if(SLIDEMAP_BUILD_TESTS)
  add_test(NAME python_pytest COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(python_pytest PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};SLIDEMAP_EXE=$<TARGET_FILE:slidemap>;SLIDEMAP_BUILD_DIR=${CMAKE_BINARY_DIR};MPLBACKEND=Agg;PYTHONDONTWRITEBYTECODE=1"
    TIMEOUT 900)
endif()

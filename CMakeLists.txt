# slidemap: tunnel mapping by slide image registration.
# SPDX-License-Identifier: GPL-3.0-or-later
cmake_minimum_required(VERSION 3.25)
project(slidemap VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# CGAL warns loudly when the build type is Debug; keep its messages quiet otherwise.
set(CGAL_DO_NOT_WARN_ABOUT_CMAKE_BUILD_TYPE TRUE)

option(SLIDEMAP_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SLIDEMAP_BUILD_BENCH "Build benchmarks (bench/)" OFF)
option(SLIDEMAP_BUILD_FUZZ "Build libFuzzer targets (needs clang)" OFF)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(CGAL REQUIRED)
# CGAL ships a FindOpenMesh.cmake that misses Debian's OpenMesh 9: ask for the config package.
find_package(OpenMesh CONFIG REQUIRED)
find_package(TBB REQUIRED)
find_package(nanoflann REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
# The Python module (python/, docs/python.md): on when pybind11 (Debian: pybind11-dev) is found. Its
# extension links the static libraries, so they are then compiled as position-independent code.
include(python/find_pybind11.cmake)
option(SLIDEMAP_BUILD_PYTHON "Build the Python module slidemap (python/, needs pybind11)" ${SLIDEMAP_PYBIND11_FOUND})
if(SLIDEMAP_BUILD_PYTHON AND NOT SLIDEMAP_PYBIND11_FOUND)
  message(FATAL_ERROR "SLIDEMAP_BUILD_PYTHON needs pybind11 (Debian: pybind11-dev) and Python 3 with numpy")
endif()
if(SLIDEMAP_BUILD_PYTHON AND NOT SLIDEMAP_BUILD_FUZZ)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()

add_compile_options(-Wall -Wextra)

# Every module includes headers as "module/header.hpp" from the source root.
set(SLIDEMAP_INCLUDE_ROOT ${CMAKE_CURRENT_SOURCE_DIR})
configure_file(cmake/version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/slidemap_version.hpp)

# A fuzz build (clang + sanitizers) holds only the file readers and their libFuzzer targets.
if(SLIDEMAP_BUILD_FUZZ)
  add_subdirectory(fuzz)
  return()
endif()

add_subdirectory(geometry)
# Modules above geometry, in dependency order. Narrow the list to build a subset while another module
# is being written (e.g. -DSLIDEMAP_MODULES=simulation).
set(SLIDEMAP_MODULES "simulation;axis;registration;mapping;experiments" CACHE STRING "Modules to build above geometry")
foreach(module ${SLIDEMAP_MODULES})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
add_subdirectory(apps)

if(SLIDEMAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SLIDEMAP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(SLIDEMAP_BUILD_PYTHON)
  add_subdirectory(python)
endif()

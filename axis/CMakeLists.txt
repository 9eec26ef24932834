# axis: natural axis detection (the centre curve of a tunnel scan) and intersections.
add_library(slidemap_axis
  natural_axis.cpp
  scene_scale.cpp
  smoothing.cpp
  cross_section.cpp
  assess.cpp
  projection_axis.cpp
  pca_axis.cpp
  spline_axis.cpp
  slicing.cpp
  slices_axis.cpp
  hough_axis.cpp
  station_refine.cpp
  walls_axis.cpp
  cylinder_axis.cpp
  features_axis.cpp
  detect_axis.cpp
)
target_include_directories(slidemap_axis PUBLIC ${SLIDEMAP_INCLUDE_ROOT})
# CGAL (shape detection, jet normals) is used in cylinder_axis.cpp only; jets need its Eigen support.
include(CGAL_Eigen3_support)
include(CGAL_TBB_support)
target_link_libraries(slidemap_axis PUBLIC slidemap_geometry PRIVATE TBB::tbb CGAL::CGAL CGAL::Eigen3_support CGAL::TBB_support)

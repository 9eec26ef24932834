# geometry: point clouds, transforms, filters and search (no IO).
add_library(slidemap_geometry
  point_cloud.cpp
  transform.cpp
  voxel_grid.cpp
  outlier_filter.cpp
  normals.cpp
  knn_search.cpp
  box_search.cpp
)
target_include_directories(slidemap_geometry PUBLIC ${SLIDEMAP_INCLUDE_ROOT} ${CMAKE_BINARY_DIR}/generated)
target_link_libraries(slidemap_geometry PUBLIC Eigen3::Eigen TBB::tbb PRIVATE CGAL::CGAL nanoflann::nanoflann)

# geometry/io: file formats (PCD, PLY, XYZ, 3DTK, pose files) and atomic writes.
add_library(slidemap_io
  io/atomic_file.cpp
  io/lzf.cpp
  io/pcd.cpp
  io/ply.cpp
  io/xyz.cpp
  io/las.cpp
  io/ptx.cpp
  io/threedtk.cpp
  io/poses.cpp
  io/cloud_io.cpp
  io/png.cpp
  io/map_writer.cpp
  io/scan_listing.cpp
  io/utf8.cpp
)
target_link_libraries(slidemap_io PUBLIC slidemap_geometry)

# mapping: whole-sequence mapping (chaining, last-k, fallbacks), loop closure, pose graph, evaluation.
# Ceres (Debian's libceres-dev, 2.1) solves the pose graph.
find_package(Ceres REQUIRED)
add_library(slidemap_mapping
  consistent_selection.cpp
  pose_graph.cpp
  synthetic_graph.cpp
  mapper.cpp
  evaluation.cpp
  map_render.cpp
)
# slidemap_io for the map and image buffer types only: the library reads and writes no files.
target_link_libraries(slidemap_mapping PUBLIC slidemap_registration slidemap_io PRIVATE Ceres::ceres)

# registration: slide images, ICP, NDT, the Fusion algorithm and degeneracy analysis.
add_library(slidemap_registration
  icp.cpp
  degeneracy.cpp
  slide_image.cpp
  slide_compare.cpp
  slide_registration.cpp
  ndt.cpp
  verification.cpp
  free_space.cpp
  fusion.cpp
  register_pair.cpp
  feature_hypotheses.cpp
)
target_link_libraries(slidemap_registration PUBLIC slidemap_geometry slidemap_axis TBB::tbb)

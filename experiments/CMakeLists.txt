# experiments: the drivers that regenerate the thesis's tables and figures, the axis study and the
# ablations (files through geometry/io; figures by scripts/plot_experiments.py).
add_library(slidemap_experiments
  table.cpp
  topology.cpp
  dataset.cpp
  experiment.cpp
  render.cpp
  figures.cpp
  thesis.cpp
)
target_include_directories(slidemap_experiments PUBLIC ${SLIDEMAP_INCLUDE_ROOT} ${CMAKE_BINARY_DIR}/generated)
target_link_libraries(slidemap_experiments PUBLIC slidemap_mapping slidemap_registration slidemap_axis slidemap_simulation
                      slidemap_io nlohmann_json::nlohmann_json)
target_compile_definitions(slidemap_experiments PRIVATE SLIDEMAP_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

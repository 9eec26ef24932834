# bench/: benchmarks (SLIDEMAP_BUILD_BENCH=ON, off by default). PCL is used only here.
# Layout: shared set-up first, then one self-contained block per set of targets. To add targets,
# append a new block at the end; do not edit the other blocks.

# ---- shared set-up ------------------------------------------------------------------------------
find_package(benchmark REQUIRED)
# PCL 1.13's CMake config pulls VTK 9.1, whose VTK::mpi target needs MPI::MPI_C: find MPI (C) first
# (see NOTES: the top-level project enables C for this). PCL is optional: without it the PCL peers
# are left out of `slidemap-bench compare` and the smoke test expects none.
find_package(MPI COMPONENTS C QUIET)
find_package(PCL 1.13 QUIET COMPONENTS common io registration features filters kdtree search)
# Debian's python3-open3d and python3-matplotlib live in the system interpreter only.
set(SLIDEMAP_BENCH_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with open3d and matplotlib for the peers and plots")

# ---- peer comparison, micro-benchmarks, scaling (issue 9) ---------------------------------------
if(TARGET slidemap_registration)
  # All PCL code sits in one library so its heavy headers are compiled once.
  if(PCL_FOUND)
    add_library(slidemap_bench_pcl STATIC pcl_peers.cpp)
    target_include_directories(slidemap_bench_pcl PUBLIC ${SLIDEMAP_INCLUDE_ROOT} PRIVATE ${PCL_INCLUDE_DIRS})
    target_link_libraries(slidemap_bench_pcl PUBLIC slidemap_geometry PRIVATE ${PCL_LIBRARIES})
    target_compile_definitions(slidemap_bench_pcl PUBLIC SLIDEMAP_HAVE_PCL)
    # PCL's headers are noisy under -Wextra.
    target_compile_options(slidemap_bench_pcl PRIVATE -Wno-deprecated-declarations -Wno-unused-parameter)
  endif()

  add_library(slidemap_bench_common STATIC bench_data.cpp peers_open3d.cpp compare_report.cpp)
  target_include_directories(slidemap_bench_common PUBLIC ${SLIDEMAP_INCLUDE_ROOT})
  target_link_libraries(slidemap_bench_common PUBLIC slidemap_io slidemap_registration nlohmann_json::nlohmann_json)
  target_compile_definitions(slidemap_bench_common PUBLIC
    SLIDEMAP_BENCH_PYTHON="${SLIDEMAP_BENCH_PYTHON}"
    SLIDEMAP_BENCH_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    SLIDEMAP_BINARY="$<TARGET_FILE:slidemap>")
  if(PCL_FOUND)
    target_link_libraries(slidemap_bench_common PUBLIC slidemap_bench_pcl)
  endif()

  # slidemap-bench compare: slidemap's methods and the PCL/Open3D peers on the same pairs.
  add_executable(slidemap-bench compare_main.cpp)
  target_link_libraries(slidemap-bench PRIVATE slidemap_bench_common CLI11::CLI11 TBB::tbb)
  add_dependencies(slidemap-bench slidemap)
  set_target_properties(slidemap-bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

  # slidemap-microbench: Google Benchmark over the hot kernels, scaling and threads.
  add_executable(slidemap-microbench micro_main.cpp)
  target_link_libraries(slidemap-microbench PRIVATE slidemap_bench_common benchmark::benchmark TBB::tbb)
  set_target_properties(slidemap-microbench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

  # Smoke test: one pair with every available peer; the CSV must have a row per method.
  if(SLIDEMAP_BUILD_TESTS)
    add_test(NAME bench_compare_smoke
             COMMAND ${SLIDEMAP_BENCH_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/smoke_test.py
                     --bench $<TARGET_FILE:slidemap-bench>
                     --expect-pcl $<IF:$<BOOL:${PCL_FOUND}>,1,0>
                     --out ${CMAKE_CURRENT_BINARY_DIR}/smoke
                     --dataset ${CMAKE_SOURCE_DIR}/../shared/datasets/fastgicp-pair)
    set_tests_properties(bench_compare_smoke PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)
  endif()
endif()

# ---- simulator timings (issue 3) ----------------------------------------------------------------
if(TARGET slidemap_simulation)
  # slidemap-bench-simulation [REPEATS]: prints the Markdown table of docs/benchmarks.md "Simulation".
  add_executable(slidemap-bench-simulation bench_simulation.cpp)
  target_include_directories(slidemap-bench-simulation PRIVATE ${SLIDEMAP_INCLUDE_ROOT})
  target_link_libraries(slidemap-bench-simulation PRIVATE slidemap_simulation TBB::tbb)
  set_target_properties(slidemap-bench-simulation PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endif()

# ---- registration time against tunnel length, time per stage (issues 5, 6, 9) -------------------
if(TARGET slidemap_registration AND TARGET slidemap_simulation)
  # slidemap-bench-length simulate|run: see bench/bench_length.cpp and docs/benchmarks.md "Tunnel length".
  add_executable(slidemap-bench-length bench_length.cpp)
  target_link_libraries(slidemap-bench-length PRIVATE slidemap_bench_common slidemap_simulation CLI11::CLI11 TBB::tbb)
  set_target_properties(slidemap-bench-length PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  if(SLIDEMAP_BUILD_TESTS)
    add_test(NAME bench_length_smoke
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/length_smoke.sh $<TARGET_FILE:slidemap-bench-length>
                     ${CMAKE_CURRENT_BINARY_DIR}/length-smoke)
    set_tests_properties(bench_length_smoke PROPERTIES TIMEOUT 300)
  endif()
endif()

# ---- pose graph at scale (issue 22) -------------------------------------------------------------
if(TARGET slidemap_mapping)
  # slidemap-bench-pose-graph: the synthetic 10,000-pose graph with 5% wrong edges, timed and checked.
  add_executable(slidemap-bench-pose-graph bench_pose_graph.cpp)
  target_include_directories(slidemap-bench-pose-graph PRIVATE ${SLIDEMAP_INCLUDE_ROOT})
  target_link_libraries(slidemap-bench-pose-graph PRIVATE slidemap_mapping CLI11::CLI11 nlohmann_json::nlohmann_json)
  set_target_properties(slidemap-bench-pose-graph PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
endif()

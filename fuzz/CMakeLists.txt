# fuzz: libFuzzer targets for every file reader (PCD, PLY, XYZ, 3DTK, poses, LAS, PTX), built with
# clang's -fsanitize=fuzzer, ASan and UBSan.
# Built alone (see the top-level CMakeLists): only the io sources and what they need, instrumented.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SLIDEMAP_BUILD_FUZZ needs clang: configure with CC=clang CXX=clang++")
endif()
set(src ${SLIDEMAP_INCLUDE_ROOT}/geometry)
set(sanitizers -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=undefined,float-cast-overflow -fno-omit-frame-pointer -g)
add_library(slidemap_io_fuzz STATIC
  ${src}/point_cloud.cpp ${src}/transform.cpp
  ${src}/io/atomic_file.cpp ${src}/io/lzf.cpp ${src}/io/pcd.cpp ${src}/io/ply.cpp ${src}/io/xyz.cpp
  ${src}/io/threedtk.cpp ${src}/io/poses.cpp ${src}/io/cloud_io.cpp ${src}/io/las.cpp ${src}/io/ptx.cpp)
target_include_directories(slidemap_io_fuzz PUBLIC ${SLIDEMAP_INCLUDE_ROOT})
target_link_libraries(slidemap_io_fuzz PUBLIC Eigen3::Eigen)
target_compile_options(slidemap_io_fuzz PUBLIC ${sanitizers} -fsanitize=fuzzer-no-link)
target_link_options(slidemap_io_fuzz PUBLIC ${sanitizers})
foreach(t pcd ply xyz 3dtk poses las ptx)
  add_executable(fuzz_${t} fuzz_${t}.cpp)
  target_link_libraries(fuzz_${t} PRIVATE slidemap_io_fuzz)
  target_compile_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
endforeach()

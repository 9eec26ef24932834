// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer target: the pose file readers (KITTI or TUM by content, and one 4x4 matrix) on arbitrary
// bytes (see fuzz_target.hpp).
#include "fuzz/fuzz_target.hpp"
#include "geometry/io/poses.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  slidemap::fuzz::run_one(data, size, [](std::string_view b) {
    volatile std::size_t sink = slidemap::io::parse_poses(b, "<fuzz>").size();
    (void)sink;
  });
  return slidemap::fuzz::run_one(data, size, [](std::string_view b) {
    volatile double sink = slidemap::io::parse_matrix4(b, "<fuzz>").translation().x();
    (void)sink;
  });
}

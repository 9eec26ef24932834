// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer target: the 3DTK readers on arbitrary bytes (see fuzz_target.hpp): a .3d scan, and the
// same bytes as a .pose file.
#include "fuzz/fuzz_target.hpp"
#include "geometry/io/threedtk.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  slidemap::fuzz::run_one(data, size, [](std::string_view b) { slidemap::fuzz::touch(slidemap::io::parse_3dtk_scan(b, "<fuzz>")); });
  return slidemap::fuzz::run_one(data, size, [](std::string_view b) {
    volatile double sink = slidemap::io::parse_3dtk_pose(b, "<fuzz>").translation().x();
    (void)sink;
  });
}

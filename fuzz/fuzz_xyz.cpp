// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer target: parse_xyz (XYZ/TXT/CSV/PTS point lists) on arbitrary bytes (see fuzz_target.hpp).
#include "fuzz/fuzz_target.hpp"
#include "geometry/io/xyz.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return slidemap::fuzz::run_one(data, size, [](std::string_view b) { slidemap::fuzz::touch(slidemap::io::parse_xyz(b, "<fuzz>")); });
}

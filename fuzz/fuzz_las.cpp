// SPDX-License-Identifier: GPL-3.0-or-later
// libFuzzer target: parse_las on arbitrary bytes (see fuzz_target.hpp).
#include "fuzz/fuzz_target.hpp"
#include "geometry/io/las.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return slidemap::fuzz::run_one(data, size, [](std::string_view b) {
    const auto c = slidemap::io::parse_las(b, "<fuzz>");
    slidemap::fuzz::touch(c);
    for (const auto& a : c.attributes) {
      volatile double sink = a.values.empty() ? 0.0 : a.values.back();
      (void)sink;
    }
  });
}

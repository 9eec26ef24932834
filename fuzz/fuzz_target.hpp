// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
// The body every libFuzzer target shares: one reader on arbitrary bytes. slidemap::Error is the
// expected answer to bad input; anything else (a sanitizer report, another exception, a timeout, an
// out-of-memory) is a bug.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "geometry/error.hpp"

namespace slidemap::fuzz {

template <class Parse>
int run_one(const std::uint8_t* data, std::size_t size, Parse&& parse) {
  try {
    parse(std::string_view(reinterpret_cast<const char*>(data), size));
  } catch (const slidemap::Error&) {
  }
  return 0;
}

// Touches a cloud's last point, so ASan checks the reader's output too.
template <class Loaded>
void touch(const Loaded& c) {
  volatile float sink = c.cloud.points.empty() ? 0.f : c.cloud.points.back().x();
  (void)sink;
}

}  // namespace slidemap::fuzz

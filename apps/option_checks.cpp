// SPDX-License-Identifier: GPL-3.0-or-later
#include "apps/option_checks.hpp"

#include <charconv>
#include <cmath>

namespace slidemap::app {
namespace {

std::string text(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

}  // namespace

std::string range_problem(double v, double lo, double hi) {
  if (std::isnan(v)) return "not a number (nan); expected a finite number in [" + text(lo) + ", " + text(hi) + "]";
  if (!std::isfinite(v)) return text(v) + " is not finite; expected a number in [" + text(lo) + ", " + text(hi) + "]";
  if (v < lo || v > hi) return text(v) + " is out of range [" + text(lo) + ", " + text(hi) + "]";
  return {};
}

void check_range(const std::string& option, double v, double lo, double hi) {
  if (const std::string p = range_problem(v, lo, hi); !p.empty()) throw UsageError(option, p);
}

CLI::Validator finite_in(double lo, double hi) {
  return CLI::Validator(
      [lo, hi](std::string& input) -> std::string {
        double v = 0;
        // CLI11 has converted the value already for typed options; this reads the text as it came,
        // so "nan" and "inf" are caught before any conversion quirk.
        const char* b = input.data() + (!input.empty() && input[0] == '+');
        const auto r = std::from_chars(b, input.data() + input.size(), v);
        if (r.ec == std::errc::result_out_of_range) return "'" + input + "' is out of range [" + text(lo) + ", " + text(hi) + "]";
        if (r.ec != std::errc() || r.ptr != input.data() + input.size()) return "'" + input + "' is not a number";
        return range_problem(v, lo, hi);
      },
      "FLOAT in [" + text(lo) + " - " + text(hi) + "]", "finite_in");
}

CLI::Validator cell_length_m() { return finite_in(kMinCellM, kMaxCellM); }

}  // namespace slidemap::app

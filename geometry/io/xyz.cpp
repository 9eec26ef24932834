// SPDX-License-Identifier: GPL-3.0-or-later
#include "geometry/io/xyz.hpp"

#include <optional>

#include "geometry/error.hpp"
#include "geometry/io/reader_util.hpp"

namespace slidemap::io {

LoadedCloud parse_xyz(std::string_view bytes, const std::string& name, std::size_t first_line) {
  LoadedCloud out;
  out.info.format = CloudFormat::Xyz;
  detail::LineReader lines(bytes, name, first_line);
  std::string_view line;
  bool first = true, with_intensity = false;
  std::size_t n = 0;
  std::optional<detail::CloudBuilder> b;
  while (lines.next(line)) {
    const std::size_t s = line.find_first_not_of(" \t");
    if (s == std::string_view::npos || line[s] == '#') continue;
    const auto tok = detail::split_tokens(line, /*commas=*/true);
    if (tok.empty()) continue;
    const std::string where = "line " + std::to_string(lines.line_number()) + ": ";
    double v[4];
    if (first) {
      first = false;
      std::size_t count;
      // A header line: anything whose first token is not a number (column names).
      if (!detail::parse_double(tok[0], v[0])) {
        out.info.encoding = "ascii with header";
        for (auto t : tok) out.info.fields.emplace_back(t);
        continue;
      }
      // PTS starts with the point count alone on its line.
      if (tok.size() == 1 && detail::parse_size(tok[0], count)) {
        out.info.encoding = "pts";
        continue;
      }
    }
    if (!b) {
      if (tok.size() < 3) throw Error(name, where + "expected at least 3 values (x y z), found " + std::to_string(tok.size()));
      with_intensity = tok.size() >= 4;
      b.emplace(with_intensity, bytes.size() / 16);
      if (out.info.fields.size() < 3)
        out.info.fields = with_intensity ? std::vector<std::string>{"x", "y", "z", "intensity"} : std::vector<std::string>{"x", "y", "z"};
      if (out.info.encoding.empty()) out.info.encoding = "ascii";
    }
    const std::size_t need = with_intensity ? 4 : 3;
    if (tok.size() < need)
      throw Error(name, where + "expected at least " + std::to_string(need) + " values, found " + std::to_string(tok.size()));
    for (std::size_t k = 0; k < need; ++k)
      if (!detail::parse_double(tok[k], v[k])) throw Error(name, where + "not a number: " + detail::quoted(tok[k]));
    b->add(v[0], v[1], v[2], with_intensity ? v[3] : 0.0);
    ++n;
  }
  out.info.declared_points = n;
  out.info.width = n;
  out.info.height = 1;
  if (!b) throw Error(name, "no finite points (no data lines)");
  b->finish(out, name);
  return out;
}

LoadedCloud read_xyz(const std::string& path) { return parse_xyz(detail::MappedFile(path), path); }

}  // namespace slidemap::io

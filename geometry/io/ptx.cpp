// SPDX-License-Identifier: GPL-3.0-or-later
// PTX reader. The layout follows Leica's PTX description as CloudCompare's and PDAL's readers apply
// it: the 4x4 matrix's lines are the columns of T_world_scan (its last line the translation), and a
// point at 0 0 0 is a missing return of the organized grid.
#include "geometry/io/ptx.hpp"

#include <cmath>

#include "geometry/error.hpp"
#include "geometry/io/reader_util.hpp"
#include "geometry/transform.hpp"

namespace slidemap::io {
namespace {

// The next non-blank line's numbers, exactly `n` of them, finite.
void numbers(detail::LineReader& lines, std::size_t n, double* v, const std::string& name, const char* what) {
  std::string_view line;
  do {
    if (!lines.next(line)) throw Error(name, std::string("PTX header ends before its ") + what);
  } while (line.find_first_not_of(" \t") == std::string_view::npos);
  const auto tok = detail::split_tokens(line);
  const std::string where = "line " + std::to_string(lines.line_number()) + ": ";
  if (tok.size() != n)
    throw Error(name, where + "the PTX " + what + " needs " + std::to_string(n) + " number" + (n == 1 ? "" : "s") + ", found " +
                          std::to_string(tok.size()));
  for (std::size_t k = 0; k < n; ++k)
    if (!detail::parse_double(tok[k], v[k]) || !std::isfinite(v[k]))
      throw Error(name, where + "the PTX " + what + ": not a finite number: " + detail::quoted(tok[k]));
}

std::size_t count(detail::LineReader& lines, const std::string& name, const char* what) {
  double v;
  numbers(lines, 1, &v, name, what);
  if (!(v >= 0 && v <= 1e12) || v != std::floor(v))
    throw Error(name, "line " + std::to_string(lines.line_number()) + ": the PTX " + what + " must be a non-negative integer");
  return static_cast<std::size_t>(v);
}

}  // namespace

LoadedCloud parse_ptx(std::string_view bytes, const std::string& name) {
  LoadedCloud out;
  out.info.format = CloudFormat::Ptx;
  out.info.encoding = "ascii";
  detail::LineReader lines(bytes, name);
  Eigen::Isometry3d T_first_world = Eigen::Isometry3d::Identity();
  std::size_t scans = 0, declared = 0, cols0 = 0, rows0 = 0, missing = 0, columns_per_point = 0;
  std::optional<detail::CloudBuilder> builder;
  while (true) {
    // Another scan, or the end of the file (blank lines allowed between scans).
    {
      detail::LineReader peek = lines;
      std::string_view line;
      bool more = false;
      while (peek.next(line))
        if (line.find_first_not_of(" \t") != std::string_view::npos) {
          more = true;
          break;
        }
      if (!more) break;
    }
    const std::size_t cols = count(lines, name, "column count"), rows = count(lines, name, "row count");
    double position[3], axes[9], m[16];
    numbers(lines, 3, position, name, "scanner position");
    for (int k = 0; k < 3; ++k) numbers(lines, 3, axes + 3 * k, name, "scanner axis");
    for (int k = 0; k < 4; ++k) numbers(lines, 4, m + 4 * k, name, "registration matrix line");
    Eigen::Matrix4d M;
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) M(r, c) = m[4 * c + r];  // line c is column c
    Eigen::Isometry3d T_world_scan;
    try {
      T_world_scan = isometry_from_matrix(M, "PTX registration matrix");
    } catch (const Error& e) {
      throw Error(name, "scan " + std::to_string(scans + 1) + ": " + e.reason());
    }
    std::size_t n = 0;
    // Every point line takes at least 8 bytes ("0 0 0 0\n"): refuse a grid the file cannot hold
    // before reading (or reserving for) it.
    if (!detail::checked_mul(cols, rows, n) || n > (bytes.size() - lines.offset()) / 8 + 1)
      throw Error(name, "scan " + std::to_string(scans + 1) + ": the header declares " + std::to_string(cols) + " x " +
                            std::to_string(rows) + " points, more than the rest of the file can hold");
    if (scans == 0) {
      T_first_world = T_world_scan.inverse();
      out.info.T_world_scan = T_world_scan;
      cols0 = cols, rows0 = rows;
    }
    const Eigen::Isometry3d T_first_scan = T_first_world * T_world_scan;
    const bool moved = scans > 0;
    std::string_view line;
    for (std::size_t i = 0; i < n; ++i) {
      if (!lines.next(line))
        throw Error(name, "scan " + std::to_string(scans + 1) + ": the file ends after " + std::to_string(i) + " of " +
                              std::to_string(n) + " points");
      const auto tok = detail::split_tokens(line);
      const std::string where = "line " + std::to_string(lines.line_number()) + ": ";
      if (columns_per_point == 0) {
        if (tok.size() != 4 && tok.size() != 7)
          throw Error(name, where + "a PTX point needs 4 values (x y z intensity) or 7 (with r g b), found " + std::to_string(tok.size()));
        columns_per_point = tok.size();
        builder.emplace(true, n);
        out.info.fields = columns_per_point == 7 ? std::vector<std::string>{"x", "y", "z", "intensity", "red", "green", "blue"}
                                                 : std::vector<std::string>{"x", "y", "z", "intensity"};
      }
      if (tok.size() != columns_per_point)
        throw Error(name, where + "expected " + std::to_string(columns_per_point) + " values, found " + std::to_string(tok.size()));
      double v[4];
      for (std::size_t k = 0; k < 4; ++k)
        if (!detail::parse_double(tok[k], v[k])) throw Error(name, where + "not a number: " + detail::quoted(tok[k]));
      if (v[0] == 0 && v[1] == 0 && v[2] == 0) {  // a missing return
        ++missing;
        continue;
      }
      Eigen::Vector3d p(v[0], v[1], v[2]);
      if (moved) p = T_first_scan * p;
      builder->add(p.x(), p.y(), p.z(), v[3]);
    }
    declared += n;
    ++scans;
  }
  if (scans == 0) throw Error(name, "no PTX header (an empty file?)");
  out.info.declared_points = declared;
  out.info.width = scans == 1 ? cols0 : declared;
  out.info.height = scans == 1 ? rows0 : 1;
  if (!builder) throw Error(name, "no finite points (the header declares 0 points)");
  try {
    builder->finish(out, name);
  } catch (const Error&) {
    throw Error(name, "no finite points (" + std::to_string(missing) + " missing returns at 0 0 0)");
  }
  out.info.dropped_nonfinite += missing;
  out.info.encoding = scans == 1 ? "ascii" : "ascii, " + std::to_string(scans) + " scans";
  return out;
}

LoadedCloud read_ptx(const std::string& path) { return parse_ptx(detail::MappedFile(path), path); }

}  // namespace slidemap::io

// SPDX-License-Identifier: GPL-3.0-or-later
// PCD reader and writer. The format is documented by PCL in doc/tutorials/content/pcd_file_format.rst;
// binary_compressed follows PCL's pcd_io.cpp: two little-endian u32 (compressed size, uncompressed
// size), then an LZF stream whose output stores each field for all points before the next field.
#include "geometry/io/pcd.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <optional>

#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/lzf.hpp"
#include "geometry/io/reader_util.hpp"

namespace slidemap::io {

namespace {

using detail::checked_add;
using detail::checked_mul;
using detail::quoted;
using detail::CloudBuilder;

struct Field {
  std::string name;
  std::size_t size = 4;
  char kind = 'F';
  std::size_t count = 1;
  std::size_t offset = 0;  ///< byte offset within one point (AoS) = sum of size*count before it
};

struct Header {
  std::vector<Field> fields;
  std::optional<std::size_t> width, height, points;
  std::string data;
  std::size_t data_offset = 0;  ///< first byte after the DATA line
  std::size_t point_size = 0;   ///< bytes per point
  Eigen::Vector3f viewpoint = Eigen::Vector3f::Zero();  ///< VIEWPOINT's translation: the sensor origin
};

// Caps that keep every size computation far from overflow and reject nonsense headers early.
constexpr std::size_t kMaxFields = 4096;
constexpr std::size_t kMaxCount = 1u << 20;

Header parse_header(std::string_view bytes, const std::string& name) {
  Header h;
  detail::LineReader lines(bytes, name);
  std::string_view line;
  bool have_size = false, have_type = false, have_count = false;
  std::vector<std::string_view> sizes, types, counts;
  while (true) {
    if (!lines.next(line)) throw Error(name, "PCD header has no DATA line");
    const auto tok = detail::split_tokens(line);
    if (tok.empty() || tok[0].front() == '#') continue;
    const std::string_view key = tok[0];
    const std::size_t ln = lines.line_number();
    auto need_one = [&](std::size_t& v) {
      if (tok.size() != 2 || !detail::parse_size(tok[1], v))
        throw Error(name, "line " + std::to_string(ln) + ": " + std::string(key) + " needs one non-negative integer");
    };
    if (key == "VERSION") {
      continue;
    } else if (key == "VIEWPOINT") {
      // tx ty tz qw qx qy qz: the acquisition pose in the points' frame. The points stay in the file's
      // frame; the translation is the sensor origin (the rays' origin for free-space verification).
      double v[7];
      bool ok = tok.size() == 8;
      for (std::size_t i = 0; ok && i < 7; ++i) ok = detail::parse_double(tok[i + 1], v[i]) && std::isfinite(v[i]);
      if (!ok) throw Error(name, "line " + std::to_string(ln) + ": VIEWPOINT needs 7 finite numbers (tx ty tz qw qx qy qz)");
      h.viewpoint = Eigen::Vector3d(v[0], v[1], v[2]).cast<float>();
    } else if (key == "FIELDS" || key == "COLUMNS") {  // COLUMNS: the v0.5 spelling
      if (tok.size() < 2 || tok.size() - 1 > kMaxFields) throw Error(name, "line " + std::to_string(ln) + ": bad FIELDS line");
      for (std::size_t i = 1; i < tok.size(); ++i) h.fields.push_back(Field{std::string(tok[i])});
    } else if (key == "SIZE") {
      sizes.assign(tok.begin() + 1, tok.end());
      have_size = true;
    } else if (key == "TYPE") {
      types.assign(tok.begin() + 1, tok.end());
      have_type = true;
    } else if (key == "COUNT") {
      counts.assign(tok.begin() + 1, tok.end());
      have_count = true;
    } else if (key == "WIDTH") {
      std::size_t v;
      need_one(v);
      h.width = v;
    } else if (key == "HEIGHT") {
      std::size_t v;
      need_one(v);
      h.height = v;
    } else if (key == "POINTS") {
      std::size_t v;
      need_one(v);
      h.points = v;
    } else if (key == "DATA") {
      if (tok.size() != 2) throw Error(name, "line " + std::to_string(ln) + ": DATA needs one word");
      h.data = std::string(tok[1]);
      h.data_offset = lines.offset();
      break;
    } else {
      throw Error(name, "line " + std::to_string(ln) + ": unknown PCD header keyword " + quoted(key));
    }
  }
  if (h.fields.empty()) throw Error(name, "PCD header has no FIELDS line");
  const std::size_t nf = h.fields.size();
  if (!have_size) throw Error(name, "PCD header has no SIZE line");
  if (sizes.size() != nf)
    throw Error(name, "PCD header/count mismatch: " + std::to_string(nf) + " FIELDS but " +
                          std::to_string(sizes.size()) + " SIZE entries");
  if (have_type && types.size() != nf)
    throw Error(name, "PCD header/count mismatch: " + std::to_string(nf) + " FIELDS but " +
                          std::to_string(types.size()) + " TYPE entries");
  if (have_count && counts.size() != nf)
    throw Error(name, "PCD header/count mismatch: " + std::to_string(nf) + " FIELDS but " +
                          std::to_string(counts.size()) + " COUNT entries");
  std::size_t offset = 0;
  for (std::size_t i = 0; i < nf; ++i) {
    Field& f = h.fields[i];
    if (!detail::parse_size(sizes[i], f.size)) throw Error(name, "bad SIZE entry " + quoted(sizes[i]));
    // Headers older than v0.6 may omit TYPE: PCL then reads every field as float.
    f.kind = have_type ? (types[i].size() == 1 ? types[i][0] : '?') : 'F';
    if (have_count && !detail::parse_size(counts[i], f.count)) throw Error(name, "bad COUNT entry " + quoted(counts[i]));
    const bool ok = (f.kind == 'F' && (f.size == 4 || f.size == 8)) ||
                    ((f.kind == 'I' || f.kind == 'U') && (f.size == 1 || f.size == 2 || f.size == 4 || f.size == 8));
    if (!ok)
      throw Error(name, "field " + quoted(f.name) + " has unsupported TYPE/SIZE " +
                            (have_type ? std::string(types[i]) : std::string("F")) + "/" + std::string(sizes[i]));
    if (f.count == 0 || f.count > kMaxCount) throw Error(name, "field " + quoted(f.name) + " has COUNT " + std::string(counts[i]));
    f.offset = offset;
    offset += f.size * f.count;  // bounded by kMaxFields * 8 * kMaxCount: no overflow
  }
  h.point_size = offset;

  // WIDTH x HEIGHT is the layout; POINTS must agree. v0.5 headers may carry only one of them.
  if (!h.width && !h.points) throw Error(name, "PCD header has neither WIDTH nor POINTS");
  if (!h.height) h.height = 1;
  if (!h.width) {
    if (*h.height == 0 || *h.points % *h.height != 0)
      throw Error(name, "PCD header/count mismatch: POINTS " + std::to_string(*h.points) + " is not a multiple of HEIGHT " +
                            std::to_string(*h.height));
    h.width = *h.points / *h.height;
  }
  std::size_t wh;
  if (!checked_mul(*h.width, *h.height, wh)) throw Error(name, "PCD header: WIDTH * HEIGHT overflows");
  if (!h.points) h.points = wh;
  if (wh != *h.points)
    throw Error(name, "PCD header/count mismatch: WIDTH * HEIGHT = " + std::to_string(*h.width) + " * " +
                          std::to_string(*h.height) + " but POINTS = " + std::to_string(*h.points));
  return h;
}

const Field* find_field(const Header& h, std::initializer_list<std::string_view> names) {
  for (std::string_view n : names)
    for (const Field& f : h.fields)
      if (f.name == n) return &f;
  return nullptr;
}

struct Layout {
  const Field* x;
  const Field* y;
  const Field* z;
  const Field* intensity;  ///< may be null
};

Layout find_layout(const Header& h, const std::string& name) {
  Layout l{find_field(h, {"x"}), find_field(h, {"y"}), find_field(h, {"z"}),
           find_field(h, {"intensity", "i", "reflectance", "Intensity"})};
  if (!l.x || !l.y || !l.z) throw Error(name, "PCD file has no x, y and z fields");
  return l;
}

void read_ascii(std::string_view bytes, const Header& h, const Layout& l, const std::string& name, CloudBuilder& b) {
  // Token index of each field's first element.
  std::vector<std::size_t> first(h.fields.size());
  std::size_t per_line = 0;
  for (std::size_t i = 0; i < h.fields.size(); ++i) {
    first[i] = per_line;
    per_line += h.fields[i].count;
  }
  // Every value takes at least two bytes ("0 "): refuse a per-point count the file cannot hold before
  // sizing the buffer by it.
  if (per_line > bytes.size() - h.data_offset)
    throw Error(name, "header/count mismatch: " + std::to_string(per_line) + " values per point, more than the data holds");
  auto index_of = [&](const Field* f) { return first[static_cast<std::size_t>(f - h.fields.data())]; };
  const std::size_t ix = index_of(l.x), iy = index_of(l.y), iz = index_of(l.z);
  const std::size_t ii = l.intensity ? index_of(l.intensity) : 0;

  std::size_t header_lines = 0;
  {
    detail::LineReader counter(bytes.substr(0, h.data_offset), name);
    std::string_view s;
    while (counter.next(s)) ++header_lines;
  }
  detail::LineReader lines(bytes.substr(h.data_offset), name, header_lines + 1);
  std::string_view line;
  std::size_t n = 0;
  std::vector<double> v(per_line);
  while (lines.next(line)) {
    const auto tok = detail::split_tokens(line);
    if (tok.empty()) continue;
    const std::string where = "line " + std::to_string(lines.line_number()) + ": ";
    if (n == *h.points)
      throw Error(name, where + "more data lines than the " + std::to_string(*h.points) + " points the header declares");
    if (tok.size() != per_line)
      throw Error(name, where + "expected " + std::to_string(per_line) + " values, found " + std::to_string(tok.size()));
    for (std::size_t k = 0; k < per_line; ++k)
      if (!detail::parse_double(tok[k], v[k])) throw Error(name, where + "not a number: " + quoted(tok[k]));
    b.add(v[ix], v[iy], v[iz], l.intensity ? v[ii] : 0.0);
    ++n;
  }
  if (n != *h.points)
    throw Error(name, "header/count mismatch: header declares " + std::to_string(*h.points) + " points but the data has " +
                          std::to_string(n) + " lines");
}

// Reads point i of field f from either layout: AoS (binary) has stride point_size; SoA
// (binary_compressed) stores field f for all points starting at points * f.offset.
void read_points(const std::uint8_t* data, const Header& h, const Layout& l, bool soa, CloudBuilder& b) {
  const std::size_t n = *h.points;
  auto value = [&](const Field* f, std::size_t i) {
    const std::size_t at = soa ? n * f->offset + i * f->size * f->count : i * h.point_size + f->offset;
    return detail::read_scalar(data + at, f->kind, f->size, false);
  };
  for (std::size_t i = 0; i < n; ++i)
    b.add(value(l.x, i), value(l.y, i), value(l.z, i), l.intensity ? value(l.intensity, i) : 0.0);
}

std::uint32_t read_u32_le(const std::uint8_t* p) {
  return std::uint32_t(p[0]) | (std::uint32_t(p[1]) << 8) | (std::uint32_t(p[2]) << 16) | (std::uint32_t(p[3]) << 24);
}

}  // namespace

LoadedCloud parse_pcd(std::string_view bytes, const std::string& name) {
  const Header h = parse_header(bytes, name);
  const Layout l = find_layout(h, name);
  LoadedCloud out;
  out.info.format = CloudFormat::Pcd;
  out.info.encoding = h.data;
  for (const Field& f : h.fields)
    if (f.name != "_") out.info.fields.push_back(f.name);  // "_" is PCL's padding field
  out.info.declared_points = *h.points;
  out.info.width = *h.width;
  out.info.height = *h.height;
  if (*h.points == 0) throw Error(name, "no finite points (the header declares 0 points)");

  const std::size_t avail = bytes.size() - h.data_offset;
  const auto* data = reinterpret_cast<const std::uint8_t*>(bytes.data()) + h.data_offset;
  std::size_t need = 0;
  const bool size_ok = checked_mul(*h.points, h.point_size, need);
  if (h.data == "ascii") {
    CloudBuilder b(l.intensity != nullptr, std::min(*h.points, bytes.size() / 2));
    read_ascii(bytes, h, l, name, b);
    b.finish(out, name);
  } else if (h.data == "binary") {
    if (!size_ok || need > avail)
      throw Error(name, "truncated binary data: the header declares " + std::to_string(*h.points) + " points of " +
                            std::to_string(h.point_size) + " bytes but only " + std::to_string(avail) + " bytes follow");
    CloudBuilder b(l.intensity != nullptr, *h.points);
    read_points(data, h, l, false, b);
    b.finish(out, name);
  } else if (h.data == "binary_compressed") {
    if (avail < 8) throw Error(name, "truncated binary_compressed data: no size words");
    const std::size_t compressed = read_u32_le(data), uncompressed = read_u32_le(data + 4);
    if (compressed > avail - 8)
      throw Error(name, "truncated binary_compressed data: " + std::to_string(compressed) + " compressed bytes declared, " +
                            std::to_string(avail - 8) + " present");
    if (!size_ok || uncompressed != need)
      throw Error(name, "header/count mismatch: uncompressed size " + std::to_string(uncompressed) + " but " +
                            std::to_string(*h.points) + " points of " + std::to_string(h.point_size) + " bytes");
    // An LZF back reference yields at most 264 bytes from 3 input bytes: anything beyond ~88x is a
    // lie, and refusing it keeps a tiny file from making us allocate gigabytes.
    if (uncompressed / 88 > compressed + 1)
      throw Error(name, "corrupt binary_compressed data: " + std::to_string(compressed) + " bytes cannot expand to " +
                            std::to_string(uncompressed));
    std::vector<std::uint8_t> raw(uncompressed);
    const auto got = lzf_decompress(data + 8, compressed, raw.data(), raw.size());
    if (!got || *got != uncompressed) throw Error(name, "corrupt LZF stream in binary_compressed data");
    CloudBuilder b(l.intensity != nullptr, *h.points);
    read_points(raw.data(), h, l, true, b);
    b.finish(out, name);
  } else {
    throw Error(name, "unknown DATA type " + quoted(h.data) + " (expected ascii, binary or binary_compressed)");
  }
  out.cloud.sensor_origin = h.viewpoint;
  return out;
}

LoadedCloud read_pcd(const std::string& path) { return parse_pcd(detail::MappedFile(path), path); }

void encode_pcd(std::ostream& out, const PointCloud& cloud, PcdEncoding encoding) {
  cloud.check_consistent();
  const bool wi = cloud.has_intensity();
  const std::size_t n = cloud.size();
  const char* data = encoding == PcdEncoding::Ascii ? "ascii" : encoding == PcdEncoding::Binary ? "binary" : "binary_compressed";
  out << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
      << (wi ? "FIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
             : "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n")
      << "WIDTH " << n << "\nHEIGHT 1\nVIEWPOINT " << cloud.sensor_origin.x() << ' '
      << cloud.sensor_origin.y() << ' ' << cloud.sensor_origin.z() << " 1 0 0 0\nPOINTS " << n << "\nDATA " << data << "\n";
  const std::size_t nf = wi ? 4 : 3;
  auto field = [&](std::size_t i, std::size_t f) { return f < 3 ? cloud.points[i][static_cast<int>(f)] : cloud.intensity[i]; };
  if (encoding == PcdEncoding::Ascii) {
    detail::write_ascii_rows(out, cloud);
  } else {
    std::vector<float> buf(n * nf);
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t f = 0; f < nf; ++f)
        buf[encoding == PcdEncoding::Binary ? i * nf + f : f * n + i] = field(i, f);
    static_assert(sizeof(float) == 4);
    const auto* raw = reinterpret_cast<const std::uint8_t*>(buf.data());
    const std::size_t bytes = buf.size() * sizeof(float);
    if (encoding == PcdEncoding::Binary) {
      out.write(reinterpret_cast<const char*>(raw), static_cast<std::streamsize>(bytes));
    } else {
      if (bytes > 0xffffffffu) throw Error("PCD writer", "binary_compressed holds at most 4 GiB");
      const auto packed = lzf_compress(raw, bytes);
      const std::uint32_t sizes[2] = {static_cast<std::uint32_t>(packed.size()), static_cast<std::uint32_t>(bytes)};
      for (std::uint32_t s : sizes) {
        const char le[4] = {char(s & 0xff), char((s >> 8) & 0xff), char((s >> 16) & 0xff), char((s >> 24) & 0xff)};
        out.write(le, 4);
      }
      out.write(reinterpret_cast<const char*>(packed.data()), static_cast<std::streamsize>(packed.size()));
    }
  }
}

void write_pcd(const std::string& path, const PointCloud& cloud, PcdEncoding encoding) {
  write_atomically(path, [&](std::ostream& out) { encode_pcd(out, cloud, encoding); });
}

}  // namespace slidemap::io

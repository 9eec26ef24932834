// SPDX-License-Identifier: GPL-3.0-or-later
// PLY reader and writer, after Greg Turk's PLY description (the format paulbourke.net reproduces).
#include "geometry/io/ply.hpp"

#include <bit>
#include <charconv>
#include <cstring>
#include <optional>

#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/reader_util.hpp"

namespace slidemap::io {

namespace {

using detail::checked_add;
using detail::checked_mul;
using detail::quoted;

struct Scalar {
  char kind = 'F';  ///< 'F', 'I' or 'U'
  std::size_t size = 4;
};

struct Property {
  std::string name;
  Scalar type;
  bool is_list = false;
  Scalar count_type;  ///< for lists
};

struct Element {
  std::string name;
  std::size_t count = 0;
  std::vector<Property> props;
};

enum class Encoding { Ascii, Little, Big };

struct Header {
  Encoding encoding = Encoding::Ascii;
  std::string encoding_name;
  std::vector<Element> elements;
  std::size_t data_offset = 0;
  std::size_t lines = 0;  ///< header lines, for ascii line numbers
};

std::optional<Scalar> scalar_type(std::string_view t) {
  if (t == "char" || t == "int8") return Scalar{'I', 1};
  if (t == "uchar" || t == "uint8") return Scalar{'U', 1};
  if (t == "short" || t == "int16") return Scalar{'I', 2};
  if (t == "ushort" || t == "uint16") return Scalar{'U', 2};
  if (t == "int" || t == "int32") return Scalar{'I', 4};
  if (t == "uint" || t == "uint32") return Scalar{'U', 4};
  if (t == "float" || t == "float32") return Scalar{'F', 4};
  if (t == "double" || t == "float64") return Scalar{'F', 8};
  return std::nullopt;
}

Header parse_header(std::string_view bytes, const std::string& name) {
  Header h;
  detail::LineReader lines(bytes, name);
  std::string_view line;
  if (!lines.next(line) || line != "ply") throw Error(name, "not a PLY file (first line is not 'ply')");
  bool have_format = false;
  while (true) {
    if (!lines.next(line)) throw Error(name, "PLY header has no end_header line");
    const std::string where = "line " + std::to_string(lines.line_number()) + ": ";
    const auto tok = detail::split_tokens(line);
    if (tok.empty()) continue;
    const std::string_view key = tok[0];
    if (key == "comment" || key == "obj_info") continue;
    if (key == "end_header") break;
    if (key == "format") {
      if (tok.size() != 3) throw Error(name, where + "bad format line");
      if (tok[1] == "ascii") h.encoding = Encoding::Ascii;
      else if (tok[1] == "binary_little_endian") h.encoding = Encoding::Little;
      else if (tok[1] == "binary_big_endian") h.encoding = Encoding::Big;
      else throw Error(name, where + "unknown PLY format " + quoted(tok[1]));
      h.encoding_name = std::string(tok[1]);
      have_format = true;
    } else if (key == "element") {
      std::size_t n;
      if (tok.size() != 3 || !detail::parse_size(tok[2], n)) throw Error(name, where + "bad element line");
      h.elements.push_back(Element{std::string(tok[1]), n, {}});
    } else if (key == "property") {
      if (h.elements.empty()) throw Error(name, where + "property before any element");
      Property p;
      if (tok.size() == 3) {
        const auto t = scalar_type(tok[1]);
        if (!t) throw Error(name, where + "unknown property type " + quoted(tok[1]));
        p.type = *t;
        p.name = std::string(tok[2]);
      } else if (tok.size() == 5 && tok[1] == "list") {
        const auto c = scalar_type(tok[2]);
        const auto t = scalar_type(tok[3]);
        if (!c || !t || c->kind == 'F') throw Error(name, where + "bad list property types");
        p.is_list = true;
        p.count_type = *c;
        p.type = *t;
        p.name = std::string(tok[4]);
      } else {
        throw Error(name, where + "bad property line");
      }
      h.elements.back().props.push_back(p);
    } else {
      throw Error(name, where + "unknown PLY header keyword " + quoted(key));
    }
  }
  if (!have_format) throw Error(name, "PLY header has no format line");
  h.data_offset = lines.offset();
  h.lines = lines.line_number();
  return h;
}

int find_prop(const Element& e, std::initializer_list<std::string_view> names) {
  for (std::string_view n : names)
    for (std::size_t i = 0; i < e.props.size(); ++i)
      if (!e.props[i].is_list && e.props[i].name == n) return static_cast<int>(i);
  return -1;
}

// Binary cursor with bounds checks: every read names the element that ran out.
struct Cursor {
  const std::uint8_t* p;
  std::size_t n, pos = 0;
  bool big;
  const std::string& name;
  void need(std::size_t k, const std::string& what) const {
    if (k > n - pos) throw Error(name, "truncated binary data in element " + quoted(what));
  }
  double scalar(const Scalar& s, const std::string& what) {
    need(s.size, what);
    const double v = detail::read_scalar(p + pos, s.kind, s.size, big);
    pos += s.size;
    return v;
  }
  void skip_list(const Property& pr, const std::string& what) {
    const double c = scalar(pr.count_type, what);
    if (c < 0) throw Error(name, "negative list length in element " + quoted(what));
    // Larger than any file: also keeps the cast below defined (a u64 count can reach 2^64).
    if (c > 1e15) throw Error(name, "truncated binary data in element " + quoted(what) + " (list length too large)");
    std::size_t bytes;
    if (!checked_mul(static_cast<std::size_t>(c), pr.type.size, bytes)) throw Error(name, "list length overflows");
    need(bytes, what);
    pos += bytes;
  }
};

// Ascii token stream with line numbers (PLY ascii is one element per line by convention, but the
// grammar is a token stream; reading tokens accepts both).
struct Tokens {
  std::string_view s;
  std::size_t pos = 0, line;
  const std::string& name;
  std::size_t line_start = 0;  ///< offset of the current line, for the line length bound
  void check_line_length() const {
    if (pos - line_start > detail::kMaxLineBytes + 1)
      throw Error(name, "line " + std::to_string(line) + ": longer than 1 MiB (not a text line)");
  }
  std::string_view next(const std::string& what) {
    while (pos < s.size() && (s[pos] == ' ' || s[pos] == '\t' || s[pos] == '\r' || s[pos] == '\n')) {
      if (s[pos] == '\n') ++line, line_start = pos + 1;
      ++pos;
      if ((pos & 0xffff) == 0) check_line_length();
    }
    check_line_length();
    if (pos >= s.size()) throw Error(name, "truncated data: the file ends inside element " + quoted(what));
    const std::size_t start = pos;
    while (pos < s.size() && !(s[pos] == ' ' || s[pos] == '\t' || s[pos] == '\r' || s[pos] == '\n')) {
      ++pos;
      if ((pos & 0xffff) == 0) check_line_length();
    }
    check_line_length();
    return s.substr(start, pos - start);
  }
  double number(const std::string& what) {
    const std::string_view t = next(what);
    double v;
    if (!detail::parse_double(t, v)) throw Error(name, "line " + std::to_string(line) + ": not a number: " + quoted(t));
    return v;
  }
  void skip_list(const std::string& what) {
    const double c = number(what);
    if (!(c >= 0 && c <= 1e15) || c != static_cast<double>(static_cast<std::size_t>(c)))
      throw Error(name, "line " + std::to_string(line) + ": bad list length");
    for (std::size_t k = 0, m = static_cast<std::size_t>(c); k < m; ++k) number(what);
  }
};

}  // namespace

LoadedCloud parse_ply(std::string_view bytes, const std::string& name) {
  const Header h = parse_header(bytes, name);
  std::size_t vi = h.elements.size();
  for (std::size_t i = 0; i < h.elements.size(); ++i)
    if (h.elements[i].name == "vertex") {
      vi = i;
      break;
    }
  if (vi == h.elements.size()) throw Error(name, "PLY file has no vertex element");
  const Element& ve = h.elements[vi];
  const int ix = find_prop(ve, {"x"}), iy = find_prop(ve, {"y"}), iz = find_prop(ve, {"z"});
  const int ii = find_prop(ve, {"intensity", "scalar_intensity", "scalar_Intensity", "Intensity", "reflectance"});
  if (ix < 0 || iy < 0 || iz < 0) throw Error(name, "PLY vertex element has no x, y and z properties");

  LoadedCloud out;
  out.info.format = CloudFormat::Ply;
  out.info.encoding = h.encoding_name;
  for (const Property& p : ve.props) out.info.fields.push_back(p.name);
  out.info.declared_points = ve.count;
  out.info.width = ve.count;
  out.info.height = 1;
  if (ve.count == 0) throw Error(name, "no finite points (the header declares 0 vertices)");

  const std::string_view data = bytes.substr(h.data_offset);
  double v[4] = {0, 0, 0, 0};
  auto slot = [&](std::size_t k) -> int {
    const int ik = static_cast<int>(k);
    return ik == ix ? 0 : ik == iy ? 1 : ik == iz ? 2 : ik == ii ? 3 : -1;
  };
  if (h.encoding == Encoding::Ascii) {
    Tokens t{data, 0, h.lines + 1, name};
    for (std::size_t e = 0; e < vi; ++e) {
      const Element& el = h.elements[e];
      if (el.props.empty()) continue;
      for (std::size_t k = 0; k < el.count; ++k)
        for (const Property& p : el.props) p.is_list ? t.skip_list(el.name) : (void)t.number(el.name);
    }
    detail::CloudBuilder b(ii >= 0, std::min(ve.count, data.size() / 2));
    for (std::size_t k = 0; k < ve.count; ++k) {
      for (std::size_t j = 0; j < ve.props.size(); ++j) {
        if (ve.props[j].is_list) {
          t.skip_list("vertex");
          continue;
        }
        const double x = t.number("vertex");
        if (const int s = slot(j); s >= 0) v[s] = x;
      }
      b.add(v[0], v[1], v[2], v[3]);
    }
    b.finish(out, name);
  } else {
    Cursor c{reinterpret_cast<const std::uint8_t*>(data.data()), data.size(), 0, h.encoding == Encoding::Big, name};
    for (std::size_t e = 0; e < vi; ++e) {
      const Element& el = h.elements[e];
      if (el.props.empty()) continue;
      for (std::size_t k = 0; k < el.count; ++k)
        for (const Property& p : el.props) p.is_list ? c.skip_list(p, el.name) : (void)(c.pos += (c.need(p.type.size, el.name), p.type.size));
    }
    // Fixed-size vertices: check the whole block up front, so the declared count cannot make us reserve
    // memory the file does not back.
    bool fixed = true;
    std::size_t stride = 0;
    for (const Property& p : ve.props) {
      fixed = fixed && !p.is_list;
      stride += p.type.size;
    }
    std::size_t block;
    if (fixed && (!checked_mul(stride, ve.count, block) || block > c.n - c.pos))
      throw Error(name, "truncated binary data: the header declares " + std::to_string(ve.count) + " vertices of " +
                            std::to_string(stride) + " bytes but only " + std::to_string(c.n - c.pos) + " bytes follow");
    detail::CloudBuilder b(ii >= 0, fixed ? ve.count : std::min(ve.count, c.n - c.pos));
    for (std::size_t k = 0; k < ve.count; ++k) {
      for (std::size_t j = 0; j < ve.props.size(); ++j) {
        const Property& p = ve.props[j];
        if (p.is_list) {
          c.skip_list(p, "vertex");
          continue;
        }
        const double x = c.scalar(p.type, "vertex");
        if (const int s = slot(j); s >= 0) v[s] = x;
      }
      b.add(v[0], v[1], v[2], v[3]);
    }
    b.finish(out, name);
  }
  return out;
}

LoadedCloud read_ply(const std::string& path) { return parse_ply(detail::MappedFile(path), path); }

void encode_ply(std::ostream& out, const PointCloud& cloud, PlyEncoding encoding) {
  cloud.check_consistent();
  const bool wi = cloud.has_intensity();
  const std::size_t n = cloud.size();
  const char* fmt = encoding == PlyEncoding::Ascii ? "ascii" : encoding == PlyEncoding::BinaryLittleEndian ? "binary_little_endian" : "binary_big_endian";
  out << "ply\nformat " << fmt << " 1.0\ncomment written by slidemap\nelement vertex " << n
      << "\nproperty float x\nproperty float y\nproperty float z\n"
      << (wi ? "property float intensity\n" : "") << "end_header\n";
  const std::size_t nf = wi ? 4 : 3;
  auto field = [&](std::size_t i, std::size_t f) { return f < 3 ? cloud.points[i][static_cast<int>(f)] : cloud.intensity[i]; };
  if (encoding == PlyEncoding::Ascii) {
    detail::write_ascii_rows(out, cloud);
    return;
  }
  const bool swap = (encoding == PlyEncoding::BinaryBigEndian) != (std::endian::native == std::endian::big);
  std::vector<char> buf(n * nf * 4);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t f = 0; f < nf; ++f) {
      const float x = field(i, f);
      char b[4];
      std::memcpy(b, &x, 4);
      if (swap) std::swap(b[0], b[3]), std::swap(b[1], b[2]);
      std::memcpy(buf.data() + (i * nf + f) * 4, b, 4);
    }
  out.write(buf.data(), static_cast<std::streamsize>(buf.size()));
}

void write_ply(const std::string& path, const PointCloud& cloud, PlyEncoding encoding) {
  write_atomically(path, [&](std::ostream& out) { encode_ply(out, cloud, encoding); });
}

}  // namespace slidemap::io

// SPDX-License-Identifier: GPL-3.0-or-later
// LAS reader and writer after the ASPRS "LAS Specification 1.4 - R15" (and 1.1-1.3, whose headers are
// prefixes of 1.4's): public header, variable length records (the Extra Bytes record: LASF_Spec 4,
// 192-byte descriptors), point data records of formats 0-10, extended VLRs (1.4).
#include "geometry/io/las.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>

#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/reader_util.hpp"

namespace slidemap::io {
namespace {

using detail::checked_add;
using detail::checked_mul;

constexpr std::size_t kHeader12 = 227, kHeader13 = 235, kHeader14 = 375;
constexpr std::size_t kVlrHeader = 54, kEvlrHeader = 60, kExtraBytesDescriptor = 192;
// Bytes of each point data format's standard dimensions (spec table 7 to 17).
constexpr std::size_t kCoreSize[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};

const char* laz_advice() {
  return "LAZ (LASzip-compressed LAS) is not supported: decompress it first (laszip -i IN.laz -o OUT.las, or "
         "pdal translate IN.laz OUT.las)";
}

std::uint64_t u(const std::uint8_t* p, std::size_t size) {
  std::uint64_t v = 0;
  for (std::size_t k = 0; k < size; ++k) v |= std::uint64_t(p[k]) << (8 * k);
  return v;
}
double f64(const std::uint8_t* p) {
  double d;
  std::memcpy(&d, p, 8);  // LAS is little-endian, as is every machine slidemap builds on
  return d;
}
std::int32_t i32(const std::uint8_t* p) { return static_cast<std::int32_t>(static_cast<std::uint32_t>(u(p, 4))); }

std::string fixed_string(const std::uint8_t* p, std::size_t n) {
  std::size_t len = 0;
  while (len < n && p[len] != 0) ++len;
  return std::string(reinterpret_cast<const char*>(p), len);
}

// The standard dimensions' names, as laspy names them (x y z for its scaled X Y Z).
std::vector<std::string> standard_fields(unsigned format) {
  std::vector<std::string> f = {"x", "y", "z", "intensity", "return_number", "number_of_returns"};
  if (format >= 6) {
    f.insert(f.end(), {"synthetic", "key_point", "withheld", "overlap", "scanner_channel", "scan_direction_flag",
                       "edge_of_flight_line", "classification", "user_data", "scan_angle", "point_source_id", "gps_time"});
  } else {
    f.insert(f.end(), {"scan_direction_flag", "edge_of_flight_line", "classification", "synthetic", "key_point", "withheld",
                       "scan_angle_rank", "user_data", "point_source_id"});
    if (format == 1 || format >= 3) f.push_back("gps_time");
  }
  if (format == 2 || format == 3 || format == 5 || format == 7 || format == 8 || format == 10)
    f.insert(f.end(), {"red", "green", "blue"});
  if (format == 8 || format == 10) f.push_back("nir");
  if (format == 4 || format == 5 || format == 9 || format == 10)
    f.insert(f.end(), {"wavepacket_index", "wavepacket_offset", "wavepacket_size", "return_point_wave_location", "x_t",
                       "y_t", "z_t"});
  return f;
}

// One extra-bytes dimension (spec table 24): its type, components and byte offset within the extra bytes.
struct ExtraDim {
  std::string name;
  char kind = 'U';           ///< 'U', 'I' or 'F'
  std::size_t size = 1;      ///< bytes a component
  std::size_t components = 1;
  std::size_t offset = 0;
  double scale[3] = {1, 1, 1}, add[3] = {0, 0, 0};
};

// Parses the Extra Bytes record's descriptors; throws when they need more bytes than the record has.
std::vector<ExtraDim> extra_dims(const std::uint8_t* p, std::size_t length, std::size_t extra_bytes, const std::string& name) {
  if (length % kExtraBytesDescriptor != 0)
    throw Error(name, "Extra Bytes record of " + std::to_string(length) + " bytes is not a multiple of 192");
  std::vector<ExtraDim> dims;
  std::size_t offset = 0;
  for (std::size_t at = 0; at < length; at += kExtraBytesDescriptor) {
    const std::uint8_t* d = p + at;
    const unsigned type = d[2], options = d[3];
    ExtraDim e;
    e.name = fixed_string(d + 4, 32);
    if (type == 0) {  // undocumented extra bytes: `options` holds their count
      e.kind = 'U', e.size = 1, e.components = options;
    } else if (type <= 30) {
      static constexpr char kinds[10] = {'U', 'I', 'U', 'I', 'U', 'I', 'U', 'I', 'F', 'F'};
      static constexpr std::size_t sizes[10] = {1, 1, 2, 2, 4, 4, 8, 8, 4, 8};
      const unsigned base = (type - 1) % 10;
      e.kind = kinds[base], e.size = sizes[base], e.components = 1 + (type - 1) / 10;
    } else {
      throw Error(name, "extra bytes dimension '" + e.name + "' has unknown data type " + std::to_string(type));
    }
    for (std::size_t k = 0; k < 3 && type != 0; ++k) {
      if (options & 0x08) e.scale[k] = f64(d + 112 + 8 * k);
      if (options & 0x10) e.add[k] = f64(d + 136 + 8 * k);
      if (!std::isfinite(e.scale[k]) || !std::isfinite(e.add[k]))
        throw Error(name, "extra bytes dimension '" + e.name + "' has a scale or offset that is not finite");
    }
    e.offset = offset;
    offset += e.size * e.components;  // at most 8 x 3 bytes a descriptor: no overflow
    if (offset > extra_bytes)
      throw Error(name, "the Extra Bytes record describes " + std::to_string(offset) + " bytes a point but the records have " +
                            std::to_string(extra_bytes));
    if (e.components > 0) dims.push_back(std::move(e));
  }
  return dims;
}

}  // namespace

LoadedCloud parse_las(std::string_view bytes, const std::string& name) {
  const auto* b = reinterpret_cast<const std::uint8_t*>(bytes.data());
  const std::size_t n_bytes = bytes.size();
  if (n_bytes < 4 || std::memcmp(b, "LASF", 4) != 0) throw Error(name, "not a LAS file (it does not start with 'LASF')");
  if (n_bytes < kHeader12) throw Error(name, "truncated LAS header: " + std::to_string(n_bytes) + " bytes, at least 227 needed");
  const unsigned major = b[24], minor = b[25];
  if (major != 1 || minor > 4)
    throw Error(name, "unsupported LAS version " + std::to_string(major) + "." + std::to_string(minor) + " (1.0 to 1.4 are read)");
  const std::size_t header_size = u(b + 94, 2), point_offset = u(b + 96, 4), n_vlrs = u(b + 100, 4);
  const unsigned format_byte = b[104];
  const std::size_t record_length = u(b + 105, 2);
  const std::size_t need_header = minor >= 4 ? kHeader14 : minor == 3 ? kHeader13 : kHeader12;
  if (header_size < need_header || header_size > n_bytes)
    throw Error(name, "LAS " + std::to_string(major) + "." + std::to_string(minor) + " header size " + std::to_string(header_size) +
                          " (at least " + std::to_string(need_header) + ", within the file's " + std::to_string(n_bytes) + " bytes)");
  if (format_byte & 0xC0) throw Error(name, laz_advice());
  const unsigned format = format_byte;
  if (format > 10) throw Error(name, "unknown LAS point data format " + std::to_string(format) + " (0 to 10 are read)");
  if (record_length < kCoreSize[format])
    throw Error(name, "point data format " + std::to_string(format) + " needs " + std::to_string(kCoreSize[format]) +
                          "-byte records, the header says " + std::to_string(record_length));
  std::size_t count = u(b + 107, 4);
  if (minor >= 4) {
    const std::uint64_t count64 = u(b + 247, 8);
    if (count64 != 0 || count == 0) count = count64;
  }
  if (point_offset < header_size || point_offset > n_bytes)
    throw Error(name, "offset to point data " + std::to_string(point_offset) + " outside the file (header " +
                          std::to_string(header_size) + " bytes, file " + std::to_string(n_bytes) + ")");
  double scale[3], offset[3];
  for (int k = 0; k < 3; ++k) {
    scale[k] = f64(b + 131 + 8 * k), offset[k] = f64(b + 155 + 8 * k);
    if (!std::isfinite(scale[k]) || scale[k] == 0 || !std::isfinite(offset[k]))
      throw Error(name, "LAS header: scale and offset must be finite and the scale non-zero");
  }

  LoadedCloud out;
  out.info.format = CloudFormat::Las;
  out.info.encoding = "LAS " + std::to_string(major) + "." + std::to_string(minor) + " point format " + std::to_string(format);
  out.info.fields = standard_fields(format);
  out.info.declared_points = count;
  out.info.width = count;
  out.info.height = 1;

  // Variable length records, between the header and the points; then (1.4) extended ones after them.
  const std::size_t extra_bytes = record_length - kCoreSize[format];
  std::vector<ExtraDim> dims;
  bool have_extra_record = false;
  auto visit = [&](const std::string& user_id, std::size_t record_id, const std::uint8_t* data, std::size_t length) {
    if (user_id == "laszip encoded") throw Error(name, laz_advice());
    if (user_id == "LASF_Spec" && record_id == 4 && !have_extra_record) {
      dims = extra_dims(data, length, extra_bytes, name);
      have_extra_record = true;
    }
  };
  std::size_t at = header_size;
  for (std::size_t i = 0; i < n_vlrs; ++i) {
    if (point_offset - at < kVlrHeader)
      throw Error(name, "variable length record " + std::to_string(i + 1) + " of " + std::to_string(n_vlrs) +
                            " does not fit before the point data");
    const std::size_t length = u(b + at + 20, 2);  // reserved u16, user id [16], record id u16, length u16
    if (point_offset - at - kVlrHeader < length)
      throw Error(name, "variable length record " + std::to_string(i + 1) + " (" + std::to_string(length) +
                            " bytes) runs into the point data");
    visit(fixed_string(b + at + 2, 16), u(b + at + 18, 2), b + at + kVlrHeader, length);
    at += kVlrHeader + length;
  }
  std::size_t point_bytes = 0, points_end = 0;
  if (!checked_mul(count, record_length, point_bytes) || !checked_add(point_offset, point_bytes, points_end) || points_end > n_bytes)
    throw Error(name, "truncated point data: the header declares " + std::to_string(count) + " points of " +
                          std::to_string(record_length) + " bytes but only " + std::to_string(n_bytes - point_offset) +
                          " bytes follow the header");
  if (minor >= 4) {
    std::uint64_t evlr_at = u(b + 235, 8);
    const std::uint64_t n_evlrs = u(b + 243, 4);
    for (std::uint64_t i = 0; i < n_evlrs; ++i) {
      if (evlr_at < points_end || evlr_at > n_bytes || n_bytes - evlr_at < kEvlrHeader)
        throw Error(name, "extended variable length record " + std::to_string(i + 1) + " outside the file");
      const std::uint64_t length = u(b + evlr_at + 20, 8);
      if (n_bytes - evlr_at - kEvlrHeader < length)
        throw Error(name, "extended variable length record " + std::to_string(i + 1) + " runs past the end of the file");
      visit(fixed_string(b + evlr_at + 2, 16), u(b + evlr_at + 18, 2), b + evlr_at + kEvlrHeader, length);
      evlr_at += kEvlrHeader + length;
    }
  }
  if (count == 0) throw Error(name, "no finite points (the header declares 0 points)");
  if (extra_bytes > 0 && !have_extra_record) out.info.fields.push_back("extra_bytes");  // undescribed: listed, not kept
  for (const ExtraDim& d : dims) {
    out.info.fields.push_back(d.name);
    out.attributes.push_back({d.name, d.components, {}});
    out.attributes.back().values.reserve(count * d.components);  // backed by the file: count fits in it
  }

  detail::CloudBuilder builder(true, count);
  const std::uint8_t* rec = b + point_offset;
  for (std::size_t i = 0; i < count; ++i, rec += record_length) {
    const double x = i32(rec) * scale[0] + offset[0], y = i32(rec + 4) * scale[1] + offset[1],
                 z = i32(rec + 8) * scale[2] + offset[2];
    builder.add(x, y, z, static_cast<double>(u(rec + 12, 2)));
    const std::uint8_t* extra = rec + kCoreSize[format];
    for (std::size_t k = 0; k < dims.size(); ++k) {
      const ExtraDim& d = dims[k];
      for (std::size_t c = 0; c < d.components; ++c) {
        const double raw = detail::read_scalar(extra + d.offset + c * d.size, d.kind, d.size, false);
        const std::size_t sc = std::min<std::size_t>(c, 2);
        out.attributes[k].values.push_back(raw * d.scale[sc] + d.add[sc]);
      }
    }
  }
  // The attributes follow the points kept: a point dropped as not finite (possible only through a
  // scale so large that x overflows a float) takes its attribute values with it.
  builder.finish(out, name);
  if (out.info.dropped_nonfinite > 0) out.attributes.clear();
  return out;
}

LoadedCloud read_las(const std::string& path) { return parse_las(detail::MappedFile(path), path); }

void encode_las(std::ostream& out, const PointCloud& cloud) {
  cloud.check_consistent();
  const std::size_t n = cloud.size();
  if (n > std::numeric_limits<std::uint32_t>::max()) throw Error("LAS writer", "LAS 1.2 holds at most 2^32 - 1 points");
  const BoundingBox box = bounding_box(cloud);
  double scale[3], offset[3];
  for (int k = 0; k < 3; ++k) {
    offset[k] = box.empty() ? 0.0 : std::floor(box.min[k]);
    scale[k] = 1e-4;
    const double span = box.empty() ? 0.0 : box.max[k] - offset[k];
    while (span / scale[k] > 2147483000.0) scale[k] *= 10;
  }
  std::vector<std::uint8_t> h(kHeader12, 0);
  auto put = [&](std::size_t at, std::uint64_t v, std::size_t size) {
    for (std::size_t k = 0; k < size; ++k) h[at + k] = static_cast<std::uint8_t>(v >> (8 * k));
  };
  auto put_f64 = [&](std::size_t at, double v) { std::memcpy(h.data() + at, &v, 8); };
  std::memcpy(h.data(), "LASF", 4);
  h[24] = 1, h[25] = 2;
  std::memcpy(h.data() + 26, "slidemap", 8);  // system identifier
  std::memcpy(h.data() + 58, "slidemap", 8);  // generating software
  const auto today = std::chrono::floor<std::chrono::days>(std::chrono::system_clock::now());
  const std::chrono::year_month_day ymd(today);
  const auto jan1 = std::chrono::sys_days(std::chrono::year_month_day(ymd.year(), std::chrono::January, std::chrono::day(1)));
  put(90, static_cast<std::uint64_t>((today - jan1).count() + 1), 2);
  put(92, static_cast<std::uint64_t>(static_cast<int>(ymd.year())), 2);
  put(94, kHeader12, 2);
  put(96, kHeader12, 4);
  put(100, 0, 4);
  h[104] = 0;
  put(105, kCoreSize[0], 2);
  put(107, n, 4);
  put(111, n, 4);  // every point a first (and only) return
  Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
  std::vector<std::uint8_t> rec(n * kCoreSize[0], 0);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint8_t* r = rec.data() + i * kCoreSize[0];
    for (int k = 0; k < 3; ++k) {
      const double q = std::nearbyint((double(cloud.points[i][k]) - offset[k]) / scale[k]);
      const auto v = static_cast<std::int32_t>(q);
      const auto uv = static_cast<std::uint32_t>(v);
      for (int byte = 0; byte < 4; ++byte) r[4 * k + byte] = static_cast<std::uint8_t>(uv >> (8 * byte));
      const double stored = v * scale[k] + offset[k];
      if (i == 0 || stored < lo[k]) lo[k] = stored;
      if (i == 0 || stored > hi[k]) hi[k] = stored;
    }
    double intensity = cloud.has_intensity() ? double(cloud.intensity[i]) : 0.0;
    intensity = std::isnan(intensity) ? 0.0 : std::clamp(std::nearbyint(intensity), 0.0, 65535.0);
    const auto iv = static_cast<std::uint16_t>(intensity);
    r[12] = static_cast<std::uint8_t>(iv), r[13] = static_cast<std::uint8_t>(iv >> 8);
    r[14] = 0x09;  // return number 1 of 1
  }
  for (int k = 0; k < 3; ++k) {
    put_f64(131 + 8 * k, scale[k]);
    put_f64(155 + 8 * k, offset[k]);
    put_f64(179 + 16 * k, hi[k]);  // max x, min x, max y, min y, max z, min z
    put_f64(187 + 16 * k, lo[k]);
  }
  out.write(reinterpret_cast<const char*>(h.data()), static_cast<std::streamsize>(h.size()));
  out.write(reinterpret_cast<const char*>(rec.data()), static_cast<std::streamsize>(rec.size()));
}

void write_las(const std::string& path, const PointCloud& cloud) {
  write_atomically(path, [&](std::ostream& out) { encode_las(out, cloud); });
}

}  // namespace slidemap::io

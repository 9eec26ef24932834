// SPDX-License-Identifier: GPL-3.0-or-later
#include "geometry/io/cloud_io.hpp"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "geometry/error.hpp"
#include "geometry/io/las.hpp"
#include "geometry/io/pcd.hpp"
#include "geometry/io/ply.hpp"
#include "geometry/io/ptx.hpp"
#include "geometry/io/reader_util.hpp"
#include "geometry/io/threedtk.hpp"
#include "geometry/io/xyz.hpp"

namespace slidemap::io {

namespace detail {

void require_regular_file(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    if (errno == ENOENT || errno == ENOTDIR) throw Error(path, "no such file");
    throw Error(path, std::string("cannot open: ") + std::strerror(errno));
  }
  if (S_ISREG(st.st_mode)) return;
  if (S_ISDIR(st.st_mode)) throw Error(path, "is a directory, not a file");
  const char* what = S_ISFIFO(st.st_mode)   ? "a FIFO (named pipe)"
                     : S_ISCHR(st.st_mode)  ? "a character device"
                     : S_ISBLK(st.st_mode)  ? "a block device"
                     : S_ISSOCK(st.st_mode) ? "a socket"
                                            : "a special file";
  throw Error(path, std::string("is ") + what + ", not a regular file");
}

namespace {
// Opens a file that stat() said is regular. O_NONBLOCK: should it have been swapped for a FIFO since,
// open() returns at once instead of waiting for a writer, and fstat() below refuses it.
int open_regular(const std::string& path, std::size_t& size) {
  require_regular_file(path);
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw Error(path, std::string("cannot open: ") + std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw Error(path, "not a regular file");
  }
  if (st.st_size <= 0) {
    ::close(fd);
    throw Error(path, "empty file");
  }
  size = static_cast<std::size_t>(st.st_size);
  return fd;
}
}  // namespace

MappedFile::MappedFile(const std::string& path) {
  std::size_t size = 0;
  const int fd = open_regular(path, size);
  void* p = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  const int mmap_errno = errno;
  ::close(fd);
  if (p == MAP_FAILED) throw Error(path, std::string("cannot map: ") + std::strerror(mmap_errno));
  ::madvise(p, size, MADV_SEQUENTIAL);
  data_ = p;
  size_ = size;
}

MappedFile::~MappedFile() {
  if (data_) ::munmap(data_, size_);
}

std::string read_file_bytes(const std::string& path, std::size_t max_bytes) {
  std::size_t size = 0;
  const int fd = open_regular(path, size);
  if (size > max_bytes) {
    ::close(fd);
    throw Error(path, "file too large (" + std::to_string(size) + " bytes, at most " + std::to_string(max_bytes) + ")");
  }
  std::string bytes(size, '\0');
  std::size_t got = 0;
  while (got < size) {
    const ssize_t r = ::read(fd, bytes.data() + got, size - got);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) break;
    got += static_cast<std::size_t>(r);
  }
  ::close(fd);
  bytes.resize(got);  // a file that shrank since fstat: what is there
  if (bytes.empty()) throw Error(path, "empty file");
  return bytes;
}

bool is_resolution_line(std::string_view line) {
  std::size_t i = 0;
  auto blanks = [&] {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r' || line[i] == '\v' || line[i] == '\f')) ++i;
  };
  auto digits = [&] {
    const std::size_t start = i;
    while (i < line.size() && line[i] >= '0' && line[i] <= '9') ++i;
    return i > start;
  };
  blanks();
  if (!digits()) return false;
  blanks();
  if (i >= line.size() || (line[i] != 'x' && line[i] != 'X')) return false;
  ++i;
  blanks();
  if (!digits()) return false;
  blanks();
  return i == line.size();
}

bool parse_double(std::string_view t, double& v) {
  if (!t.empty() && t.front() == '+') t.remove_prefix(1);
  if (t.empty() || t.size() > 4096) return false;
  const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
  if (r.ec == std::errc::result_out_of_range) {
    // Overflow or underflow: fall back to strtod's saturating answer (inf or a denormal/0).
    const std::string s(t);
    char* end = nullptr;
    v = std::strtod(s.c_str(), &end);
    return end == s.c_str() + s.size();
  }
  return r.ec == std::errc() && r.ptr == t.data() + t.size();
}

bool parse_size(std::string_view t, std::size_t& v) {
  if (t.empty()) return false;
  const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
  return r.ec == std::errc() && r.ptr == t.data() + t.size();
}

std::vector<std::string_view> split_tokens(std::string_view line, bool commas) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  auto sep = [&](char c) { return c == ' ' || c == '\t' || c == '\v' || c == '\f' || (commas && c == ','); };
  while (i < line.size()) {
    while (i < line.size() && sep(line[i])) ++i;
    const std::size_t start = i;
    while (i < line.size() && !sep(line[i])) ++i;
    if (i > start) out.push_back(line.substr(start, i - start));
  }
  return out;
}

bool LineReader::next(std::string_view& line) {
  if (pos_ >= data_.size()) return false;
  // Look for the line break within the bound only (a '\r' before it is allowed past the bound): a
  // file without one is refused after 1 MiB, not scanned to its end.
  const std::size_t rest = data_.size() - pos_;
  const std::size_t found = data_.substr(pos_, std::min(rest, kMaxLineBytes + 2)).find('\n');
  if ((found == std::string_view::npos && rest > kMaxLineBytes + 1) || (found != std::string_view::npos && found > kMaxLineBytes + 1))
    throw Error(name_, "line " + std::to_string(line_no_ + 1) + ": longer than 1 MiB (not a text line)");
  const std::size_t nl = found == std::string_view::npos ? std::string_view::npos : pos_ + found;
  const std::size_t end = nl == std::string_view::npos ? data_.size() : nl;
  line = data_.substr(pos_, end - pos_);
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  pos_ = nl == std::string_view::npos ? data_.size() : nl + 1;
  ++line_no_;
  return true;
}

double read_scalar(const std::uint8_t* p, char kind, std::size_t size, bool big_endian) {
  std::uint8_t b[8];
  std::memcpy(b, p, size);
  if (big_endian != (std::endian::native == std::endian::big)) std::reverse(b, b + size);
  switch (kind) {
    case 'F':
      if (size == 4) { float f; std::memcpy(&f, b, 4); return f; }
      { double d; std::memcpy(&d, b, 8); return d; }
    case 'I':
      switch (size) {
        case 1: { std::int8_t v; std::memcpy(&v, b, 1); return v; }
        case 2: { std::int16_t v; std::memcpy(&v, b, 2); return v; }
        case 4: { std::int32_t v; std::memcpy(&v, b, 4); return v; }
        default: { std::int64_t v; std::memcpy(&v, b, 8); return static_cast<double>(v); }
      }
    default:
      switch (size) {
        case 1: return b[0];
        case 2: { std::uint16_t v; std::memcpy(&v, b, 2); return v; }
        case 4: { std::uint32_t v; std::memcpy(&v, b, 4); return v; }
        default: { std::uint64_t v; std::memcpy(&v, b, 8); return static_cast<double>(v); }
      }
  }
}

CloudBuilder::CloudBuilder(bool with_intensity, std::size_t reserve_hint) : with_intensity_(with_intensity) {
  // The hint comes from a header: callers cap it by the file size, this caps it again (4M points,
  // 64 MB); a larger cloud grows as its points arrive, so memory follows the points actually read.
  cloud_.reserve(std::min<std::size_t>(reserve_hint, std::size_t(1) << 22), with_intensity);
}

namespace {
// double -> float without undefined behaviour: out-of-range values become inf (as IEEE would round).
float to_float(double v) {
  if (std::isnan(v)) return std::numeric_limits<float>::quiet_NaN();
  if (std::abs(v) > static_cast<double>(std::numeric_limits<float>::max()))
    return v > 0 ? std::numeric_limits<float>::infinity() : -std::numeric_limits<float>::infinity();
  return static_cast<float>(v);
}
}  // namespace

void CloudBuilder::add(double x, double y, double z, double intensity) {
  const Eigen::Vector3f p(to_float(x), to_float(y), to_float(z));
  if (!p.allFinite()) {
    ++dropped_;
    return;
  }
  cloud_.points.push_back(p);
  if (with_intensity_) cloud_.intensity.push_back(to_float(intensity));
}

void CloudBuilder::finish(LoadedCloud& out, const std::string& name) {
  out.info.dropped_nonfinite = dropped_;
  if (cloud_.empty())
    throw Error(name, dropped_ ? "no finite points (all " + std::to_string(dropped_) + " points have a NaN or inf coordinate)"
                               : std::string("no finite points"));
  out.cloud = std::move(cloud_);
}

void write_ascii_rows(std::ostream& out, const PointCloud& cloud) {
  const std::size_t nf = cloud.has_intensity() ? 4 : 3;
  char buf[32];
  std::string line;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    line.clear();
    for (std::size_t f = 0; f < nf; ++f) {
      const float v = f < 3 ? cloud.points[i][static_cast<int>(f)] : cloud.intensity[i];
      const auto r = std::to_chars(buf, buf + sizeof buf, v);  // shortest form that reads back the same
      if (f) line += ' ';
      line.append(buf, r.ptr);
    }
    line += '\n';
    out << line;
  }
}

std::string quoted(std::string_view s) {
  std::string out = "'";
  for (char c : s.substr(0, 40)) out += (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) > 126) ? '?' : c;
  if (s.size() > 40) out += "...";
  return out + "'";
}

}  // namespace detail

CloudFormat format_from_path(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".pcd") return CloudFormat::Pcd;
  if (ext == ".ply") return CloudFormat::Ply;
  if (ext == ".xyz" || ext == ".txt" || ext == ".csv" || ext == ".pts") return CloudFormat::Xyz;
  if (ext == ".3d") return CloudFormat::ThreeDtk;
  if (ext == ".las") return CloudFormat::Las;
  if (ext == ".ptx") return CloudFormat::Ptx;
  if (ext == ".laz")
    throw Error(path, "LAZ (LASzip-compressed LAS) is not supported: decompress it first (laszip -i IN.laz -o OUT.las, "
                      "or pdal translate IN.laz OUT.las)");
  if (ext == ".e57") throw Error(path, "E57 is not supported: convert it first (e.g. pdal translate IN.e57 OUT.las)");
  if (ext == ".bag") throw Error(path, "ROS bags are not supported: export the scans first (e.g. to .pcd with pcl_ros's bag_to_pcd)");
  throw Error(path, "unknown point cloud extension " + detail::quoted(ext) +
                        " (expected .pcd, .ply, .xyz, .txt, .csv, .pts, .3d, .las or .ptx)");
}

const char* format_name(CloudFormat f) {
  switch (f) {
    case CloudFormat::Pcd: return "pcd";
    case CloudFormat::Ply: return "ply";
    case CloudFormat::Xyz: return "xyz";
    case CloudFormat::ThreeDtk: return "3dtk";
    case CloudFormat::Las: return "las";
    case CloudFormat::Ptx: return "ptx";
  }
  return "?";
}

LoadedCloud read_cloud(const std::string& path) {
  // Existence first, so a missing file with any name says "no such file".
  const detail::MappedFile file(path);
  const std::string_view bytes = file.bytes();
  switch (format_from_path(path)) {
    case CloudFormat::Pcd: return parse_pcd(bytes, path);
    case CloudFormat::Ply: return parse_ply(bytes, path);
    case CloudFormat::Xyz: return parse_xyz(bytes, path);
    case CloudFormat::ThreeDtk: return parse_3dtk_scan(bytes, path);
    case CloudFormat::Las: return parse_las(bytes, path);
    case CloudFormat::Ptx: return parse_ptx(bytes, path);
  }
  throw Error(path, "unsupported format");
}

void write_cloud(const std::string& path, const PointCloud& cloud, const WriteOptions& options) {
  cloud.check_consistent();
  const CloudFormat f = format_from_path(path);
  if (f == CloudFormat::Pcd) return write_pcd(path, cloud, options.pcd_encoding);
  if (f == CloudFormat::Ply) return write_ply(path, cloud, options.ply_encoding);
  if (f == CloudFormat::Las) return write_las(path, cloud);
  throw Error(path, std::string("cannot write ") + format_name(f) + " files (write .pcd, .ply or .las)");
}

}  // namespace slidemap::io

// SPDX-License-Identifier: GPL-3.0-or-later
#include "geometry/io/scan_listing.hpp"

#include <fnmatch.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "geometry/error.hpp"
#include "geometry/io/cloud_io.hpp"
#include "geometry/io/reader_util.hpp"
#include "geometry/io/threedtk.hpp"

namespace slidemap::io {
namespace {
namespace fs = std::filesystem;

constexpr std::size_t kSniffBytes = 64 * 1024;  // the content rule looks at this much of a file
constexpr std::size_t kSniffLines = 50;         // ... and at most this many data lines

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  return s;
}

bool is_digit(char c) { return c >= '0' && c <= '9'; }

// <0, 0, >0 in natural order, ignoring case and leading zeros.
int natural_compare(std::string_view a, std::string_view b) {
  std::size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (is_digit(a[i]) && is_digit(b[j])) {
      std::size_t ie = i, je = j;
      while (ie < a.size() && is_digit(a[ie])) ++ie;
      while (je < b.size() && is_digit(b[je])) ++je;
      std::size_t is = i, js = j;  // skip leading zeros
      while (is + 1 < ie && a[is] == '0') ++is;
      while (js + 1 < je && b[js] == '0') ++js;
      if (ie - is != je - js) return ie - is < je - js ? -1 : 1;
      if (const int c = a.substr(is, ie - is).compare(b.substr(js, je - js)); c != 0) return c;
      i = ie, j = je;
      continue;
    }
    const int ca = std::tolower(static_cast<unsigned char>(a[i])), cb = std::tolower(static_cast<unsigned char>(b[j]));
    if (ca != cb) return ca < cb ? -1 : 1;
    ++i, ++j;
  }
  if (i < a.size()) return 1;
  if (j < b.size()) return -1;
  return 0;
}

// Names of the files that sit beside scans in real datasets (KITTI's poses/calib/times, 3DTK's
// .pose, a registration's relative.txt, READMEs), matched at the start of the name, any case.
constexpr std::array<std::string_view, 7> kNotScanPrefixes = {"pose", "relative", "calib", "readme", "groundtruth", "ground_truth", "times"};

std::string read_head(const std::string& path, bool& whole) {
  whole = true;
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return {};  // stat() first: opening a FIFO would block
  std::ifstream in(path, std::ios::binary);
  std::string s(kSniffBytes + 1, '\0');
  in.read(s.data(), std::streamsize(s.size()));
  s.resize(std::size_t(in.gcount()));
  whole = s.size() <= kSniffBytes;
  if (!whole) s.resize(kSniffBytes);
  return s;
}

bool parse_number(const std::string& t, double& v) {
  if (t.empty()) return false;
  char* end = nullptr;
  v = std::strtod(t.c_str(), &end);
  return end == t.c_str() + t.size();
}

std::vector<std::string> tokens(std::string_view line) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : line) {
    if (c == ' ' || c == '\t' || c == ',' || c == '\r') {
      if (!cur.empty()) out.push_back(std::move(cur)), cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) out.push_back(std::move(cur));
  return out;
}

// The content rule for text point lists (.xyz .txt .csv .pts .3d): see docs/formats.md.
std::optional<std::string> text_not_a_scan(const std::string& head, bool whole, bool threedtk) {
  if (head.find('\0') != std::string::npos) return "binary data in a text point list";
  std::vector<std::vector<double>> rows;
  std::size_t pos = 0;
  bool first = true, header = false;
  while (pos < head.size() && rows.size() < kSniffLines) {
    std::size_t end = head.find('\n', pos);
    if (end == std::string::npos) {
      if (!whole) break;  // a line cut by the 64 KiB window
      end = head.size();
    }
    const std::string_view line(head.data() + pos, end - pos);
    pos = end + 1;
    const std::vector<std::string> t = tokens(line);
    if (t.empty() || t[0][0] == '#') continue;
    std::vector<double> row;
    double v = 0;
    bool numeric = true;
    for (const auto& s : t) {
      if (!parse_number(s, v)) numeric = false;
      row.push_back(v);
    }
    if (first) {
      first = false;
      // As the readers: a header line (first token not a number), a PTS count or a 3DTK resolution.
      header = !parse_number(t[0], v);
      if (header || (t.size() == 1 && std::floor(v) == v) || (threedtk && detail::is_resolution_line(line))) continue;
    }
    if (!numeric) return std::nullopt;  // the reader will say which value is wrong
    rows.push_back(std::move(row));
  }
  if (rows.empty()) return "no data lines";
  const std::size_t cols = rows.front().size();
  if (cols < 3) return "not a point list: its first data line has " + std::to_string(cols) + " value" + (cols == 1 ? "" : "s") + " (x y z needs 3)";
  // Named columns make a table of points: pose and matrix files (read_poses, read_matrix4) have none.
  if (header) return std::nullopt;
  const bool same = std::all_of(rows.begin(), rows.end(), [&](const auto& r) { return r.size() == cols; });
  const bool all_rows = whole && pos >= head.size();  // every line of the file was looked at
  if (same && cols == 12) return "KITTI poses: every line has 12 numbers (a 3x4 matrix a line)";
  if (same && cols == 16) return "4x4 matrices: every line has 16 numbers";
  if (same && cols == 4 && all_rows && rows.size() == 4) return "a 4x4 matrix: 4 lines of 4 numbers";
  if (same && cols == 4 && all_rows && rows.size() == 3) return "a 3x4 matrix: 3 lines of 4 numbers";
  if (same && cols == 8 && std::all_of(rows.begin(), rows.end(), [](const auto& r) {
        return std::abs(std::sqrt(r[4] * r[4] + r[5] * r[5] + r[6] * r[6] + r[7] * r[7]) - 1.0) < 1e-3;
      }))
    return "TUM poses: every line has 8 numbers ending in a unit quaternion";
  return std::nullopt;
}

std::optional<std::string> pcd_not_a_scan(const std::string& head) {
  static const std::array<std::string_view, 11> keys = {"VERSION", "FIELDS", "COLUMNS", "SIZE",  "TYPE", "COUNT",
                                                        "WIDTH",   "HEIGHT", "VIEWPOINT", "POINTS", "DATA"};
  std::size_t pos = 0;
  while (pos < head.size()) {
    std::size_t end = head.find('\n', pos);
    if (end == std::string::npos) end = head.size();
    const std::vector<std::string> t = tokens(std::string_view(head.data() + pos, end - pos));
    pos = end + 1;
    if (t.empty() || t[0][0] == '#') continue;
    for (auto k : keys)
      if (t[0] == k) return std::nullopt;
    return "not a PCD file: its header starts with '" + t[0].substr(0, 20) + "'";
  }
  return "not a PCD file: no header";
}

// A PTX file starts with its column and row counts, one integer a line, then the scanner position.
std::optional<std::string> ptx_not_a_scan(const std::string& head) {
  std::size_t pos = 0;
  for (int k = 0; k < 2; ++k) {
    const std::size_t end = std::min(head.find('\n', pos), head.size());
    const std::vector<std::string> t = tokens(std::string_view(head.data() + pos, end - pos));
    pos = end + 1;
    double v = 0;
    if (t.size() != 1 || !parse_number(t[0], v) || v < 0 || v != std::floor(v))
      return std::string("not a PTX file: it does not start with its column and row counts");
  }
  return std::nullopt;
}

bool same_file(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  return !a.empty() && !b.empty() && fs::equivalent(a, b, ec) && !ec;
}

}  // namespace

bool natural_less(std::string_view a, std::string_view b) {
  const int c = natural_compare(a, b);
  return c != 0 ? c < 0 : a < b;
}

std::optional<std::string> not_a_scan(const std::string& path) {
  const fs::path p(path);
  const std::string name = p.filename().string(), name_lower = lower(name);
  if (!name.empty() && name[0] == '.') return "a hidden file";
  const std::string ext = lower(p.extension().string());
  if (ext == ".pose") return "a 3DTK pose file (.pose)";
  if (ext == ".laz") return "LAZ (compressed LAS) is not supported: decompress it to .las first";
  CloudFormat format;
  try {
    format = format_from_path(path);
  } catch (const Error&) {
    return "not a point cloud extension (" + (ext.empty() ? std::string("none") : ext) + ")";
  }
  for (auto prefix : kNotScanPrefixes)
    if (name_lower.rfind(prefix, 0) == 0) return "named like a pose, calibration or notes file (" + std::string(prefix) + "*)";
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return "not a regular file";
  bool whole = false;
  const std::string head = read_head(path, whole);
  if (head.empty()) return "an empty file";
  switch (format) {
    case CloudFormat::Ply:
      if (head.rfind("ply\n", 0) != 0 && head.rfind("ply\r\n", 0) != 0) return std::string("not a PLY file: it does not start with 'ply'");
      return std::nullopt;
    case CloudFormat::Pcd: return pcd_not_a_scan(head);
    case CloudFormat::Xyz: return text_not_a_scan(head, whole, false);
    case CloudFormat::ThreeDtk: return text_not_a_scan(head, whole, true);
    case CloudFormat::Las:
      if (head.rfind("LASF", 0) != 0) return std::string("not a LAS file: it does not start with 'LASF'");
      return std::nullopt;
    case CloudFormat::Ptx: return ptx_not_a_scan(head);
  }
  return std::nullopt;
}

ScanListing list_scan_folder(const std::string& folder, const ScanListingConfig& config) {
  std::error_code ec;
  if (!fs::exists(folder, ec)) throw Error(folder, "no such folder");
  if (!fs::is_directory(folder, ec)) throw Error(folder, "not a folder");
  const bool is_output_folder = same_file(folder, config.output_folder);
  ScanListing out;
  fs::directory_iterator it(folder, ec);
  if (ec) throw Error(folder, "cannot list: " + ec.message());
  std::vector<std::string> threedtk, others;
  for (const auto& entry : it) {
    const std::string path = entry.path().string(), name = entry.path().filename().string();
    auto ignore = [&](std::string reason) { out.ignored.push_back({path, std::move(reason)}); };
    if (entry.is_directory(ec)) {
      ignore(same_file(entry.path(), config.output_folder) ? "the output folder" : "a folder (subfolders are not searched)");
      continue;
    }
    if (!entry.is_regular_file(ec)) {
      ignore("not a regular file");
      continue;
    }
    if (name[0] == '.') {
      ignore("a hidden file");
      continue;
    }
    if (!config.glob.empty() && fnmatch(config.glob.c_str(), name.c_str(), 0) != 0) {
      ignore("does not match the glob '" + config.glob + "'");
      continue;
    }
    if (is_output_folder && std::find(config.output_names.begin(), config.output_names.end(), name) != config.output_names.end()) {
      ignore("an output of this run (this folder is the output folder)");
      continue;
    }
    if (const auto reason = not_a_scan(path)) {
      ignore(*reason);
      continue;
    }
    (threedtk_scan_number(name) ? threedtk : others).push_back(path);
  }
  if (!threedtk.empty()) {
    out.scans = std::move(threedtk);
    for (auto& f : others) out.ignored.push_back({std::move(f), "not a scanNNN.3d of this 3DTK folder"});
  } else {
    out.scans = std::move(others);
  }
  auto by_name = [](const std::string& a, const std::string& b) {
    return natural_less(fs::path(a).filename().string(), fs::path(b).filename().string());
  };
  std::sort(out.scans.begin(), out.scans.end(), by_name);
  std::sort(out.ignored.begin(), out.ignored.end(), [&](const IgnoredFile& a, const IgnoredFile& b) { return by_name(a.path, b.path); });
  return out;
}

bool is_scan_list_path(const std::string& path) {
  const std::string ext = lower(fs::path(path).extension().string());
  return ext == ".lst" || ext == ".list";
}

std::vector<std::string> read_scan_list(const std::string& list_path) {
  std::error_code ec;
  const detail::MappedFile bytes(list_path);  // a regular file, lines of at most 1 MiB
  detail::LineReader lines(bytes, list_path);
  const fs::path base = fs::path(list_path).parent_path();
  std::vector<std::string> files;
  std::string_view line_view;
  while (lines.next(line_view)) {
    const std::size_t number = lines.line_number();
    const std::string line(line_view);
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const auto last = line.find_last_not_of(" \t\r");
    const fs::path named(line.substr(first, last - first + 1));
    const fs::path p = named.is_absolute() ? named : base / named;
    const std::string where = "line " + std::to_string(number) + ": ";
    if (!fs::exists(p, ec)) throw Error(list_path, where + "no such file: " + p.string());
    if (fs::is_directory(p, ec)) throw Error(list_path, where + "is a folder: " + p.string());
    try {
      format_from_path(p.string());
    } catch (const Error& e) {
      throw Error(list_path, where + p.string() + ": " + e.reason());
    }
    files.push_back(p.lexically_normal().string());
  }
  if (files.empty()) throw Error(list_path, "names no scans");
  return files;
}

}  // namespace slidemap::io

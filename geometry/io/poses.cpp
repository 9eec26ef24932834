// SPDX-License-Identifier: GPL-3.0-or-later
#include "geometry/io/poses.hpp"

#include <charconv>
#include <cmath>
#include <sstream>

#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/reader_util.hpp"
#include "geometry/transform.hpp"

namespace slidemap::io {

namespace {

// Numbers of each non-empty, non-comment line, with its line number.
struct NumberLine {
  std::size_t line;
  std::vector<double> v;
};

// Pose files are small (a KITTI line is ~150 bytes: 256 MiB is 1.7 million poses); the bound keeps
// the per-line vectors below from costing gigabytes on a huge file of short lines.
constexpr std::size_t kMaxPoseFileBytes = std::size_t(256) << 20;
constexpr std::size_t kMaxNumbersPerLine = 16;  // a 4x4 matrix on one line; KITTI has 12, TUM 8

std::vector<NumberLine> number_lines(std::string_view bytes, const std::string& path) {
  if (bytes.size() > kMaxPoseFileBytes)
    throw Error(path, "too large for a pose file (" + std::to_string(bytes.size()) + " bytes, at most 256 MiB)");
  detail::LineReader lines(bytes, path);
  std::string_view line;
  std::vector<NumberLine> out;
  while (lines.next(line)) {
    const std::size_t s = line.find_first_not_of(" \t");
    if (s == std::string_view::npos || line[s] == '#') continue;
    NumberLine nl{lines.line_number(), {}};
    const auto tokens = detail::split_tokens(line, true);
    if (tokens.size() > kMaxNumbersPerLine)
      throw Error(path, "line " + std::to_string(nl.line) + ": " + std::to_string(tokens.size()) +
                            " values, more than any pose line has (16)");
    for (auto t : tokens) {
      double v;
      if (!detail::parse_double(t, v) || !std::isfinite(v))
        throw Error(path, "line " + std::to_string(nl.line) + ": not a finite number: " + detail::quoted(t));
      nl.v.push_back(v);
    }
    out.push_back(std::move(nl));
  }
  if (out.empty()) throw Error(path, "no poses");
  return out;
}

Eigen::Isometry3d rigid(const Eigen::Matrix4d& M, const std::string& path, std::size_t line) {
  try {
    return isometry_from_matrix(M, path.c_str());
  } catch (const Error& e) {
    throw Error(path, (line ? "line " + std::to_string(line) + ": " : std::string()) + e.reason());
  }
}

Eigen::Isometry3d kitti_line(const NumberLine& nl, const std::string& path) {
  Eigen::Matrix4d M = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = nl.v[static_cast<std::size_t>(4 * r + c)];
  return rigid(M, path, nl.line);
}

StampedPose tum_line(const NumberLine& nl, const std::string& path) {
  StampedPose p;
  p.timestamp = nl.v[0];
  Eigen::Quaterniond q(nl.v[7], nl.v[4], nl.v[5], nl.v[6]);  // file order qx qy qz qw
  const double norm = q.norm();
  if (norm < 1e-6) throw Error(path, "line " + std::to_string(nl.line) + ": zero quaternion");
  if (std::abs(norm - 1.0) > 1e-3) throw Error(path, "line " + std::to_string(nl.line) + ": quaternion is not unit length");
  p.T_world_scan.linear() = q.normalized().toRotationMatrix();
  p.T_world_scan.translation() = Eigen::Vector3d(nl.v[1], nl.v[2], nl.v[3]);
  return p;
}

// Shortest text that reads back to the same double.
std::string num(double v) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

void need_count(const NumberLine& nl, std::size_t n, const char* what, const std::string& path) {
  if (nl.v.size() != n)
    throw Error(path, "line " + std::to_string(nl.line) + ": a " + what + " pose needs " + std::to_string(n) + " numbers, found " +
                          std::to_string(nl.v.size()));
}

}  // namespace

std::vector<Eigen::Isometry3d> read_kitti_poses(const std::string& path) {
  std::vector<Eigen::Isometry3d> out;
  for (const auto& nl : number_lines(detail::MappedFile(path), path)) {
    need_count(nl, 12, "KITTI", path);
    out.push_back(kitti_line(nl, path));
  }
  return out;
}

void write_kitti_poses(const std::string& path, const std::vector<Eigen::Isometry3d>& T_world_scan) {
  std::string text;
  for (const auto& T : T_world_scan) {
    const Eigen::Matrix4d M = T.matrix();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) text += num(M(r, c)) + (r == 2 && c == 3 ? "\n" : " ");
  }
  write_text_atomically(path, text);
}

std::vector<StampedPose> read_tum_poses(const std::string& path) {
  std::vector<StampedPose> out;
  for (const auto& nl : number_lines(detail::MappedFile(path), path)) {
    need_count(nl, 8, "TUM", path);
    out.push_back(tum_line(nl, path));
  }
  return out;
}

void write_tum_poses(const std::string& path, const std::vector<StampedPose>& poses) {
  std::string text = "# timestamp tx ty tz qx qy qz qw\n";
  for (const auto& p : poses) {
    const Eigen::Quaterniond q(p.T_world_scan.linear());
    const Eigen::Vector3d t = p.T_world_scan.translation();
    text += num(p.timestamp) + " " + num(t.x()) + " " + num(t.y()) + " " + num(t.z()) + " " + num(q.x()) + " " +
            num(q.y()) + " " + num(q.z()) + " " + num(q.w()) + "\n";
  }
  write_text_atomically(path, text);
}

std::vector<Eigen::Isometry3d> read_poses(const std::string& path) { return parse_poses(detail::MappedFile(path), path); }

std::vector<Eigen::Isometry3d> parse_poses(std::string_view bytes, const std::string& path) {
  const auto lines = number_lines(bytes, path);
  std::vector<Eigen::Isometry3d> out;
  const bool kitti = lines.front().v.size() == 12;
  if (!kitti && lines.front().v.size() != 8)
    throw Error(path, "line " + std::to_string(lines.front().line) + ": neither KITTI (12 numbers) nor TUM (8 numbers)");
  for (const auto& nl : lines) {
    need_count(nl, kitti ? 12 : 8, kitti ? "KITTI" : "TUM", path);
    out.push_back(kitti ? kitti_line(nl, path) : tum_line(nl, path).T_world_scan);
  }
  return out;
}

Eigen::Isometry3d read_matrix4(const std::string& path) { return parse_matrix4(detail::MappedFile(path), path); }

Eigen::Isometry3d parse_matrix4(std::string_view bytes, const std::string& path) {
  std::vector<double> v;
  for (const auto& nl : number_lines(bytes, path)) {
    if (v.size() + nl.v.size() > 16) throw Error(path, "line " + std::to_string(nl.line) + ": a 4x4 matrix needs 16 numbers, found more");
    v.insert(v.end(), nl.v.begin(), nl.v.end());
  }
  if (v.size() != 16) throw Error(path, "a 4x4 matrix needs 16 numbers, found " + std::to_string(v.size()));
  Eigen::Matrix4d M;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) M(r, c) = v[static_cast<std::size_t>(4 * r + c)];
  return rigid(M, path, 0);
}

}  // namespace slidemap::io

// SPDX-License-Identifier: GPL-3.0-or-later
#include "geometry/io/threedtk.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "geometry/error.hpp"
#include "geometry/io/reader_util.hpp"
#include "geometry/io/xyz.hpp"

namespace slidemap::io {

Eigen::Matrix3d threedtk_axes() {
  Eigen::Matrix3d M;
  M << 0, 0, 1,   // x (forward) = z_3dtk (depth)
      -1, 0, 0,   // y (left)    = -x_3dtk (3DTK's x points right)
      0, 1, 0;    // z (up)      = y_3dtk
  return M;
}

Eigen::Vector3d point_from_3dtk(const Eigen::Vector3d& p_cm) { return threedtk_axes() * p_cm / 100.0; }

Eigen::Isometry3d pose_from_3dtk(const Eigen::Vector3d& position_cm, const Eigen::Vector3d& theta_deg) {
  const Eigen::Vector3d th = theta_deg * (M_PI / 180.0);
  // 3DTK's EulerToMatrix4 (globals.icc) builds, column-major, R = Rx(th_x) Ry(th_y) Rz(th_z) acting on
  // 3DTK coordinates: p_world = R p_scan + t. Conjugating by M expresses the same map in our axes.
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(th.x(), Eigen::Vector3d::UnitX()) *
                             Eigen::AngleAxisd(th.y(), Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(th.z(), Eigen::Vector3d::UnitZ()))
                                .toRotationMatrix();
  const Eigen::Matrix3d M = threedtk_axes();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = M * R * M.transpose();
  T.translation() = M * position_cm / 100.0;
  return T;
}

LoadedCloud parse_3dtk_scan(std::string_view bytes, const std::string& name) {
  // The Osnabrück files begin with the scanner resolution, e.g. "361 x 401"; some have no header.
  std::size_t first_line = 1;
  {
    detail::LineReader lines(bytes, name);
    std::string_view line;
    if (lines.next(line)) {
      if (detail::is_resolution_line(line)) {
        bytes.remove_prefix(lines.offset());
        first_line = 2;
        if (bytes.empty()) throw Error(name, "no finite points (only a resolution header)");
      }
    }
  }
  LoadedCloud out = parse_xyz(bytes, name, first_line);
  out.info.format = CloudFormat::ThreeDtk;
  out.info.encoding = "uos";
  if (out.cloud.has_intensity()) out.info.fields = {"x", "y", "z", "reflectance"};
  for (auto& p : out.cloud.points) p = point_from_3dtk(p.cast<double>()).cast<float>();
  return out;
}

LoadedCloud read_3dtk_scan(const std::string& path) { return parse_3dtk_scan(detail::MappedFile(path), path); }

Eigen::Isometry3d read_3dtk_pose(const std::string& path) { return parse_3dtk_pose(detail::MappedFile(path), path); }

Eigen::Isometry3d parse_3dtk_pose(std::string_view bytes, const std::string& path) {
  detail::LineReader lines(bytes, path);
  std::string_view line;
  Eigen::Vector3d v[2];
  int got = 0;
  while (got < 2 && lines.next(line)) {
    const auto tok = detail::split_tokens(line);
    if (tok.empty()) continue;
    const std::string where = "line " + std::to_string(lines.line_number()) + ": ";
    if (tok.size() != 3) throw Error(path, where + "expected 3 numbers, found " + std::to_string(tok.size()));
    for (int k = 0; k < 3; ++k)
      if (!detail::parse_double(tok[k], v[got][k]) || !std::isfinite(v[got][k]))
        throw Error(path, where + "not a finite number: " + detail::quoted(tok[k]));
    ++got;
  }
  if (got < 2) throw Error(path, "a .pose file needs two lines: position (cm) and Euler angles (deg)");
  return pose_from_3dtk(v[0], v[1]);
}

std::optional<int> threedtk_scan_number(std::string_view name) {
  if (name.size() < 8 || name.substr(0, 4) != "scan" || name.substr(name.size() - 3) != ".3d") return std::nullopt;
  const std::string_view digits = name.substr(4, name.size() - 7);
  if (digits.empty() || digits.size() > 9) return std::nullopt;
  int n = 0;
  for (char c : digits) {
    if (c < '0' || c > '9') return std::nullopt;
    n = n * 10 + (c - '0');
  }
  return n;
}

std::vector<ThreeDtkScan> list_3dtk_folder(const std::string& folder) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) throw Error(folder, "not a folder");
  std::vector<ThreeDtkScan> scans;
  for (const auto& entry : fs::directory_iterator(folder, ec)) {
    const std::string file = entry.path().filename().string();
    const std::optional<int> number = threedtk_scan_number(file);
    if (!number) continue;
    ThreeDtkScan s;
    s.index = *number;
    s.scan_path = entry.path().string();
    const fs::path pose = entry.path().parent_path() / (file.substr(0, file.size() - 3) + ".pose");
    if (fs::is_regular_file(pose, ec)) s.pose_path = pose.string();
    scans.push_back(std::move(s));
  }
  if (ec) throw Error(folder, "cannot list: " + ec.message());
  if (scans.empty()) throw Error(folder, "no scanNNN.3d files");
  std::sort(scans.begin(), scans.end(), [](const auto& a, const auto& b) { return a.index < b.index; });
  return scans;
}

}  // namespace slidemap::io

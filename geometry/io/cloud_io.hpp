// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Reading and writing point cloud files, dispatched on the file extension.
/// Readers throw slidemap::Error(path, reason) on any bad input and never read out of bounds.
/// Writers are atomic: data goes to a temporary file in the same folder, which is then renamed.
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "geometry/point_cloud.hpp"

namespace slidemap::io {

enum class CloudFormat { Pcd, Ply, Xyz, ThreeDtk, Las, Ptx };

/// What a reader learned about the file besides the points.
struct CloudFileInfo {
  CloudFormat format = CloudFormat::Pcd;
  std::string encoding;              ///< "ascii", "binary", "binary_compressed", "binary_little_endian", ...
  std::vector<std::string> fields;   ///< field names present in the file, in file order
  std::size_t declared_points = 0;   ///< points the header declares (or lines read, for text formats)
  std::size_t width = 0, height = 0; ///< organized layout; height > 1 means organized
  std::size_t dropped_nonfinite = 0; ///< points dropped because a coordinate was NaN or inf
  /// The scan's pose the file states (PTX's registration matrix): T_world_scan, the points being in
  /// the scan (scanner) frame. Unset for formats that state none.
  std::optional<Eigen::Isometry3d> T_world_scan;
  bool organized() const { return height > 1; }
};

/// A per-point value a reader keeps besides position and intensity (LAS's extra bytes), `components`
/// values a point (a 3-element extra byte is 3), point-major: values[i * components + k].
struct PointAttribute {
  std::string name;
  std::size_t components = 1;
  std::vector<double> values;
};

struct LoadedCloud {
  PointCloud cloud;
  CloudFileInfo info;
  std::vector<PointAttribute> attributes;  ///< LAS extra bytes, scaled as the file says; empty otherwise
};

/// Format from the extension (.pcd, .ply, .xyz/.txt/.csv/.pts, .3d, .las, .ptx). Throws on an unknown
/// extension, and for .laz (compressed LAS, not supported) with a reason that says so.
CloudFormat format_from_path(const std::string& path);
const char* format_name(CloudFormat f);

/// Reads any supported file. Throws slidemap::Error(path, reason) when the file is missing, is a
/// directory, is empty, is truncated, is inconsistent, or holds zero finite points.
LoadedCloud read_cloud(const std::string& path);

enum class PcdEncoding { Ascii, Binary, BinaryCompressed };
enum class PlyEncoding { Ascii, BinaryLittleEndian, BinaryBigEndian };

struct WriteOptions {
  PcdEncoding pcd_encoding = PcdEncoding::Binary;
  PlyEncoding ply_encoding = PlyEncoding::BinaryLittleEndian;
};

/// Writes PCD (x y z [intensity] as F4), PLY (float x y z [intensity]) or LAS (1.2, point format 0)
/// by extension, atomically.
void write_cloud(const std::string& path, const PointCloud& cloud, const WriteOptions& options = {});

}  // namespace slidemap::io

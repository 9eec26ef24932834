// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// PTX, the ASCII export of terrestrial laser scanners (Leica Cyclone and others). Each scan is a
/// 10-line header then columns x rows point lines:
///
///     COLUMNS                      (integer)
///     ROWS                         (integer)
///     px py pz                     scanner position, registered (world) frame
///     ax ay az / bx by bz / cx cy cz   scanner axes X, Y, Z in the world frame
///     r11 r12 r13 0                the registration matrix, stored column by column: line k is
///     r21 r22 r23 0                column k of T_world_scan (so the 4th line is the translation)
///     r31 r32 r33 0
///     tx ty tz 1
///     x y z intensity [r g b]      in the scanner's own frame; "0 0 0 ..." is a missing return
///
/// read_ptx keeps the points in the first scan's frame (later scans of the same file are moved into
/// it through their matrices), reports T_world_scan (CloudFileInfo::T_world_scan) and drops missing
/// returns, counting them with the non-finite points. See docs/formats.md.
#include <string>
#include <string_view>

#include "geometry/io/cloud_io.hpp"

namespace slidemap::io {

LoadedCloud read_ptx(const std::string& path);
/// Parses PTX bytes already in memory; `name` is the subject of errors.
LoadedCloud parse_ptx(std::string_view bytes, const std::string& name);

}  // namespace slidemap::io

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// ASPRS LAS 1.1 to 1.4, uncompressed, point data formats 0 to 10 (ASPRS "LAS Specification 1.4 -
/// R15", 2019). Reads x y z (the records' integers times the header's scale plus its offset) and the
/// intensity; lists every dimension of the record format and every extra-bytes dimension (the Extra
/// Bytes VLR, LASF_Spec record 4) in CloudFileInfo::fields, and keeps the extra bytes' values (scaled
/// and offset as their descriptors say) in LoadedCloud::attributes. LAZ is refused with an error that
/// names it. See docs/formats.md.
#include <ostream>
#include <string>
#include <string_view>

#include "geometry/io/cloud_io.hpp"

namespace slidemap::io {

LoadedCloud read_las(const std::string& path);
/// Parses LAS bytes already in memory; `name` is the subject of errors.
LoadedCloud parse_las(std::string_view bytes, const std::string& name);

/// Writes LAS 1.2, point data format 0 (20-byte records): x y z at a scale of 0.1 mm (coarser, by
/// powers of ten, when the cloud spans more than 2^31 steps), the offset the cloud's minimum; the
/// intensity rounded and clamped to 0-65535 (0 without intensity).
void encode_las(std::ostream& out, const PointCloud& cloud);
void write_las(const std::string& path, const PointCloud& cloud);

}  // namespace slidemap::io

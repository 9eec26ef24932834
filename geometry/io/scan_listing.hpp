// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Which files of a folder are scans, in which order: the folder listing of `slidemap map DIR` and
/// `slidemap eval --scans DIR`, and list files (`.lst` / `.list`). The rule (docs/formats.md, "Which
/// files of a folder are scans"): a scan has a point cloud extension, a name that is not a pose,
/// calibration or notes file's, and a content that is a point cloud's and not a pose or matrix file's.
/// Scans are sorted naturally (scan_2 before scan_10); every other file is reported with its reason.
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace slidemap::io {

struct ScanListingConfig {
  std::string glob;                       ///< when set, only file names matching it (fnmatch: * ? [...]) are scans
  /// The run's output folder: a subfolder that is it, and files in it named in `output_names` (when
  /// the listed folder is it), are never scans.
  std::string output_folder;
  std::vector<std::string> output_names;  ///< e.g. map.ply, map.pcd
};

struct IgnoredFile {
  std::string path;
  std::string reason;                     ///< e.g. "KITTI poses: every line has 12 numbers"
};

struct ScanListing {
  std::vector<std::string> scans;         ///< paths, in mapping order
  std::vector<IgnoredFile> ignored;       ///< in natural order of their names
};

/// Natural order of file names: runs of digits compare as numbers (scan_2 < scan_10 < scan_010b),
/// other characters case-insensitively; ties are broken by plain byte order, so the order is total.
bool natural_less(std::string_view a, std::string_view b);

/// Why the file at `path` is not a scan, judged by its name and its first 64 KiB; nullopt when it is
/// one. Does not read the whole file, so a scan can still fail to load later.
std::optional<std::string> not_a_scan(const std::string& path);

/// The scans of a folder (not its subfolders). A 3DTK folder (one with scanNNN.3d files) gives only
/// those, by NNN. Throws slidemap::Error(folder, reason) when it is not a readable folder; an empty
/// result is not an error here (the caller says what it needed).
ScanListing list_scan_folder(const std::string& folder, const ScanListingConfig& config = {});

/// True for a list file's name (.lst or .list, any case).
bool is_scan_list_path(const std::string& path);

/// The scans named in a list file, in its order: one path a line, relative to the list's folder (or
/// absolute); blank lines and lines starting with # are skipped, surrounding spaces and \r trimmed.
/// Named files are taken as given (no name or content rule). Throws slidemap::Error(list, "line N:
/// ...") when a named file is missing, is a folder, or has no point cloud extension, or when the
/// list names none.
std::vector<std::string> read_scan_list(const std::string& list_path);

}  // namespace slidemap::io

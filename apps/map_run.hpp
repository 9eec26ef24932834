// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The code paths of `slidemap map` and `slidemap eval`, shared with `slidemap demo`.
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "geometry/io/scan_listing.hpp"
#include "mapping/mapper.hpp"

namespace slidemap::app {

struct MapRunOptions {
  std::vector<std::string> inputs;  ///< a folder, a 3DTK folder, files, or list files (.lst/.list)
  std::string glob;                 ///< with a folder: only file names matching this
  std::string out;
  bool list_only = false;           ///< `--list`: print the scans and the ignored files, map nothing
  std::string method = "fusion";    ///< icp | slide | fusion | fusion-ndt
  std::string config;               ///< JSON settings file
  std::vector<std::string> settings;
  int last_k = 1;
  bool loop_closure = false;
  bool resume = false;
  bool allow_gaps = false;
  /// Ground truth (KITTI or TUM, T_world_scan, one pose per scan): evaluated into report.json. Without
  /// it, 3DTK scans with a scanNNN.pose beside every scan are evaluated against those.
  std::string gt;
  bool predict = true;              ///< fusion also verifies the placement's prediction (MapConfig::predict_prior); `--no-predict`          ///< `--allow-gaps`: a map with unplaced or failed scans exits 0
  std::string icp_init = "identity";  ///< identity | velocity
  double map_voxel_m = 0.05;
  std::string label = "map";        ///< progress prefix
};

struct MapRunSummary {
  std::vector<std::string> files;
  std::vector<io::IgnoredFile> ignored;  ///< files of the input folder that are not scans, with reasons
  MapResult result;
  double seconds = 0.0;
  std::size_t reused = 0;           ///< registrations taken from the checkpoint
  std::optional<nlohmann::ordered_json> evaluation;  ///< against the ground truth, when there is one
};

struct ScanInputs {
  std::vector<std::string> files;        ///< the scans, in mapping order
  std::vector<io::IgnoredFile> ignored;  ///< a folder's files that are not scans, with reasons
};

/// The scan files of `inputs`: one folder gives its scans (io::list_scan_folder: point cloud files,
/// not pose/matrix/notes files, sorted naturally, only those matching `glob` when it is set; a 3DTK
/// folder its scanNNN.3d by NNN); files and list files (.lst/.list) are taken in the order given.
/// The map's own output clouds in the `out` folder are never inputs. Throws slidemap::Error when
/// there is no scan, a file is missing, or `glob` is given without a folder.
ScanInputs resolve_scan_inputs(const std::vector<std::string>& inputs, const std::string& glob = "", const std::string& out = "");

/// Maps, writes every output into options.out, and returns the result.
MapRunSummary run_map(const MapRunOptions& options);

/// Evaluation of `est` against `gt` (and the pair errors when scans are given), as JSON.
nlohmann::ordered_json evaluate_json(const std::vector<Eigen::Isometry3d>& est, const std::vector<Eigen::Isometry3d>& gt,
                                     const std::vector<std::string>& scan_files);
/// The Markdown tables of an evaluate_json result.
std::string eval_markdown(const nlohmann::ordered_json& eval, const std::string& title);

}  // namespace slidemap::app

// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Internal to experiments/: what the runner, the renderer and the figure jobs share.
#include <Eigen/Geometry>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "experiments/experiment.hpp"

namespace slidemap::experiments::detail {

namespace fs = std::filesystem;
using Row = std::vector<std::string>;

/// Column indices of results.csv.
enum Col : std::size_t {
  kJob, kDataset, kVariant, kPair, kBase, kNew, kMethod, kStatus, kErrorCm, kTranslationCm, kRotationDeg,
  kAxisErrorBaseCm, kAxisErrorNewCm, kIntersection, kTimeMs, kTransform, kColumns
};

/// One configuration a job runs under: the registration settings and the fusion method.
struct Variant {
  std::string label = "default";
  PairConfig pair;
  PairMethod fusion_method = PairMethod::Fusion;
};

/// The 12 numbers of the upper 3x4 of T, space separated, and back (throws Error(subject, ...)).
std::string transform_field(const Eigen::Isometry3d& T);
Eigen::Isometry3d parse_transform_field(const std::string& field, const std::string& subject);

/// The thesis's error of one estimate (Sec. IV.1.2), translation and rotation error, as fields
/// error_cm, translation_cm, rotation_deg.
void fill_errors(Row& row, const Eigen::Isometry3d& T_est, const Eigen::Isometry3d& T_gt, const PointCloud& cloud_new);

std::string num(double v, int decimals = 4);

/// Writes the tables, the overlay data and the figures of a finished (or merged) run.
void render(const fs::path& out, Experiment e, const nlohmann::json& params, const CsvTable& results, const PlotConfig& plot,
            DatasetCache& cache, ExperimentResult& result);

/// Figures experiment jobs. Each writes its data files under data_dir and returns its result rows.
std::vector<Row> figure_axes_job(const Dataset& d, std::size_t scan, const Variant& v, const fs::path& data_dir);
std::vector<Row> figure_images_job(const Dataset& d, std::size_t scan, const Variant& v, const fs::path& data_dir);
std::vector<Row> figure_match_job(const Dataset& d, std::size_t base, std::size_t nw, const Variant& v, const fs::path& data_dir);

/// The options the datasets of a run were loaded with, from params.json.
DatasetOptions dataset_options(const nlohmann::json& params);

/// Ablation sweep (internal form): reads and sets one value of a Variant by its label.
struct Sweep {
  SweepInfo info;
  std::function<std::string(const Variant&)> get;
  std::function<void(Variant&, const std::string&)> set;
};
const std::vector<Sweep>& sweeps();

}  // namespace slidemap::experiments::detail

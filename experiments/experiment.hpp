// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The experiment drivers of thesis chapter IV and the studies its future work asks for. Config in,
/// Result out; the drivers write their folder through geometry/io (atomically):
///   params.json   every value used, the seed, the slidemap version, the shard
///   results.csv   one row per pair, method and variant (rewritten after each registration: a checkpoint)
///   table.md/.csv the thesis's tables (Mean, Std, Min, Max in cm, Delta rows)
///   data/*.csv    figure data (overlays, curves, images)
///   figures/*.png made from the CSVs by scripts/plot_experiments.py
/// A run is a list of jobs (one registration of one pair under one variant), numbered the same in
/// every process, so `--shard K/N` runs the jobs with number % N == K - 1 and merge unions the rows.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "experiments/dataset.hpp"
#include "experiments/table.hpp"
#include "registration/register_pair.hpp"

namespace slidemap::experiments {

enum class Experiment { SlideVsIcp, Fusion, AxisStudy, Ablation, Figures };
inline constexpr Experiment kExperiments[] = {Experiment::SlideVsIcp, Experiment::Fusion, Experiment::AxisStudy,
                                              Experiment::Ablation, Experiment::Figures};
const char* experiment_name(Experiment e);  ///< "slide-vs-icp", "fusion", "axis-study", "ablation", "figures"
std::optional<Experiment> experiment_from_name(std::string_view name);
/// The datasets an experiment runs on when none are given.
std::vector<std::string> default_datasets(Experiment e);

struct PlotConfig {
  bool enabled = true;
  std::string python = "/usr/bin/python3";  ///< Debian's, with python3-matplotlib
  std::string script;                       ///< empty = scripts/plot_experiments.py of the source tree
};

struct ExperimentConfig {
  Experiment experiment = Experiment::SlideVsIcp;
  std::vector<std::string> datasets;  ///< folders or built-in worlds; empty = default_datasets
  std::string out_dir;
  PairConfig pair;                    ///< the registration settings (--set applied)
  nlohmann::json pair_settings;       ///< their echo for params.json (the command line's dotted keys)
  std::vector<std::string> set_args;  ///< the --set strings as given
  std::uint64_t seed = 1;             ///< built-in worlds' seed
  std::optional<int> scans;           ///< built-in worlds' scan count (default 23)
  std::size_t max_pairs = 0;          ///< per dataset, evenly spread over the consecutive pairs; 0 = all
  int shard_index = 1, shard_count = 1;  ///< run the jobs with number % count == index - 1
  bool resume = false;                ///< keep the rows of an earlier results.csv and skip their jobs
  /// Table IV.3: a pair is an intersection pair when the main centerline between its two sensors,
  /// widened by this much at each end (m), holds a side passage's junction.
  double intersection_margin_m = 1.0;
  /// Ablation: the swept keys to run (empty = all) and the full or the quick value lists.
  std::vector<std::string> sweeps;
  bool full_sweeps = false;
  /// Figures: the pair (index into the consecutive pairs) the method figures are drawn from.
  std::size_t figure_pair = 2;
  PlotConfig plot;
  bool progress = true;               ///< one line per job on stderr
  DatasetCache* cache = nullptr;      ///< share loaded datasets between runs (the thesis run)
  std::string command_line;           ///< echoed in params.json
};

struct ExperimentResult {
  std::size_t jobs_total = 0, jobs_run = 0, jobs_skipped = 0;
  CsvTable results;
  std::vector<Table> tables;          ///< empty for a shard of several (merge makes them)
  std::string table_markdown;
  bool partial = false;               ///< a shard of several: merge the folders for the tables
  bool plotted = false;
  std::string plot_message;           ///< why there are no figures, and how to make them
  std::vector<std::string> figures;   ///< PNG paths written
  double seconds = 0.0;
};

/// Runs one experiment into config.out_dir. Throws slidemap::Error for bad input (a dataset, an
/// unknown sweep key, a results.csv from a different run when resuming).
ExperimentResult run_experiment(const ExperimentConfig& config);

/// Unions the results.csv of shard folders (made with the same parameters) into out_dir and makes
/// the tables and figures there. Throws slidemap::Error naming the folder when a folder has no
/// results.csv or params.json, or the folders come from different experiments or job lists.
ExperimentResult merge_experiments(const std::vector<std::string>& dirs, const std::string& out_dir, const PlotConfig& plot,
                                   DatasetCache* cache = nullptr);

/// The header of results.csv.
const std::vector<std::string>& results_header();

/// Ablation: the swept keys (dotted, as `--set`) with their quick and full values.
struct SweepInfo {
  std::string key;
  std::vector<std::string> quick, full;
};
std::vector<SweepInfo> ablation_sweeps();

}  // namespace slidemap::experiments

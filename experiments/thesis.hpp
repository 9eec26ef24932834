// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// `slidemap experiment thesis`: every experiment on the built-in tunnel and hall, and a Markdown
/// report (docs/experiments.md) with our Tables IV.1-IV.5 beside the thesis's, the figures, and the
/// axis study and ablations summarised.
#include <string>

#include "experiments/experiment.hpp"

namespace slidemap::experiments {

struct ThesisConfig {
  /// Settings shared by every experiment (pair, seed, scans, plot, progress, resume); its experiment,
  /// datasets, out_dir and max_pairs are set per experiment.
  ExperimentConfig base;
  std::string out_dir;            ///< one subfolder per experiment, and experiments.md
  std::string doc_path;           ///< also write the report here (its figures go to <doc dir>/figures/experiments/); empty = no
  std::size_t table_pairs = 0;    ///< pairs per dataset for Tables IV.1-IV.5 (0 = every consecutive pair)
  std::size_t study_pairs = 6;    ///< pairs per dataset for the axis study and the ablations (0 = all)
};

struct ThesisResult {
  ExperimentResult slide_vs_icp, fusion, axis_study, ablation, figures;
  std::string report;             ///< the Markdown written
  double seconds = 0.0;
};

ThesisResult run_thesis(const ThesisConfig& config);

/// The thesis's published numbers (Mean, Std, Min, Max in cm) by table ("IV.1".."IV.5") and row label.
struct ThesisRow {
  const char* label;
  double mean, std, min, max;
};
const std::vector<ThesisRow>& thesis_table(const std::string& table);

}  // namespace slidemap::experiments

// SPDX-License-Identifier: GPL-3.0-or-later
#include "experiments/thesis.hpp"

#include <algorithm>
#include <functional>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <map>

#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/reader_util.hpp"
#include "slidemap_version.hpp"

namespace slidemap::experiments {
namespace {
namespace fs = std::filesystem;

const char* kBegin = "<!-- BEGIN HAND-WRITTEN -->";
const char* kEnd = "<!-- END HAND-WRITTEN -->";

const Table* find_table(const ExperimentResult& r, const std::string& title) {
  for (const auto& t : r.tables)
    if (t.title == title) return &t;
  return nullptr;
}

const TableRow* find_row(const Table& t, const std::string& label) {
  for (const auto& r : t.rows)
    if (r.label == label) return &r;
  return nullptr;
}

std::string side_by_side(const std::string& number, const std::string& caption, const Table* ours) {
  std::string o = "### Table " + number + ": " + caption + "\n\n";
  o += "| Registration Algorithm | Thesis Mean | Std | Min | Max | Ours Mean | Std | Min | Max | Median | Pairs |\n";
  o += "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const ThesisRow& t : thesis_table(number)) {
    o += std::string("| ") + t.label + " | " + fixed(t.mean) + " | " + fixed(t.std) + " | " + fixed(t.min) + " | " + fixed(t.max) + " | ";
    const TableRow* r = ours ? find_row(*ours, t.label) : nullptr;
    if (r && r->stats.count)
      o += fixed(r->stats.mean) + " | " + fixed(r->stats.std) + " | " + fixed(r->stats.min) + " | " + fixed(r->stats.max) + " | " +
           fixed(r->stats.median) + " | " + std::to_string(r->stats.count) + " |\n";
    else
      o += "– | – | – | – | – | 0 |\n";
  }
  return o + "\n";
}

/// Copies the PNGs of one experiment next to the report and returns their Markdown embeds.
std::string copy_figures(const ExperimentResult& r, const std::string& experiment, const fs::path& fig_dir, const std::string& rel,
                         const std::function<bool(const std::string&)>& keep) {
  std::string md;
  for (const auto& f : r.figures) {
    const std::string name = fs::path(f).filename().string();
    if (!keep(name)) continue;
    const std::string target = experiment + "_" + name;
    if (!fig_dir.empty()) {
      fs::create_directories(fig_dir);
      io::write_text_atomically((fig_dir / target).string(), io::detail::read_file_bytes(f));
    }
    md += "![" + experiment + " " + name + "](" + rel + target + ")\n";
  }
  return md.empty() ? (r.plot_message.empty() ? "" : "_No figures: " + r.plot_message + "_\n") : md + "\n";
}

std::string axis_summary(const ExperimentResult& r) {
  std::string o;
  for (const auto& t : r.tables) {
    std::vector<std::string> dets;
    for (const auto& row : t.rows)
      if (row.label.size() > 11 && row.label.substr(row.label.size() - 11) == " axis error") dets.push_back(row.label.substr(0, row.label.size() - 11));
    o += "| " + t.title.substr(0, t.title.find(':')) + " detector | axis error mean (cm) | scans with an axis | slide mean / median (cm) | fusion mean / median (cm) |\n|---|---|---|---|---|\n";
    std::string best_axis, best_fusion;
    double ba = 1e300, bf = 1e300;
    // A detector that finds an axis in few scans is not ranked (its mean covers only its easy scans).
    std::size_t most = 0;
    for (const auto& d : dets)
      if (const TableRow* a = find_row(t, d + " axis error")) most = std::max(most, a->stats.count);
    for (const auto& d : dets) {
      const TableRow* a = find_row(t, d + " axis error");
      const TableRow* s = find_row(t, d + " slide");
      const TableRow* f = find_row(t, d + " fusion");
      auto cell = [](const TableRow* x, bool median) {
        return x && x->stats.count ? fixed(x->stats.mean) + (median ? " / " + fixed(x->stats.median) : "") : std::string("–");
      };
      o += "| " + d + " | " + cell(a, false) + " | " + std::to_string(a ? a->stats.count : 0) + " | " + cell(s, true) + " | " + cell(f, true) + " |\n";
      if (a && 2 * a->stats.count >= most && a->stats.count && a->stats.mean < ba) ba = a->stats.mean, best_axis = d;
      if (f && f->stats.count && f->stats.median < bf) bf = f->stats.median, best_fusion = d;
    }
    o += "\nLowest axis error (among detectors with an axis in at least half as many scans as the best): **" + best_axis + "**; lowest median fusion error: **" + best_fusion + "**" +
         (best_axis == best_fusion ? " (the same detector)." : " (a different detector).") + "\n\n";
  }
  const auto pos = r.table_markdown.find("Axis error:");
  if (pos != std::string::npos) {
    // The rank correlations, one paragraph per dataset, as table.md states them.
    std::string text = r.table_markdown;
    std::size_t at = 0;
    while ((at = text.find("Spearman", at)) != std::string::npos) {
      const std::size_t end = text.find("\n", at);
      o += "- " + text.substr(at, end - at) + "\n";
      at = end;
    }
    o += "\n";
  }
  return o;
}

std::string ablation_summary(const ExperimentResult& r) {
  // Per swept parameter: every value's slide and fusion mean (median), and the best value of each.
  std::string o = "| swept parameter | value: slide mean (median) / fusion mean (median), cm | best for slide | best for fusion |\n|---|---|---|---|\n";
  for (const auto& t : r.tables) {
    const std::string key = t.title.substr(t.title.find(": ") + 2);
    std::map<std::string, std::pair<const Stats*, const Stats*>> by_value;
    std::vector<std::string> order;
    for (const auto& row : t.rows) {
      const std::string value = row.label.substr(0, row.label.rfind(' '));
      const bool fusion = row.label.size() > 7 && row.label.substr(row.label.size() - 7) == " fusion";
      if (!by_value.count(value)) order.push_back(value);
      (fusion ? by_value[value].second : by_value[value].first) = &row.stats;
    }
    std::string cells, best_s, best_f;
    double bs = HUGE_VAL, bf = HUGE_VAL, ws = -HUGE_VAL, wf = -HUGE_VAL;
    for (const auto& v : order) {
      const auto [s, f] = by_value[v];
      if (!s || !f || !s->count || !f->count) continue;
      cells += (cells.empty() ? "" : "; ") + v + ": " + fixed(s->mean) + " (" + fixed(s->median) + ") / " + fixed(f->mean) + " (" +
               fixed(f->median) + ")";
      if (s->mean < bs) bs = s->mean, best_s = v;
      if (f->mean < bf) bf = f->mean, best_f = v;
      ws = std::max(ws, s->mean);
      wf = std::max(wf, f->mean);
    }
    if (ws - bs < 0.05) best_s = "all within 0.05 cm";
    if (wf - bf < 0.05) best_f = "all within 0.05 cm";
    o += "| `" + key + "` | " + cells + " | " + best_s + " | " + best_f + " |\n";
  }
  return o + "\n";
}

std::string read_hand_written(const std::string& path) {
  if (path.empty() || !fs::exists(path)) return "";
  const std::string text = io::detail::read_file_bytes(path);
  const auto b = text.find(kBegin), e = text.find(kEnd);
  if (b == std::string::npos || e == std::string::npos || e < b) return "";
  return text.substr(b + std::string(kBegin).size(), e - b - std::string(kBegin).size());
}

}  // namespace

const std::vector<ThesisRow>& thesis_table(const std::string& table) {
  // Thesis chapter IV, Tables IV.1-IV.5, as printed.
  static const std::map<std::string, std::vector<ThesisRow>> tables = {
      {"IV.1",
       {{"Slide Image Registration", 26.4, 9.6, 4.8, 48.3},
        {"Iterative Closest Point", 143.0, 58.6, 27.0, 237.4},
        {"Delta (ICP - Slide Image)", 116.6, 59.3, -21.3, 204.9}}},
      {"IV.2",
       {{"Slide Image Registration", 220.0, 331.7, 32.7, 926.9},
        {"Iterative Closest Point", 116.0, 122.9, 4.8, 334.6},
        {"Delta (ICP - Slide Image)", -104.0, 368.1, -883.3, 285.2}}},
      {"IV.3",
       {{"Slide Image Registration", 46.9, 19.0, 32.7, 86.8},
        {"Iterative Closest Point", 132.7, 140.1, 4.8, 334.6},
        {"Delta (ICP - Slide Image)", 85.9, 145.2, -34.8, 285.2}}},
      {"IV.4",
       {{"Fusion Registration", 12.1, 7.1, 4.2, 25.5},
        {"Slide Image Registration", 26.4, 9.6, 4.8, 48.3},
        {"Iterative Closest Point", 143.0, 58.6, 27.0, 237.4},
        {"Delta (ICP - Fusion)", 131.0, 57.7, 1.5, 221.2},
        {"Delta (Slide Image - Fusion)", 14.4, 9.0, -2.2, 30.3}}},
      {"IV.5",
       {{"Fusion Registration", 33.3, 75.4, 3.1, 247.5},
        {"Slide Image Registration", 220.0, 331.7, 32.7, 926.9},
        {"Iterative Closest Point", 116.0, 122.9, 4.8, 334.6},
        {"Delta (ICP - Fusion)", 82.7, 98.0, -6.9, 283.0},
        {"Delta (Slide Image - Fusion)", 186.7, 333.1, -198.0, 911.1}}},
  };
  static const std::vector<ThesisRow> none;
  const auto it = tables.find(table);
  return it == tables.end() ? none : it->second;
}

ThesisResult run_thesis(const ThesisConfig& c) {
  const auto t0 = std::chrono::steady_clock::now();
  if (c.out_dir.empty()) throw Error("--out", "an output folder is needed");
  const fs::path out(c.out_dir);
  fs::create_directories(out);
  DatasetCache cache;
  ThesisResult res;
  auto config = [&](Experiment e, std::vector<std::string> datasets, std::size_t pairs) {
    ExperimentConfig x = c.base;
    x.experiment = e;
    x.datasets = std::move(datasets);
    x.out_dir = (out / experiment_name(e)).string();
    x.max_pairs = pairs;
    x.cache = &cache;
    return x;
  };
  // Fusion first: its rows (ICP, slide, fusion per pair) are the slide-vs-icp run's too, which then
  // resumes from them and registers nothing twice.
  res.fusion = run_experiment(config(Experiment::Fusion, {"tunnel", "hall"}, c.table_pairs));
  {
    ExperimentConfig x = config(Experiment::SlideVsIcp, {"tunnel", "hall"}, c.table_pairs);
    fs::create_directories(x.out_dir);
    io::write_text_atomically((fs::path(x.out_dir) / "results.csv").string(),
                              io::detail::read_file_bytes((out / "fusion" / "results.csv").string()));
    fs::remove(fs::path(x.out_dir) / "params.json");
    x.resume = true;
    res.slide_vs_icp = run_experiment(x);
  }
  res.axis_study = run_experiment(config(Experiment::AxisStudy, {"tunnel", "hall"}, c.study_pairs));
  res.ablation = run_experiment(config(Experiment::Ablation, {"tunnel"}, c.study_pairs));
  res.figures = run_experiment(config(Experiment::Figures, {"tunnel"}, 0));

  const fs::path doc = c.doc_path.empty() ? out / "experiments.md" : fs::path(c.doc_path);
  const fs::path fig_dir = doc.parent_path() / "figures" / "experiments";
  const std::string rel = "figures/experiments/";
  const std::string hand = read_hand_written(c.doc_path);
  const auto all = [](const std::string&) { return true; };
  std::string md;
  md += "# Experiments: thesis chapter IV on the simulated worlds\n\n";
  md += "Written by `slidemap experiment thesis` (slidemap " SLIDEMAP_VERSION "; see `" + (out / "fusion" / "params.json").string() + "` for every value used). Datasets: the built-in `tunnel` and `hall` "
        "worlds, simulated with the defaults of `slidemap simulate WORLD` (seed " + std::to_string(c.base.seed) + ", " +
        std::to_string(c.base.scans.value_or(23)) + " scans; tunnel: nodding scanner, up and back; hall: omnidirectional scanner). "
        "Every pair is registered without an initial guess, as in the thesis. Metric: the thesis's mean point error per pair "
        "(Sec. IV.1.2), in cm; Std is the sample standard deviation; Delta rows are per-pair differences. A pair a method cannot "
        "register counts with the identity.\n\n";
  md += "The thesis's numbers come from real scans (a border tunnel with a PackBot nodding scanner, the Orebro AASS hall with an "
        "omnidirectional scanner, hand-aligned or NDT ground truth); ours from simulated worlds built to resemble them, so the "
        "comparison is of behaviour (which method wins where, and why), not of the digits.\n\n";
  md += std::string(kBegin) + (hand.empty() ? "\n" : hand) + kEnd + "\n\n";
  md += "## Slide images vs ICP (Tables IV.1-IV.3)\n\n";
  md += side_by_side("IV.1", "slide image tunnel data", find_table(res.slide_vs_icp, "tunnel"));
  md += side_by_side("IV.2", "slide image hall data", find_table(res.slide_vs_icp, "hall"));
  md += side_by_side("IV.3", "slide image hall data without intersections", find_table(res.slide_vs_icp, "hall without intersections"));
  {
    const std::string& t = res.slide_vs_icp.table_markdown;
    const auto h = t.find("**hall without intersections**");
    const auto p = h == std::string::npos ? h : t.find("Left out as intersection pairs", h);
    if (p != std::string::npos) md += t.substr(p, t.find('\n', p) - p) + " (hall; a pair whose stretch of main centerline, " +
                                      fixed(c.base.intersection_margin_m) + " m wider at both ends, holds a side passage's junction)\n\n";
  }
  md += copy_figures(res.slide_vs_icp, "slide-vs-icp", fig_dir, rel, all);
  md += "## Fusion (Tables IV.4, IV.5)\n\n";
  md += side_by_side("IV.4", "fusion tunnel data", find_table(res.fusion, "tunnel"));
  md += side_by_side("IV.5", "fusion hall data", find_table(res.fusion, "hall"));
  md += copy_figures(res.fusion, "fusion", fig_dir, rel, all);
  md += "## Axis study: does a better axis give a better registration?\n\n";
  md += "Every detector of `axis/` (`kAxisMethods`) on " + std::to_string(c.study_pairs ? c.study_pairs : 0) +
        " evenly spread pairs per world (0 = all): the mean distance of its axis from the true centerline, and the slide image "
        "and fusion errors it leads to.\n\n";
  md += axis_summary(res.axis_study);
  md += copy_figures(res.axis_study, "axis-study", fig_dir, rel, all);
  md += "## Ablations (tunnel)\n\n";
  md += "One parameter at a time from the defaults, on " + std::to_string(c.study_pairs) + " evenly spread tunnel pairs" +
        std::string(c.base.full_sweeps ? " (full value lists)" : " (quick value lists; `--full` for all values)") + ". Tables per "
        "parameter: `" + (out / "ablation" / "table.md").string() + "`.\n\n";
  md += ablation_summary(res.ablation);
  md += copy_figures(res.ablation, "ablation", fig_dir, rel, [](const std::string& n) { return n == "ablation_all.png"; });
  md += "## Method figures (thesis III.3-III.9)\n\n";
  md += copy_figures(res.figures, "figures", fig_dir, rel, all);
  md += "## Running time\n\n| experiment | jobs run | seconds |\n|---|---|---|\n";
  for (const auto& [n, r] : std::vector<std::pair<std::string, const ExperimentResult*>>{
           {"fusion", &res.fusion}, {"slide-vs-icp", &res.slide_vs_icp}, {"axis-study", &res.axis_study}, {"ablation", &res.ablation},
           {"figures", &res.figures}})
    md += "| " + n + " | " + std::to_string(r->jobs_run) + " | " + fixed(r->seconds, 0) + " |\n";
  md += "\n## Running the experiments\n\n"
        "```sh\n"
        "slidemap experiment thesis --out runs/thesis --doc docs/experiments.md   # this page\n"
        "slidemap experiment fusion --dataset tunnel --dataset /data/my-run --out runs/fusion\n"
        "slidemap experiment ablation --full --pairs 0 --out runs/ablation-full     # every value, every pair\n"
        "slidemap experiment axis-study --dataset tunnel --dataset hall --dataset mine --pairs 0 --out runs/axis\n"
        "slidemap experiment fusion --set slide.compare.compression=5 --out runs/m5  # any registration setting\n"
        "slidemap experiment fusion --resume --out runs/fusion                      # continue after a kill\n"
        "```\n\n"
        "A dataset is a built-in world (`tunnel`, `hall`, `mine`, simulated in memory) or a folder as `slidemap simulate` writes "
        "it (`scans/`, `poses_kitti.txt` or `poses_tum.txt`, optional `centerline.csv` for the intersection pairs and the axis "
        "error). Each run writes `params.json`, `results.csv` (rewritten after every registration, so `--resume` skips what is "
        "done), `table.md`, `table.csv`, `data/*.csv` and `figures/*.png`; the figures are made by "
        "`/usr/bin/python3 scripts/plot_experiments.py DIR` from the CSVs, so they can be restyled without re-running.\n\n"
        "The full sweeps (`--full --pairs 0`, 11 parameters, 3-5 values each, 22 tunnel pairs) are about 700 registrations: "
        "roughly 40 minutes on this 2-core machine, or minutes as an array job.\n\n"
        "### On a cluster (Slurm array)\n\n"
        "Jobs are numbered the same in every process; shard K of N runs the jobs whose number is K-1 modulo N.\n\n"
        "```sh\n"
        "#!/bin/bash\n"
        "#SBATCH --job-name=slidemap-ablation\n"
        "#SBATCH --array=1-16\n"
        "#SBATCH --cpus-per-task=2\n"
        "#SBATCH --time=01:00:00\n"
        "slidemap experiment ablation --full --pairs 0 --shard ${SLURM_ARRAY_TASK_ID}/16 \\\n"
        "    --out runs/ablation/shard-${SLURM_ARRAY_TASK_ID} --no-plot\n"
        "```\n\n"
        "then, once the array is done (`sbatch --dependency=afterok:JOBID`):\n\n"
        "```sh\n"
        "slidemap experiment merge runs/ablation/shard-* --out runs/ablation/merged\n"
        "```\n\n"
        "Locally, the same across cores: `for k in 1 2; do slidemap experiment ablation --shard $k/2 --out runs/s$k & done; wait`.\n";
  res.report = md;
  io::write_text_atomically((out / "experiments.md").string(), md);
  if (!c.doc_path.empty()) io::write_text_atomically(c.doc_path, md);
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace slidemap::experiments

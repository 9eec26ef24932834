// SPDX-License-Identifier: GPL-3.0-or-later
// `slidemap experiment NAME`: the thesis's tables and figures, the axis study and the ablations
// (experiments/), and `slidemap experiment merge DIR...` for the shards of an array job.
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>

#include "apps/command.hpp"
#include "apps/option_checks.hpp"
#include "apps/pair_config.hpp"
#include "experiments/experiment.hpp"
#include "experiments/thesis.hpp"
#include "geometry/error.hpp"

namespace slidemap::app {
namespace {
namespace fs = std::filesystem;
namespace ex = slidemap::experiments;

void parse_shard(const std::string& text, int& k, int& n) {
  const auto slash = text.find('/');
  try {
    if (slash == std::string::npos) throw std::invalid_argument("no slash");
    std::size_t used = 0;
    k = std::stoi(text.substr(0, slash), &used);
    if (used != slash) throw std::invalid_argument("K");
    const std::string tail = text.substr(slash + 1);
    n = std::stoi(tail, &used);
    if (used != tail.size()) throw std::invalid_argument("N");
  } catch (const std::exception&) {
    throw Error("--shard", "expected K/N (e.g. 3/16), got '" + text + "'");
  }
  if (n < 1 || k < 1 || k > n) throw Error("--shard", "expected 1 <= K <= N, got '" + text + "'");
}

void report(const ex::ExperimentResult& r, const std::string& out) {
  std::cerr << "slidemap experiment: " << r.jobs_run << " jobs run, " << r.jobs_skipped << " resumed, of " << r.jobs_total
            << " (" << ex::fixed(r.seconds, 0) << " s) -> " << out << "\n";
  if (!r.figures.empty()) std::cerr << "slidemap experiment: " << r.figures.size() << " figures in " << out << "/figures\n";
}

}  // namespace

Command add_experiment_command(CLI::App& root) {
  struct Options {
    std::vector<std::string> args, datasets, settings, sweeps;
    std::string out, shard, doc, python = "/usr/bin/python3", config;
    std::size_t pairs = 0, study_pairs = 6, figure_pair = 2;
    std::optional<int> scans;
    std::uint64_t seed = 1;
    double margin = 1.0;
    bool resume = false, no_plot = false, full = false, quiet = false;
  };
  auto opt = std::make_shared<Options>();
  std::string names;
  for (ex::Experiment e : ex::kExperiments) names += std::string(names.empty() ? "" : ", ") + ex::experiment_name(e);
  CLI::App* app = root.add_subcommand("experiment", "Reproduce the thesis's experiments (tables, figures), the axis study and ablations");
  app->add_option("NAME", opt->args, "Experiment: " + names + ", thesis; or `merge DIR...` to combine shard folders")->required();
  app->add_option("--dataset", opt->datasets, "A dataset folder (as `slidemap simulate` writes) or a built-in world: tunnel, hall, mine (repeatable)");
  app->add_option("--out", opt->out, "Output folder (default: experiments/NAME under the current folder; merge: the shards' parent/merged)");
  app->add_option("--set", opt->settings, "One registration setting key=value (repeatable), as `slidemap register --set`");
  app->add_option("--config", opt->config, "JSON file of registration settings, as `slidemap register --config`");
  app->add_option("--shard", opt->shard, "Run part K of N of the jobs (K/N, 1-based); combine with `slidemap experiment merge`");
  app->add_option("--pairs", opt->pairs, "Pairs per dataset, evenly spread (0 = every consecutive pair; thesis: for Tables IV.1-IV.5)")
      ->capture_default_str();
  app->add_option("--study-pairs", opt->study_pairs, "thesis: pairs per dataset for the axis study and the ablations (0 = all)")
      ->capture_default_str();
  app->add_option("--scans", opt->scans, "Built-in worlds: scans to simulate (default 23)")->check(CLI::Range(2, 10000));
  app->add_option("--seed", opt->seed, "Built-in worlds: seed")->capture_default_str();
  app->add_option("--sweep", opt->sweeps, "ablation: only this swept key (repeatable; default all)");
  app->add_flag("--full", opt->full, "ablation: the full value lists (default: quick lists)");
  app->add_option("--figure-pair", opt->figure_pair, "figures: the pair the method figures are drawn from")->capture_default_str();
  app->add_option("--intersection-margin", opt->margin, "Table IV.3: widen each pair's centerline stretch by this (m) when looking for junctions")
      ->check(finite_in(0.0, 1e3))
      ->capture_default_str();
  app->add_flag("--resume", opt->resume, "Keep the rows of an earlier results.csv in --out and run only the missing jobs");
  app->add_flag("--no-plot", opt->no_plot, "Write CSV and Markdown only (make figures later with scripts/plot_experiments.py)");
  app->add_option("--python", opt->python, "Python with matplotlib for the figures")->capture_default_str();
  app->add_option("--doc", opt->doc, "thesis: also write the report here (e.g. docs/experiments.md), figures beside it");
  app->add_flag("--quiet", opt->quiet, "No per-job progress lines");

  return {app, [opt, app] {
            const std::string name = opt->args.front();
            ex::PlotConfig plot;
            plot.enabled = !opt->no_plot;
            plot.python = opt->python;
            if (name == "merge") {
              if (opt->args.size() < 2) {
                std::cerr << "slidemap: error: experiment merge: give the shard folders (slidemap experiment merge DIR... [--out DIR])\n";
                return kExitUsage;
              }
              const std::vector<std::string> dirs(opt->args.begin() + 1, opt->args.end());
              const std::string out = !opt->out.empty() ? opt->out : (fs::path(dirs.front()).lexically_normal().parent_path() / "merged").string();
              const ex::ExperimentResult r = ex::merge_experiments(dirs, out, plot);
              report(r, out);
              return kExitOk;
            }
            if (opt->args.size() > 1) {
              std::cerr << "slidemap: error: experiment: one NAME expected, got " << opt->args.size() << " arguments\n";
              return kExitUsage;
            }
            const auto e = ex::experiment_from_name(name);
            if (!e && name != "thesis") {
              std::cerr << "slidemap: error: experiment: unknown experiment '" << name << "' (known: " << app->get_option("NAME")->get_description()
                        << ")\n";
              return kExitUsage;
            }
            ex::ExperimentConfig c;
            if (!opt->config.empty()) apply_pair_config_file(c.pair, opt->config);
            apply_pair_settings(c.pair, opt->settings);
            c.pair_settings = pair_config_to_json(c.pair);
            c.set_args = opt->settings;
            c.datasets = opt->datasets;
            c.seed = opt->seed;
            c.scans = opt->scans;
            c.max_pairs = opt->pairs;
            c.resume = opt->resume;
            c.intersection_margin_m = opt->margin;
            c.sweeps = opt->sweeps;
            c.full_sweeps = opt->full;
            c.figure_pair = opt->figure_pair;
            c.plot = plot;
            c.progress = !opt->quiet;
            if (!opt->shard.empty()) parse_shard(opt->shard, c.shard_index, c.shard_count);
            std::ostringstream cl;
            cl << "slidemap experiment " << name;
            for (const auto& d : opt->datasets) cl << " --dataset " << d;
            for (const auto& s : opt->settings) cl << " --set " << s;
            if (!opt->shard.empty()) cl << " --shard " << opt->shard;
            if (opt->pairs) cl << " --pairs " << opt->pairs;
            if (opt->scans) cl << " --scans " << *opt->scans;
            if (opt->full) cl << " --full";
            c.command_line = cl.str();
            const std::string out = !opt->out.empty() ? opt->out : (fs::path("experiments") / name).string();
            if (name == "thesis") {
              if (!opt->datasets.empty()) throw Error("--dataset", "thesis runs on the built-in tunnel and hall; run the experiments one by one for other datasets");
              if (c.shard_count > 1) throw Error("--shard", "thesis is not sharded; shard its experiments one by one and merge them");
              ex::ThesisConfig t;
              t.base = c;
              t.out_dir = out;
              t.doc_path = opt->doc;
              t.table_pairs = opt->pairs;
              t.study_pairs = opt->study_pairs;
              const ex::ThesisResult r = ex::run_thesis(t);
              std::cerr << "slidemap experiment thesis: done in " << ex::fixed(r.seconds / 60.0, 1) << " min -> " << out << "/experiments.md"
                        << (opt->doc.empty() ? "" : " and " + opt->doc) << "\n";
              return kExitOk;
            }
            c.experiment = *e;
            c.out_dir = out;
            const ex::ExperimentResult r = ex::run_experiment(c);
            report(r, out);
            if (!r.partial) std::cout << r.table_markdown;
            return kExitOk;
          }};
}

}  // namespace slidemap::app

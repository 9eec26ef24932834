// SPDX-License-Identifier: GPL-3.0-or-later
// Tables, overlay data and figures of a finished or merged run, from results.csv alone (plus the
// datasets' scans for the overlays).
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <set>

#include "experiments/detail.hpp"
#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"

#ifndef SLIDEMAP_SOURCE_DIR
#define SLIDEMAP_SOURCE_DIR "."
#endif

namespace slidemap::experiments::detail {
namespace {

using json = nlohmann::json;

std::vector<std::string> datasets_in(const CsvTable& t) {
  std::vector<std::string> out;
  for (const auto& r : t.rows)
    if (std::find(out.begin(), out.end(), r[kDataset]) == out.end()) out.push_back(r[kDataset]);
  return out;
}

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return q + "'";
}

TableSpec registration_spec(Experiment e, const std::string& title) {
  TableSpec s;
  s.title = title;
  if (e == Experiment::Fusion) {
    s.methods = {{"fusion", "Fusion Registration"}, {"slide", "Slide Image Registration"}, {"icp", "Iterative Closest Point"}};
    s.deltas = {{"icp", "fusion", "Delta (ICP - Fusion)"}, {"slide", "fusion", "Delta (Slide Image - Fusion)"}};
  } else {
    s.methods = {{"slide", "Slide Image Registration"}, {"icp", "Iterative Closest Point"}};
    s.deltas = {{"icp", "slide", "Delta (ICP - Slide Image)"}};
  }
  return s;
}

/// Per pair id ("dataset/pair") of one method and variant: the results row.
std::map<std::string, const Row*> rows_of(const CsvTable& t, const std::string& dataset, const std::string& method,
                                          const std::string& variant = "default") {
  std::map<std::string, const Row*> out;
  for (const auto& r : t.rows)
    if (r[kDataset] == dataset && r[kMethod] == method && r[kVariant] == variant) out[r[kPair]] = &r;
  return out;
}

double value(const Row& r, Col c) { return r[c].empty() ? std::nan("") : std::strtod(r[c].c_str(), nullptr); }

/// Writes data/overlay_<tag>_<dataset>.csv: the base scan and the new scan placed by the truth and by
/// each method, top-down figure data (thesis Figures IV.6, IV.12, IV.13, IV.15, IV.17).
void write_overlay(const fs::path& out, const Dataset& d, const CsvTable& t, const std::string& pair, const std::string& tag,
                   const std::vector<std::string>& methods, json& index) {
  std::size_t base = 0, nw = 0;
  std::map<std::string, const Row*> chosen;
  for (const auto& m : methods) {
    const auto rows = rows_of(t, d.name, m);
    const auto it = rows.find(pair);
    if (it == rows.end()) return;
    chosen[m] = it->second;
    base = std::stoul(it->second->at(kBase));
    nw = std::stoul(it->second->at(kNew));
  }
  if (base >= d.scans.size() || nw >= d.scans.size()) return;
  const std::size_t cap = 6000;
  auto emit = [&](std::string& s, const std::string& layer, const PointCloud& c, const Eigen::Isometry3d& T) {
    const std::size_t stride = std::max<std::size_t>(1, c.size() / cap);
    for (std::size_t i = 0; i < c.size(); i += stride) {
      const Eigen::Vector3d p = T * c.points[i].cast<double>();
      s += layer + "," + num(p.x(), 3) + "," + num(p.y(), 3) + "," + num(p.z(), 3) + "\n";
    }
  };
  std::string s = "layer,x,y,z\n";
  emit(s, "base", d.scans[base], Eigen::Isometry3d::Identity());
  emit(s, "truth", d.scans[nw], d.T_world_scan[base].inverse() * d.T_world_scan[nw]);
  json errors = json::object();
  for (const auto& m : methods) {
    emit(s, m, d.scans[nw], parse_transform_field(chosen[m]->at(kTransform), "results.csv"));
    errors[m] = value(*chosen[m], kErrorCm);
  }
  const std::string file = "overlay_" + tag + "_" + d.name + ".csv";
  io::write_text_atomically((out / "data" / file).string(), s);
  index.push_back({{"file", file}, {"dataset", d.name}, {"pair", std::stoi(pair)}, {"base", base}, {"new", nw}, {"tag", tag}, {"errors_cm", errors}});
}

/// The pair maximising f over the pairs every method has (empty when none).
std::string argmax_pair(const CsvTable& t, const std::string& dataset, const std::vector<std::string>& methods,
                        const std::function<double(const std::map<std::string, double>&)>& f,
                        const std::function<bool(const Row&)>& keep = nullptr) {
  std::map<std::string, std::map<std::string, double>> per_pair;
  std::map<std::string, const Row*> any;
  for (const auto& m : methods)
    for (const auto& [p, r] : rows_of(t, dataset, m)) {
      per_pair[p][m] = value(*r, kErrorCm);
      any[p] = r;
    }
  std::string best;
  double best_v = -std::numeric_limits<double>::infinity();
  for (const auto& [p, e] : per_pair) {
    if (e.size() != methods.size() || (keep && !keep(*any[p]))) continue;
    const double v = f(e);
    if (std::isfinite(v) && v > best_v) best_v = v, best = p;
  }
  return best;
}

std::string registration_tables(Experiment e, const CsvTable& t, std::vector<Table>& tables, json& notes) {
  std::string md;
  for (const auto& d : datasets_in(t)) {
    const Table all = make_table(collect_errors(t, "error_cm", {{"dataset", d}, {"variant", "default"}}, "results.csv"), registration_spec(e, d));
    tables.push_back(all);
    md += table_markdown(all) + "\n";
    std::vector<std::pair<int, std::string>> numbered;
    for (const auto& [p, r] : rows_of(t, d, e == Experiment::Fusion ? "fusion" : "slide"))
      if (r->at(kIntersection) == "1") numbered.emplace_back(std::stoi(p), r->at(kBase) + "->" + r->at(kNew));
    std::sort(numbered.begin(), numbered.end());
    std::vector<std::string> inter;
    for (const auto& [k, label] : numbered) inter.push_back(label);
    if (e == Experiment::SlideVsIcp && !inter.empty()) {
      const Table w = make_table(collect_errors(t, "error_cm", {{"dataset", d}, {"variant", "default"}, {"intersection", "0"}}, "results.csv"),
                                 registration_spec(e, d + " without intersections"));
      tables.push_back(w);
      std::string list;
      for (const auto& p : inter) list += (list.empty() ? "" : ", ") + p;
      md += table_markdown(w) + "\nLeft out as intersection pairs (from the ground-truth centerlines): " + list + ".\n\n";
    }
    notes[d]["intersection_pairs"] = inter;
  }
  return md;
}

std::string axis_study_tables(const CsvTable& t, std::vector<Table>& tables) {
  std::string md;
  std::vector<std::string> detectors;
  for (const auto& r : t.rows)
    if (std::find(detectors.begin(), detectors.end(), r[kVariant]) == detectors.end()) detectors.push_back(r[kVariant]);
  for (const auto& d : datasets_in(t)) {
    Table table;
    table.title = d + ": axis error against the true centerline, and the registrations each detector leads to";
    std::vector<double> pair_axis, pair_fusion, pair_slide, det_axis, det_fusion;
    for (const auto& det : detectors) {
      std::map<std::string, double> per_scan;
      std::vector<double> slide, fusion;
      for (const auto& r : t.rows) {
        if (r[kDataset] != d || r[kVariant] != det) continue;
        const double ab = value(r, kAxisErrorBaseCm), an = value(r, kAxisErrorNewCm);
        if (std::isfinite(ab)) per_scan[r[kBase]] = ab;
        if (std::isfinite(an)) per_scan[r[kNew]] = an;
        const double err = value(r, kErrorCm);
        if (r[kMethod] == "slide") slide.push_back(err);
        if (r[kMethod] == "fusion") {
          fusion.push_back(err);
          if (std::isfinite(ab) && std::isfinite(an)) {
            pair_axis.push_back(0.5 * (ab + an));
            pair_fusion.push_back(err);
          }
        }
        if (r[kMethod] == "slide" && std::isfinite(ab) && std::isfinite(an)) pair_slide.push_back(err);
      }
      std::vector<double> scans;
      for (const auto& [s, e] : per_scan) scans.push_back(e);
      const Stats sa = summarize(scans), sf = summarize(fusion);
      table.rows.push_back({det + " axis error", sa});
      table.rows.push_back({det + " slide", summarize(slide)});
      table.rows.push_back({det + " fusion", sf});
      if (sa.count && sf.count) det_axis.push_back(sa.mean), det_fusion.push_back(sf.median);
    }
    tables.push_back(table);
    md += table_markdown(table) + "\n";
    md += "Axis error: mean distance of the detected axis (placed by the true pose) from the true main centerline, per scan "
          "(Pairs = scans with an axis). " + d + ": Spearman rank correlation over the pairs of every detector: axis error vs fusion "
          "error rho = " + fixed(spearman(pair_axis, pair_fusion), 2) + ", vs slide error rho = " +
          fixed(pair_slide.size() == pair_axis.size() ? spearman(pair_axis, pair_slide) : 0.0, 2) + " (" + std::to_string(pair_axis.size()) +
          " pairs); over the detectors, mean axis error vs median fusion error rho = " + fixed(spearman(det_axis, det_fusion), 2) + ".\n\n";
  }
  return md;
}

std::string ablation_tables(const CsvTable& t, const json& params, std::vector<Table>& tables) {
  std::string md;
  if (!params.contains("sweeps")) return md;
  for (const auto& d : datasets_in(t))
    for (const auto& s : params["sweeps"]) {
      const std::string key = s["key"], def = s["default"];
      Table table;
      table.title = d + ": " + key;
      for (const auto& v : s["values"]) {
        const std::string value = v.get<std::string>();
        const std::string variant = value == def ? "default" : key + "=" + value;
        const PairErrors e = collect_errors(t, "error_cm", {{"dataset", d}, {"variant", variant}}, "results.csv");
        const std::string label = value + (value == def ? " (default)" : "");
        for (const char* m : {"slide", "fusion"}) {
          std::vector<double> vals;
          if (const auto it = e.find(m); it != e.end())
            for (const auto& [p, x] : it->second) vals.push_back(x);
          table.rows.push_back({label + " " + m, summarize(vals)});
        }
      }
      tables.push_back(table);
      md += table_markdown(table) + "\n";
    }
  return md;
}

std::string figures_tables(const CsvTable& t, std::vector<Table>& tables) {
  Table table;
  table.title = "the figure scans: axis error per detector, and the pair's registration";
  for (const auto& r : t.rows) {
    const double v = value(r, r[kMethod].rfind("axis/", 0) == 0 ? kAxisErrorNewCm : kErrorCm);
    table.rows.push_back({r[kDataset] + " " + r[kMethod], summarize(std::isfinite(v) ? std::vector<double>{v} : std::vector<double>{})});
  }
  tables.push_back(table);
  return table_markdown(table) + "\n";
}

void run_plot(const fs::path& out, const PlotConfig& plot, ExperimentResult& result) {
  const std::string script = plot.script.empty() ? std::string(SLIDEMAP_SOURCE_DIR) + "/scripts/plot_experiments.py" : plot.script;
  const std::string how = "make them with `" + plot.python + " " + script + " " + out.string() + "`";
  if (!plot.enabled) {
    result.plot_message = "figures not made (plotting off); " + how;
    return;
  }
  if (!fs::exists(script)) {
    result.plot_message = "figures not made: no plotting script at " + script + "; " + how;
    return;
  }
  const std::string check = shell_quote(plot.python) + " -c 'import matplotlib, numpy' >/dev/null 2>&1";
  if (std::system(check.c_str()) != 0) {
    result.plot_message = "figures not made: " + plot.python +
                          " cannot import matplotlib and numpy (Debian: apt-get install python3-matplotlib python3-numpy); then " + how;
    return;
  }
  const std::string cmd = shell_quote(plot.python) + " " + shell_quote(script) + " " + shell_quote(out.string());
  if (std::system(cmd.c_str()) != 0) {
    result.plot_message = "the plotting script failed; see its message above, then " + how;
    return;
  }
  result.plotted = true;
  if (fs::is_directory(out / "figures"))
    for (const auto& e : fs::directory_iterator(out / "figures"))
      if (e.path().extension() == ".png") result.figures.push_back(e.path().string());
  std::sort(result.figures.begin(), result.figures.end());
}

}  // namespace

void render(const fs::path& out, Experiment e, const json& params, const CsvTable& results, const PlotConfig& plot,
            DatasetCache& cache, ExperimentResult& result) {
  std::string md = std::string("# ") + experiment_name(e) + "\n\n";
  md += "slidemap " + params.value("slidemap_version", std::string("?")) + ", seed " + std::to_string(params.value("seed", 1)) +
        ". Mean point error per pair (thesis Sec. IV.1.2) in cm; Std is the sample standard deviation; a Delta row is the "
        "per-pair difference over the pairs both methods have. A pair a method cannot register counts with the identity.\n\n";
  json notes = json::object();
  result.tables.clear();
  switch (e) {
    case Experiment::SlideVsIcp:
    case Experiment::Fusion: md += registration_tables(e, results, result.tables, notes); break;
    case Experiment::AxisStudy: md += axis_study_tables(results, result.tables); break;
    case Experiment::Ablation: md += ablation_tables(results, params, result.tables); break;
    case Experiment::Figures: md += figures_tables(results, result.tables); break;
  }
  result.table_markdown = md;
  io::write_text_atomically((out / "table.md").string(), md);
  io::write_text_atomically((out / "table.csv").string(), tables_csv(result.tables));

  // Overlay data for the registration experiments, chosen from the results.
  if (e == Experiment::SlideVsIcp || e == Experiment::Fusion) {
    json index = json::array();
    const DatasetOptions dopt = dataset_options(params);
    for (const auto& de : params["datasets"]) {
      const std::string name = de.value("name", ""), spec = de.value("spec", "");
      if (rows_of(results, name, "icp").empty()) continue;
      const Dataset* d = nullptr;
      try {
        d = &cache.get(spec, dopt);
      } catch (const Error& err) {
        std::cerr << "slidemap experiment: warning: no overlays for " << name << ": " << err.what() << "\n";
        continue;
      }
      if (e == Experiment::SlideVsIcp) {
        const std::vector<std::string> m = {"slide", "icp"};
        // Thesis Fig. IV.6: ICP in a local minimum where the slide images are right.
        std::string a = argmax_pair(results, name, m, [](const auto& x) { return x.at("slide") < 50 ? x.at("icp") - x.at("slide") : -HUGE_VAL; });
        if (a.empty()) a = argmax_pair(results, name, m, [](const auto& x) { return x.at("icp") - x.at("slide"); });
        if (!a.empty()) write_overlay(out, *d, results, a, "example", m, index);
        const std::string b = argmax_pair(results, name, m, [](const auto& x) { return x.at("slide"); },
                                          [](const Row& r) { return r[kIntersection] == "1"; });
        if (!b.empty()) write_overlay(out, *d, results, b, "intersection", m, index);
      } else {
        const std::vector<std::string> m = {"fusion", "slide"};
        // Thesis Fig. IV.15: the refinement fixing a roughly right slide image answer.
        std::string a = argmax_pair(results, name, m, [](const auto& x) { return x.at("fusion") < 25 ? x.at("slide") - x.at("fusion") : -HUGE_VAL; });
        if (a.empty()) a = argmax_pair(results, name, m, [](const auto& x) { return x.at("slide") - x.at("fusion"); });
        if (!a.empty()) write_overlay(out, *d, results, a, "improved", m, index);
        const std::string b = argmax_pair(results, name, m, [](const auto& x) { return x.at("fusion"); });
        if (!b.empty() && b != a) write_overlay(out, *d, results, b, "worst", m, index);
      }
    }
    io::write_text_atomically((out / "data" / "overlays.json").string(), index.dump(2) + "\n");
  }
  run_plot(out, plot, result);
  if (!result.plot_message.empty()) std::cerr << "slidemap experiment: " << result.plot_message << "\n";
}

}  // namespace slidemap::experiments::detail

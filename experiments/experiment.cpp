// SPDX-License-Identifier: GPL-3.0-or-later
#include "experiments/experiment.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <iostream>
#include <limits>
#include <set>

#include "experiments/detail.hpp"
#include "experiments/topology.hpp"
#include "geometry/error.hpp"
#include "geometry/io/atomic_file.hpp"
#include "geometry/io/reader_util.hpp"
#include "mapping/evaluation.hpp"
#include "slidemap_version.hpp"

namespace slidemap::experiments {

using detail::Col;
using detail::Row;
using detail::Variant;
namespace fs = std::filesystem;
using json = nlohmann::json;

const char* experiment_name(Experiment e) {
  switch (e) {
    case Experiment::SlideVsIcp: return "slide-vs-icp";
    case Experiment::Fusion: return "fusion";
    case Experiment::AxisStudy: return "axis-study";
    case Experiment::Ablation: return "ablation";
    case Experiment::Figures: return "figures";
  }
  return "unknown";
}

std::optional<Experiment> experiment_from_name(std::string_view name) {
  for (Experiment e : kExperiments)
    if (name == experiment_name(e)) return e;
  return std::nullopt;
}

std::vector<std::string> default_datasets(Experiment e) {
  switch (e) {
    case Experiment::SlideVsIcp:
    case Experiment::Fusion: return {"tunnel", "hall"};
    case Experiment::AxisStudy: return {"tunnel", "hall", "mine"};
    case Experiment::Ablation:
    case Experiment::Figures: return {"tunnel"};
  }
  return {"tunnel"};
}

const std::vector<std::string>& results_header() {
  static const std::vector<std::string> h = {"job",          "dataset",       "variant",           "pair",
                                             "base",         "new",           "method",            "status",
                                             "error_cm",     "translation_cm", "rotation_deg",     "axis_error_base_cm",
                                             "axis_error_new_cm", "intersection", "time_ms",        "T_base_new"};
  return h;
}

namespace detail {

std::string num(double v, int decimals) { return std::isfinite(v) ? fixed(v, decimals) : std::string(); }

std::string transform_field(const Eigen::Isometry3d& T) {
  std::string s;
  char buf[32];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) {
      std::snprintf(buf, sizeof buf, "%.9g", T(r, c));
      if (!s.empty()) s += ' ';
      s += buf;
    }
  return s;
}

Eigen::Isometry3d parse_transform_field(const std::string& field, const std::string& subject) {
  const auto tokens = io::detail::split_tokens(field);
  if (tokens.size() != 12) throw Error(subject, "T_base_new needs 12 numbers, got " + std::to_string(tokens.size()));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 12; ++i) {
    double v = 0;
    if (!io::detail::parse_double(tokens[i], v) || !std::isfinite(v)) throw Error(subject, "T_base_new: '" + std::string(tokens[i]) + "' is not a number");
    T.matrix()(i / 4, i % 4) = v;
  }
  return T;
}

void fill_errors(Row& row, const Eigen::Isometry3d& T_est, const Eigen::Isometry3d& T_gt, const PointCloud& cloud_new) {
  row[kErrorCm] = num(100.0 * mean_point_error(T_est, T_gt, cloud_new));
  row[kTranslationCm] = num(100.0 * (T_est.translation() - T_gt.translation()).norm());
  const Eigen::AngleAxisd d(T_gt.rotation().transpose() * T_est.rotation());
  row[kRotationDeg] = num(std::abs(d.angle()) * 180.0 / M_PI);
  row[kTransform] = transform_field(T_est);
}

DatasetOptions dataset_options(const json& params) {
  DatasetOptions o;
  o.seed = params.value("seed", std::uint64_t{1});
  if (params.contains("scans") && params["scans"].is_number_integer()) o.scans = params["scans"].get<int>();
  return o;
}

namespace {

std::string g(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}
double to_double(const std::string& s) {
  double v = 0;
  if (!io::detail::parse_double(s, v) || !std::isfinite(v)) throw Error("ablation", "'" + s + "' is not a number");
  return v;
}

template <class E>
Sweep enum_sweep(std::string key, std::vector<std::pair<E, const char*>> names, std::function<E&(Variant&)> field,
                 std::vector<std::string> quick, std::vector<std::string> full) {
  Sweep s;
  s.info = {std::move(key), std::move(quick), std::move(full)};
  s.get = [names, field](const Variant& v) {
    const E e = field(const_cast<Variant&>(v));
    for (const auto& [x, n] : names)
      if (x == e) return std::string(n);
    return std::string("unknown");
  };
  s.set = [names, field, k = s.info.key](Variant& v, const std::string& value) {
    for (const auto& [x, n] : names)
      if (value == n) {
        field(v) = x;
        return;
      }
    throw Error("ablation", k + ": unknown value '" + value + "'");
  };
  return s;
}

Sweep number_sweep(std::string key, std::function<double&(Variant&)> field, std::vector<std::string> quick,
                   std::vector<std::string> full) {
  Sweep s;
  s.info = {std::move(key), std::move(quick), std::move(full)};
  s.get = [field](const Variant& v) { return g(field(const_cast<Variant&>(v))); };
  s.set = [field](Variant& v, const std::string& value) { field(v) = to_double(value); };
  return s;
}

Sweep int_sweep(std::string key, std::function<int&(Variant&)> field, std::vector<std::string> quick, std::vector<std::string> full) {
  Sweep s;
  s.info = {std::move(key), std::move(quick), std::move(full)};
  s.get = [field](const Variant& v) { return std::to_string(field(const_cast<Variant&>(v))); };
  s.set = [field](Variant& v, const std::string& value) { field(v) = static_cast<int>(std::lround(to_double(value))); };
  return s;
}

}  // namespace

const std::vector<Sweep>& sweeps() {
  // The ablations of issue #8, each a dotted key as `--set` spells it (refine is the fusion's
  // refinement method, which the command line picks by --method).
  static const std::vector<Sweep> list = [] {
    std::vector<Sweep> s;
    s.push_back(number_sweep("slide.images.box_spacing_m", [](Variant& v) -> double& { return v.pair.fusion.slide.images.box_spacing_m; },
                             {"0.05", "0.2"}, {"0.05", "0.1", "0.2", "0.4"}));
    s.push_back(int_sweep("slide.images.rot_bins", [](Variant& v) -> int& { return v.pair.fusion.slide.images.rot_bins; }, {"36", "144"},
                          {"24", "36", "72", "144"}));
    s.push_back(int_sweep("slide.images.rad_bins", [](Variant& v) -> int& { return v.pair.fusion.slide.images.rad_bins; }, {"12", "48"},
                          {"8", "12", "24", "48"}));
    s.push_back(number_sweep("slide.images.blur_per_range", [](Variant& v) -> double& { return v.pair.fusion.slide.images.blur_per_range; },
                             {"0", "0.03"}, {"0", "0.005", "0.01", "0.02", "0.03"}));
    s.push_back(enum_sweep<SlideImageConfig::Blur>(
        "slide.images.blur",
        {{SlideImageConfig::Blur::None, "none"}, {SlideImageConfig::Blur::PerPoint, "per_point"},
         {SlideImageConfig::Blur::PerImage, "per_image"}, {SlideImageConfig::Blur::Matched, "matched"}},
        [](Variant& v) -> SlideImageConfig::Blur& { return v.pair.fusion.slide.images.blur; }, {"per_point"},
        {"none", "per_point", "per_image", "matched"}));
    s.push_back(int_sweep("slide.compare.compression", [](Variant& v) -> int& { return v.pair.fusion.slide.compare.compression; },
                          {"1", "40"}, {"1", "5", "10", "20", "40"}));
    s.push_back(enum_sweep<SlideMetric>("slide.compare.metric",
                                        {{SlideMetric::Profile, "profile"}, {SlideMetric::MeanAbsolute, "mean_absolute"},
                                         {SlideMetric::ChiSquare, "chi_square"}, {SlideMetric::Correlation, "correlation"}},
                                        [](Variant& v) -> SlideMetric& { return v.pair.fusion.slide.compare.metric; },
                                        {"mean_absolute"}, {"profile", "mean_absolute", "chi_square", "correlation"}));
    s.push_back(enum_sweep<SlideSearch>("slide.compare.search", {{SlideSearch::Decoupled, "decoupled"}, {SlideSearch::Joint, "joint"}},
                                        [](Variant& v) -> SlideSearch& { return v.pair.fusion.slide.compare.search; }, {"joint"},
                                        {"decoupled", "joint"}));
    s.push_back(enum_sweep<OverlapMode>("fusion.overlap",
                                        {{OverlapMode::None, "none"}, {OverlapMode::ThesisSigma, "thesis_sigma"},
                                         {OverlapMode::AxisRange, "axis_range"}},
                                        [](Variant& v) -> OverlapMode& { return v.pair.fusion.overlap; }, {"none"},
                                        {"thesis_sigma", "axis_range", "none"}));
    {
      Sweep r;
      r.info = {"fusion.refine", {"icp_point_to_point", "ndt"}, {"icp_point_to_plane", "icp_point_to_point", "ndt"}};
      r.get = [](const Variant& v) {
        if (v.fusion_method == PairMethod::FusionNdt) return std::string("ndt");
        return std::string(v.pair.fusion.icp.method == IcpMethod::PointToPlane ? "icp_point_to_plane" : "icp_point_to_point");
      };
      r.set = [](Variant& v, const std::string& value) {
        if (value == "ndt") {
          v.fusion_method = PairMethod::FusionNdt;
        } else if (value == "icp_point_to_plane" || value == "icp_point_to_point") {
          v.fusion_method = PairMethod::Fusion;
          v.pair.fusion.icp.method = value == "icp_point_to_plane" ? IcpMethod::PointToPlane : IcpMethod::PointToPoint;
        } else {
          throw Error("ablation", "fusion.refine: unknown value '" + value + "'");
        }
      };
      s.push_back(std::move(r));
    }
    {
      Sweep b;
      b.info = {"slide.images.intensity_channel", {"true"}, {"false", "true"}};
      b.get = [](const Variant& v) { return std::string(v.pair.fusion.slide.images.intensity_channel ? "true" : "false"); };
      b.set = [](Variant& v, const std::string& value) { v.pair.fusion.slide.images.intensity_channel = value == "true"; };
      s.push_back(std::move(b));
    }
    return s;
  }();
  return list;
}

}  // namespace detail

std::vector<SweepInfo> ablation_sweeps() {
  std::vector<SweepInfo> out;
  for (const auto& s : detail::sweeps()) out.push_back(s.info);
  return out;
}

namespace {

enum class JobKind { Icp, Fusion, FigureAxes, FigureImages, FigureMatch };

struct Job {
  std::size_t id = 0;
  std::size_t dataset = 0;
  std::size_t variant = 0;
  std::size_t pair = 0;  ///< index into the consecutive pairs
  std::size_t base = 0, nw = 0;
  JobKind kind = JobKind::Icp;
  bool intersection = false;
};

std::vector<std::size_t> select_pairs(std::size_t count, std::size_t max_pairs) {
  std::vector<std::size_t> out;
  if (max_pairs == 0 || max_pairs >= count) {
    for (std::size_t i = 0; i < count; ++i) out.push_back(i);
    return out;
  }
  for (std::size_t k = 0; k < max_pairs; ++k) {
    const std::size_t i = max_pairs == 1 ? count / 2 : static_cast<std::size_t>(std::lround(double(k) * double(count - 1) / double(max_pairs - 1)));
    if (out.empty() || out.back() != i) out.push_back(i);
  }
  return out;
}

std::vector<Variant> make_variants(const ExperimentConfig& c, json& echo) {
  std::vector<Variant> out;
  Variant base;
  base.pair = c.pair;
  switch (c.experiment) {
    case Experiment::SlideVsIcp:
    case Experiment::Fusion:
    case Experiment::Figures:
      out.push_back(base);
      break;
    case Experiment::AxisStudy:
      echo = json::array();
      for (AxisMethod m : kAxisMethods) {
        Variant v = base;
        v.label = method_name(m);
        v.pair.axis_method = m;
        out.push_back(v);
        echo.push_back(v.label);
      }
      break;
    case Experiment::Ablation: {
      for (const std::string& k : c.sweeps) {
        bool known = false;
        for (const auto& s : detail::sweeps()) known = known || s.info.key == k;
        if (!known) {
          std::string all;
          for (const auto& s : detail::sweeps()) all += (all.empty() ? "" : ", ") + s.info.key;
          throw Error("--sweep", "unknown swept key '" + k + "' (known: " + all + ")");
        }
      }
      out.push_back(base);
      echo = json::array();
      for (const auto& s : detail::sweeps()) {
        if (!c.sweeps.empty() && std::find(c.sweeps.begin(), c.sweeps.end(), s.info.key) == c.sweeps.end()) continue;
        const std::string def = s.get(base);
        std::vector<std::string> values = c.full_sweeps ? s.info.full : s.info.quick;
        if (std::find(values.begin(), values.end(), def) == values.end()) values.insert(values.begin(), def);
        for (const std::string& value : values) {
          if (value == def) continue;  // the default's rows are the "default" variant's
          Variant v = base;
          s.set(v, value);
          v.label = s.info.key + "=" + value;
          out.push_back(v);
        }
        echo.push_back({{"key", s.info.key}, {"values", values}, {"default", def}});
      }
      break;
    }
  }
  return out;
}

std::vector<Job> make_jobs(const ExperimentConfig& c, const std::vector<const Dataset*>& datasets, const std::vector<Variant>& variants) {
  std::vector<Job> jobs;
  for (std::size_t d = 0; d < datasets.size(); ++d) {
    const Dataset& ds = *datasets[d];
    const std::size_t pair_count = ds.scans.size() - 1;
    std::vector<std::pair<std::size_t, std::size_t>> all;
    for (std::size_t i = 0; i < pair_count; ++i) all.emplace_back(i, i + 1);
    const std::vector<bool> inter = intersection_pairs(ds.centerlines, ds.T_world_scan, all, c.intersection_margin_m);
    if (c.experiment == Experiment::Figures) {
      const std::size_t p = std::min(c.figure_pair, pair_count - 1);
      for (JobKind k : {JobKind::FigureAxes, JobKind::FigureImages, JobKind::FigureMatch})
        jobs.push_back({jobs.size(), d, 0, p, p, p + 1, k, inter[p]});
      continue;
    }
    const std::vector<std::size_t> pairs = select_pairs(pair_count, c.max_pairs);
    for (std::size_t v = 0; v < variants.size(); ++v)
      for (std::size_t p : pairs) {
        if (c.experiment == Experiment::SlideVsIcp || c.experiment == Experiment::Fusion)
          jobs.push_back({jobs.size(), d, v, p, p, p + 1, JobKind::Icp, inter[p]});
        jobs.push_back({jobs.size(), d, v, p, p, p + 1, JobKind::Fusion, inter[p]});
      }
  }
  return jobs;
}

/// Per-dataset state while running: the true main centerline and the detected axes per detector.
struct DatasetState {
  std::optional<NaturalAxis> truth;
  std::map<std::pair<int, std::size_t>, AxisResult> axes;  ///< (axis method, scan) -> result
  std::map<std::pair<int, std::size_t>, double> axis_error_cm;
};

const AxisResult& axis_of(DatasetState& st, const Dataset& d, std::size_t scan, const PairConfig& pc) {
  const auto key = std::make_pair(static_cast<int>(pc.axis_method), scan);
  auto it = st.axes.find(key);
  if (it == st.axes.end()) {
    it = st.axes.emplace(key, detect_pair_axis(d.scans[scan], pc)).first;
    double err = std::numeric_limits<double>::quiet_NaN();
    if (st.truth && it->second.ok() && it->second.axis.size() >= 2) {
      std::vector<Eigen::Vector3d> world;
      for (const auto& p : it->second.axis.points()) world.push_back(d.T_world_scan[scan] * p);
      try {
        const AxisDistance ad = axis_distance(NaturalAxis(world), *st.truth);
        if (ad.compared > 0) err = 100.0 * ad.mean_m;
      } catch (const Error&) {
      }
    }
    st.axis_error_cm[key] = err;
  }
  return it->second;
}

Row blank_row(const Job& j, const Dataset& d, const Variant& v) {
  Row r(detail::kColumns);
  r[Col::kJob] = std::to_string(j.id);
  r[Col::kDataset] = d.name;
  r[Col::kVariant] = v.label;
  r[Col::kPair] = std::to_string(j.pair);
  r[Col::kBase] = std::to_string(j.base);
  r[Col::kNew] = std::to_string(j.nw);
  r[Col::kIntersection] = j.intersection ? "1" : "0";
  return r;
}

std::vector<Row> run_job(const Job& j, const Dataset& d, DatasetState& st, const Variant& v, const fs::path& data_dir) {
  const Eigen::Isometry3d T_gt = d.T_world_scan[j.base].inverse() * d.T_world_scan[j.nw];
  const PointCloud& base = d.scans[j.base];
  const PointCloud& nw = d.scans[j.nw];
  std::vector<Row> rows;
  switch (j.kind) {
    case JobKind::Icp: {
      const PairResult r = register_pair(base, nw, PairMethod::Icp, v.pair);
      Row row = blank_row(j, d, v);
      row[Col::kMethod] = "icp";
      row[Col::kStatus] = r.status;
      detail::fill_errors(row, r.T_base_new, T_gt, nw);
      row[Col::kTimeMs] = detail::num(r.total_ms, 1);
      rows.push_back(row);
      break;
    }
    case JobKind::Fusion: {
      const auto t0 = std::chrono::steady_clock::now();
      const AxisResult& ab = axis_of(st, d, j.base, v.pair);
      const AxisResult& an = axis_of(st, d, j.nw, v.pair);
      const double axis_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      const PairResult r = register_pair(base, nw, v.fusion_method, v.pair, std::nullopt, &ab, &an);
      const int am = static_cast<int>(v.pair.axis_method);
      Row slide = blank_row(j, d, v);
      slide[Col::kMethod] = "slide";
      slide[Col::kAxisErrorBaseCm] = detail::num(st.axis_error_cm[{am, j.base}]);
      slide[Col::kAxisErrorNewCm] = detail::num(st.axis_error_cm[{am, j.nw}]);
      Row fusion = slide;
      // A pair the slide images cannot register counts with the identity (no answer: the error of not
      // moving the scan), so every method is averaged over the same pairs.
      const bool slide_ok = r.slide && r.slide->registered();
      slide[Col::kStatus] = r.slide ? status_name(r.slide->status) : "no_axis";
      detail::fill_errors(slide, slide_ok ? r.slide->T_base_new : Eigen::Isometry3d::Identity(), T_gt, nw);
      slide[Col::kTimeMs] = detail::num(axis_ms + (r.slide ? r.slide->total_ms : 0.0), 1);
      fusion[Col::kMethod] = "fusion";
      fusion[Col::kStatus] = r.status;
      detail::fill_errors(fusion, r.registered ? r.T_base_new : Eigen::Isometry3d::Identity(), T_gt, nw);
      fusion[Col::kTimeMs] = detail::num(axis_ms + r.total_ms, 1);
      rows.push_back(slide);
      rows.push_back(fusion);
      break;
    }
    case JobKind::FigureAxes: rows = detail::figure_axes_job(d, j.base, v, data_dir); break;
    case JobKind::FigureImages: rows = detail::figure_images_job(d, j.base, v, data_dir); break;
    case JobKind::FigureMatch: rows = detail::figure_match_job(d, j.base, j.nw, v, data_dir); break;
  }
  for (Row& r : rows) {  // figure jobs fill their own method-specific fields; the keys are the job's
    const Row b = blank_row(j, d, v);
    for (Col c : {Col::kJob, Col::kDataset, Col::kVariant, Col::kPair, Col::kBase, Col::kNew, Col::kIntersection}) r[c] = b[c];
  }
  return rows;
}

std::string duration(double s) {
  const long t = std::lround(s);
  char buf[32];
  if (t >= 3600) std::snprintf(buf, sizeof buf, "%ldh%02ldm", t / 3600, (t / 60) % 60);
  else if (t >= 60) std::snprintf(buf, sizeof buf, "%ldm%02lds", t / 60, t % 60);
  else std::snprintf(buf, sizeof buf, "%lds", t);
  return buf;
}

const char* kind_name(JobKind k) {
  switch (k) {
    case JobKind::Icp: return "icp";
    case JobKind::Fusion: return "slide+fusion";
    case JobKind::FigureAxes: return "figure: axes";
    case JobKind::FigureImages: return "figure: slide images";
    case JobKind::FigureMatch: return "figure: match";
  }
  return "";
}

json read_json_file(const fs::path& path) {
  const std::string text = io::detail::read_file_bytes(path.string());
  json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw Error(path.string(), "not a JSON object");
  return j;
}

CsvTable read_results(const fs::path& path) {
  CsvTable t = parse_csv(io::detail::read_file_bytes(path.string()), path.string());
  if (t.header != results_header()) throw Error(path.string(), "not a slidemap experiment results.csv (unexpected columns)");
  for (const auto& r : t.rows) {
    std::size_t id = 0;
    if (!io::detail::parse_size(r[Col::kJob], id)) throw Error(path.string(), "job '" + r[Col::kJob] + "' is not a number");
  }
  return t;
}

std::size_t job_of(const Row& r) {
  std::size_t id = 0;
  io::detail::parse_size(r[Col::kJob], id);
  return id;
}

void sort_rows(CsvTable& t) {
  std::stable_sort(t.rows.begin(), t.rows.end(), [](const Row& a, const Row& b) { return job_of(a) < job_of(b); });
}

}  // namespace

ExperimentResult run_experiment(const ExperimentConfig& c) {
  const auto t0 = std::chrono::steady_clock::now();
  if (c.out_dir.empty()) throw Error("--out", "an output folder is needed");
  if (c.shard_count < 1 || c.shard_index < 1 || c.shard_index > c.shard_count)
    throw Error("--shard", "expected K/N with 1 <= K <= N, got " + std::to_string(c.shard_index) + "/" + std::to_string(c.shard_count));
  const fs::path out(c.out_dir);
  if (fs::exists(out) && !fs::is_directory(out)) throw Error(c.out_dir, "exists and is not a folder");
  fs::create_directories(out / "data");

  DatasetCache local;
  DatasetCache& cache = c.cache ? *c.cache : local;
  DatasetOptions dopt;
  dopt.seed = c.seed;
  dopt.scans = c.scans;
  const std::vector<std::string> specs = c.datasets.empty() ? default_datasets(c.experiment) : c.datasets;
  std::vector<const Dataset*> datasets;
  std::set<std::string> names;
  json dataset_echo = json::array();
  for (const auto& s : specs) {
    const Dataset& d = cache.get(s, dopt);
    if (d.scans.size() < 2) throw Error(s, "needs at least 2 scans");
    if (!names.insert(d.name).second) throw Error(s, "two datasets are named '" + d.name + "'");
    datasets.push_back(&d);
    json e = d.description;
    e["spec"] = s;
    e["name"] = d.name;
    dataset_echo.push_back(e);
  }
  json variant_echo;
  const std::vector<Variant> variants = make_variants(c, variant_echo);
  const std::vector<Job> jobs = make_jobs(c, datasets, variants);

  ExperimentResult result;
  result.jobs_total = jobs.size();
  result.partial = c.shard_count > 1;
  const fs::path results_path = out / "results.csv";
  CsvTable results;
  results.header = results_header();
  std::set<std::size_t> done;
  if (c.resume && fs::exists(results_path)) {
    results = read_results(results_path);
    if (fs::exists(out / "params.json")) {
      const json old = read_json_file(out / "params.json");
      if (old.value("experiment", "") != experiment_name(c.experiment) || old.value("jobs_total", std::size_t{0}) != jobs.size())
        throw Error(results_path.string(), "comes from a different run (experiment or job list differ); use another --out or drop --resume");
    }
    for (const auto& r : results.rows) done.insert(job_of(r));
  }

  json params;
  params["experiment"] = experiment_name(c.experiment);
  params["slidemap_version"] = SLIDEMAP_VERSION;
  params["command_line"] = c.command_line;
  params["seed"] = c.seed;
  params["scans"] = c.scans ? json(*c.scans) : json(nullptr);
  params["max_pairs"] = c.max_pairs;
  params["datasets"] = dataset_echo;
  params["shard"] = {{"index", c.shard_index}, {"count", c.shard_count}};
  params["jobs_total"] = jobs.size();
  params["intersection_margin_m"] = c.intersection_margin_m;
  params["registration"] = c.pair_settings;
  params["set"] = c.set_args;
  params["axis_method"] = method_name(c.pair.axis_method);
  params["metric"] = "mean point error per pair (thesis Sec. IV.1.2), cm; unregistered pairs count with the identity";
  params["std"] = "sample standard deviation (n - 1)";
  if (c.experiment == Experiment::AxisStudy) params["detectors"] = variant_echo;
  if (c.experiment == Experiment::Ablation) {
    params["sweeps"] = variant_echo;
    params["full_sweeps"] = c.full_sweeps;
    json swept = json::object();
    Variant base;
    base.pair = c.pair;
    for (const auto& s : detail::sweeps()) swept[s.info.key] = s.get(base);
    params["swept_defaults"] = swept;  // the swept values, also those the dotted-key echo cannot name
  }
  if (c.experiment == Experiment::Figures) params["figure_pair"] = c.figure_pair;
  params["plot"] = {{"python", c.plot.python}, {"script", c.plot.script}};
  io::write_text_atomically((out / "params.json").string(), params.dump(2) + "\n");

  std::vector<DatasetState> states(datasets.size());
  for (std::size_t i = 0; i < datasets.size(); ++i)
    for (const auto& l : datasets[i]->centerlines)
      if (l.branch_id == 0 && l.points.size() >= 2) {
        try {
          states[i].truth.emplace(l.points);
        } catch (const Error&) {
        }
      }

  std::vector<const Job*> mine;
  for (const Job& j : jobs)
    if (static_cast<int>(j.id % static_cast<std::size_t>(c.shard_count)) == c.shard_index - 1) mine.push_back(&j);
  std::size_t n_todo = 0;
  for (const Job* j : mine) n_todo += done.count(j->id) == 0;
  const auto t_run = std::chrono::steady_clock::now();
  std::size_t k = 0;
  for (const Job* j : mine) {
    if (done.count(j->id)) {
      ++result.jobs_skipped;
      continue;
    }
    const Dataset& d = *datasets[j->dataset];
    const auto tj = std::chrono::steady_clock::now();
    std::vector<Row> rows = run_job(*j, d, states[j->dataset], variants[j->variant], out / "data");
    for (const auto& r : rows) results.rows.push_back(r);
    sort_rows(results);
    io::write_text_atomically(results_path.string(), format_csv(results));  // the checkpoint
    ++result.jobs_run;
    ++k;
    if (c.progress) {
      const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - tj).count();
      const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_run).count();
      std::cerr << "slidemap experiment " << experiment_name(c.experiment) << ": [" << k << "/" << n_todo << "] " << d.name
                << " pair " << j->base << "->" << j->nw << " " << variants[j->variant].label << " " << kind_name(j->kind) << ":";
      for (const Row& r : rows)
        if (!r[Col::kErrorCm].empty()) std::cerr << " " << r[Col::kMethod] << " " << r[Col::kErrorCm] << " cm";
      std::cerr << " (" << fixed(dt, 1) << " s, ~" << duration(elapsed / double(k) * double(n_todo - k)) << " left)\n";
    }
  }
  sort_rows(results);
  io::write_text_atomically(results_path.string(), format_csv(results));
  result.results = results;
  if (!result.partial) {
    detail::render(out, c.experiment, params, results, c.plot, cache, result);
  } else if (c.progress) {
    std::cerr << "slidemap experiment: shard " << c.shard_index << "/" << c.shard_count << " done (" << result.jobs_run
              << " jobs); combine the shard folders with `slidemap experiment merge DIR... --out DIR`\n";
  }
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

ExperimentResult merge_experiments(const std::vector<std::string>& dirs, const std::string& out_dir, const PlotConfig& plot,
                                   DatasetCache* cache) {
  const auto t0 = std::chrono::steady_clock::now();
  if (dirs.empty()) throw Error("merge", "no shard folders given");
  if (out_dir.empty()) throw Error("--out", "an output folder is needed");
  json first;
  CsvTable merged;
  merged.header = results_header();
  std::map<std::size_t, std::string> job_owner;
  std::string experiment;
  std::vector<int> shard_seen;
  for (const std::string& dir : dirs) {
    const fs::path p(dir);
    if (!fs::is_directory(p)) throw Error(dir, "not a folder");
    if (!fs::exists(p / "params.json")) throw Error(dir, "no params.json: not an experiment folder");
    if (!fs::exists(p / "results.csv")) throw Error(dir, "no results.csv: the shard has not run yet");
    const json params = read_json_file(p / "params.json");
    if (first.is_null()) {
      first = params;
    } else {
      if (params.value("experiment", "") != first.value("experiment", ""))
        throw Error(dir, "is a '" + params.value("experiment", "") + "' run, the first folder a '" + first.value("experiment", "") + "' run");
      if (params.value("jobs_total", 0) != first.value("jobs_total", 0) || params["registration"] != first["registration"] ||
          params["datasets"] != first["datasets"])
        throw Error(dir, "was run with other parameters than " + dirs.front() + " (datasets, settings or job list differ)");
    }
    const CsvTable t = read_results(p / "results.csv");
    std::set<std::size_t> jobs_here;
    for (const auto& r : t.rows) {
      const std::size_t id = job_of(r);
      const auto owner = job_owner.find(id);
      if (owner != job_owner.end() && owner->second != dir) continue;  // a job two shards both ran: keep the first
      job_owner[id] = dir;
      merged.rows.push_back(r);
    }
    // Figure data files the jobs wrote.
    if (fs::is_directory(p / "data") && fs::absolute(p) != fs::absolute(out_dir)) {
      fs::create_directories(fs::path(out_dir) / "data");
      for (const auto& e : fs::directory_iterator(p / "data"))
        if (e.is_regular_file() && e.path().filename().string().rfind("fig_", 0) == 0)
          io::write_text_atomically((fs::path(out_dir) / "data" / e.path().filename()).string(), io::detail::read_file_bytes(e.path().string()));
    }
  }
  sort_rows(merged);
  const std::string name = first.value("experiment", "");
  const auto e = experiment_from_name(name);
  if (!e) throw Error(dirs.front() + "/params.json", "unknown experiment '" + name + "'");
  std::set<std::size_t> ids;
  for (const auto& r : merged.rows) ids.insert(job_of(r));
  const fs::path out(out_dir);
  fs::create_directories(out / "data");
  json params = first;
  params["shard"] = {{"index", nullptr}, {"count", first["shard"].value("count", 1)}, {"merged_from", dirs}};
  io::write_text_atomically((out / "params.json").string(), params.dump(2) + "\n");
  io::write_text_atomically((out / "results.csv").string(), format_csv(merged));
  ExperimentResult result;
  result.jobs_total = first.value("jobs_total", std::size_t{0});
  result.jobs_run = ids.size();
  if (ids.size() < result.jobs_total)
    std::cerr << "slidemap experiment merge: warning: " << ids.size() << " of " << result.jobs_total
              << " jobs have results (a shard missing or unfinished?); the tables cover those\n";
  result.results = merged;
  DatasetCache local;
  detail::render(out, *e, params, merged, plot, cache ? *cache : local, result);
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

}  // namespace slidemap::experiments

// SPDX-License-Identifier: GPL-3.0-or-later
#include "apps/pair_config.hpp"

#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>

#include "apps/option_checks.hpp"
#include "geometry/error.hpp"
#include "geometry/io/reader_util.hpp"

namespace slidemap::app {
namespace {

using json = nlohmann::json;

struct Entry {
  std::function<json(const PairConfig&)> get;
  std::function<void(PairConfig&, const json&)> set;
};

template <class T>
T as(const json& v) {
  return v.get<T>();
}

double as_nonneg(const json& v) {
  if (!v.is_number()) throw std::invalid_argument("expected a number");
  const double d = v.get<double>();
  if (!std::isfinite(d) || d < 0) throw std::invalid_argument("expected a finite number >= 0");
  return d;
}
// A grid cell (m): 0 where the key says "0 = derived", else within [min_m, kMaxCellM].
double as_cell(const json& v, bool zero_derives, double min_m) {
  if (!v.is_number()) throw std::invalid_argument("expected a number");
  const double d = v.get<double>();
  if (zero_derives && d == 0) return d;
  if (const std::string p = range_problem(d, min_m, kMaxCellM); !p.empty())
    throw std::invalid_argument(p + " (m" + (zero_derives ? "; 0 = derived from the data)" : ")"));
  return d;
}
double as_fraction(const json& v, double hi) {
  if (!v.is_number()) throw std::invalid_argument("expected a number");
  const double d = v.get<double>();
  if (const std::string p = range_problem(d, 0.0, hi); !p.empty()) throw std::invalid_argument(p);
  return d;
}
int as_int(const json& v) {
  if (!v.is_number_integer()) throw std::invalid_argument("expected an integer");
  return v.get<int>();
}
bool as_bool(const json& v) {
  if (!v.is_boolean()) throw std::invalid_argument("expected true or false");
  return v.get<bool>();
}

template <class E>
struct EnumNames {
  std::vector<std::pair<E, const char*>> names;
  json get(E e) const {
    for (const auto& [v, n] : names)
      if (v == e) return n;
    return "unknown";
  }
  E set(const json& j) const {
    if (j.is_string())
      for (const auto& [v, n] : names)
        if (j.get<std::string>() == n) return v;
    std::string all;
    for (const auto& [v, n] : names) {
      if (!all.empty()) all += ", ";
      all += n;
    }
    throw std::invalid_argument("expected one of: " + all);
  }
};

const EnumNames<AxisMethod> kAxisMethodNames = [] {
  EnumNames<AxisMethod> e;
  for (AxisMethod m : kAxisMethods) e.names.emplace_back(m, method_name(m));
  return e;
}();
const EnumNames<SlideImageConfig::Blur> kBlur{{{SlideImageConfig::Blur::None, "none"},
                                               {SlideImageConfig::Blur::PerPoint, "per_point"},
                                               {SlideImageConfig::Blur::PerImage, "per_image"},
                                               {SlideImageConfig::Blur::Matched, "matched"}}};
const EnumNames<PartitionSearch> kPartition{{{PartitionSearch::OrientedBox3d, "box3d"},
                                             {PartitionSearch::Rect2dVertical, "rect2d"}}};
const EnumNames<SlideMetric> kMetric{{{SlideMetric::MeanAbsolute, "mean_absolute"},
                                      {SlideMetric::ChiSquare, "chi_square"},
                                      {SlideMetric::Correlation, "correlation"},
                                      {SlideMetric::Profile, "profile"}}};
const EnumNames<SlideSearch> kSearch{{{SlideSearch::Decoupled, "decoupled"}, {SlideSearch::Joint, "joint"}}};
const EnumNames<IcpMethod> kIcpMethod{{{IcpMethod::PointToPoint, "point_to_point"},
                                       {IcpMethod::PointToPlane, "point_to_plane"}}};
const EnumNames<RobustLoss> kLoss{{{RobustLoss::None, "none"}, {RobustLoss::Huber, "huber"}, {RobustLoss::Cauchy, "cauchy"}}};
const EnumNames<OverlapMode> kOverlap{{{OverlapMode::None, "none"},
                                       {OverlapMode::ThesisSigma, "thesis_sigma"},
                                       {OverlapMode::AxisRange, "axis_range"}}};
const EnumNames<FitWeighting> kFitWeighting{{{FitWeighting::Points, "points"}, {FitWeighting::Area, "area"}}};

#define SM_NUM(key, field) \
  {key, {[](const PairConfig& c) { return json(c.field); }, [](PairConfig& c, const json& v) { c.field = as_nonneg(v); }}}
#define SM_INT(key, field, lo, hi)                                                                \
  {key,                                                                                           \
   {[](const PairConfig& c) { return json(c.field); }, [](PairConfig& c, const json& v) {        \
      const int i = as_int(v);                                                                    \
      if (i < (lo) || i > (hi)) throw std::invalid_argument("expected an integer in [" #lo ", " #hi "]"); \
      c.field = i;                                                                                \
    }}}
/// A grid cell length (m) of at least MIN_M; DERIVES: 0 means derived from the data.
#define SM_CELL(key, field, DERIVES, MIN_M) \
  {key, {[](const PairConfig& c) { return json(c.field); }, [](PairConfig& c, const json& v) { c.field = as_cell(v, DERIVES, MIN_M); }}}
// Slide images are one image a box along the whole axis: boxes closer than 1 cm multiply the images
// (72 x 24 bins each) past what memory holds long before they add anything (a 50 m scan at 1 cm is
// 5,000 images, 35 MB; at 0.1 mm it would be 3.4 GB).
constexpr double kMinBoxM = 0.01;
#define SM_FRAC(key, field, hi) \
  {key, {[](const PairConfig& c) { return json(c.field); }, [](PairConfig& c, const json& v) { c.field = as_fraction(v, hi); }}}
#define SM_BOOL(key, field) \
  {key, {[](const PairConfig& c) { return json(c.field); }, [](PairConfig& c, const json& v) { c.field = as_bool(v); }}}
#define SM_ENUM(key, field, names) \
  {key, {[](const PairConfig& c) { return names.get(c.field); }, [](PairConfig& c, const json& v) { c.field = names.set(v); }}}

const std::map<std::string, Entry>& entries() {
  static const std::map<std::string, Entry> table = {
      SM_ENUM("axis.method", axis_method, kAxisMethodNames),
      SM_CELL("slide.images.box_spacing_m", fusion.slide.images.box_spacing_m, false, kMinBoxM),
      SM_CELL("slide.images.box_length_m", fusion.slide.images.box_length_m, true, kMinBoxM),
      SM_CELL("slide.images.max_radius_m", fusion.slide.images.max_radius_m, true, kMinBoxM),
      SM_INT("slide.images.rot_bins", fusion.slide.images.rot_bins, 4, 3600),
      SM_INT("slide.images.rad_bins", fusion.slide.images.rad_bins, 1, 1000),
      SM_NUM("slide.images.blur_per_range", fusion.slide.images.blur_per_range),
      SM_NUM("slide.images.blur_min_m", fusion.slide.images.blur_min_m),
      SM_NUM("slide.images.blur_max_m", fusion.slide.images.blur_max_m),
      SM_ENUM("slide.images.blur", fusion.slide.images.blur, kBlur),
      SM_NUM("slide.images.side_branch_weight", fusion.slide.images.side_branch_weight),
      SM_BOOL("slide.images.intensity_channel", fusion.slide.images.intensity_channel),
      SM_BOOL("slide.images.normalize", fusion.slide.images.normalize),
      SM_ENUM("slide.images.search", fusion.slide.images.search, kPartition),
      SM_ENUM("slide.compare.metric", fusion.slide.compare.metric, kMetric),
      SM_ENUM("slide.compare.search", fusion.slide.compare.search, kSearch),
      SM_INT("slide.compare.compression", fusion.slide.compare.compression, 1, 100000),
      SM_NUM("slide.compare.min_overlap_m", fusion.slide.compare.min_overlap_m),
      SM_NUM("slide.compare.separation_m", fusion.slide.compare.separation_m),
      SM_NUM("slide.compare.min_confidence", fusion.slide.compare.min_confidence),
      SM_NUM("slide.compare.intensity_weight", fusion.slide.compare.intensity_weight),
      SM_BOOL("slide.compare.prealign_roll", fusion.slide.compare.prealign_roll),
      SM_NUM("slide.compare.max_roll_deg", fusion.slide.compare.max_roll_deg),
      SM_NUM("slide.max_tilt_deg", fusion.slide.max_tilt_deg),
      SM_NUM("slide.reference_radius_m", fusion.slide.reference_radius_m),
      SM_BOOL("slide.try_reversed_axis", fusion.slide.try_reversed_axis),
      SM_INT("slide.compare.candidates", fusion.slide.compare.candidates, 1, 1000),
      SM_INT("slide.max_hypotheses", fusion.slide.max_hypotheses, 0, 1000),
      SM_BOOL("slide.verify", fusion.slide.verify),
      SM_BOOL("slide.recentre", fusion.slide.recentre),
      SM_ENUM("slide.verification.weighting", fusion.slide.verification.weighting, kFitWeighting),
      SM_BOOL("slide.verification.sparse_base_hits", fusion.slide.verification.sparse_base_hits),
      SM_INT("slide.polish_iterations", fusion.slide.polish_iterations, 0, 100),
      SM_NUM("slide.polish_prune", fusion.slide.polish_prune),
      SM_INT("slide.polish_prune_after", fusion.slide.polish_prune_after, 0, 100),
      SM_BOOL("slide.robust_extraction", fusion.slide.robust_extraction),
      SM_BOOL("fusion.weak_axis_fallback", weak_axis_fallback),
      SM_NUM("fusion.min_fit", min_fit),
      SM_BOOL("scan.thin", thin),
      SM_CELL("scan.thin_voxel_m", thin_voxel_m, true, kMinCellM),
      SM_ENUM("icp.method", fusion.icp.method, kIcpMethod),
      SM_INT("icp.max_iterations", fusion.icp.max_iterations, 1, 100000),
      SM_NUM("icp.max_correspondence_distance_m", fusion.icp.max_correspondence_distance_m),
      SM_BOOL("icp.coarse_to_fine", fusion.icp.coarse_to_fine),
      SM_NUM("icp.min_correspondence_distance_m", fusion.icp.min_correspondence_distance_m),
      SM_FRAC("icp.trim_fraction", fusion.icp.trim_fraction, 0.9),
      SM_ENUM("icp.loss", fusion.icp.loss, kLoss),
      SM_NUM("icp.loss_scale_m", fusion.icp.loss_scale_m),
      SM_NUM("icp.translation_tolerance_m", fusion.icp.translation_tolerance_m),
      SM_NUM("icp.rotation_tolerance_rad", fusion.icp.rotation_tolerance_rad),
      SM_NUM("icp.relative_error_tolerance", fusion.icp.relative_error_tolerance),
      SM_CELL("icp.voxel_m", icp_voxel_m, true, kMinCellM),
      SM_CELL("ndt.resolution_m", fusion.ndt.resolution_m, true, kMinCellM),
      SM_FRAC("ndt.outlier_ratio", fusion.ndt.outlier_ratio, 0.99),
      SM_INT("ndt.max_iterations", fusion.ndt.max_iterations, 1, 100000),
      SM_NUM("ndt.max_step_m", fusion.ndt.max_step_m),
      SM_ENUM("fusion.overlap", fusion.overlap, kOverlap),
      SM_NUM("fusion.overlap_sigma", fusion.overlap_sigma),
      SM_CELL("fusion.refine_voxel_m", fusion.refine_voxel_m, true, kMinCellM),
      SM_NUM("fusion.max_correction_m", fusion.max_correction_m),
      SM_INT("fusion.refine_hypotheses", fusion.refine_hypotheses, 0, 1000),
      SM_BOOL("fusion.refine_in_doubt_only", fusion.refine_in_doubt_only),
      SM_NUM("fusion.confident_fit", fusion.confident_fit),
      SM_ENUM("fusion.verification.weighting", fusion.verification.weighting, kFitWeighting),
      SM_BOOL("fusion.verification.sparse_base_hits", fusion.verification.sparse_base_hits),
      SM_NUM("fusion.free_space_weight", fusion.free_space_weight),
      SM_BOOL("fusion.identity_hypothesis", fusion.identity_hypothesis),
      SM_NUM("fusion.ambiguity_margin", fusion.ambiguity_margin),
      SM_NUM("fusion.ambiguity_ratio", fusion.ambiguity_ratio),
      SM_NUM("fusion.ambiguity_ratio_near", fusion.ambiguity_ratio_near),
      SM_NUM("fusion.distinct_translation_m", fusion.distinct_translation_m),
      SM_NUM("fusion.distinct_rotation_deg", fusion.distinct_rotation_deg),
      SM_NUM("fusion.free_space.margin_m", fusion.free_space.margin_m),
      SM_NUM("degeneracy.weak_ratio", fusion.degeneracy.weak_ratio),
  };
  return table;
}

void flatten(const json& j, const std::string& prefix, std::vector<std::pair<std::string, json>>& out) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string key = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it.value().is_object())
      flatten(it.value(), key, out);
    else
      out.emplace_back(key, it.value());
  }
}

}  // namespace

void set_pair_option(PairConfig& config, const std::string& key, const json& value, const std::string& subject) {
  const auto& table = entries();
  // From the command line (--set, --axis-method) a bad key or value is a usage error (exit 2); from a
  // --config file it is bad input (exit 1), naming the file.
  const bool usage = subject.rfind("--", 0) == 0;
  auto fail = [&](const std::string& reason) {
    if (usage) throw UsageError(subject, reason);
    throw Error(subject, reason);
  };
  const auto it = table.find(key);
  if (it == table.end()) fail("unknown setting '" + key + "'");
  try {
    it->second.set(config, value);
  } catch (const std::exception& e) {
    fail("setting '" + key + "': " + e.what());
  }
}

void apply_pair_config_file(PairConfig& config, const std::string& path) {
  // A regular file of at most 16 MiB (a FIFO or a device named as the config is refused, not read).
  const std::string text = io::detail::read_file_bytes(path, std::size_t(16) << 20);
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    throw Error(path, std::string("not valid JSON: ") + e.what());
  }
  if (!j.is_object()) throw Error(path, "the config must be a JSON object");
  std::vector<std::pair<std::string, json>> flat;
  flatten(j, "", flat);
  for (const auto& [k, v] : flat) {
    if (k == "method" || k == "slidemap_version" || k.rfind("gravity", 0) == 0) continue;  // echoed, not settings
    set_pair_option(config, k, v, path);
  }
}

void apply_pair_settings(PairConfig& config, const std::vector<std::string>& settings) {
  for (const std::string& s : settings) {
    const auto eq = s.find('=');
    if (eq == std::string::npos || eq == 0) throw UsageError("--set", "expected key=value, got '" + s + "'");
    const std::string key = s.substr(0, eq), text = s.substr(eq + 1);
    json v = json::parse(text, nullptr, false);
    if (v.is_discarded()) v = text;  // a bare word: an enum name
    set_pair_option(config, key, v, "--set");
  }
}

json pair_config_to_json(const PairConfig& config) {
  json out = json::object();
  for (const auto& [key, e] : entries()) {
    // "a.b.c" -> out["a"]["b"]["c"]
    json* node = &out;
    std::size_t start = 0;
    for (std::size_t dot = key.find('.'); dot != std::string::npos; start = dot + 1, dot = key.find('.', start))
      node = &(*node)[key.substr(start, dot - start)];
    (*node)[key.substr(start)] = e.get(config);
  }
  out["gravity"] = {config.gravity.x(), config.gravity.y(), config.gravity.z()};
  return out;
}

Eigen::Vector3d parse_vector3(const std::string& text, const std::string& subject) {
  std::string t = text;
  for (auto& ch : t)
    if (ch == ',') ch = ' ';
  std::istringstream in(t);
  Eigen::Vector3d v;
  std::string rest;
  if (!(in >> v.x() >> v.y() >> v.z()) || (in >> rest) || !v.allFinite())
    throw UsageError(subject, "expected three finite numbers x,y,z, got '" + text + "'");
  if (v.norm() == 0) throw UsageError(subject, "the vector must not be zero");
  return v;
}

}  // namespace slidemap::app

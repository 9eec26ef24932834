// SPDX-License-Identifier: GPL-3.0-or-later
#include "mapping/mapper.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <iomanip>
#include <sstream>
#include <tuple>

#include "geometry/error.hpp"
#include "geometry/transform.hpp"

namespace slidemap {
namespace {

struct CachedScan {
  PointCloud cloud;
  std::optional<AxisResult> axis;
  std::string error;  ///< why the scan cannot be used ("" = usable)
};

// Why a scan cannot be registered ("" when it can): too few points, all in one spot, or coordinates
// no scanner measures.
std::string unusable_scan(const PointCloud& c, const MapConfig& config) {
  if (c.size() < config.min_scan_points)
    return std::to_string(c.size()) + " points (at least " + std::to_string(config.min_scan_points) + " needed)";
  Eigen::Vector3f lo = c.points.front(), hi = lo;
  for (const auto& p : c.points) {
    if (!p.allFinite() || p.cwiseAbs().maxCoeff() > config.max_coordinate_m)
      return "a coordinate beyond " + std::to_string(config.max_coordinate_m) + " m";
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  if ((hi - lo).norm() < config.min_scan_extent_m) return "every point within " + std::to_string(config.min_scan_extent_m) + " m";
  return "";
}

// The hypotheses a registration offers: the answer (relative score 1), then its other verified
// trials that differ from it and from each other, each with its score over the answer's.
std::vector<WeightedHypothesis> hypotheses_of(const PairResult& r, bool registered, const MapConfig& config) {
  std::vector<WeightedHypothesis> out;
  if (!registered) return out;
  const EdgeWeights& w = config.weights;
  out.push_back({r.T_base_new, 1.0, "answer"});
  double answer_score = -1;  // the score of the trial that gave the answer
  for (const auto& t : r.trials)
    if (t.failure.empty() && placements_agree(t.T_refined, r.T_base_new, config.selection)) answer_score = std::max(answer_score, t.score);
  if (!(answer_score > 0.0)) return out;
  std::vector<const FusionTrial*> alternatives;
  for (const auto& t : r.trials)
    if (t.failure.empty() && t.score >= w.min_score_ratio * answer_score) alternatives.push_back(&t);
  std::stable_sort(alternatives.begin(), alternatives.end(), [](auto* a, auto* b) { return a->score > b->score; });
  for (const FusionTrial* t : alternatives) {
    if (static_cast<int>(out.size()) > w.max_alternatives) break;
    if (std::any_of(out.begin(), out.end(), [&](const WeightedHypothesis& h) { return placements_agree(h.T_base_scan, t->T_refined, config.selection); }))
      continue;
    out.push_back({t->T_refined, std::min(1.0, t->score / answer_score), t->source});
  }
  return out;
}

EdgeRecord record_from(const PairResult& r, std::size_t base, std::size_t scan, bool loop, const MapConfig& config) {
  EdgeRecord e;
  e.base = base;
  e.scan = scan;
  e.loop = loop;
  e.method = method_name(r.method);
  e.status = r.status;
  e.message = r.message;
  // A poor fit is still an answer here, weighed lightly (EdgeWeights::flagged): the selection uses
  // it only when nothing better agrees.
  e.registered = r.registered || r.status == "poor_fit";
  e.T_base_scan = r.T_base_new;
  e.hypotheses = hypotheses_of(r, e.registered, config);
  if (r.slide) e.confidence = r.slide->match.confidence;
  if (r.method == PairMethod::Icp) e.quality = r.refine ? r.refine->fitness : 0.0;
  else if (r.method == PairMethod::Slide) e.quality = e.confidence;
  else e.quality = r.verification_quality;
  if (r.refine) e.icp_rmse_m = r.refine->rmse_m;
  if (r.degeneracy) {
    e.degenerate_along_axis = r.degeneracy->degenerate_along_axis;
    e.weak_direction = r.degeneracy->weak_direction;
  }
  e.axis_ms = r.axis_ms;
  e.total_ms = r.total_ms;
  return e;
}

// The median of `v` (0 for none).
double median_of(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// Whether an "ok" pair verifies as well as the sequence's "ok" pairs typically do (EdgeWeights::
// relative_quality); below that it counts as flagged.
bool clearly_ok(const EdgeRecord& e, const EdgeWeights& w, double typical_ok_quality) {
  return e.status == "ok" && e.quality >= w.relative_quality * typical_ok_quality;
}

// The pair as the selection weighs it (EdgeWeights): its status's weight for the answer (an "ok"
// pair verifying below relative_quality times the typical "ok" quality counts as flagged), times the
// relative score for an alternative (and `alternative` when the pair was "ok"), times
// separation_decay per stop beyond the first.
CandidateEdge candidate_of(const EdgeRecord& e, const EdgeWeights& w, double typical_ok_quality) {
  CandidateEdge c{e.base, e.scan, e.hypotheses};
  const double status_w = clearly_ok(e, w, typical_ok_quality) ? 1.0 : e.status == "ambiguous" ? w.ambiguous : w.flagged;
  const double decay = std::pow(w.separation_decay, static_cast<double>(e.scan - e.base - 1));
  for (std::size_t h = 0; h < c.hypotheses.size(); ++h)
    c.hypotheses[h].weight *= status_w * decay * (h > 0 && e.status == "ok" ? w.alternative : 1.0);
  return c;
}

// Says, per sequential edge, what the selection made of it and why; per scan, how it was placed.
void explain(MapResult& out, const SelectionResult& sel, const std::vector<std::size_t>& sequential, const SelectionConfig& c) {
  for (std::size_t q = 0; q < sequential.size(); ++q) {
    EdgeRecord& e = out.edges[sequential[q]];
    e.hypothesis_used = sel.chosen[q];
    e.used = e.hypothesis_used >= 0;
    if (!e.decision.empty()) continue;  // scan failed
    if (e.hypotheses.empty()) {
      e.decision = "refused: " + e.status;
    } else if (e.used && e.hypothesis_used == 0) {
      e.decision = e.status == "ok" ? "used" : "used: its answer (" + e.status + "), consistent with the other pairs";
    } else if (e.used) {
      e.decision = "used: the alternative " + e.hypotheses[std::size_t(e.hypothesis_used)].source + " hypothesis of an " + e.status +
                   " pair, the one consistent with the other pairs";
    } else if (!sel.placed[e.scan] || !sel.placed[e.base]) {
      e.decision = "unused: scan " + std::to_string(sel.placed[e.scan] ? e.base : e.scan) + " is unplaced";
    } else {
      const Eigen::Isometry3d at = sel.T_world[e.base] * e.hypotheses.front().T_base_scan;
      const PoseError d = pose_error(at, sel.T_world[e.scan]);
      std::ostringstream m;
      m << std::fixed << std::setprecision(2) << "inconsistent: puts scan " << e.scan << " " << d.translation_m << " m and "
        << std::setprecision(1) << d.rotation_rad * 180.0 / M_PI << " deg from where its other pairs place it (tolerance "
        << std::setprecision(2) << c.tolerance_m << " m, " << c.tolerance_deg << " deg)";
      e.decision = m.str();
    }
  }
  std::vector<bool> ok_link(out.scan_status.size(), false);
  for (std::size_t q : sequential)
    if (out.edges[q].used && out.edges[q].status == "ok") ok_link[out.edges[q].scan] = true;
  for (std::size_t i = 1; i < out.scan_status.size(); ++i) {
    if (out.scan_status[i] == "failed") continue;
    if (!sel.placed[i]) {
      out.scan_status[i] = "unplaced";
      out.scan_reason[i] = "no registration to or from it agrees with the others: its pose repeats the previous motion";
    } else {
      out.scan_status[i] = ok_link[i] ? "ok" : "weak";
    }
  }
}

}  // namespace

MapResult build_map(std::size_t n, const ScanLoader& load, const MapConfig& config, const std::vector<EdgeRecord>& finished,
                    const MapCallbacks& callbacks) {
  if (n == 0) throw Error("map", "no scans");
  if (config.last_k < 1) throw Error("map.last_k", "must be at least 1");
  if (config.loop_radius_m <= 0.0) throw Error("map.loop_radius_m", "must be positive");
  const auto t0 = std::chrono::steady_clock::now();

  std::map<std::tuple<std::size_t, std::size_t, bool>, EdgeRecord> reuse;
  for (const auto& e : finished) reuse[{e.base, e.scan, e.loop}] = e;

  MapResult out;
  out.scan_status.assign(n, "first");
  out.scan_reason.assign(n, "");
  std::map<std::size_t, CachedScan> cache;
  auto scan_at = [&](std::size_t i) -> CachedScan& {
    auto it = cache.find(i);
    if (it != cache.end()) return it->second;
    CachedScan c;
    try {
      c.cloud = load(i);
      c.error = unusable_scan(c.cloud, config);
    } catch (const Error& e) {
      c.error = e.what();
    }
    if (!c.error.empty()) {
      c.cloud = PointCloud{};
      out.scan_status[i] = "failed";
      out.scan_reason[i] = c.error;
    }
    return cache.emplace(i, std::move(c)).first->second;
  };
  auto axis_at = [&](std::size_t i) -> const AxisResult& {
    CachedScan& c = scan_at(i);
    if (!c.axis) c.axis = detect_pair_axis(c.cloud, config.pair);
    return *c.axis;
  };

  auto run_pair = [&](std::size_t base, std::size_t scan, bool loop, PairMethod method,
                      const std::optional<Eigen::Isometry3d>& init, MapProgress progress) -> EdgeRecord& {
    if (auto it = reuse.find({base, scan, loop}); it != reuse.end()) {
      out.edges.push_back(it->second);
      out.edges.back().used = false;
      out.edges.back().hypothesis_used = -1;
      out.edges.back().decision.clear();
      progress.reused = true;
      // A reused record skips loading; a scan that failed says so in the record.
      for (std::size_t i : {base, scan})
        if (out.edges.back().status == "scan_failed" && out.edges.back().message.find("scan " + std::to_string(i) + ":") == 0) {
          out.scan_status[i] = "failed";
          out.scan_reason[i] = out.edges.back().message.substr(out.edges.back().message.find(':') + 2);
        }
    } else {
      EdgeRecord e;
      const CachedScan& b = scan_at(base);
      const CachedScan& s = scan_at(scan);
      if (!b.error.empty() || !s.error.empty()) {
        e.base = base, e.scan = scan, e.loop = loop, e.method = method_name(method), e.status = "scan_failed";
        e.message = !b.error.empty() ? "scan " + std::to_string(base) + ": " + b.error : "scan " + std::to_string(scan) + ": " + s.error;
      } else {
        try {
          const AxisResult* ab = method != PairMethod::Icp ? &axis_at(base) : nullptr;
          const AxisResult* an = method != PairMethod::Icp ? &axis_at(scan) : nullptr;
          e = record_from(register_pair(b.cloud, s.cloud, method, config.pair, init, ab, an), base, scan, loop, config);
        } catch (const Error& err) {  // a degenerate pair the registration cannot take
          e = EdgeRecord{};
          e.base = base, e.scan = scan, e.loop = loop, e.method = method_name(method), e.status = "error";
          e.message = err.what();
        }
      }
      out.edges.push_back(std::move(e));
      if (callbacks.checkpoint) callbacks.checkpoint(out.edges);
    }
    EdgeRecord& e = out.edges.back();
    if (e.status == "scan_failed") e.decision = "scan failed: " + e.message;
    progress.edge = &e;
    if (callbacks.progress) callbacks.progress(progress);
    return e;
  };

  // Sequential pairs, each scan to the last k, placed as they come by the consistent selection.
  const EdgeWeights& weights = config.weights;
  const SelectionConfig& selection = config.selection;
  ConsistentSelector selector(selection);
  selector.add_scan({});
  const std::size_t k = static_cast<std::size_t>(config.last_k);
  const std::size_t lookback_max = k + static_cast<std::size_t>(std::max(config.weak_lookback, 0));
  std::size_t total_pairs = 0;
  for (std::size_t i = 1; i < n; ++i) total_pairs += std::min(k, i);
  std::size_t done = 0;
  std::vector<std::size_t> sequential;  // indices into out.edges, in the order given to the selector
  std::vector<double> ok_quality;        // verification qualities of the "ok" pairs so far
  for (std::size_t i = 1; i < n; ++i) {
    const std::vector<Eigen::Isometry3d>& placed = selector.best();
    const Eigen::Isometry3d pred = repeat_last_motion(placed);
    std::vector<CandidateEdge> into;
    bool any_ok = false;
    for (std::size_t j = i; j-- > i - std::min(i, lookback_max);) {
      if (i - j > k && any_ok) break;  // beyond the last k only when none of them registered "ok"
      if (i - j > k) ++total_pairs;
      std::optional<Eigen::Isometry3d> init;
      const Eigen::Isometry3d T_j_pred = placed[j].inverse() * pred;
      if (config.method == PairMethod::Icp)
        init = config.icp_init == IcpInit::Identity ? Eigen::Isometry3d::Identity() : T_j_pred;
      else if (config.predict_prior && i >= 2 && config.method != PairMethod::Slide)
        init = T_j_pred;
      const EdgeRecord& e = run_pair(j, i, false, config.method, init, MapProgress{"pairs", ++done, total_pairs, nullptr, false});
      const double typical = median_of(ok_quality);
      any_ok = any_ok || (!e.hypotheses.empty() && clearly_ok(e, weights, typical));
      sequential.push_back(out.edges.size() - 1);
      into.push_back(candidate_of(e, weights, typical));
      if (e.status == "ok") ok_quality.push_back(e.quality);
    }
    std::reverse(into.begin(), into.end());  // oldest base first: the order carries no weight, but is fixed
    std::reverse(sequential.end() - static_cast<long>(into.size()), sequential.end());
    selector.add_scan(into);
    // Keep the scans later pairs need (the last k and the look-back) and let the rest go.
    while (!cache.empty() && cache.begin()->first + lookback_max < i + 1) cache.erase(cache.begin());
  }
  const SelectionResult sel = selector.result();
  explain(out, sel, sequential, config.selection);
  std::vector<Eigen::Isometry3d> T = sel.T_world;
  out.T_world_odometry = T;
  out.T_world = T;

  std::vector<double> trusted_quality;  // qualities of the "ok" links in the map
  for (std::size_t q : sequential)
    if (out.edges[q].used && out.edges[q].status == "ok") trusted_quality.push_back(out.edges[q].quality);

  // Loop-closure candidates: close in the placement, not already linked by a sequential pair.
  std::vector<std::size_t> accepted;
  if (config.loop_closure && n >= 3) {
    const std::size_t min_sep = std::max<std::size_t>(static_cast<std::size_t>(std::max(config.loop_min_separation, 1)), lookback_max + 1);
    std::vector<std::pair<std::size_t, std::size_t>> candidates;
    for (std::size_t i = 0; i < n; ++i) {
      if (out.scan_status[i] == "failed" || out.scan_status[i] == "unplaced") continue;
      std::vector<std::pair<double, std::size_t>> near;
      for (std::size_t j = 0; j + min_sep <= i; ++j) {
        if (out.scan_status[j] == "failed" || out.scan_status[j] == "unplaced") continue;
        const double d = (T[i].translation() - T[j].translation()).norm();
        if (d < config.loop_radius_m) near.emplace_back(d, j);
      }
      std::sort(near.begin(), near.end());
      for (std::size_t c = 0; c < near.size() && c < static_cast<std::size_t>(std::max(config.loop_per_scan, 0)); ++c)
        candidates.emplace_back(near[c].second, i);
    }
    out.loop_candidates = candidates.size();
    const PairMethod loop_method = config.method == PairMethod::FusionNdt ? PairMethod::FusionNdt : PairMethod::Fusion;
    const double loop_min_q = std::max(config.min_quality, config.loop_min_quality * median_of(trusted_quality));
    cache.clear();
    for (std::size_t c = 0; c < candidates.size(); ++c) {
      const auto [j, i] = candidates[c];
      // The placement is one more hypothesis (verified like the others): near a revisit the drift is
      // small next to the tunnel's repetitions that make a slide match ambiguous.
      const Eigen::Isometry3d T_est = T[j].inverse() * T[i];
      const std::optional<Eigen::Isometry3d> loop_init = config.predict_prior ? std::optional<Eigen::Isometry3d>(T_est) : std::nullopt;
      EdgeRecord& e = run_pair(j, i, true, loop_method, loop_init, MapProgress{"loops", c + 1, candidates.size(), nullptr, false});
      const double disagreement = (T_est.translation() - e.T_base_scan.translation()).norm();
      double path_m = 0.0;
      for (std::size_t a = j; a < i; ++a) path_m += (T[a + 1].translation() - T[a].translation()).norm();
      const double allowed = config.loop_max_disagreement_m + config.loop_drift_per_m * path_m;
      const double turn_deg = Eigen::AngleAxisd(T_est.linear().transpose() * e.T_base_scan.linear()).angle() * 180.0 / M_PI;
      std::ostringstream why;
      why << std::fixed << std::setprecision(2);
      if (!e.registered || e.status != "ok") why << "refused: " << e.status;
      else if (e.quality < loop_min_q) why << "rejected: quality " << e.quality << " below " << loop_min_q;
      else if (disagreement > allowed) why << "inconsistent: " << disagreement << " m from the placement (allowed " << allowed << " m)";
      else if (turn_deg > config.loop_max_rotation_disagreement_deg) why << "inconsistent: " << turn_deg << " deg from the placement";
      else {
        e.used = true;
        e.hypothesis_used = 0;
        why << "used";
        accepted.push_back(out.edges.size() - 1);
      }
      if (e.decision.empty()) e.decision = why.str();
      while (cache.size() > 4) cache.erase(cache.begin());  // candidates jump around the sequence
    }
    out.loops_accepted = accepted.size();
  }
  for (const auto& s : out.scan_status) out.gaps += s == "failed" || s == "unplaced";

  // The pose graph over every consistent link (several per scan), the accepted closures, and a loose
  // link through each gap so the graph stays connected.
  std::vector<PoseGraphEdge> graph;
  auto add = [&](const EdgeRecord& e, double scale) {
    const WeightedHypothesis& h = e.hypotheses[std::size_t(e.hypothesis_used)];
    const double q = std::clamp(h.weight * std::clamp(e.quality, 0.1, 1.0), 0.05, 1.0);
    graph.push_back({e.base, e.scan, h.T_base_scan, config.sigma_translation_m * scale / q, config.sigma_rotation_rad * scale / q, std::nullopt});
  };
  std::size_t links = 0;
  for (std::size_t q : sequential)
    if (out.edges[q].used) add(out.edges[q], 1.0), ++links;
  for (std::size_t i = 1; i < n; ++i)
    if (!sel.placed[i]) graph.push_back({i - 1, i, T[i - 1].inverse() * T[i], 2.0, 0.3, std::nullopt});
  // Closures constrain where a scan is far more than how it is turned: across a revisit the two
  // scans often face opposite ways and share little of the hull, and roll is the tube's weak
  // direction (a closure 4 cm right in position was 3.8 deg off in rotation). Their rotation sigma
  // is loop_rotation_scale times looser.
  for (std::size_t a : accepted) {
    add(out.edges[a], 1.0);
    graph.back().sigma_rotation_rad *= config.loop_rotation_scale;
  }
  // Worth solving when some scan has more than one link (a chain alone is its own optimum).
  if (links + accepted.size() > n - 1 - std::min(out.gaps, n - 1)) {
    if (callbacks.progress) callbacks.progress(MapProgress{"graph", 0, 1, nullptr, false});
    out.graph = optimize_pose_graph(T, graph, config.graph);
    out.T_world = out.graph->T_world;
    if (callbacks.progress) callbacks.progress(MapProgress{"graph", 1, 1, nullptr, false});
  }
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace slidemap

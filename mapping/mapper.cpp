// SPDX-License-Identifier: GPL-3.0-or-later
#include "mapping/mapper.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <tuple>

#include "geometry/error.hpp"

namespace slidemap {
namespace {

struct CachedScan {
  PointCloud cloud;
  std::optional<AxisResult> axis;
};

EdgeRecord record_from(const PairResult& r, std::size_t base, std::size_t scan, bool loop) {
  EdgeRecord e;
  e.base = base;
  e.scan = scan;
  e.loop = loop;
  e.method = method_name(r.method);
  e.status = r.status;
  e.message = r.message;
  // A poor fit is still an answer here: the chain weighs every edge by its verification quality
  // (trust, MapConfig::min_quality) and uses an untrusted one when nothing better registered.
  e.registered = r.registered || r.status == "poor_fit";
  e.T_base_scan = r.T_base_new;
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

// Whether heading `b` faces more than 135 deg away from heading `a` in the ground plane (x axes).
bool turned_round(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const Eigen::Vector2d xa = a.col(0).head<2>(), xb = b.col(0).head<2>();
  return xa.dot(xb) < std::cos(135.0 * M_PI / 180.0) * xa.norm() * xb.norm();
}

// A half-turn together with a drive: a stop-and-scan robot turns in place, so a scan that faces back
// lies next to the previous scan. An edge that turns scan i by more than 135 deg in yaw and puts it
// farther than max_turn_translation_m from scan i - 1 (in the chain so far) is the slide match's
// reversed-axis hypothesis winning by mistake (seen on the simulated tunnel).
bool implausible_flip(const EdgeRecord& e, const Eigen::Isometry3d& T_world_base, const Eigen::Isometry3d& T_world_prev,
                      double max_turn_translation_m) {
  if (!(max_turn_translation_m > 0.0) || !turned_round(Eigen::Matrix3d::Identity(), e.T_base_scan.linear())) return false;
  const Eigen::Vector3d at = T_world_base * e.T_base_scan.translation();
  return (at - T_world_prev.translation()).head<2>().norm() > max_turn_translation_m;
}

// How far an edge can be trusted: registered and "ok" beats registered-but-flagged beats failed; within
// a class, the verification quality decides.
double trust(const EdgeRecord& e, double min_quality, bool flipped) {
  if (!e.registered || flipped) return -1.0;
  const double cls = (e.status == "ok" && e.quality >= min_quality) ? 2.0 : 1.0;
  return cls + std::clamp(e.quality, 0.0, 1.0) * 0.999;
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

  std::map<std::size_t, CachedScan> cache;
  auto scan_at = [&](std::size_t i) -> CachedScan& {
    auto it = cache.find(i);
    if (it == cache.end()) it = cache.emplace(i, CachedScan{load(i), std::nullopt}).first;
    return it->second;
  };
  auto axis_at = [&](std::size_t i) -> const AxisResult& {
    CachedScan& c = scan_at(i);
    if (!c.axis) c.axis = detect_pair_axis(c.cloud, config.pair);
    return *c.axis;
  };

  MapResult out;
  auto run_pair = [&](std::size_t base, std::size_t scan, bool loop, PairMethod method,
                      const std::optional<Eigen::Isometry3d>& init, MapProgress progress) -> EdgeRecord& {
    if (auto it = reuse.find({base, scan, loop}); it != reuse.end()) {
      out.edges.push_back(it->second);
      out.edges.back().used = false;
      progress.reused = true;
    } else {
      const AxisResult* ab = nullptr;
      const AxisResult* an = nullptr;
      if (method != PairMethod::Icp) {
        ab = &axis_at(base);
        an = &axis_at(scan);
      }
      const PairResult r = register_pair(scan_at(base).cloud, scan_at(scan).cloud, method, config.pair, init, ab, an);
      out.edges.push_back(record_from(r, base, scan, loop));
      if (callbacks.checkpoint) callbacks.checkpoint(out.edges);
    }
    progress.edge = &out.edges.back();
    if (callbacks.progress) callbacks.progress(progress);
    return out.edges.back();
  };

  // Sequential chain.
  std::vector<Eigen::Isometry3d> T(n, Eigen::Isometry3d::Identity());
  out.scan_status.assign(n, "first");
  const std::size_t k = static_cast<std::size_t>(config.last_k);
  std::size_t total_pairs = 0;
  for (std::size_t i = 1; i < n; ++i) total_pairs += std::min(k, i);
  std::size_t done = 0;
  std::vector<double> trusted_quality;  // qualities of the chain's trusted edges so far
  for (std::size_t i = 1; i < n; ++i) {
    const Eigen::Isometry3d pred = i >= 2 ? Eigen::Isometry3d(T[i - 1] * (T[i - 2].inverse() * T[i - 1])) : T[i - 1];
    const double min_q = std::max(config.min_quality, config.relative_quality * median_of(trusted_quality));
    std::size_t best = 0;
    double best_trust = -2.0;
    std::vector<std::size_t> trusted;  // candidates of the top class ("ok", quality >= min_q)
    const std::size_t lookback = std::min(i, k + static_cast<std::size_t>(std::max(config.weak_lookback, 0)));
    bool trusted_in_k = false;
    for (std::size_t j = i; j-- > i - lookback;) {
      if (i - j == k + 1) trusted_in_k = best_trust >= 2.0;
      if (i - j > k && trusted_in_k) break;  // beyond the last k only when none of them is trusted
      std::optional<Eigen::Isometry3d> init;
      const Eigen::Isometry3d T_j_pred = T[j].inverse() * pred;
      if (config.method == PairMethod::Icp)
        init = config.icp_init == IcpInit::Identity ? Eigen::Isometry3d::Identity() : T_j_pred;
      else if (config.predict_prior && i >= 2 && config.method != PairMethod::Slide)
        init = T_j_pred;
      if (i - j > k) ++total_pairs;
      EdgeRecord& e = run_pair(j, i, false, config.method, init, MapProgress{"pairs", ++done, total_pairs, nullptr, false});
      const double t = trust(e, min_q, implausible_flip(e, T[j], T[i - 1], config.max_turn_translation_m));
      if (t >= 2.0) trusted.push_back(out.edges.size() - 1);
      if (t > best_trust) {
        best_trust = t;
        best = out.edges.size() - 1;
      }
    }
    // Trusted candidates that disagree about where scan i is (one of them slid or flipped): the
    // constant-velocity prediction breaks the tie, since the robot moves smoothly between stops.
    if (trusted.size() >= 2 && i >= 2) {
      auto world = [&](std::size_t e) { return Eigen::Vector3d(T[out.edges[e].base] * out.edges[e].T_base_scan.translation()); };
      double spread = 0;
      for (std::size_t a : trusted)
        for (std::size_t b : trusted) spread = std::max(spread, (world(a) - world(b)).norm());
      if (spread > config.disagreement_m) {
        // Among the candidates that verify about as well as the best (within 0.1), the one nearest the
        // prediction. When the best fit is a turn, the robot turned and the prediction (still driving
        // the old way) is no judge: the best fit wins.
        double best_q = 0.0;
        std::size_t best_fit = trusted.front();
        for (std::size_t a : trusted)
          if (out.edges[a].quality > best_q) best_q = out.edges[a].quality, best_fit = a;
        const bool turned =
            turned_round(T[i - 1].linear(), (T[out.edges[best_fit].base] * out.edges[best_fit].T_base_scan).linear());
        double best_d = 1e300;
        best = best_fit;
        if (!turned)
          for (std::size_t a : trusted)
            if (const double d = (world(a) - pred.translation()).norm(); out.edges[a].quality >= best_q - 0.1 && d < best_d)
              best_d = d, best = a;
      }
    }
    EdgeRecord& chosen = out.edges[best];
    if (chosen.registered && best_trust > -1.0) {
      chosen.used = true;
      T[i] = T[chosen.base] * chosen.T_base_scan;
      out.scan_status[i] = best_trust >= 2.0 ? "ok" : "weak";
      if (best_trust >= 2.0) trusted_quality.push_back(chosen.quality);
    } else {
      T[i] = pred;  // no pair registered: keep moving as before
      out.scan_status[i] = "fallback";
    }
    // Keep the scans later pairs need (the last k) and let the rest go.
    while (!cache.empty() && cache.begin()->first + k < i + 1) cache.erase(cache.begin());
  }
  out.T_world_odometry = T;
  out.T_world = T;

  if (!config.loop_closure || n < 3) {
    out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }

  // Loop-closure candidates: close in the current estimate, not already linked by the chain.
  const std::size_t min_sep = std::max<std::size_t>(static_cast<std::size_t>(std::max(config.loop_min_separation, 1)), k + 1);
  std::vector<std::pair<std::size_t, std::size_t>> candidates;
  for (std::size_t i = 0; i < n; ++i) {
    std::vector<std::pair<double, std::size_t>> near;
    for (std::size_t j = 0; j + min_sep <= i; ++j) {
      const double d = (T[i].translation() - T[j].translation()).norm();
      if (d < config.loop_radius_m) near.emplace_back(d, j);
    }
    std::sort(near.begin(), near.end());
    for (std::size_t c = 0; c < near.size() && c < static_cast<std::size_t>(std::max(config.loop_per_scan, 0)); ++c)
      candidates.emplace_back(near[c].second, i);
  }
  out.loop_candidates = candidates.size();
  const PairMethod loop_method = config.method == PairMethod::FusionNdt ? PairMethod::FusionNdt : PairMethod::Fusion;
  std::vector<std::size_t> accepted;
  const double loop_min_q = std::max(config.min_quality, config.loop_min_quality * median_of(trusted_quality));
  cache.clear();
  for (std::size_t c = 0; c < candidates.size(); ++c) {
    const auto [j, i] = candidates[c];
    // The current estimate is one more hypothesis (verified like the slide ones): near a revisit the
    // chain's drift is small next to the tunnel's repetitions that make a slide match ambiguous.
    const Eigen::Isometry3d T_est = T[j].inverse() * T[i];
    const std::optional<Eigen::Isometry3d> loop_init =
        config.predict_prior ? std::optional<Eigen::Isometry3d>(T_est) : std::nullopt;
    EdgeRecord& e = run_pair(j, i, true, loop_method, loop_init, MapProgress{"loops", c + 1, candidates.size(), nullptr, false});
    const double disagreement = (T_est.translation() - e.T_base_scan.translation()).norm();
    double path_m = 0.0;
    for (std::size_t a = j; a < i; ++a) path_m += (T[a + 1].translation() - T[a].translation()).norm();
    const double allowed = config.loop_max_disagreement_m + config.loop_drift_per_m * path_m;
    const double turn_deg = Eigen::AngleAxisd(T_est.linear().transpose() * e.T_base_scan.linear()).angle() * 180.0 / M_PI;
    if (e.registered && e.status == "ok" && e.quality >= loop_min_q && disagreement <= allowed &&
        turn_deg <= config.loop_max_rotation_disagreement_deg) {
      e.used = true;
      accepted.push_back(out.edges.size() - 1);
    }
    // Loop candidates jump around the sequence: keep at most a few scans in memory.
    while (cache.size() > 4) cache.erase(cache.begin());
  }
  out.loops_accepted = accepted.size();
  if (accepted.empty()) {  // nothing to close: the chain's own edges are the best estimate
    out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }

  // The pose graph: every trusted sequential edge, the chain's weak and fallback links (loosely), and
  // the accepted closures.
  std::vector<PoseGraphEdge> graph;
  auto add = [&](const EdgeRecord& e, double scale) {
    const double q = std::clamp(e.quality, 0.1, 1.0);
    graph.push_back({e.base, e.scan, e.T_base_scan, config.sigma_translation_m * scale / q, config.sigma_rotation_rad * scale / q, std::nullopt});
  };
  for (const auto& e : out.edges) {
    if (e.loop) continue;
    // The chain's own edges only: a trusted candidate the chain did not use lost to one that agreed
    // better with the sequence (measured: such edges were metres off and pulled the graph).
    if (!e.used) continue;
    add(e, out.scan_status[e.scan] == "ok" ? 1.0 : 10.0);
  }
  for (std::size_t i = 1; i < n; ++i)
    if (out.scan_status[i] == "fallback")
      graph.push_back({i - 1, i, T[i - 1].inverse() * T[i], 2.0, 0.3, std::nullopt});
  // Closures constrain where a scan is far more than how it is turned: across a revisit the two
  // scans often face opposite ways and share little of the hull, and roll is the tube's weak
  // direction (measured: a closure 4 cm right in position was 3.8 deg off in rotation). Their
  // rotation sigma is loop_rotation_scale times looser.
  for (std::size_t a : accepted) {
    add(out.edges[a], 1.0);
    graph.back().sigma_rotation_rad *= config.loop_rotation_scale;
  }
  if (callbacks.progress) callbacks.progress(MapProgress{"graph", 0, 1, nullptr, false});
  out.graph = optimize_pose_graph(T, graph, config.graph);
  out.T_world = out.graph->T_world;
  if (callbacks.progress) callbacks.progress(MapProgress{"graph", 1, 1, nullptr, false});
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace slidemap

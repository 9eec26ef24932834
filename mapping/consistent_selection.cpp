// SPDX-License-Identifier: GPL-3.0-or-later
#include "mapping/consistent_selection.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "geometry/error.hpp"

namespace slidemap {
namespace {

struct Candidate {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  double support = 0.0;  ///< weight of the edges into the scan that agree with T
  double own = 0.0;      ///< weight of the hypothesis that proposed T (ties)
  bool placed = true;
};

void validate(const SelectionConfig& c) {
  if (!(c.tolerance_m > 0.0) || !std::isfinite(c.tolerance_m)) throw Error("selection.tolerance_m", "must be positive");
  if (!(c.tolerance_deg > 0.0) || !(c.tolerance_deg < 180.0)) throw Error("selection.tolerance_deg", "must be in (0, 180)");
  if (c.beam_width < 1) throw Error("selection.beam_width", "must be at least 1");
  if (c.branches < 1) throw Error("selection.branches", "must be at least 1");
  if (c.merge_window < 1) throw Error("selection.merge_window", "must be at least 1");
}

// The weight of `e`'s best hypothesis that puts its scan at T_scan, given its base at T_base (0: none).
double agreeing_weight(const CandidateEdge& e, const Eigen::Isometry3d& T_base, const Eigen::Isometry3d& T_scan,
                       const SelectionConfig& c, int* which = nullptr) {
  double w = 0.0;
  for (std::size_t h = 0; h < e.hypotheses.size(); ++h)
    if (e.hypotheses[h].weight > w && placements_agree(T_base * e.hypotheses[h].T_base_scan, T_scan, c)) {
      w = e.hypotheses[h].weight;
      if (which) *which = static_cast<int>(h);
    }
  return w;
}

// The candidate placements of the next scan under the partial placement T: every hypothesis's
// position, scored by every edge's agreement, the best `branches` that differ from each other.
std::vector<Candidate> candidates_for(const std::vector<Eigen::Isometry3d>& T, const std::vector<CandidateEdge>& edges,
                                      const SelectionConfig& c) {
  std::vector<Candidate> all;
  for (const auto& e : edges)
    for (const auto& h : e.hypotheses) all.push_back({T[e.base] * h.T_base_scan, 0.0, h.weight, true});
  for (auto& cand : all)
    for (const auto& e : edges) cand.support += agreeing_weight(e, T[e.base], cand.T, c);
  std::stable_sort(all.begin(), all.end(), [](const Candidate& a, const Candidate& b) {
    return a.support != b.support ? a.support > b.support : a.own > b.own;
  });
  std::vector<Candidate> kept;
  for (const auto& cand : all) {
    if (kept.size() >= static_cast<std::size_t>(c.branches)) break;
    if (std::none_of(kept.begin(), kept.end(), [&](const Candidate& k) { return placements_agree(k.T, cand.T, c); }))
      kept.push_back(cand);
  }
  // Every edge into the scan may be wrong: the scan unplaced stays an option (support 0), so that
  // later scans' pairs can still prefer it.
  kept.push_back({repeat_last_motion(T), 0.0, 0.0, false});
  return kept;
}

// A scan no pair into it placed may still be placed by its pairs to later scans (a scan the one
// before it hardly overlaps, seen again from further on): T_a = T_b T_ab^-1, the position most of
// them agree on.
void place_from_later_scans(std::vector<Eigen::Isometry3d>& T, std::vector<bool>& placed, const std::vector<CandidateEdge>& edges,
                            const SelectionConfig& c) {
  for (std::size_t a = T.size(); a-- > 1;) {
    if (placed[a]) continue;
    std::vector<Candidate> all;
    for (const auto& e : edges)
      if (e.base == a && placed[e.scan])
        for (const auto& h : e.hypotheses) all.push_back({T[e.scan] * h.T_base_scan.inverse(), 0.0, h.weight, true});
    for (auto& cand : all)
      for (const auto& e : edges) {
        if (e.base != a || !placed[e.scan]) continue;
        double w = 0.0;
        for (const auto& h : e.hypotheses)
          if (placements_agree(T[e.scan] * h.T_base_scan.inverse(), cand.T, c)) w = std::max(w, h.weight);
        cand.support += w;
      }
    const auto best = std::max_element(all.begin(), all.end(), [](const Candidate& x, const Candidate& y) {
      return x.support != y.support ? x.support < y.support : x.own < y.own;
    });
    if (best == all.end()) continue;
    T[a] = best->T;
    placed[a] = true;
  }
}

}  // namespace

Eigen::Isometry3d repeat_last_motion(const std::vector<Eigen::Isometry3d>& T) {
  const std::size_t i = T.size();
  if (i < 2) return T.back();
  return T[i - 1] * (T[i - 2].inverse() * T[i - 1]);
}

bool placements_agree(const Eigen::Isometry3d& T_a, const Eigen::Isometry3d& T_b, const SelectionConfig& c) {
  if ((T_a.translation() - T_b.translation()).norm() > c.tolerance_m) return false;
  const double angle = Eigen::AngleAxisd(T_a.linear().transpose() * T_b.linear()).angle();
  return angle * 180.0 / M_PI <= c.tolerance_deg;
}

ConsistentSelector::ConsistentSelector(const SelectionConfig& config) : config_(config) { validate(config_); }

void ConsistentSelector::add_scan(const std::vector<CandidateEdge>& edges_into_scan) {
  const std::size_t i = scans_;
  for (const auto& e : edges_into_scan) {
    if (e.scan != i || e.base >= i) throw Error("selection", "an edge into scan " + std::to_string(i) + " must come from an earlier scan");
    for (const auto& h : e.hypotheses)
      if (!(h.weight > 0.0) || !std::isfinite(h.weight)) throw Error("selection", "hypothesis weights must be positive");
  }
  edges_.insert(edges_.end(), edges_into_scan.begin(), edges_into_scan.end());
  ++scans_;
  if (i == 0) {
    beam_ = {State{{Eigen::Isometry3d::Identity()}, {true}, 0.0}};
    return;
  }
  std::vector<State> next;
  for (const State& s : beam_)
    for (const Candidate& cand : candidates_for(s.T, edges_into_scan, config_)) {
      State t = s;
      t.T.push_back(cand.T);
      t.placed.push_back(cand.placed);
      t.score += cand.support;
      next.push_back(std::move(t));
    }
  std::stable_sort(next.begin(), next.end(), [](const State& a, const State& b) { return a.score > b.score; });
  // Partial placements that agree on the recent scans continue alike: keep the better one.
  const std::size_t window = std::min<std::size_t>(static_cast<std::size_t>(config_.merge_window), i + 1);
  beam_.clear();
  for (State& s : next) {
    if (beam_.size() >= static_cast<std::size_t>(config_.beam_width)) break;
    const bool same = std::any_of(beam_.begin(), beam_.end(), [&](const State& k) {
      for (std::size_t a = i + 1 - window; a <= i; ++a)
        if (k.placed[a] != s.placed[a] || !placements_agree(k.T[a], s.T[a], config_)) return false;
      return true;
    });
    if (!same) beam_.push_back(std::move(s));
  }
}

const std::vector<Eigen::Isometry3d>& ConsistentSelector::best() const {
  if (beam_.empty()) throw Error("selection", "no scans added");
  return beam_.front().T;
}

SelectionResult ConsistentSelector::result() const {
  SelectionResult r;
  if (beam_.empty()) return r;
  State s = beam_.front();
  place_from_later_scans(s.T, s.placed, edges_, config_);
  r.T_world = s.T;
  r.placed = s.placed;
  r.score = s.score;
  r.support.assign(s.T.size(), 0.0);
  r.chosen.assign(edges_.size(), -1);
  for (std::size_t k = 0; k < edges_.size(); ++k) {
    const CandidateEdge& e = edges_[k];
    r.support[e.scan] += agreeing_weight(e, s.T[e.base], s.T[e.scan], config_, &r.chosen[k]);
  }
  return r;
}

SelectionResult select_consistent(std::size_t n, const std::vector<CandidateEdge>& edges, const SelectionConfig& config) {
  std::vector<std::vector<CandidateEdge>> into(n);
  for (const auto& e : edges) {
    if (e.scan >= n || e.base >= e.scan) throw Error("selection", "an edge must join an earlier scan to a later one of the sequence");
    into[e.scan].push_back(e);
  }
  ConsistentSelector s(config);
  for (std::size_t i = 0; i < n; ++i) s.add_scan(into[i]);
  // The result lists edges in scan order; report them in the caller's order.
  SelectionResult r = s.result();
  std::vector<int> chosen(edges.size(), -1);
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t k = 0; k < edges.size(); ++k)
      if (edges[k].scan == i) order.push_back(k);
  for (std::size_t q = 0; q < order.size(); ++q) chosen[order[q]] = r.chosen[q];
  r.chosen = std::move(chosen);
  return r;
}

}  // namespace slidemap

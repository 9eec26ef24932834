// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Thesis future work (V.1): an axis parallel to a long linear feature along the wall. Cables, ducts,
/// painted lines and retro-reflective marks return more (or less) light than rock: points whose
/// intensity is an outlier within their cross-section (a robust z-score of log intensity) are
/// candidates, and the densest thin cluster of them in the cross-section frame of a robust first
/// centreline (the slices detector's) that runs along most of the scan is the feature. The axis is
/// that feature moved by its median offset from the hull centre: its shape comes from the feature, which
/// is sharper than a wall, and only one offset comes from the hull.
///
/// A scan without intensity, or without a feature that runs along most of it, gives no_axis_found
/// with the reason in the message.
#include <optional>

#include "axis/assess.hpp"

namespace slidemap {

struct FeaturesAxisConfig {
  AxisAssessConfig assess;
  std::optional<double> station_spacing_m;  ///< distance between stations (m); unset: radius / 2
  std::optional<double> feature_width_m;    ///< cross-section radius of a feature cluster (m); unset: radius / 10
  std::optional<double> smoothing_m;        ///< kernel standard deviation of the feature deviation filter (m); unset: 2 radii
  double intensity_mads = 3.0;              ///< outlier threshold: robust z-score of log intensity (scaled MADs)
  double min_span = 0.5;                    ///< share of the observed stations the feature must appear in
};

/// Throws slidemap::Error for non-positive lengths or thresholds, or a span outside (0, 1].
AxisResult detect_axis_features(const PointCloud& cloud, const FeaturesAxisConfig& config = {});

}  // namespace slidemap

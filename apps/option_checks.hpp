// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// The ranges of the command line's numeric options and `--set` values, in one place. CLI11's own
/// PositiveNumber and Range let NaN through (every comparison with NaN is false), so numeric options
/// use these instead; a value out of range is a usage error (exit 2) that names the option.
#include <CLI/CLI.hpp>
#include <string>

#include "geometry/error.hpp"

namespace slidemap::app {

/// A usage error found after parsing (a `--set` value, a vector option): main() exits 2 for it.
class UsageError : public Error {
 public:
  using Error::Error;
};

/// The finest and coarsest grid cell (voxel size, spacing, resolution) an option may ask for (m).
/// Under 0.1 mm no laser scanner resolves anything, and the grids' cell counts explode: the voxel grid
/// indexes 2^21 cells per axis (210 m at 0.1 mm), the map's 2^21 too; an axis 100 m long sampled
/// every 0.1 mm is a million points. Over 1 km a cell holds any tunnel.
inline constexpr double kMinCellM = 1e-4;
inline constexpr double kMaxCellM = 1e3;
/// The finest spacing of a natural axis's output points (m): the axis is resampled along its whole
/// length, and its cost grows with the sample count (the 1,098-point fixture: 0.19 s at 1 cm, 0.95 s
/// at 1 mm, 8.9 s at 0.1 mm), while a tunnel's centre line has nothing to show below a centimetre.
inline constexpr double kMinAxisSpacingM = 1e-2;

/// A finite number in [lo, hi] (NaN and infinities refused).
CLI::Validator finite_in(double lo, double hi);
/// A grid cell length: finite, in [kMinCellM, kMaxCellM] metres.
CLI::Validator cell_length_m();

/// Why `v` is not a finite number in [lo, hi]; empty when it is.
std::string range_problem(double v, double lo, double hi);
/// Throws UsageError(option, ...) unless `v` is a finite number in [lo, hi].
void check_range(const std::string& option, double v, double lo, double hi);

}  // namespace slidemap::app

// SPDX-License-Identifier: GPL-3.0-or-later
#include "axis/smoothing.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "geometry/error.hpp"

namespace slidemap {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Uniform cubic B-spline: the four non-zero basis values at local coordinate u in [0, 1].
Eigen::Vector4d cubic_basis(double u) {
  const double u2 = u * u, u3 = u2 * u;
  return Eigen::Vector4d((1 - u) * (1 - u) * (1 - u) / 6.0, (3 * u3 - 6 * u2 + 4) / 6.0,
                         (-3 * u3 + 3 * u2 + 3 * u + 1) / 6.0, u3 / 6.0);
}

Eigen::MatrixXd basis_matrix(const std::vector<double>& t, double t0, double t1, int segments) {
  const double h = (t1 - t0) / segments;
  Eigen::MatrixXd B = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(t.size()), segments + 3);
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double x = std::clamp((t[i] - t0) / h, 0.0, static_cast<double>(segments));
    const int j = std::min(static_cast<int>(std::floor(x)), segments - 1);
    B.block<1, 4>(static_cast<Eigen::Index>(i), j) = cubic_basis(x - j).transpose();
  }
  return B;
}

Eigen::MatrixXd difference_matrix(int k, int order) {
  Eigen::MatrixXd D = Eigen::MatrixXd::Identity(k, k);
  for (int o = 0; o < order; ++o) {
    Eigen::MatrixXd Dn(D.rows() - 1, k);
    for (Eigen::Index r = 0; r + 1 < D.rows(); ++r) Dn.row(r) = D.row(r + 1) - D.row(r);
    D = Dn;
  }
  return D;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

}  // namespace

Eigen::MatrixXd local_quadratic_smooth(const std::vector<double>& t, const Eigen::MatrixXd& values,
                                       const std::vector<double>& weights, double bandwidth,
                                       const std::vector<double>& t_out) {
  if (static_cast<Eigen::Index>(t.size()) != values.rows() || weights.size() != t.size())
    throw Error("local_quadratic_smooth", "sizes differ");
  if (!(bandwidth > 0)) throw Error("local_quadratic_smooth", "bandwidth must be > 0");
  const Eigen::Index d = values.cols();
  Eigen::MatrixXd out(static_cast<Eigen::Index>(t_out.size()), d);
  for (std::size_t k = 0; k < t_out.size(); ++k) {
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::MatrixXd b = Eigen::MatrixXd::Zero(3, d);
    double sw = 0, sw2 = 0;
    for (std::size_t i = 0; i < t.size(); ++i) {
      const double x = (t[i] - t_out[k]) / bandwidth;
      if (std::abs(x) > 3.0 || !(weights[i] > 0)) continue;
      const double w = weights[i] * std::exp(-0.5 * x * x);
      const Eigen::Vector3d phi(1.0, x, x * x);
      A += w * phi * phi.transpose();
      b += w * phi * values.row(static_cast<Eigen::Index>(i));
      sw += w;
      sw2 += w * w;
    }
    if (!(sw > 0)) {
      out.row(static_cast<Eigen::Index>(k)).setConstant(kNaN);
      continue;
    }
    const double n_eff = sw * sw / sw2;
    // Near an end the support is one-sided; a quadratic still has no bias on a bend (a linear fit
    // would cut the corner), so keep it while at least 3.5 effective samples remain.
    int order = n_eff >= 3.5 ? 3 : (n_eff >= 2.0 ? 2 : 1);
    Eigen::RowVectorXd row;
    for (; order >= 1; --order) {
      const Eigen::MatrixXd Ao = A.topLeftCorner(order, order);
      Eigen::LDLT<Eigen::MatrixXd> ldlt(Ao);
      // A near-singular system (all samples on one side, clustered) falls back to a lower order.
      if (ldlt.info() != Eigen::Success || ldlt.rcond() < 1e-9) continue;
      row = ldlt.solve(b.topRows(order)).row(0);
      break;
    }
    if (row.size() == 0) row = b.row(0) / A(0, 0);
    out.row(static_cast<Eigen::Index>(k)) = row;
  }
  return out;
}

Eigen::MatrixXd PSplineFit::evaluate(const std::vector<double>& t) const {
  return basis_matrix(t, t0, t1, segments) * coefficients;
}

PSplineFit fit_pspline(const std::vector<double>& t, const Eigen::MatrixXd& values,
                       const std::vector<double>& weights, const PSplineConfig& config) {
  const std::size_t n = t.size();
  if (n < 4) throw Error("fit_pspline", "needs at least 4 samples");
  if (values.rows() != static_cast<Eigen::Index>(n) || weights.size() != n)
    throw Error("fit_pspline", "sizes differ");
  for (std::size_t i = 1; i < n; ++i)
    if (!(t[i] > t[i - 1])) throw Error("fit_pspline", "t must be strictly increasing");
  if (config.lambda && !(*config.lambda >= 0)) throw Error("spline.lambda", "must be >= 0");
  if (config.segments && *config.segments < 1) throw Error("spline.segments", "must be >= 1");
  if (config.penalty_order < 1 || config.penalty_order > 3) throw Error("spline.penalty_order", "must be 1..3");

  PSplineFit fit;
  fit.t0 = t.front();
  fit.t1 = t.back();
  fit.segments = config.segments ? *config.segments : std::clamp(static_cast<int>(n / 3), 4, 200);
  const Eigen::MatrixXd B = basis_matrix(t, fit.t0, fit.t1, fit.segments);
  const int K = fit.segments + 3;
  const Eigen::MatrixXd D = difference_matrix(K, config.penalty_order);
  const Eigen::MatrixXd P = D.transpose() * D;

  Eigen::VectorXd prior(static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i) prior(static_cast<Eigen::Index>(i)) = std::max(0.0, weights[i]);
  Eigen::VectorXd w = prior;

  for (int pass = 0; pass <= std::max(0, config.robust_iterations); ++pass) {
    const Eigen::MatrixXd BtWB = B.transpose() * w.asDiagonal() * B;
    const Eigen::MatrixXd BtWY = B.transpose() * w.asDiagonal() * values;
    // Scale lambda by the ratio of traces so that its value means the same for any data density.
    const double scale = BtWB.trace() / std::max(P.trace(), 1e-12);
    // The effective number of samples (Kish: (sum w)^2 / sum w^2), not their count: a centre with 4% of
    // the weight is not a whole sample, and counting it as one let GCV pick an interpolating spline
    // through such centres (hall scan 22 of `slidemap simulate hall`: 14 centres, 12 degrees of
    // freedom, 5 m off in a gap next to a centre of weight 0.04).
    const double n_used = w.sum() * w.sum() / std::max(w.squaredNorm(), 1e-300);
    std::vector<double> grid;
    if (config.lambda)
      grid.push_back(*config.lambda);
    else
      for (int k = 0; k <= 40; ++k) grid.push_back(std::pow(10.0, -6.0 + 0.25 * k));
    double best = std::numeric_limits<double>::infinity();
    for (double lam : grid) {
      Eigen::MatrixXd A = BtWB + lam * scale * P + 1e-12 * scale * Eigen::MatrixXd::Identity(K, K);
      Eigen::LDLT<Eigen::MatrixXd> ldlt(A);
      if (ldlt.info() != Eigen::Success) continue;
      const Eigen::MatrixXd C = ldlt.solve(BtWY);
      const Eigen::MatrixXd R = values - B * C;
      const double rss = (R.rowwise().squaredNorm().array() * w.array()).sum() / std::max(w.mean(), 1e-300);
      const double tr = ldlt.solve(BtWB).trace();
      // Generalised cross-validation (Craven & Wahba): n RSS / (n - tr H)^2.
      const double denom = std::max(n_used - tr, 1e-3);
      const double gcv = n_used * rss / (denom * denom);
      if (gcv < best || grid.size() == 1) {
        best = gcv;
        fit.coefficients = C;
        fit.lambda = lam;
        fit.effective_dof = tr;
        fit.gcv = gcv;
      }
    }
    if (fit.coefficients.size() == 0) throw Error("fit_pspline", "singular system");
    if (pass == config.robust_iterations) break;
    // Tukey biweight on residual norms, scale from the median absolute residual.
    const Eigen::VectorXd r = (values - B * fit.coefficients).rowwise().norm();
    std::vector<double> rv;
    for (Eigen::Index i = 0; i < r.size(); ++i)
      if (prior(i) > 0) rv.push_back(r(i));
    const double sigma = 1.4826 * median(rv);
    if (!(sigma > 1e-9)) break;
    const double c = 4.685 * sigma;
    for (Eigen::Index i = 0; i < r.size(); ++i) {
      const double q = r(i) / c;
      w(i) = q < 1 ? prior(i) * (1 - q * q) * (1 - q * q) : 0.0;
    }
  }
  fit.weights = w;
  return fit;
}

}  // namespace slidemap

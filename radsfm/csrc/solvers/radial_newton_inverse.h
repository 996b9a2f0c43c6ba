// The inverse of a radial map g(r) = r h(r) on its first increasing branch (paper 001, Sec. 4.5):
// safeguarded 1D Newton shared by the generic rational models (rational_model.cc) and the
// fixed-size ones (rational_model_fixed.h).
//
// [lo, hi] brackets the root. lo: g < y seen with h > 0, g' > 0. hi: g > y seen, or an invalid
// point (h <= 0: beyond a pole or zero of h, e.g. U(0,1) with lambda < 0 past 1/sqrt(-lambda);
// g' <= 0: past a fold), which lies beyond the branch. Steps leaving the bracket are replaced by
// bisection (or doubling while no upper bound is known).
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>

namespace radsfm::radial {

// eval(r, &dg) returns h(r) and sets dg = g'(r). r: the start (> 0).
inline constexpr double kAcceptStep = 1e-8;  // see the step test below

// accept_step: a Newton step at most this (relative to max(1, r)) is taken as converged
// without evaluating at its end (error ~ (g'' / 2 g') accept_step^2).
template <typename Eval>
inline bool newton_invert_g(double y, double r, int max_iter, Eval&& eval, double* r_out,
                            double accept_step = kAcceptStep) {
  double lo = 0, hi = std::numeric_limits<double>::infinity();
  const double tol = 1e-13 * std::max(1.0, y);
  for (int it = 0; it < max_iter; ++it) {
    double dg;
    const double h = eval(r, &dg);
    const double res = r * h - y;
    double rn;
    if (!(h > 0) || !(dg > 0) || !std::isfinite(res)) {
      hi = std::min(hi, r);
      rn = 0.5 * (lo + hi);
    } else {
      // converged: residual small, or the Newton correction below the resolution of r
      if (std::abs(res) <= tol || std::abs(res) <= 4e-16 * r * dg) {
        *r_out = r;
        return true;
      }
      if (res < 0)
        lo = std::max(lo, r);
      else
        hi = std::min(hi, r);
      rn = r - res / dg;
      if (!(rn > lo && rn < hi)) {
        rn = std::isfinite(hi) ? 0.5 * (lo + hi) : 2 * r;
      } else if (std::abs(rn - r) <= accept_step * std::max(1.0, r)) {
        // Quadratic convergence: the error after a Newton step of size delta is about
        // (g'' / 2 g') delta^2 (~1e-16 with the default accept_step), so the step is taken
        // without evaluating at its end (the last of typically 3-4 evaluations from a nearby
        // start).
        *r_out = rn;
        return true;
      }
    }
    if (std::abs(rn - r) <= 1e-16 * std::max(1.0, r)) return false;  // bracket collapsed
    r = rn;
  }
  return false;
}

}  // namespace radsfm::radial

#include "misc/univariate.h"

#include <algorithm>
#include <cmath>

namespace radsfm {
namespace {
constexpr double kLeadingTol = 1e-14;

void polish(const double* c, int n, double* x) {
  for (int it = 0; it < 2; ++it) {
    double p, dp;
    poly_eval(c, n, *x, &p, &dp);
    if (dp == 0.0 || !std::isfinite(dp)) return;
    const double step = p / dp;
    if (!std::isfinite(step)) return;
    *x -= step;
  }
}
}  // namespace

int solve_quadratic_real(double a, double b, double c, double roots[2]);

namespace {
// Real roots of y^4 + p y^2 + r (z = y^2 in a quadratic).
int solve_biquadratic(double p, double r, double y[4]) {
  double z[2];
  const int nz = solve_quadratic_real(1.0, p, r, z);
  int n = 0;
  for (int i = 0; i < nz; ++i) {
    if (z[i] >= 0.0) {
      const double s = std::sqrt(z[i]);
      y[n++] = s;
      y[n++] = -s;
    }
  }
  return n;
}
}  // namespace

int solve_quadratic_real(double a, double b, double c, double roots[2]) {
  const double scale = std::max({std::abs(a), std::abs(b), std::abs(c)});
  if (scale == 0.0) return 0;
  if (std::abs(a) <= kLeadingTol * scale) {
    if (b == 0.0) return 0;
    roots[0] = -c / b;
    return 1;
  }
  const double disc = b * b - 4.0 * a * c;
  if (disc < 0.0) return 0;
  // Numerically stable form: q = -(b + sign(b) sqrt(disc)) / 2, roots q/a and c/q.
  const double sq = std::sqrt(disc);
  const double q = -0.5 * (b + std::copysign(sq, b));
  roots[0] = q / a;
  if (q != 0.0) {
    roots[1] = c / q;
    return 2;
  }
  roots[1] = -roots[0];  // b == 0 and c == 0: double root at 0 (roots[0] is 0 as well)
  return 2;
}

int solve_cubic_real(double a, double b, double c, double d, double roots[3]) {
  const double scale = std::max({std::abs(a), std::abs(b), std::abs(c), std::abs(d)});
  if (scale == 0.0) return 0;
  if (std::abs(a) <= kLeadingTol * scale) return solve_quadratic_real(b, c, d, roots);
  // Monic x^3 + B x^2 + C x + D, depressed by x = t - B/3: t^3 + p t + q.
  const double B = b / a, C = c / a, D = d / a;
  const double shift = B / 3.0;
  const double p = C - B * B / 3.0;
  const double q = 2.0 * B * B * B / 27.0 - B * C / 3.0 + D;
  const double h = q * q / 4.0 + p * p * p / 27.0;
  int n;
  if (h > 0.0) {
    // One real root (Cardano).
    const double sh = std::sqrt(h);
    const double u = std::cbrt(-q / 2.0 + sh);
    const double v = std::cbrt(-q / 2.0 - sh);
    roots[0] = u + v - shift;
    n = 1;
  } else if (p == 0.0) {
    roots[0] = -shift;
    n = 1;
  } else {
    // Three real roots (trigonometric form).
    const double m = 2.0 * std::sqrt(-p / 3.0);
    const double arg = std::clamp(3.0 * q / (p * m), -1.0, 1.0);
    const double theta = std::acos(arg) / 3.0;
    for (int k = 0; k < 3; ++k) roots[k] = m * std::cos(theta - 2.0 * M_PI * k / 3.0) - shift;
    n = 3;
  }
  const double coeffs[4] = {a, b, c, d};
  for (int i = 0; i < n; ++i) polish(coeffs, 3, &roots[i]);
  return n;
}

int solve_quartic_real(double a, double b, double c, double d, double e, double roots[4]) {
  const double scale = std::max({std::abs(a), std::abs(b), std::abs(c), std::abs(d), std::abs(e)});
  if (scale == 0.0) return 0;
  if (std::abs(a) <= kLeadingTol * scale) return solve_cubic_real(b, c, d, e, roots);
  // Monic, then depressed by x = y - B/4: y^4 + p y^2 + q y + r = 0.
  const double B = b / a, C = c / a, D = d / a, E = e / a;
  const double shift = B / 4.0;
  const double B2 = B * B;
  const double p = C - 3.0 * B2 / 8.0;
  const double q = D - B * C / 2.0 + B2 * B / 8.0;
  const double r = E - B * D / 4.0 + B2 * C / 16.0 - 3.0 * B2 * B2 / 256.0;
  int n = 0;
  double y[4];
  if (std::abs(q) <= 1e-14 * std::max({1.0, std::abs(p), std::abs(r)})) {
    n = solve_biquadratic(p, r, y);  // q = 0: z = y^2
  } else {
    // Ferrari: y^4 + p y^2 + q y + r = (y^2 + m)^2 - (2m - p) y^2 + q y + (r - m^2) ... pick m with
    // 2m - p > 0 making the right side a perfect square: resolvent 8m^3 - 4p m^2 - 8r m + 4pr -
    // q^2.
    double m_roots[3];
    const int nm = solve_cubic_real(8.0, -4.0 * p, -8.0 * r, 4.0 * p * r - q * q, m_roots);
    double m = -1e300;
    for (int i = 0; i < nm; ++i) m = std::max(m, m_roots[i]);
    const double s2 = 2.0 * m - p;
    if (s2 <= 0.0) {
      n = solve_biquadratic(p, r, y);  // only through round-off when q ~ 0
    } else {
      const double s = std::sqrt(s2);
      const double t = q / (2.0 * s);
      // (y^2 + m)^2 = (s y - t)^2  ->  y^2 - s y + (m + t) = 0  and  y^2 + s y + (m - t) = 0.
      double z[2];
      int nz = solve_quadratic_real(1.0, -s, m + t, z);
      for (int i = 0; i < nz; ++i) y[n++] = z[i];
      nz = solve_quadratic_real(1.0, s, m - t, z);
      for (int i = 0; i < nz; ++i) y[n++] = z[i];
    }
  }
  const double coeffs[5] = {a, b, c, d, e};
  for (int i = 0; i < n; ++i) {
    roots[i] = y[i] - shift;
    polish(coeffs, 4, &roots[i]);
  }
  return n;
}

}  // namespace radsfm

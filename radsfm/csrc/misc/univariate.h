// Real roots of univariate polynomials of degree <= 4, in closed form, plus Newton polishing.
//
// Coefficients are given highest degree first: c[0] x^n + c[1] x^(n-1) + ... + c[n].
// A leading coefficient that is negligible relative to the others (|c0| <= 1e-14 max|c|) is
// dropped, so a quartic whose x^4 term vanishes (e.g. ITD's (15) with zero distortion) falls back
// to the cubic. Each function writes the real roots into `roots` (unsorted) and returns their
// number.
#pragma once

namespace radsfm {

int solve_quadratic_real(double a, double b, double c, double roots[2]);
int solve_cubic_real(double a, double b, double c, double d, double roots[3]);
// Ferrari's method through the resolvent cubic; each root is polished by two Newton steps on the
// original quartic (the closed form loses digits when roots are clustered).
int solve_quartic_real(double a, double b, double c, double d, double e, double roots[4]);

// Evaluate p(x) = c[0] x^n + ... + c[n] and its derivative (Horner).
inline void poly_eval(const double* c, int n, double x, double* p, double* dp) {
  double v = c[0], dv = 0.0;
  for (int i = 1; i <= n; ++i) {
    dv = dv * x + v;
    v = v * x + c[i];
  }
  *p = v;
  *dp = dv;
}

}  // namespace radsfm

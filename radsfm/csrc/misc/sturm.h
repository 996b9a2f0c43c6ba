// Real roots of a univariate polynomial of arbitrary degree by Sturm sequences.
//
// Coefficients are given highest degree first (same convention as misc/univariate.h and
// numpy.roots): p(x) = c[0] x^n + c[1] x^(n-1) + ... + c[n].
//
// Method (Hook & McAree, "Using Sturm sequences to bracket real roots of polynomial equations"):
//   s_0 = p, s_1 = p', s_{k+1} = -rem(s_{k-1}, s_k) until the remainder is (numerically) zero or a
//   constant. V(x) = number of sign changes of (s_0(x), s_1(x), ...); the number of distinct real
//   roots in (a, b] is V(a) - V(b). Intervals are bisected until each holds exactly one root, which
//   is then polished by safeguarded Newton (Newton steps that leave the bracket fall back to
//   bisection) to full double precision.
//
// Leading coefficients with |c0| <= 1e-14 max|c| are dropped (degree reduced). Multiple roots are
// reported once. Roots are returned sorted ascending. Degree is limited to kSturmMaxDegree.
#pragma once

#include <vector>

namespace radsfm {

constexpr int kSturmMaxDegree = 64;

// Real roots of p in the half-open interval (lo, hi]. Writes at most `degree` roots and returns
// their number (0 for a constant or identically zero polynomial, or degree > kSturmMaxDegree).
int sturm_real_roots(const double* c, int degree, double lo, double hi, double* roots);

// All real roots (interval given by the Cauchy bound 1 + max|c_k / c_0|).
int sturm_real_roots(const double* c, int degree, double* roots);

// Cauchy bound on the magnitude of all roots: 1 + max_k |c_k / c_0|.
double poly_root_bound(const double* c, int degree);

std::vector<double> sturm_real_roots(const std::vector<double>& c, double lo, double hi);
std::vector<double> sturm_real_roots(const std::vector<double>& c);

}  // namespace radsfm

#include "misc/sturm.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "misc/univariate.h"

namespace radsfm {
namespace {

constexpr double kLeadTol = 1e-14;
constexpr double kRemTol = 1e-13;  // remainder treated as zero below this (relative)

// Horner, highest degree first.
inline double peval(const double* c, int n, double x) {
  double v = c[0];
  for (int i = 1; i <= n; ++i) v = v * x + c[i];
  return v;
}

inline void peval_d(const double* c, int n, double x, double* p, double* dp) {
  double v = c[0], dv = 0.0;
  for (int i = 1; i <= n; ++i) {
    dv = dv * x + v;
    v = v * x + c[i];
  }
  *p = v;
  *dp = dv;
}

struct SturmChain {
  // seq[k] has degree deg[k], stored highest first, normalised to |leading| = 1 (sign kept).
  double seq[kSturmMaxDegree + 1][kSturmMaxDegree + 1];
  int deg[kSturmMaxDegree + 1];
  int len = 0;
  // Regular chain (each remainder one degree lower, ending in a constant): the three-term
  // recurrence s_{k-1} = (qa_k x + qb_k) s_k - qc_k s_{k+1} (qc_k > 0: the remainder's scale)
  // evaluates the whole chain in O(n) instead of O(n^2) per point.
  bool regular = false;
  double qa[kSturmMaxDegree + 1], qb[kSturmMaxDegree + 1], qc[kSturmMaxDegree + 1];

  int sign_changes(double x) const {
    if (regular) return sign_changes_recurrence(x);
    int changes = 0;
    double prev = 0.0;
    for (int k = 0; k < len; ++k) {
      const double v = peval(seq[k], deg[k], x);
      if (v == 0.0) continue;
      if (prev != 0.0 && ((v > 0.0) != (prev > 0.0))) ++changes;
      prev = v;
    }
    return changes;
  }

  // Same count from the recurrence, from the constant end of the chain up to s_0.
  int sign_changes_recurrence(double x) const {
    const int last = len - 1;  // deg 0
    double next = seq[last][0];
    double cur = seq[last - 1][0] * x + seq[last - 1][1];
    int changes = 0;
    double prev = next;  // nonzero (normalised constant)
    auto count = [&](double v) {
      if (v == 0.0) return;
      if ((v > 0.0) != (prev > 0.0)) ++changes;
      prev = v;
    };
    count(cur);
    for (int k = last - 1; k >= 1; --k) {
      const double up = (qa[k] * x + qb[k]) * cur - qc[k] * next;
      next = cur;
      cur = up;
      count(cur);
    }
    return changes;  // counted from the end: the number of changes is the same in either order
  }
};

void normalise(double* c, int n) {
  const double s = 1.0 / std::abs(c[0]);
  for (int i = 0; i <= n; ++i) c[i] *= s;
}

// Builds the chain for monic-normalised p of degree n >= 1.
void build_chain(const double* p, int n, SturmChain* ch) {
  std::copy(p, p + n + 1, ch->seq[0]);
  ch->deg[0] = n;
  normalise(ch->seq[0], n);
  for (int i = 0; i < n; ++i) ch->seq[1][i] = ch->seq[0][i] * (n - i);
  ch->deg[1] = n - 1;
  normalise(ch->seq[1], n - 1);
  ch->len = 2;
  double rem[kSturmMaxDegree + 1];
  while (ch->deg[ch->len - 1] > 0) {
    const double* a = ch->seq[ch->len - 2];
    const double* b = ch->seq[ch->len - 1];
    const int da = ch->deg[ch->len - 2], db = ch->deg[ch->len - 1];
    // Polynomial long division a = q b + r (b has |leading| = 1).
    std::copy(a, a + da + 1, rem);
    double scale = 0.0;
    for (int i = 0; i <= da; ++i) scale = std::max(scale, std::abs(a[i]));
    double quot[2] = {0.0, 0.0};
    for (int i = 0; i <= da - db; ++i) {
      const double q = rem[i] / b[0];
      if (i < 2) quot[i] = q;
      for (int j = 0; j <= db; ++j) rem[i + j] -= q * b[j];
    }
    // Remainder occupies rem[da-db+1 .. da], degree <= db-1. Strip leading (near) zeros.
    int start = da - db + 1;
    const int dr_max = db - 1;
    int dr = dr_max;
    double rmax = 0.0;
    for (int i = start; i <= da; ++i) rmax = std::max(rmax, std::abs(rem[i]));
    if (rmax <= kRemTol * std::max(scale, 1.0)) break;  // a, b share a factor: chain ends at b
    while (dr >= 0 && std::abs(rem[start]) <= kLeadTol * rmax) {
      ++start;
      --dr;
    }
    if (dr < 0) break;
    double* out = ch->seq[ch->len];
    for (int i = 0; i <= dr; ++i) out[i] = -rem[start + i];
    ch->deg[ch->len] = dr;
    // a = (quot0 x + quot1) b + rem, out = -rem / |rem_lead|  =>  a = (..) b - |rem_lead| out
    const int k = ch->len - 1;
    ch->qa[k] = quot[0];
    ch->qb[k] = quot[1];
    ch->qc[k] = std::abs(out[0]);
    normalise(out, dr);
    ++ch->len;
  }
  ch->regular = ch->len == n + 1;
  for (int k = 0; k < ch->len && ch->regular; ++k) ch->regular = ch->deg[k] == n - k;
}

// Polishes a simple root bracketed in [a, b] where p(a), p(b) have opposite signs (or one is 0).
double polish_bracketed(const double* c, int n, double a, double b) {
  double fa = peval(c, n, a), fb = peval(c, n, b);
  if (fa == 0.0) return a;
  if (fb == 0.0) return b;
  if ((fa > 0.0) == (fb > 0.0)) {
    // No sign change (root of even multiplicity): Newton from the midpoint on p, clamped.
    double x = 0.5 * (a + b);
    for (int it = 0; it < 50; ++it) {
      double p, dp;
      peval_d(c, n, x, &p, &dp);
      if (dp == 0.0) break;
      double xn = x - p / dp;
      if (!(xn > a && xn < b)) break;
      if (std::abs(xn - x) <= 1e-16 * std::max(1.0, std::abs(x))) {
        x = xn;
        break;
      }
      x = xn;
    }
    return x;
  }
  double x = 0.5 * (a + b);
  for (int it = 0; it < 200; ++it) {
    double p, dp;
    peval_d(c, n, x, &p, &dp);
    if (p == 0.0) return x;
    if ((p > 0.0) == (fa > 0.0)) {
      a = x;
      fa = p;
    } else {
      b = x;
    }
    double xn = (dp != 0.0) ? x - p / dp : 0.5 * (a + b);
    if (!(xn > a && xn < b)) xn = 0.5 * (a + b);
    const double step = std::abs(xn - x);
    x = xn;
    if (step <= 4.0 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::abs(x)) ||
        b - a <= 4.0 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::abs(x)))
      break;
  }
  return x;
}

}  // namespace

double poly_root_bound(const double* c, int degree) {
  double m = 0.0;
  for (int i = 1; i <= degree; ++i) m = std::max(m, std::abs(c[i] / c[0]));
  return 1.0 + m;
}

int sturm_real_roots(const double* c_in, int degree, double lo, double hi, double* roots) {
  // Drop negligible leading coefficients.
  double cmax = 0.0;
  for (int i = 0; i <= degree; ++i) cmax = std::max(cmax, std::abs(c_in[i]));
  if (cmax == 0.0 || !std::isfinite(cmax)) return 0;
  int off = 0;
  while (off < degree && std::abs(c_in[off]) <= kLeadTol * cmax) ++off;
  const double* c = c_in + off;
  const int n = degree - off;
  if (n <= 0 || n > kSturmMaxDegree) return 0;
  const double bound = poly_root_bound(c, n);
  lo = std::max(lo, -bound);
  hi = std::min(hi, bound);
  if (!(lo < hi)) return 0;
  if (n == 1) {
    const double r = -c[1] / c[0];
    if (r > lo && r <= hi) {
      roots[0] = r;
      return 1;
    }
    return 0;
  }
  if (n == 2) {  // closed form (distinct roots; a double root once)
    double q[2];
    const int nq = solve_quadratic_real(c[0], c[1], c[2], q);
    int k = 0;
    if (nq == 2 && q[0] > q[1]) std::swap(q[0], q[1]);
    for (int i = 0; i < nq; ++i)
      if (q[i] > lo && q[i] <= hi && (k == 0 || q[i] != roots[k - 1])) roots[k++] = q[i];
    return k;
  }

  SturmChain ch;
  build_chain(c, n, &ch);

  struct Interval {
    double a, b;
    int va, vb;
  };
  // Depth-first bisection: at most one pending sibling per level, and the width test stops
  // bisection after ~1100 halvings (double range), so this bound is never reached in practice.
  Interval stack[2048];
  int sp = 0;
  int nroots = 0;
  stack[sp++] = {lo, hi, ch.sign_changes(lo), ch.sign_changes(hi)};
  while (sp > 0) {
    const Interval iv = stack[--sp];
    const int count = iv.va - iv.vb;
    if (count <= 0) continue;
    const double width = iv.b - iv.a;
    const double tiny = 1e-15 * std::max(1.0, std::max(std::abs(iv.a), std::abs(iv.b)));
    if (count == 1) {
      roots[nroots++] = polish_bracketed(c, n, iv.a, iv.b);
      continue;
    }
    if (width <= tiny || sp + 2 > static_cast<int>(sizeof(stack) / sizeof(stack[0]))) {
      // Clustered roots that cannot be separated in double precision: report one.
      roots[nroots++] = 0.5 * (iv.a + iv.b);
      continue;
    }
    const double m = 0.5 * (iv.a + iv.b);
    const int vm = ch.sign_changes(m);
    stack[sp++] = {iv.a, m, iv.va, vm};
    stack[sp++] = {m, iv.b, vm, iv.vb};
  }
  std::sort(roots, roots + nroots);
  return nroots;
}

int sturm_real_roots(const double* c, int degree, double* roots) {
  const double inf = std::numeric_limits<double>::infinity();
  return sturm_real_roots(c, degree, -inf, inf, roots);
}

std::vector<double> sturm_real_roots(const std::vector<double>& c, double lo, double hi) {
  if (c.size() < 2) return {};
  std::vector<double> r(c.size());
  const int n = sturm_real_roots(c.data(), static_cast<int>(c.size()) - 1, lo, hi, r.data());
  r.resize(n);
  return r;
}

std::vector<double> sturm_real_roots(const std::vector<double>& c) {
  const double inf = std::numeric_limits<double>::infinity();
  return sturm_real_roots(c, -inf, inf);
}

}  // namespace radsfm

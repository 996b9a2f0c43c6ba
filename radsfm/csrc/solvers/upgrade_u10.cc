#include "solvers/upgrade_u10.h"

#include <algorithm>
#include <cmath>

#include "misc/univariate.h"
#include "solvers/radial_upgrade_impl.h"

namespace radsfm::radial {
namespace {

using S = fixed::Upgrade<RadialModel::kUndistortion, 1, 0>;

// Minimal U(1,0) sample in closed form. Point i (normalised, radial_upgrade_impl.h) gives the row
// (c0_i, c1_i d_i, c2_i d_i) = (-beta_i, s_i^3 d_i, s_i d_i), d_i = z_i + t, of A(t) in eq. (12),
// A(t) (f, mu', 1)^T = 0. Expanding det A(t) along the constant f column, the cofactor of
// (i, 0) for the cyclic triple (i, j, k) is
//     (c1_j c2_k - c1_k c2_j) d_j d_k = s_j s_k (s_j - s_k)(s_j + s_k) d_j d_k
// (written in factored form: no cancellation when s_j ~ s_k), so (13) is the quadratic
//     det A(t) = sum_cyc g_i (z_j + t)(z_k + t),   g_i = -beta_i s_j s_k (s_j^2 - s_k^2).
// This is |c0| times the 2 x 2 determinant the generic code forms after projecting out the f
// column (det_roots), so the roots and the identically-zero test are the same; its real roots
// in the cheirality interval are found directly instead of by Sturm bracketing.
bool det_quadratic(const S::Prepared& P, double a[3]) {
  const S::Point* p = &P.pts[0];
  double c0n2 = 0;  // |c0|^2
  for (int i = 0; i < 3; ++i) c0n2 += p[i].c[0] * p[i].c[0];
  if (!(c0n2 > 0)) return false;  // constant block of rank 0 (all beta_i = 0)
  a[0] = a[1] = a[2] = 0;
  for (int i = 0; i < 3; ++i) {
    const int j = (i + 1) % 3, k = (i + 2) % 3;
    const double sj = p[j].c[2], sk = p[k].c[2];
    const double g = p[i].c[0] * sj * sk * (sj - sk) * (sj + sk);
    a[2] += g;
    a[1] += g * (p[j].z + p[k].z);
    a[0] += g * p[j].z * p[k].z;
  }
  // Identically zero polynomial (degenerate sample), relative to the Hadamard bound of the
  // projected 2 x 2 polynomial matrix as in det_roots: the projected coefficient columns have
  // |P v|^2 = |v|^2 - (c0 . v)^2 / |c0|^2 (v = coefficient vectors of the mu' and 1 columns).
  double had = 1.0;
  for (int col = 1; col <= 2; ++col) {
    double n2 = 0;
    for (int pw = 0; pw <= 1; ++pw) {  // coefficient of t^pw: c_col * z (pw = 0) or c_col
      double vv = 0, cv = 0;
      for (int i = 0; i < 3; ++i) {
        const double v = pw == 0 ? p[i].c[col] * p[i].z : p[i].c[col];
        vv += v * v;
        cv += p[i].c[0] * v;
      }
      n2 += std::max(vv - cv * cv / c0n2, 0.0);
    }
    had *= std::sqrt(n2);
  }
  const double pmax = std::max({std::abs(a[0]), std::abs(a[1]), std::abs(a[2])});
  return pmax / std::sqrt(c0n2) > fixed::kZeroPolyTol * had;
}

// Real roots of a[2] t^2 + a[1] t + a[0] in (lo, inf), ascending, a double root once
// (misc/univariate.h's stable closed form, which drops a negligible leading coefficient).
int quadratic_real_roots_above(const double a[3], double lo, double* roots) {
  double r[2];
  int n = solve_quadratic_real(a[2], a[1], a[0], r);
  if (n == 2 && r[0] > r[1]) std::swap(r[0], r[1]);
  if (n == 2 && r[0] == r[1]) n = 1;
  int m = 0;
  for (int i = 0; i < n; ++i)
    if (r[i] > lo && std::isfinite(r[i])) roots[m++] = r[i];
  return m;
}

}  // namespace

int upgrade_u10(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
  if (opt.use_pep) return S::solve_pep(x, X, pose, out, opt);
  if (std::min(x.size(), X.size()) != 3) return S::solve(x, X, pose, out, opt);
  // Minimal sample: closed-form quadratic (13) instead of Sturm bracketing.
  fixed::CameraSink sink(out);
  S::Prepared P;
  if (!S::prepare(x, X, pose, &P) || P.pts.size() < 3) return sink.finish();
  double a[3], roots[2];
  if (!det_quadratic(P, a)) return sink.finish();
  const int nr = quadratic_real_roots_above(a, -P.zmin, roots);
  for (int r = 0; r < nr; ++r) {
    S::VecT theta;  // recovery (18) / (19): the unrolled 3 x 2 QR of radial_upgrade_impl.h
    if (S::solve_recovery(P, roots[r], opt.damping, &theta) &&
        S::finish(P, pose, roots[r], theta, sink.slot()))
      sink.commit();
  }
  return sink.finish();
}

}  // namespace radsfm::radial

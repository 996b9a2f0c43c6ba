// Eigenvalues (only) of a real upper Hessenberg matrix by the implicitly shifted Francis
// double-shift QR iteration (Golub & Van Loan, "Matrix Computations", Alg. 7.5.1-7.5.2).
//
// Used by the polynomial eigenvalue solver (solvers/pep.cc), whose companion linearisations are
// small (D(3,3): 28 x 28) and whose eigenvectors are never needed. Unlike a full real Schur
// decomposition (Eigen::RealSchur keeps the whole quasi-triangular T up to date), every Francis
// step here is applied to the active diagonal window [lo, hi] only: once a subdiagonal entry
// becomes negligible the matrix is block upper triangular and the eigenvalues of each diagonal
// block do not depend on the coupling block above it. This is roughly half the flops of the
// Schur form for these sizes, with the same backward stability (orthogonal 3 x 3 Householder
// reflectors).
//
// Deflation: |h(i, i-1)| <= eps (|h(i-1, i-1)| + |h(i, i)|) (the classical criterion). 1 x 1 and
// 2 x 2 blocks give the eigenvalues; a 2 x 2 block with a negative discriminant a complex pair.
// Exceptional (ad hoc) shifts after 10 and 20 iterations without deflation of the current
// block; failure after 40 iterations per eigenvalue (returns false, the caller falls back).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <vector>

namespace radsfm {

// Diagonal similarity D^-1 M D (D = powers of 2, exact) that makes each row and column of M
// (diagonal excluded) about equally large in 1-norm (Parlett & Reinsch 1969; LAPACK's dgebal
// without the permutations). Eigenvalues are unchanged; their computed accuracy improves for the
// badly scaled companion matrices of the PEP (the error of a backward stable eigensolver is
// relative to the norm of the matrix it is given).
template <class Derived>
void balance_matrix(Eigen::MatrixBase<Derived>& M, int max_sweeps = 20) {
  const int n = static_cast<int>(M.rows());
  // Off-diagonal column / row 1-norms c[i], r[i], computed in one pass at the start of each
  // sweep and then updated in O(n) whenever index i is rescaled (column i times f changes the
  // row norms of the other rows, row i divided by f the column norms of the other columns), so
  // that the per-index test costs O(1) instead of two O(n) sums (one of them strided).
  constexpr int kStack = 64;
  double buf[2 * kStack];
  std::vector<double> heap;
  double* c = buf;
  if (n > kStack) {
    heap.resize(2 * n);
    c = heap.data();
  }
  double* r = c + n;
  for (int sweep = 0; sweep < max_sweeps; ++sweep) {
    // (The diagonal is skipped, not subtracted: (|d| + |a|) - |d| can round to 0 for |a| << |d|,
    // which the incremental updates below would then drive negative.)
    for (int i = 0; i < n; ++i) r[i] = 0;
    for (int j = 0; j < n; ++j) {
      const double* col = &M(0, j);
      double cj = 0;
      for (int i = 0; i < j; ++i) {
        const double a = std::abs(col[i]);
        cj += a;
        r[i] += a;
      }
      for (int i = j + 1; i < n; ++i) {
        const double a = std::abs(col[i]);
        cj += a;
        r[i] += a;
      }
      c[j] = cj;
    }
    bool changed = false;
    for (int i = 0; i < n; ++i) {
      const double ci = c[i], ri = r[i];
      if (!(ci > 0) || !(ri > 0) || !std::isfinite(ci + ri)) continue;
      // f = 2^e with c f ~ r / f, i.e. f^2 ~ r / c
      double f = 1, cf = ci;
      while (cf < 0.5 * ri) {
        f *= 2;
        cf *= 4;
      }
      while (cf > 2 * ri) {
        f *= 0.5;
        cf *= 0.25;
      }
      if ((cf + ri) / f < 0.95 * (ci + ri)) {  // column i times f, row i divided by f (exact)
        const double g = 1.0 / f;
        // (k = i and j = i included: M(i, i) is scaled by f then g, exactly back; c[i], r[i]
        // are overwritten below.)
        double* col = &M(0, i);
        for (int k = 0; k < n; ++k) {
          r[k] += std::abs(col[k]) * (f - 1.0);
          col[k] *= f;
        }
        for (int j = 0; j < n; ++j) {
          c[j] += std::abs(M(i, j)) * (g - 1.0);
          M(i, j) *= g;
        }
        c[i] = ci * f;
        r[i] = ri * g;
        changed = true;
      }
    }
    if (!changed) return;
  }
}

// In-place reduction of a square matrix to upper Hessenberg form H = Q^T A Q by Householder
// reflectors (Golub & Van Loan, Alg. 7.4.2), Q not formed; entries below the subdiagonal are set
// to zero. Raw column-major loops without temporaries: at the companion sizes of the PEP (<= 64)
// this is ~2x fewer instructions than Eigen::HessenbergDecomposition + matrixH().
template <class Derived>
void hessenberg_reduce(Eigen::MatrixBase<Derived>& A) {
  const int n = static_cast<int>(A.rows());
  if (n < 3) return;
  double* const a = &A(0, 0);
  const Eigen::Index ld = A.outerStride();
  constexpr int kStack = 64;
  double vbuf[kStack], wbuf[kStack];
  std::vector<double> heap;
  double* v = vbuf;
  double* w = wbuf;
  if (n > kStack) {
    heap.resize(2 * n);
    v = heap.data();
    w = v + n;
  }
  for (int k = 0; k + 2 < n; ++k) {
    // Reflector P = I - tau u u^T (u = (1, v[k+2..n-1])) with P A(k+1:n, k) = beta e1.
    double* colk = a + k * ld;
    double sig = 0;
    for (int i = k + 2; i < n; ++i) sig += colk[i] * colk[i];
    if (sig == 0) continue;  // already reduced (P = I)
    const double x0 = colk[k + 1];
    const double beta = -std::copysign(std::sqrt(x0 * x0 + sig), x0);
    const double tau = (beta - x0) / beta;
    const double inv = 1.0 / (x0 - beta);
    v[k + 1] = 1.0;
    for (int i = k + 2; i < n; ++i) {
      v[i] = colk[i] * inv;
      colk[i] = 0;
    }
    colk[k + 1] = beta;
    // Left: A(k+1:n, k+1:n) -= tau u (u^T A(k+1:n, k+1:n)), column by column.
    for (int j = k + 1; j < n; ++j) {
      double* cj = a + j * ld;
      double d = 0;
      for (int i = k + 1; i < n; ++i) d += v[i] * cj[i];
      d *= tau;
      for (int i = k + 1; i < n; ++i) cj[i] -= d * v[i];
    }
    // Right: A(0:n, k+1:n) -= tau (A(0:n, k+1:n) u) u^T.
    for (int i = 0; i < n; ++i) w[i] = 0;
    for (int j = k + 1; j < n; ++j) {
      const double* cj = a + j * ld;
      const double vj = v[j];
      for (int i = 0; i < n; ++i) w[i] += cj[i] * vj;
    }
    for (int j = k + 1; j < n; ++j) {
      double* cj = a + j * ld;
      const double tv = tau * v[j];
      for (int i = 0; i < n; ++i) cj[i] -= w[i] * tv;
    }
  }
}

// H: upper Hessenberg (entries below the first subdiagonal are ignored), overwritten.
// Writes the n eigenvalues to re[], im[] (conjugate pairs adjacent). Returns false on
// non-convergence (re / im then incomplete).
template <class Derived>
bool hessenberg_eigenvalues(Eigen::MatrixBase<Derived>& H, double* re, double* im) {
  using std::abs;
  const int n = static_cast<int>(H.rows());
  const double eps = std::numeric_limits<double>::epsilon();
  double norm = 0;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i <= std::min(j + 1, n - 1); ++i) norm += abs(H(i, j));
  if (!std::isfinite(norm)) return false;
  int hi = n - 1;
  int iter = 0;
  double exshift = 0;  // accumulated exceptional shifts (subtracted from the diagonal)
  while (hi >= 0) {
    // Lowest lo such that H(lo..hi, lo..hi) is unreduced.
    int lo = hi;
    while (lo > 0) {
      double s = abs(H(lo - 1, lo - 1)) + abs(H(lo, lo));
      if (s == 0) s = norm;
      if (abs(H(lo, lo - 1)) <= eps * s) {
        H(lo, lo - 1) = 0;
        break;
      }
      --lo;
    }
    if (lo == hi) {  // 1 x 1 block
      re[hi] = H(hi, hi) + exshift;
      im[hi] = 0;
      --hi;
      iter = 0;
      continue;
    }
    if (lo == hi - 1) {  // 2 x 2 block [a b; c d]: lambda = d + p +- sqrt(p^2 + b c), p = (a-d)/2
      const double a = H(hi - 1, hi - 1), b = H(hi - 1, hi), c = H(hi, hi - 1), d = H(hi, hi);
      const double p = 0.5 * (a - d);
      const double disc = p * p + b * c;
      if (disc >= 0) {
        const double z = p + std::copysign(std::sqrt(disc), p);  // no cancellation
        re[hi - 1] = d + z + exshift;
        re[hi] = (z != 0 ? d - b * c / z : d + z) + exshift;
        im[hi - 1] = im[hi] = 0;
      } else {
        re[hi - 1] = re[hi] = d + p + exshift;
        im[hi - 1] = std::sqrt(-disc);
        im[hi] = -im[hi - 1];
      }
      hi -= 2;
      iter = 0;
      continue;
    }
    if (++iter > 40) return false;

    // Shifts: the eigenvalues of the trailing 2 x 2 block, through their sum s and product t.
    double s, t;
    if (iter == 10 || iter == 20) {  // exceptional shift against stagnation
      const double x = H(hi, hi);
      exshift += x;
      for (int i = 0; i <= hi; ++i) H(i, i) -= x;  // the whole undeflated part: H - x I
      const double w = abs(H(hi, hi - 1)) + abs(H(hi - 1, hi - 2));
      s = 1.5 * w;
      t = w * w;
    } else {
      s = H(hi - 1, hi - 1) + H(hi, hi);
      t = H(hi - 1, hi - 1) * H(hi, hi) - H(hi - 1, hi) * H(hi, hi - 1);
    }
    // First column of (H - s1 I)(H - s2 I) = H^2 - s H + t I (only three nonzeros).
    double x = H(lo, lo) * H(lo, lo) + H(lo, lo + 1) * H(lo + 1, lo) - s * H(lo, lo) + t;
    double y = H(lo + 1, lo) * (H(lo, lo) + H(lo + 1, lo + 1) - s);
    double z = H(lo + 1, lo) * H(lo + 2, lo + 1);
    // Chase the bulge down the window with 3 x 3 reflectors P = I - tau v v^T, v = (1, v1, v2).
    // Column-major raw access (stride ld). Two scheduling details matter at these sizes (the
    // chase is latency bound): the column update runs bottom-up, so that the entries the next
    // reflector is built from (rows k+1..k+3 of column k) are final first and its sqrt / divisions
    // overlap the rest of the update; and column k-1, which the reflector maps to (beta, 0, 0),
    // is written directly.
    double* const h = &H(0, 0);
    const Eigen::Index ld = H.outerStride();
    for (int k = lo; k <= hi - 2; ++k) {
      const double alpha = std::sqrt(x * x + y * y + z * z);
      if (alpha != 0) {
        const double beta = -std::copysign(alpha, x);  // P (x, y, z) = beta e1
        const double tau = (beta - x) / beta;
        const double inv = 1.0 / (x - beta);
        const double v1 = y * inv, v2 = z * inv;
        if (k > lo) {  // exact zeros of the reflection
          double* cp = h + (k - 1) * ld + k;
          cp[0] = beta;
          cp[1] = cp[2] = 0;
        }
        double* p = h + k * ld + k;
        for (int j = k; j <= hi; ++j, p += ld) {  // rows k..k+2
          const double w = tau * (p[0] + v1 * p[1] + v2 * p[2]);
          p[0] -= w;
          p[1] -= w * v1;
          p[2] -= w * v2;
        }
        const int r1 = std::min(k + 3, hi);
        double* c0p = h + k * ld;
        double* c1p = c0p + ld;
        double* c2p = c1p + ld;
        for (int i = r1; i >= lo; --i) {  // columns k..k+2
          const double w = tau * (c0p[i] + v1 * c1p[i] + v2 * c2p[i]);
          c0p[i] -= w;
          c1p[i] -= w * v1;
          c2p[i] -= w * v2;
        }
      }
      x = H(k + 1, k);
      y = H(k + 2, k);
      if (k < hi - 2) z = H(k + 3, k);
    }
    // Final 2-vector (x, y) at rows hi-1, hi: a 2 x 2 reflector.
    {
      const int k = hi - 1;
      const double alpha = std::hypot(x, y);
      if (alpha != 0) {
        const double beta = -std::copysign(alpha, x);
        const double tau = (beta - x) / beta;
        const double v1 = y / (x - beta);
        for (int j = std::max(lo, k - 1); j <= hi; ++j) {
          const double w = tau * (H(k, j) + v1 * H(k + 1, j));
          H(k, j) -= w;
          H(k + 1, j) -= w * v1;
        }
        for (int i = lo; i <= hi; ++i) {
          const double w = tau * (H(i, k) + v1 * H(i, k + 1));
          H(i, k) -= w;
          H(i, k + 1) -= w * v1;
        }
        if (k > lo) H(k + 1, k - 1) = 0;
      }
    }
  }
  return true;
}

}  // namespace radsfm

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

namespace radsfm {

// Diagonal similarity D^-1 M D (D = powers of 2, exact) that makes each row and column of M
// (diagonal excluded) about equally large in 1-norm (Parlett & Reinsch 1969; LAPACK's dgebal
// without the permutations). Eigenvalues are unchanged; their computed accuracy improves for the
// badly scaled companion matrices of the PEP (the error of a backward stable eigensolver is
// relative to the norm of the matrix it is given).
template <class Derived>
void balance_matrix(Eigen::MatrixBase<Derived>& M, int max_sweeps = 20) {
  const int n = static_cast<int>(M.rows());
  for (int sweep = 0; sweep < max_sweeps; ++sweep) {
    bool changed = false;
    for (int i = 0; i < n; ++i) {
      const double c = M.col(i).cwiseAbs().sum() - std::abs(M(i, i));
      const double r = M.row(i).cwiseAbs().sum() - std::abs(M(i, i));
      if (c == 0 || r == 0) continue;
      // f = 2^e with c f ~ r / f, i.e. f^2 ~ r / c
      double f = 1, cf = c;
      while (cf < 0.5 * r) {
        f *= 2;
        cf *= 4;
      }
      while (cf > 2 * r) {
        f *= 0.5;
        cf *= 0.25;
      }
      if ((cf + r) / f < 0.95 * (c + r)) {  // column i times f, row i divided by f
        M.col(i) *= f;
        M.row(i) /= f;
        changed = true;
      }
    }
    if (!changed) return;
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
    for (int k = lo; k <= hi - 2; ++k) {
      const double alpha = std::sqrt(x * x + y * y + z * z);
      if (alpha != 0) {
        const double beta = -std::copysign(alpha, x);  // P (x, y, z) = beta e1
        const double tau = (beta - x) / beta;
        const double v1 = y / (x - beta), v2 = z / (x - beta);
        const int c0 = std::max(lo, k - 1);
        for (int j = c0; j <= hi; ++j) {  // rows k..k+2
          const double w = tau * (H(k, j) + v1 * H(k + 1, j) + v2 * H(k + 2, j));
          H(k, j) -= w;
          H(k + 1, j) -= w * v1;
          H(k + 2, j) -= w * v2;
        }
        const int r1 = std::min(k + 3, hi);
        for (int i = lo; i <= r1; ++i) {  // columns k..k+2
          const double w = tau * (H(i, k) + v1 * H(i, k + 1) + v2 * H(i, k + 2));
          H(i, k) -= w;
          H(i, k + 1) -= w * v1;
          H(i, k + 2) -= w * v2;
        }
        if (k > lo) H(k + 1, k - 1) = H(k + 2, k - 1) = 0;  // exact zeros of the reflection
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

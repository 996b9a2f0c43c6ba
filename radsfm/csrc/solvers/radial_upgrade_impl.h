// Fixed-size (templated) implementation of the hidden-variable upgrade solvers of
// radial_upgrade.h, instantiated once per named solver (upgrade_u10.cc, upgrade_d20.cc, ...).
//
// Same algorithm as the generic runtime-sized upgrade_rational / upgrade_rational_pep of
// radial_upgrade.cc (paper 001 Sec. 4: hidden t3, eqs. (12)/(17); det polynomial (13) + Sturm, or
// the PEP (14); recovery (18)-(19); Newton/Gauss-Newton polishing), with every size a compile-time
// constant of the model U(NP, ND) / D(NP, ND): Eigen fixed-size matrices, stack buffers for the
// minimal sample (no heap allocation per call on the minimal path; the output cameras reuse the
// slots of *out), per-point coefficients computed once. Non-minimal samples (N > K) compress the
// N equations to K rows: U_K^T S = Sigma_K V_K^T for the SVD S = U Sigma V^T of S = [A_0 ... A_n],
// computed from the eigen-decomposition of the Gram matrix S^T S (the same dominant row
// combinations as the generic code without forming U or S; the squared conditioning only
// affects the non-dominant directions, which are dropped; D(3,3) does not survive it and uses
// the generic code for N > K).
#pragma once

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include "misc/sturm.h"
#include "solvers/pep.h"
#include "solvers/radial_upgrade.h"
#include "solvers/radial_upgrade_prepare.h"

namespace radsfm::radial::fixed {

using namespace upgrade_tol;
inline constexpr int kInline = kInlinePoints;  // points kept on the stack

// Writes solutions into *out reusing its existing elements (their mu / lambda keep capacity).
class CameraSink {
 public:
  explicit CameraSink(std::vector<RadialCamera>* out) : out_(out) {}
  RadialCamera* slot() {
    if (count_ == static_cast<int>(out_->size())) out_->emplace_back();
    return &(*out_)[count_];
  }
  void commit() { ++count_; }
  int finish() {
    out_->resize(count_);
    return count_;
  }

 private:
  std::vector<RadialCamera>* out_;
  int count_ = 0;
};

inline double ipow(double x, int e) {
  double r = 1.0;
  while (e > 0) {
    if (e & 1) r *= x;
    x *= x;
    e >>= 1;
  }
  return r;
}

// U(NP, ND) / D(NP, ND) with columns [f, lambda_1..ND, mu_1..NP, const] (radial_upgrade.h).
template <RadialModel M, int NP, int ND>
struct Upgrade {
  static constexpr bool kUndist = M == RadialModel::kUndistortion;
  static constexpr int K = 2 + NP + ND;
  static constexpr int n = kUndist ? 1 : std::max(2 * NP + 1, 2 * ND);  // degree in d
  // Degree in d = z + t3 of column j: U eq. (11) times s, D eq. (16).
  static constexpr int deg(int j) {
    if (kUndist) return j <= ND ? 0 : 1;
    if (j == 0) return n - 1;
    if (j <= ND) return n - 2 * j;
    if (j < K - 1) return n - 1 - 2 * (j - ND);
    return n;
  }
  static constexpr int kConst = [] {
    int c = 0;
    for (int j = 0; j < K; ++j) c += deg(j) == 0;
    return c;
  }();
  static constexpr int Q = K - kConst;  // columns left after eliminating the constant ones
  static constexpr int kDetDegree = [] {
    int d = 0;
    for (int j = 0; j < K; ++j) d += deg(j);
    return d;
  }();
  static constexpr int MC = deg(K - 1);  // residuals in image units: equations divided by d^MC

  using MatK = Eigen::Matrix<double, K, K>;
  using VecK = Eigen::Matrix<double, K, 1>;
  using VecT = Eigen::Matrix<double, K - 1, 1>;  // theta = (f, lambda', mu')
  using Hidden = std::array<MatK, n + 1>;        // A(t) = sum_k t^k A_k (eqs. (12), (17))

  struct Point {
    double z;
    double c[K];  // sum_j c_j d^deg(j) theta_j = 0, theta_{K-1} = 1
  };
  struct Prepared {
    SmallBuffer<Point, kInline> pts;  // points with |x| > 0
    double zmin = 0, zbar = 0, sigma = 1;
  };

  // The shared preparation (radial_upgrade_prepare.h) and the per-point coefficients; false on
  // the degenerate cases of radial_upgrade.h.
  static bool prepare(const Points2D& x, const Points3D& X, const RadialPose1D& pose, Prepared* P) {
    P->pts.resize(static_cast<int>(std::min(x.size(), X.size())));
    int used = 0;
    UpgradeFrame F;
    const bool ok =
        prepare_upgrade_points(x, X, pose, &F,
                               [&](double s, double beta, const Eigen::Vector2d& q, double z) {
                                 Point& p = P->pts[used++];
                                 p.z = z;
                                 p.c[K - 1] = s;
                                 p.c[0] = -beta;
                                 if constexpr (kUndist) {
                                   const double s2 = s * s;
                                   double pw = 1.0;
                                   for (int k = 1; k <= ND; ++k) {
                                     pw *= s2;
                                     p.c[k] = -beta * pw;  // lambda'_k: -beta s^2k
                                   }
                                   pw = s;
                                   for (int k = 1; k <= NP; ++k) {
                                     pw *= s2;
                                     p.c[ND + k] = pw;  // mu'_k: s^(2k+1)
                                   }
                                 } else {
                                   const double rho2 = q.squaredNorm();
                                   double pw = 1.0;
                                   for (int k = 1; k <= ND; ++k) {
                                     pw *= rho2;
                                     p.c[k] = s * pw;  // lambda_k: s rho^2k
                                   }
                                   pw = 1.0;
                                   for (int k = 1; k <= NP; ++k) {
                                     pw *= rho2;
                                     p.c[ND + k] = -beta * pw;  // mu'_k: -beta rho^2k
                                   }
                                 }
                               });
    P->pts.resize(used);
    P->zmin = F.zmin;
    P->zbar = F.zbar;
    P->sigma = F.sigma;
    return ok;
  }

  // Rows of the recovery problem at t3 = tau (normalised): e = M theta - b (image units).
  template <int R>
  static void recovery_rows(const Prepared& P, double tau, Eigen::Matrix<double, R, K - 1>* Mr,
                            Eigen::Matrix<double, R, 1>* b) {
    const int N = P.pts.size();
    if constexpr (R == Eigen::Dynamic) {
      Mr->resize(N, K - 1);
      b->resize(N);
    }
    for (int i = 0; i < N; ++i) {
      const Point& p = P.pts[i];
      double ipw[n + 1];  // d^-e
      ipw[0] = 1.0;
      const double id = 1.0 / (p.z + tau);
      for (int e = 1; e <= n; ++e) ipw[e] = ipw[e - 1] * id;
      for (int j = 0; j < K - 1; ++j) (*Mr)(i, j) = p.c[j] * ipw[MC - deg(j)];
      (*b)(i) = -p.c[K - 1];
    }
  }

  // Least squares K x (K-1) (the minimal recovery, consistent at a root): Householder QR of the
  // column-normalised matrix, unpivoted and fully unrolled (a ColPivHouseholderQR costs ~7x more
  // here). Rank deficiency returns false, as qr.rank() < K - 1 (threshold kRankTol) does: a
  // column of norm <= kRankTol times the largest (numerically zero; the normalisation would
  // otherwise blow it up to unit size, e.g. the f column of image directions orthogonal to the
  // points), or, after normalisation, |R_jj| <= kRankTol max_i |R_ii| (with unit columns every
  // |R_jj| <= 1 and their product is the volume of the columns).
  static bool householder_solve(Eigen::Matrix<double, K, K - 1> A, Eigen::Matrix<double, K, 1> b,
                                VecT* x) {
    constexpr int C = K - 1;
    double cs[C], nmax = 0;
    for (int j = 0; j < C; ++j) {
      cs[j] = A.col(j).norm();
      if (!std::isfinite(cs[j])) return false;
      nmax = std::max(nmax, cs[j]);
    }
    for (int j = 0; j < C; ++j) {
      if (!(cs[j] > kRankTol * nmax)) return false;
      cs[j] = 1.0 / cs[j];
      A.col(j) *= cs[j];
    }
    double rmax = 0, rmin = std::numeric_limits<double>::infinity();
    for (int j = 0; j < C; ++j) {
      double sig = 0;
      for (int i = j + 1; i < K; ++i) sig += A(i, j) * A(i, j);
      const double x0 = A(j, j);
      const double alpha = std::sqrt(x0 * x0 + sig);
      if (!(alpha > 0)) return false;
      const double beta = -std::copysign(alpha, x0);  // H a_j = beta e_j
      const double u0 = x0 - beta;
      const double g = 1.0 / (beta * u0);  // H = I - g u u^T, u = (u0, a_{j+1..}): 2 / u^T u = -g
      for (int c = j + 1; c < C; ++c) {
        double w = u0 * A(j, c);
        for (int i = j + 1; i < K; ++i) w += A(i, j) * A(i, c);
        w *= g;
        A(j, c) += w * u0;
        for (int i = j + 1; i < K; ++i) A(i, c) += w * A(i, j);
      }
      double w = u0 * b(j);
      for (int i = j + 1; i < K; ++i) w += A(i, j) * b(i);
      w *= g;
      b(j) += w * u0;
      for (int i = j + 1; i < K; ++i) b(i) += w * A(i, j);
      A(j, j) = beta;
      rmax = std::max(rmax, alpha);
      rmin = std::min(rmin, alpha);
    }
    if (!(rmin > kRankTol * rmax)) return false;
    for (int j = C - 1; j >= 0; --j) {  // R y = (Q^T b)_{0..C-1}, theta = diag(cs) y
      double r = b(j);
      for (int c = j + 1; c < C; ++c) r -= A(j, c) * (*x)(c);
      (*x)(j) = r / A(j, j);
    }
    for (int j = 0; j < C; ++j) (*x)(j) *= cs[j];
    return x->allFinite();
  }

  template <int R>
  static bool solve_recovery_rows(const Prepared& P, double tau, double damping, VecT* theta) {
    Eigen::Matrix<double, R, K - 1> Mr;
    Eigen::Matrix<double, R, 1> b;
    recovery_rows<R>(P, tau, &Mr, &b);
    if constexpr (R == K) {
      if (damping <= 0) return householder_solve(Mr, b, theta);
    }
    Eigen::ColPivHouseholderQR<Eigen::Matrix<double, R, K - 1>> qr(Mr);
    qr.setThreshold(kRankTol);
    if (qr.rank() < K - 1) return false;
    if (damping <= 0) {
      *theta = qr.solve(b);
    } else {
      Eigen::Matrix<double, K - 1, K - 1> H = Mr.transpose() * Mr;
      const double mean_diag = H.trace() / (K - 1);
      for (int j = 1; j < K - 1; ++j) H(j, j) += damping * mean_diag;
      *theta = H.ldlt().solve(Mr.transpose() * b);
    }
    return theta->allFinite();
  }

  // Linear recovery of theta at tau (Sec. 4.4, eqs. (18)-(19)).
  static bool solve_recovery(const Prepared& P, double tau, double damping, VecT* theta) {
    if (P.pts.size() == K) return solve_recovery_rows<K>(P, tau, damping, theta);
    return solve_recovery_rows<Eigen::Dynamic>(P, tau, damping, theta);
  }

  // Residual e_i and, optionally, its derivatives (d e_i / d tau, d e_i / d theta).
  static double residual(const Point& p, double tau, const VecT& th, double* de_dtau,
                         VecT* de_dth) {
    double ipw[n + 2];
    ipw[0] = 1.0;
    const double id = 1.0 / (p.z + tau);
    for (int e = 1; e <= n + 1; ++e) ipw[e] = ipw[e - 1] * id;
    double e = p.c[K - 1], de = 0;
    for (int j = 0; j < K - 1; ++j) {
      const int ex = MC - deg(j);  // residual term c_j d^-ex theta_j
      const double v = p.c[j] * ipw[ex];
      e += v * th(j);
      if (de_dth) {
        (*de_dth)(j) = v;
        if (ex != 0) de -= ex * p.c[j] * ipw[ex + 1] * th(j);
      }
    }
    if (de_dtau) *de_dtau = de;
    return e;
  }

  static double cost_at(const Prepared& P, double tau, const VecT& th) {
    double c = 0;
    for (int i = 0; i < P.pts.size(); ++i) {
      const double e = residual(P.pts[i], tau, th, nullptr, nullptr);
      c += e * e;
    }
    return c;
  }

  // Minimal sample (N = K, undamped): the K residual equations e_i(tau, theta) = 0 in the K
  // unknowns are square, so Newton's method solves them directly with a K x K LU of the Jacobian
  // (no normal equations, whose squared condition number costs digits on D(3,3)), starting from
  // the recovery (18) at the root. It recovers the digits the root lost in the monomial-basis
  // polynomial or the eigenvalue solver, and it is a certificate: a root of the minimal problem
  // solves the K equations to rounding level, so a root whose residual stays above kRootTol
  // (relative to the RMS image radius) is spurious (a near-real complex pair accepted by the
  // imaginary-part tolerance, or an inaccurate eigenvalue) and is rejected (returns false).
  // The tolerance is loose on purpose: on an ill-conditioned sample (D(3,3) near a trade-off of
  // numerator and denominator) the true root converges slowly, and a reprojection of 1e-6 of
  // the RMS image radius (~1e-3 px) still certifies a solution of the sample.
  static constexpr double kRootTol = 1e-6;
  static constexpr int kNewtonIterations = 4;
  static bool newton_minimal(const Prepared& P, double* tau, VecT* theta) {
    if (!solve_recovery(P, *tau, 0.0, theta)) return false;
    double scale2 = 0;
    for (int i = 0; i < K; ++i) scale2 += P.pts[i].c[K - 1] * P.pts[i].c[K - 1];
    const double exact = kExactRms * kExactRms * scale2, accept = kRootTol * kRootTol * scale2;
    double cost = cost_at(P, *tau, *theta);
    for (int it = 0; it < kNewtonIterations && cost > exact; ++it) {
      MatK J;
      VecK e;
      for (int i = 0; i < K; ++i) {
        double dt;
        VecT dth;
        e(i) = residual(P.pts[i], *tau, *theta, &dt, &dth);
        J(i, 0) = dt;
        J.row(i).template tail<K - 1>() = dth.transpose();
      }
      const VecK delta = -Eigen::PartialPivLU<MatK>(J).solve(e);
      if (!delta.allFinite()) break;
      const double tn = *tau + delta(0);
      const VecT thn = *theta + delta.template tail<K - 1>();
      const double cn = cost_at(P, tn, thn);
      if (!(cn <= cost)) break;
      *tau = tn;
      *theta = thn;
      cost = cn;
      if (std::abs(delta(0)) < 1e-12 * std::max(1.0, std::abs(tn))) break;
    }
    if (cost > accept) return false;
    // The residual is the radial reprojection error times the denominator of the distortion
    // at the point, 1 + sum_k lambda_k r^2k (eq. (16)); near a pole of the model a small residual
    // still reprojects badly, so the test is on the reprojection error itself.
    double ipw[n + 1];
    for (int i = 0; i < K; ++i) {
      const Point& p = P.pts[i];
      ipw[0] = 1.0;
      const double id = 1.0 / (p.z + *tau);
      for (int e = 1; e <= n; ++e) ipw[e] = ipw[e - 1] * id;
      double den = p.c[K - 1];
      for (int j = 1; j <= ND; ++j) den += p.c[j] * ipw[MC - deg(j)] * (*theta)(j);
      const double e = residual(p, *tau, *theta, nullptr, nullptr);
      if (!(std::abs(e) * p.c[K - 1] <= kRootTol * std::sqrt(scale2 / K) * std::abs(den)))
        return false;
    }
    return true;
  }

  // Gauss-Newton on (tau, theta) over all points (radial_upgrade.cc's polish). A minimal sample
  // whose residuals are already at rounding level (|e| RMS below kExactRms, e.g. a PEP root) is
  // left as it is: returns true with *theta_out = the recovery at the unchanged *tau. Otherwise
  // returns false (the caller recovers theta at the polished tau).
  static constexpr double kExactRms = 1e-12;
  static bool polish(const Prepared& P, double damping, int iters, double* tau,
                     VecT* theta_out = nullptr) {
    VecT theta;
    if (!solve_recovery(P, *tau, damping, &theta)) return false;
    const int N = P.pts.size();
    double cost = cost_at(P, *tau, theta);
    if (theta_out && N == K && cost <= kExactRms * kExactRms * N) {
      *theta_out = theta;
      return true;
    }
    for (int it = 0; it < iters; ++it) {
      MatK H = MatK::Zero();
      VecK g = VecK::Zero();
      VecK J;
      for (int i = 0; i < N; ++i) {
        double dt;
        VecT dth;
        const double e = residual(P.pts[i], *tau, theta, &dt, &dth);
        J(0) = dt;
        J.template tail<K - 1>() = dth;
        H.template selfadjointView<Eigen::Lower>().rankUpdate(J);
        g += e * J;
      }
      H.template triangularView<Eigen::StrictlyUpper>() = H.transpose();
      if (damping > 0) {
        const double mean_diag = H.template bottomRightCorner<K - 1, K - 1>().trace() / (K - 1);
        for (int j = 2; j < K; ++j) {
          H(j, j) += damping * mean_diag;
          g(j) += damping * mean_diag * theta(j - 1);
        }
      }
      const VecK delta = -H.ldlt().solve(g);
      if (!delta.allFinite()) return false;
      const double tn = *tau + delta(0);
      const VecT thn = theta + delta.template tail<K - 1>();
      const double cn = cost_at(P, tn, thn);
      if (!(cn <= cost)) return false;
      const bool done = std::abs(delta(0)) < 1e-15 * std::max(1.0, std::abs(*tau));
      *tau = tn;
      theta = thn;
      cost = cn;
      if (done) return false;
    }
    return false;
  }

  static bool finish(const Prepared& P, const RadialPose1D& pose, double tau, const VecT& theta,
                     RadialCamera* cam) {
    if (!(tau + P.zmin > 0)) return false;  // some point behind the camera
    const double f = theta(0);
    if (!(f > 0) || !std::isfinite(f)) return false;
    cam->R = pose.R;
    cam->t << pose.t, P.sigma * tau - P.zbar;
    cam->f = f;
    cam->model = M;
    cam->lambda.resize(ND);
    cam->mu.resize(NP);
    if constexpr (kUndist) {  // lambda'_k = lambda_k / f^(2k-1), mu'_k = mu_k / f^2k
      double fp = 1.0 / f;
      for (int k = 1; k <= ND; ++k) {
        fp *= f * f;
        cam->lambda[k - 1] = theta(k) * fp;
      }
      fp = 1.0;
      for (int k = 1; k <= NP; ++k) {
        fp *= f * f;
        cam->mu[k - 1] = theta(ND + k) * fp;
      }
    } else {  // mu'_k = f mu_k
      for (int k = 1; k <= ND; ++k) cam->lambda[k - 1] = theta(k);
      for (int k = 1; k <= NP; ++k) cam->mu[k - 1] = theta(ND + k) / f;
    }
    return true;
  }

  // A_k of A(t) = sum_k t^k A_k from the minimal sample, or compressed to K rows (N > K).
  static void hidden_matrices(const Prepared& P, Hidden* A) {
    const int N = P.pts.size();
    auto row = [&](const Point& p, auto&& put) {
      double zp[n + 1];
      zp[0] = 1.0;
      for (int e = 1; e <= n; ++e) zp[e] = zp[e - 1] * p.z;
      for (int j = 0; j < K; ++j) {  // c_j (z + t)^m = c_j sum_k binom(m, k) z^(m-k) t^k
        const int m = deg(j);
        double binom = 1.0;
        for (int k = 0; k <= m; ++k) {
          put(k, j, p.c[j] * binom * zp[m - k]);
          binom = binom * (m - k) / (k + 1);
        }
      }
    };
    for (int k = 0; k <= n; ++k) (*A)[k].setZero();
    if (N == K) {
      for (int i = 0; i < K; ++i) row(P.pts[i], [&](int k, int j, double v) { (*A)[k](i, j) = v; });
      return;
    }
    // U_K^T S = Sigma_K V_K^T with V, Sigma^2 the eigenvectors / eigenvalues of the Gram matrix
    // S^T S = sum_i s_i s_i^T (W x W, accumulated row by row without forming S: N W^2 / 2
    // flops instead of the 2 N W^2 of a QR of S, and a symmetric tridiagonal eigensolver instead
    // of a Jacobi SVD). Only the K dominant directions are kept, which the Gram matrix resolves
    // to ~ eps sigma_1^2 / sigma_K^2; the roots are then polished on all N equations (polish),
    // so this only affects the starting points. (D(3,3), whose compressed system is too poorly
    // conditioned for this, uses the runtime-sized SVD compression of radial_upgrade.cc.)
    // Only the coefficients (k, j) with k <= deg(j) can be nonzero: S has kDetDegree + K
    // structurally nonzero columns out of K (n + 1) (e.g. D(3,0): 24 of 40), packed column by
    // column at cs[j] + k, which shrinks the eigenproblem (cubic cost) without changing it.
    constexpr int W = kDetDegree + K;
    int cs[K];
    for (int j = 0, c = 0; j < K; c += deg(j) + 1, ++j) cs[j] = c;
    using MatW = Eigen::Matrix<double, W, W>;
    MatW G = MatW::Zero();
    Eigen::Matrix<double, W, 1> srow;
    for (int i = 0; i < N; ++i) {
      row(P.pts[i], [&](int k, int j, double v) { srow(cs[j] + k) = v; });  // fills all W
      G.template selfadjointView<Eigen::Lower>().rankUpdate(srow);
    }
    Eigen::SelfAdjointEigenSolver<MatW> es(G);  // reads the lower triangle; ascending
    for (int r = 0; r < K; ++r) {
      const int c = W - 1 - r;
      const double sv = std::sqrt(std::max(es.eigenvalues()(c), 0.0));
      for (int j = 0; j < K; ++j)
        for (int k = 0; k <= deg(j); ++k) (*A)[k](r, j) = sv * es.eigenvectors()(cs[j] + k, c);
    }
  }

  // Roots of det A(t) (eq. (13)) in the cheirality interval, via Sturm sequences.
  static int det_roots(const Prepared& P, const Hidden& A, double* roots) {
    constexpr int D = kDetDegree;
    int jn[Q > 0 ? Q : 1], jc[kConst > 0 ? kConst : 1];
    {
      int a = 0, b = 0;
      for (int j = 0; j < K; ++j) {
        if (deg(j) == 0)
          jc[b++] = j;
        else
          jn[a++] = j;
      }
    }
    Eigen::Matrix<double, Q, K> W2;
    if constexpr (kConst > 0) {
      Eigen::Matrix<double, K, kConst> C;
      for (int c = 0; c < kConst; ++c) C.col(c) = A[0].col(jc[c]);
      Eigen::ColPivHouseholderQR<Eigen::Matrix<double, K, kConst>> qr(C);
      qr.setThreshold(kRankTol);
      if (qr.rank() < kConst) return 0;
      const MatK Qm = qr.householderQ();
      W2 = Qm.template rightCols<Q>().transpose();
    } else {
      W2.setIdentity();
    }
    // E[r][c]: polynomial (ascending) of degree deg(jn[c]).
    double E[Q][Q][n + 1];
    int cd[Q];
    double colscale[Q];
    for (int c = 0; c < Q; ++c) {
      cd[c] = deg(jn[c]);
      colscale[c] = 0;
      for (int k = 0; k <= cd[c]; ++k) {
        const Eigen::Matrix<double, Q, 1> v = W2 * A[k].col(jn[c]);
        for (int r = 0; r < Q; ++r) {
          E[r][c][k] = v(r);
          colscale[c] += v(r) * v(r);
        }
      }
    }
    double det[D + 1];
    static_assert(Q >= 1 && Q <= 4, "Laplace expansion of the det polynomial: Q <= 4");
    const int dd = poly_det(E, cd, 0, (1u << Q) - 1, det);
    double hadamard = 1.0;
    for (int c = 0; c < Q; ++c) hadamard *= std::sqrt(colscale[c]);
    double pmax = 0;
    for (int k = 0; k <= dd; ++k) pmax = std::max(pmax, std::abs(det[k]));
    if (!(pmax > kZeroPolyTol * hadamard)) return 0;  // identically zero: degenerate sample
    double hi_first[D + 1];
    for (int k = 0; k <= dd; ++k) hi_first[k] = det[dd - k];
    return sturm_real_roots(hi_first, dd, -P.zmin, std::numeric_limits<double>::infinity(), roots);
  }

  // det of the polynomial matrix E restricted to rows [row, Q) and the columns in mask (Laplace
  // along the first row); writes the ascending coefficients, returns the degree.
  static int poly_det(const double (&E)[Q][Q][n + 1], const int* cd, int row, unsigned mask,
                      double* out) {
    if (row == Q - 1) {
      for (int c = 0; c < Q; ++c)
        if (mask & (1u << c)) {
          for (int k = 0; k <= cd[c]; ++k) out[k] = E[row][c][k];
          return cd[c];
        }
      out[0] = 0;
      return 0;
    }
    int total = 0;
    for (int c = 0; c < Q; ++c)
      if (mask & (1u << c)) total += cd[c];
    for (int k = 0; k <= total; ++k) out[k] = 0;
    double sign = 1.0;
    double minor[kDetDegree + 1];
    for (int c = 0; c < Q; ++c) {
      if (!(mask & (1u << c))) continue;
      const int dm = poly_det(E, cd, row + 1, mask & ~(1u << c), minor);
      for (int a = 0; a <= cd[c]; ++a) {
        const double ea = sign * E[row][c][a];
        if (ea == 0) continue;
        for (int b = 0; b <= dm; ++b) out[a + b] += ea * minor[b];
      }
      sign = -sign;
    }
    return total;
  }

  // Polishes, deduplicates and recovers the cameras of the candidate roots.
  static int finish_roots(const Prepared& P, const RadialPose1D& pose, double* roots, int nr,
                          const UpgradeOptions& opt, CameraSink* sink) {
    const int N = P.pts.size();
    int kept = 0;
    for (int r = 0; r < nr; ++r) {
      double tau = roots[r];
      VecT theta;
      bool have_theta = false;
      // Non-minimal: Gauss-Newton over all points. Minimal: Newton on the square system, which
      // recovers digits lost in the monomial-basis polynomial (high degree for D models).
      if (opt.polish_iterations > 0 && N == K && !kUndist && opt.damping <= 0) {
        if (!newton_minimal(P, &tau, &theta)) continue;  // not a root of the minimal problem
        have_theta = true;
      } else if (opt.polish_iterations > 0 && (N > K || !kUndist)) {
        have_theta = polish(P, opt.damping, N > K ? opt.polish_iterations : 2, &tau, &theta);
      }
      bool dup = false;  // polishing can merge roots
      for (int q2 = 0; q2 < kept && !dup; ++q2)
        dup = std::abs(roots[q2] - tau) <= 1e-10 * std::max(1.0, std::abs(tau));
      if (dup) continue;
      roots[kept++] = tau;
      if (!have_theta && !solve_recovery(P, tau, opt.damping, &theta)) continue;
      if (finish(P, pose, tau, theta, sink->slot())) sink->commit();
    }
    return kept;
  }

  static int solve(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                   std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
    CameraSink sink(out);
    Prepared P;
    if (!prepare(x, X, pose, &P) || P.pts.size() < K) return sink.finish();
    if constexpr (kUndist && NP == 0) {
      // U(0, ND), minimal: eq. (11) is linear in (t3, f, lambda'), a square K x K system (the
      // same unique solution as the hidden-variable route, whose det polynomial is linear).
      if (P.pts.size() == K) {
        MatK Am;
        VecK b;
        for (int i = 0; i < K; ++i) {
          const Point& p = P.pts[i];
          Am(i, 0) = p.c[K - 1];  // s tau
          for (int j = 0; j < K - 1; ++j) Am(i, 1 + j) = p.c[j];
          b(i) = -p.c[K - 1] * p.z;
        }
        // Columns scaled to unit norm; LU pivots below kRankTol of the largest: rank deficient.
        VecK cs;
        for (int j = 0; j < K; ++j) {
          const double nj = Am.col(j).norm();
          if (!(nj > 0)) return sink.finish();
          cs(j) = 1.0 / nj;
          Am.col(j) *= cs(j);
        }
        const Eigen::PartialPivLU<MatK> lu(Am);
        const VecK piv = lu.matrixLU().diagonal().cwiseAbs();
        if (!(piv.minCoeff() > kRankTol * piv.maxCoeff())) return sink.finish();
        const VecK sol = cs.cwiseProduct(lu.solve(b));
        if (sol.allFinite() && finish(P, pose, sol(0), sol.template tail<K - 1>(), sink.slot()))
          sink.commit();
        return sink.finish();
      }
    }
    Hidden A;
    hidden_matrices(P, &A);
    double roots[kDetDegree > 0 ? kDetDegree : 1];
    const int nr = det_roots(P, A, roots);
    finish_roots(P, pose, roots, nr, opt, &sink);
    return sink.finish();
  }

  // The PEP route (14) (solvers/pep.h) on the same (compressed) K x K system.
  static int solve_pep(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                       std::vector<RadialCamera>* out, const UpgradeOptions& opt) {
    CameraSink sink(out);
    Prepared P;
    if (!prepare(x, X, pose, &P) || P.pts.size() < K) return sink.finish();
    Hidden A;
    hidden_matrices(P, &A);
    PepOptions popt;
    popt.imag_tol = opt.pep_imag_tol;
    popt.t_min = -P.zmin - 0.05 * std::max(1.0, std::abs(P.zmin));  // polishing may move roots
    popt.compute_vectors = false;
    popt.balance = false;  // see PepOptions::balance
    std::vector<Eigen::MatrixXd> Ad(A.begin(), A.end());
    std::vector<double> roots;
    solve_pep_real(Ad, &roots, nullptr, popt);
    const int nr = static_cast<int>(roots.size());
    finish_roots(P, pose, roots.data(), nr, opt, &sink);
    return sink.finish();
  }
};

}  // namespace radsfm::radial::fixed

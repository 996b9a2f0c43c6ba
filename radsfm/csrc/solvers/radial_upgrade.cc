#include "solvers/radial_upgrade.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "misc/sturm.h"
#include "solvers/pep.h"
#include "solvers/radial_upgrade_prepare.h"

namespace radsfm::radial {
namespace {

using namespace upgrade_tol;

using Poly = std::vector<double>;  // ascending coefficients

inline double ipow(double x, int e) {
  if (e < 0) return 1.0 / ipow(x, -e);
  double r = 1.0;
  while (e > 0) {
    if (e & 1) r *= x;
    x *= x;
    e >>= 1;
  }
  return r;
}

struct PointData {
  double s, beta, rho, z;  // beta, rho, z normalised: z -> (z - z_bar) / sigma
};

struct Prepared {
  std::vector<PointData> pts;  // points with |x| > 0
  double zmin = 0;             // min normalised z over all points (cheirality)
  double zbar = 0, sigma = 1;
};

// The shared preparation (radial_upgrade_prepare.h), keeping (s, beta, rho, z) per point.
bool prepare(const Points2D& x, const Points3D& X, const RadialPose1D& pose, Prepared* P) {
  P->pts.clear();
  UpgradeFrame F;
  const bool ok =
      prepare_upgrade_points(x, X, pose, &F,
                             [&](double s, double beta, const Eigen::Vector2d& q, double z) {
                               P->pts.push_back({s, beta, q.norm(), z});
                             });
  P->zmin = F.zmin;
  P->zbar = F.zbar;
  P->sigma = F.sigma;
  return ok;
}

// Column layout: [f, lambda_1..nd, mu_1..np, const]; exponent of d per column.
struct Layout {
  RadialModel model;
  int np, nd, K, n;
  std::vector<int> m;
};

Layout make_layout(RadialModel model, int np, int nd) {
  Layout L{model, np, nd, 2 + np + nd, 0, {}};
  L.m.resize(L.K);
  if (model == RadialModel::kUndistortion) {
    L.n = 1;
    L.m[0] = 0;
    for (int k = 1; k <= nd; ++k) L.m[k] = 0;
    for (int k = 1; k <= np; ++k) L.m[nd + k] = 1;
    L.m[L.K - 1] = 1;
  } else {
    L.n = std::max(2 * np + 1, 2 * nd);
    L.m[0] = L.n - 1;
    for (int k = 1; k <= nd; ++k) L.m[k] = L.n - 2 * k;
    for (int k = 1; k <= np; ++k) L.m[nd + k] = L.n - 1 - 2 * k;
    L.m[L.K - 1] = L.n;
  }
  return L;
}

// Point coefficient c_ij of column j (the equation is sum_j c_ij d^m_j theta_j = 0, theta_K = 1).
inline double coef(const Layout& L, const PointData& p, int j) {
  if (j == L.K - 1) return p.s;
  if (j == 0) return -p.beta;
  if (L.model == RadialModel::kUndistortion) {
    if (j <= L.nd) return -p.beta * ipow(p.s, 2 * j);
    const int k = j - L.nd;
    return ipow(p.s, 2 * k + 1);
  }
  if (j <= L.nd) return p.s * ipow(p.rho, 2 * j);
  const int k = j - L.nd;
  return -p.beta * ipow(p.rho, 2 * k);
}

// det of a q x q matrix of polynomials (row-major in `E`), Laplace along the first free row.
Poly poly_mul(const Poly& a, const Poly& b) {
  Poly r(a.size() + b.size() - 1, 0.0);
  for (size_t i = 0; i < a.size(); ++i)
    for (size_t j = 0; j < b.size(); ++j) r[i + j] += a[i] * b[j];
  return r;
}
void poly_axpy(double s, const Poly& a, Poly* r) {
  if (r->size() < a.size()) r->resize(a.size(), 0.0);
  for (size_t i = 0; i < a.size(); ++i) (*r)[i] += s * a[i];
}
Poly poly_det(const std::vector<Poly>& E, int q, int row, unsigned colmask) {
  if (row == q - 1) {
    for (int c = 0; c < q; ++c)
      if (colmask & (1u << c)) return E[row * q + c];
    return Poly{0.0};
  }
  Poly acc{0.0};
  double sign = 1.0;
  for (int c = 0; c < q; ++c) {
    if (!(colmask & (1u << c))) continue;
    const Poly minor = poly_det(E, q, row + 1, colmask & ~(1u << c));
    poly_axpy(sign, poly_mul(E[row * q + c], minor), &acc);
    sign = -sign;
  }
  return acc;
}

// Residual rows of the recovery problem at t3 = tau (normalised): e_i = M_i theta - b_i.
void recovery_system(const Layout& L, const Prepared& P, double tau, Eigen::MatrixXd* M,
                     Eigen::VectorXd* b) {
  const int N = static_cast<int>(P.pts.size());
  M->resize(N, L.K - 1);
  b->resize(N);
  const int mc = L.m[L.K - 1];
  for (int i = 0; i < N; ++i) {
    const PointData& p = P.pts[i];
    const double d = p.z + tau;
    for (int j = 0; j < L.K - 1; ++j) (*M)(i, j) = coef(L, p, j) * ipow(d, L.m[j] - mc);
    (*b)(i) = -coef(L, p, L.K - 1);
  }
}

bool solve_recovery(const Layout& L, const Prepared& P, double tau, double damping,
                    Eigen::VectorXd* theta) {
  Eigen::MatrixXd M;
  Eigen::VectorXd b;
  recovery_system(L, P, tau, &M, &b);
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(M);
  qr.setThreshold(kRankTol);
  if (qr.rank() < L.K - 1) return false;
  if (damping <= 0) {
    *theta = qr.solve(b);
  } else {
    Eigen::MatrixXd H = M.transpose() * M;
    const double mean_diag = H.trace() / H.rows();
    for (int j = 1; j < L.K - 1; ++j) H(j, j) += damping * mean_diag;
    *theta = H.ldlt().solve(M.transpose() * b);
  }
  return theta->allFinite();
}

// Gauss-Newton on (tau, theta) over all points (non-minimal samples).
void polish(const Layout& L, const Prepared& P, double damping, int iters, double* tau) {
  Eigen::VectorXd theta;
  if (!solve_recovery(L, P, *tau, damping, &theta)) return;
  const int N = static_cast<int>(P.pts.size()), K = L.K;
  const int mc = L.m[K - 1];
  auto cost_at = [&](double t, const Eigen::VectorXd& th) {
    double c = 0;
    for (int i = 0; i < N; ++i) {
      const PointData& p = P.pts[i];
      const double d = p.z + t;
      double e = coef(L, p, K - 1);
      for (int j = 0; j < K - 1; ++j) e += coef(L, p, j) * ipow(d, L.m[j] - mc) * th(j);
      c += e * e;
    }
    return c;
  };
  double cost = cost_at(*tau, theta);
  for (int it = 0; it < iters; ++it) {
    Eigen::MatrixXd J(N, K);
    Eigen::VectorXd e(N);
    for (int i = 0; i < N; ++i) {
      const PointData& p = P.pts[i];
      const double d = p.z + *tau;
      double ei = coef(L, p, K - 1), de = 0;
      for (int j = 0; j < K - 1; ++j) {
        const double c = coef(L, p, j);
        const int ex = L.m[j] - mc;
        J(i, 1 + j) = c * ipow(d, ex);
        ei += J(i, 1 + j) * theta(j);
        if (ex != 0) de += c * ex * ipow(d, ex - 1) * theta(j);
      }
      J(i, 0) = de;
      e(i) = ei;
    }
    Eigen::MatrixXd H = J.transpose() * J;
    Eigen::VectorXd g = J.transpose() * e;
    if (damping > 0) {
      const double mean_diag = H.block(1, 1, K - 1, K - 1).trace() / (K - 1);
      for (int j = 2; j < K; ++j) {
        H(j, j) += damping * mean_diag;
        g(j) += damping * mean_diag * theta(j - 1);
      }
    }
    const Eigen::VectorXd delta = -H.ldlt().solve(g);
    if (!delta.allFinite()) return;
    const double tn = *tau + delta(0);
    const Eigen::VectorXd thn = theta + delta.tail(K - 1);
    const double cn = cost_at(tn, thn);
    if (!(cn <= cost)) return;
    const bool done = std::abs(delta(0)) < 1e-15 * std::max(1.0, std::abs(*tau));
    *tau = tn;
    theta = thn;
    cost = cn;
    if (done) return;
  }
}

bool finish(const Layout& L, const Prepared& P, const RadialPose1D& pose, double tau,
            const Eigen::VectorXd& theta, RadialCamera* cam) {
  if (!(tau + P.zmin > 0)) return false;  // some point behind the camera
  const double f = theta(0);
  if (!(f > 0) || !std::isfinite(f)) return false;
  cam->R = pose.R;
  cam->t << pose.t, P.sigma * tau - P.zbar;
  cam->f = f;
  cam->model = L.model;
  cam->lambda.assign(L.nd, 0.0);
  cam->mu.assign(L.np, 0.0);
  for (int k = 1; k <= L.nd; ++k) {
    const double v = theta(k);
    cam->lambda[k - 1] = L.model == RadialModel::kUndistortion ? v * std::pow(f, 2 * k - 1) : v;
  }
  for (int k = 1; k <= L.np; ++k) {
    const double v = theta(L.nd + k);
    cam->mu[k - 1] = L.model == RadialModel::kUndistortion ? v * std::pow(f, 2 * k) : v / f;
  }
  return true;
}

// A(t) = sum_k t^k A_k (N x K, t = normalised t3); compressed to K x K rows spanning the dominant
// row combinations when N > K.
void build_hidden_matrices(const Layout& L, const Prepared& P, std::vector<Eigen::MatrixXd>* Aout) {
  const int N = static_cast<int>(P.pts.size()), K = L.K, n = L.n;
  std::vector<Eigen::MatrixXd>& A = *Aout;
  A.assign(n + 1, Eigen::MatrixXd::Zero(N, K));
  for (int i = 0; i < N; ++i) {
    const double z = P.pts[i].z;
    for (int j = 0; j < K; ++j) {
      const double c = coef(L, P.pts[i], j);
      const int m = L.m[j];
      double binom = 1.0;
      for (int k = 0; k <= m; ++k) {
        A[k](i, j) += c * binom * ipow(z, m - k);
        binom = binom * (m - k) / (k + 1);
      }
    }
  }
  if (N > K) {  // compress to K rows spanning the dominant row combinations
    const int C = K * (n + 1);
    Eigen::MatrixXd S(N, C);
    for (int k = 0; k <= n; ++k) S.middleCols(k * K, K) = A[k];
    if (N > C) {
      // Tall S = Q R: the dominant left singular vectors of S are Q U_R (U_R those of the C x C
      // R), so U_K^T A_k = (U_R)_K^T Q^T A_k = (U_R)_K^T R(:, block k): the same compression as
      // the thin SVD of S, at the cost of one Householder QR (the SVD of the tall S dominated the
      // non-minimal D(3,3) upgrade of LO).
      Eigen::HouseholderQR<Eigen::MatrixXd> qr(S);
      const Eigen::MatrixXd R = qr.matrixQR().topRows(C).triangularView<Eigen::Upper>();
      Eigen::JacobiSVD<Eigen::MatrixXd> svd(R, Eigen::ComputeFullU);
      const Eigen::MatrixXd W = svd.matrixU().leftCols(K).transpose();
      for (int k = 0; k <= n; ++k) A[k] = W * R.middleCols(k * K, K);
    } else {
      Eigen::JacobiSVD<Eigen::MatrixXd> svd(S, Eigen::ComputeThinU);
      const Eigen::MatrixXd W = svd.matrixU().leftCols(K).transpose();
      for (int k = 0; k <= n; ++k) A[k] = W * A[k];
    }
  }
}

}  // namespace

bool recover_intrinsics(RadialModel model, int np, int nd, const Points2D& x, const Points3D& X,
                        const RadialPose1D& pose, double t3, double damping, RadialCamera* cam) {
  Prepared P;
  if (!prepare(x, X, pose, &P)) return false;
  const Layout L = make_layout(model, np, nd);
  if (static_cast<int>(P.pts.size()) < L.K - 1) return false;
  const double tau = (t3 + P.zbar) / P.sigma;
  Eigen::VectorXd theta;
  if (!solve_recovery(L, P, tau, damping, &theta)) return false;
  return finish(L, P, pose, tau, theta, cam);
}

int upgrade_rational(RadialModel model, int np, int nd, const Points2D& x, const Points3D& X,
                     const RadialPose1D& pose, std::vector<RadialCamera>* out,
                     const UpgradeOptions& opt) {
  if (opt.use_pep) return upgrade_rational_pep(model, np, nd, x, X, pose, out, opt);
  out->clear();
  const Layout L = make_layout(model, np, nd);
  Prepared P;
  if (!prepare(x, X, pose, &P)) return 0;
  const int N = static_cast<int>(P.pts.size()), K = L.K, n = L.n;
  if (N < K) return 0;

  std::vector<Eigen::MatrixXd> A;
  build_hidden_matrices(L, P, &A);

  // Eliminate the t-independent columns.
  std::vector<int> jc, jn;
  for (int j = 0; j < K; ++j) (L.m[j] == 0 ? jc : jn).push_back(j);
  const int mcst = static_cast<int>(jc.size()), q = K - mcst;
  if (q < 1 || q > 4) return 0;  // unsupported size for the Laplace expansion
  Eigen::MatrixXd W2 = Eigen::MatrixXd::Identity(K, K);
  if (mcst > 0) {
    Eigen::MatrixXd C(K, mcst);
    for (int c = 0; c < mcst; ++c) C.col(c) = A[0].col(jc[c]);
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(C);
    qr.setThreshold(kRankTol);
    if (qr.rank() < mcst) return 0;
    const Eigen::MatrixXd Q = qr.householderQ();
    W2 = Q.rightCols(q).transpose();
  } else {
    W2 = Eigen::MatrixXd::Identity(K, K);
  }
  std::vector<Poly> E(q * q, Poly(n + 1, 0.0));
  std::vector<double> colscale(q, 0.0);
  for (int k = 0; k <= n; ++k) {
    Eigen::MatrixXd Bk(W2.rows(), q);
    for (int c = 0; c < q; ++c) Bk.col(c) = W2 * A[k].col(jn[c]);
    for (int r = 0; r < q; ++r)
      for (int c = 0; c < q; ++c) {
        E[r * q + c][k] = Bk(r, c);
        colscale[c] += Bk(r, c) * Bk(r, c);
      }
  }
  const Poly det = poly_det(E, q, 0, (1u << q) - 1);
  double hadamard = 1.0;
  for (int c = 0; c < q; ++c) hadamard *= std::sqrt(colscale[c]);
  double pmax = 0;
  for (double v : det) pmax = std::max(pmax, std::abs(v));
  if (!(pmax > kZeroPolyTol * hadamard)) return 0;  // identically zero: degenerate sample

  const int deg = static_cast<int>(det.size()) - 1;
  std::vector<double> hi_first(det.rbegin(), det.rend());
  std::vector<double> roots(std::max(deg, 1));
  const int nr = sturm_real_roots(hi_first.data(), deg, -P.zmin,
                                  std::numeric_limits<double>::infinity(), roots.data());
  for (int r = 0; r < nr; ++r) {
    double tau = roots[r];
    // Non-minimal: Gauss-Newton over all points. Minimal: the same iteration is Newton on the
    // square system and recovers digits lost in the monomial-basis polynomial (high degree for D
    // models).
    if (opt.polish_iterations > 0 && (N > K || L.model == RadialModel::kDistortion))
      polish(L, P, opt.damping, N > K ? opt.polish_iterations : 2, &tau);
    bool dup = false;  // polishing can merge roots of the compressed system
    for (int q2 = 0; q2 < r && !dup; ++q2)
      dup = std::abs(roots[q2] - tau) <= 1e-10 * std::max(1.0, std::abs(tau));
    if (dup) continue;
    roots[r] = tau;
    Eigen::VectorXd theta;
    if (!solve_recovery(L, P, tau, opt.damping, &theta)) continue;
    RadialCamera cam;
    if (finish(L, P, pose, tau, theta, &cam)) out->push_back(cam);
  }
  return static_cast<int>(out->size());
}

int upgrade_rational_pep(RadialModel model, int np, int nd, const Points2D& x, const Points3D& X,
                         const RadialPose1D& pose, std::vector<RadialCamera>* out,
                         const UpgradeOptions& opt) {
  out->clear();
  const Layout L = make_layout(model, np, nd);
  Prepared P;
  if (!prepare(x, X, pose, &P)) return 0;
  const int N = static_cast<int>(P.pts.size()), K = L.K;
  if (N < K) return 0;
  std::vector<Eigen::MatrixXd> A;
  build_hidden_matrices(L, P, &A);
  PepOptions popt;
  popt.imag_tol = opt.pep_imag_tol;
  popt.balance = false;                                           // see PepOptions::balance
  popt.t_min = -P.zmin - 0.05 * std::max(1.0, std::abs(P.zmin));  // polishing may move roots in
  popt.compute_vectors = false;
  std::vector<double> roots;
  solve_pep_real(A, &roots, nullptr, popt);
  std::vector<double> kept;
  for (double tau : roots) {
    if (opt.polish_iterations > 0 && (N > K || L.model == RadialModel::kDistortion))
      polish(L, P, opt.damping, N > K ? opt.polish_iterations : 2, &tau);
    bool dup = false;
    for (double t2 : kept) dup = dup || std::abs(t2 - tau) <= 1e-10 * std::max(1.0, std::abs(tau));
    if (dup) continue;
    kept.push_back(tau);
    Eigen::VectorXd theta;
    if (!solve_recovery(L, P, tau, opt.damping, &theta)) continue;
    RadialCamera cam;
    if (finish(L, P, pose, tau, theta, &cam)) out->push_back(cam);
  }
  return static_cast<int>(out->size());
}

}  // namespace radsfm::radial

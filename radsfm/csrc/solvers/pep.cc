#include "solvers/pep.h"

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "misc/hessenberg_eigenvalues.h"

namespace radsfm {
namespace {

constexpr double kRankTol = 1e-10;

Eigen::VectorXd null_vector(const std::vector<Eigen::MatrixXd>& A, double t) {
  Eigen::MatrixXd M = A.back();
  for (int k = static_cast<int>(A.size()) - 2; k >= 0; --k) M = M * t + A[k];  // Horner
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(M, Eigen::ComputeFullV);
  Eigen::VectorXd v = svd.matrixV().col(M.cols() - 1);
  Eigen::Index imax = 0;
  v.cwiseAbs().maxCoeff(&imax);
  if (v(imax) < 0) v = -v;
  return v;
}

}  // namespace

int solve_pep_real(const std::vector<Eigen::MatrixXd>& A, std::vector<double>* t,
                   std::vector<Eigen::VectorXd>* v, const PepOptions& opt, PepStats* stats) {
  t->clear();
  if (v) v->clear();
  if (stats) *stats = PepStats();
  if (A.empty()) return 0;
  const int K = static_cast<int>(A[0].rows());
  if (K == 0 || A[0].cols() != K) return 0;
  for (const auto& Ak : A)
    if (Ak.rows() != K || Ak.cols() != K || !Ak.allFinite()) return 0;
  const int n = static_cast<int>(A.size()) - 1;

  // Column degrees and column norms (over all coefficients).
  std::vector<int> m(K, -1);
  Eigen::VectorXd cn = Eigen::VectorXd::Zero(K);
  for (int j = 0; j < K; ++j)
    for (int k = 0; k <= n; ++k) {
      const double c2 = A[k].col(j).squaredNorm();
      if (c2 > 0) m[j] = k;
      cn(j) += c2;
    }
  for (int j = 0; j < K; ++j) {
    if (m[j] < 0) return 0;  // zero column: every t is a solution
    cn(j) = 1.0 / std::sqrt(cn(j));
  }

  // Scale of t: geometric mean over columns of (|a_lowest| / |a_lead|)^(1/(m - k0)).
  double logc = 0;
  int nc = 0;
  for (int j = 0; j < K; ++j) {
    if (m[j] <= 0) continue;
    int k0 = 0;
    while (A[k0].col(j).squaredNorm() == 0) ++k0;
    if (k0 >= m[j]) continue;
    logc += (std::log(A[k0].col(j).norm()) - std::log(A[m[j]].col(j).norm())) / (m[j] - k0);
    ++nc;
  }
  const double c = nc > 0 ? std::exp(logc / nc) : 1.0;
  std::vector<Eigen::MatrixXd> B(n + 1);
  {
    double ck = 1.0;
    for (int k = 0; k <= n; ++k, ck *= c) B[k] = ck * A[k] * cn.asDiagonal();
  }

  // Deflate the constant columns.
  std::vector<int> jc, jn;
  for (int j = 0; j < K; ++j) (m[j] == 0 ? jc : jn).push_back(j);
  const int q = K - static_cast<int>(jc.size());
  if (q == 0) return 0;  // constant non-singular (or singular) matrix: no isolated eigenvalue
  Eigen::MatrixXd W;     // q x K
  if (!jc.empty()) {
    Eigen::MatrixXd C(K, jc.size());
    for (size_t i = 0; i < jc.size(); ++i) C.col(i) = B[0].col(jc[i]);
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(C);
    qr.setThreshold(kRankTol);
    if (qr.rank() < static_cast<int>(jc.size())) return 0;
    const Eigen::MatrixXd Q = qr.householderQ();
    W = Q.rightCols(q).transpose();
  } else {
    W = Eigen::MatrixXd::Identity(K, K);
  }
  std::vector<Eigen::MatrixXd> P(n + 1, Eigen::MatrixXd(q, q));
  for (int k = 0; k <= n; ++k)
    for (int c2 = 0; c2 < q; ++c2) P[k].col(c2) = W * B[k].col(jn[c2]);
  // Row normalisation.
  Eigen::VectorXd rn = Eigen::VectorXd::Zero(q);
  for (int k = 0; k <= n; ++k) rn += P[k].rowwise().squaredNorm();
  for (int r = 0; r < q; ++r) rn(r) = rn(r) > 0 ? 1.0 / std::sqrt(rn(r)) : 1.0;
  for (int k = 0; k <= n; ++k) P[k] = rn.asDiagonal() * P[k];

  // Linearisation L0 w = s L1 w  (from P0 w + s P1 w = 0 written as L0 w = s L1 w with L1 = -P1).
  std::vector<int> off(q + 1, 0), mm(q);
  for (int i = 0; i < q; ++i) {
    mm[i] = m[jn[i]];
    off[i + 1] = off[i] + mm[i];
  }
  const int S = off[q];
  if (stats) stats->size = S;
  // L0 / L1 are formed only for the fallback paths; the fast path needs the top q rows of L0.
  Eigen::MatrixXd L0top = Eigen::MatrixXd::Zero(q, S);
  for (int i = 0; i < q; ++i)
    for (int k = 0; k < mm[i]; ++k) L0top.col(off[i] + k) = P[k].col(i);
  auto pencil = [&](Eigen::MatrixXd* L0, Eigen::MatrixXd* L1) {
    L0->setZero(S, S);
    L1->setZero(S, S);
    L0->topRows(q) = L0top;
    for (int i = 0; i < q; ++i) L1->block(0, off[i] + mm[i] - 1, q, 1) = -P[mm[i]].col(i);
    int row = q;
    for (int i = 0; i < q; ++i)
      for (int k = 0; k + 1 < mm[i]; ++k, ++row) {
        (*L1)(row, off[i] + k) = 1.0;  // s w_k = w_{k+1}
        (*L0)(row, off[i] + k + 1) = 1.0;
      }
  };

  std::vector<double> ts;
  auto accept = [&](double re, double im) {
    const double tt = c * re;
    if (!std::isfinite(tt)) return;
    if (std::abs(c * im) > opt.imag_tol * std::max(1.0, std::abs(tt))) return;
    if (!(tt > opt.t_min && tt <= opt.t_max)) return;
    ts.push_back(tt);
  };
  // Fast path. L1 is, up to a permutation, diag(-Lead, I) with Lead = [P_{m_i}(:, i)]_i the
  // column-wise leading coefficients, so L1^-1 L0 is the block companion matrix: shift rows
  // t w_{i,k} = w_{i,k+1}, and rows t w_{i,m_i-1} = -(Lead^-1 L0top w)_i. It is formed with a
  // q x q LU, balanced (misc/hessenberg_eigenvalues.h), reduced to Hessenberg form and its
  // eigenvalues found by Francis QR restricted to the active window (eigenvalues only).
  Eigen::MatrixXd Lead(q, q);
  for (int i = 0; i < q; ++i) Lead.col(i) = P[mm[i]].col(i);
  Eigen::PartialPivLU<Eigen::MatrixXd> lu1(Lead);
  if (lu1.rcond() > opt.rcond_tol) {
    if (stats) stats->path = 0;
    const Eigen::MatrixXd top = -lu1.solve(L0top);
    // The transpose of the companion matrix, with the blocks in decreasing degree: its shift
    // entries t w_{i,k} = w_{i,k+1} are on the subdiagonal, and only the q columns of the dense
    // rows have entries below it. The first dense column comes after the largest block, so the
    // Householder reduction to Hessenberg form starts there (D(3,3): at column 6 of 28).
    std::vector<int> ord(q), pos(q + 1, 0);
    for (int i = 0; i < q; ++i) ord[i] = i;
    std::stable_sort(ord.begin(), ord.end(), [&](int a, int b) { return mm[a] > mm[b]; });
    for (int r = 0; r < q; ++r) pos[r + 1] = pos[r] + mm[ord[r]];
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(S, S);  // H = P M^T P^T
    for (int r = 0; r < q; ++r) {
      const int i = ord[r];
      for (int k = 0; k + 1 < mm[i]; ++k) H(pos[r] + k + 1, pos[r] + k) = 1.0;
      for (int r2 = 0; r2 < q; ++r2) {
        const int i2 = ord[r2];
        for (int k = 0; k < mm[i2]; ++k) H(pos[r2] + k, pos[r] + mm[i] - 1) = top(i, off[i2] + k);
      }
    }
    if (opt.balance) balance_matrix(H);
    hessenberg_reduce(H);
    Eigen::VectorXd re(S), im(S);
    if (hessenberg_eigenvalues(H, re.data(), im.data())) {
      for (int i = 0; i < S; ++i) accept(re(i), im(i));
    } else {  // no convergence (not seen in practice): the full real Schur route
      Eigen::MatrixXd M = Eigen::MatrixXd::Zero(S, S);
      for (int i = 0; i < q; ++i) {
        for (int k = 0; k + 1 < mm[i]; ++k) M(off[i] + k, off[i] + k + 1) = 1.0;
        M.row(off[i] + mm[i] - 1) = top.row(i);
      }
      Eigen::EigenSolver<Eigen::MatrixXd> es(M, false);
      if (es.info() != Eigen::Success) return 0;
      const Eigen::VectorXcd ev = es.eigenvalues();
      for (int i = 0; i < S; ++i) accept(ev(i).real(), ev(i).imag());
    }
  } else {
    Eigen::MatrixXd L0, L1;
    pencil(&L0, &L1);
    Eigen::PartialPivLU<Eigen::MatrixXd> lu0(L0);
    if (lu0.rcond() > opt.rcond_tol) {
      if (stats) stats->path = 1;
      const Eigen::MatrixXd M = lu0.solve(L1);
      Eigen::EigenSolver<Eigen::MatrixXd> es(M, false);
      if (es.info() != Eigen::Success) return 0;
      const Eigen::VectorXcd ev = es.eigenvalues();
      const double mscale = std::max(1e-300, ev.cwiseAbs().maxCoeff());
      for (int i = 0; i < S; ++i) {
        const std::complex<double> mu = ev(i);
        if (std::abs(mu) <= 1e-13 * mscale) continue;  // infinite eigenvalue
        const std::complex<double> s = 1.0 / mu;
        accept(s.real(), s.imag());
      }
    } else {
      if (stats) stats->path = 2;
      Eigen::GeneralizedEigenSolver<Eigen::MatrixXd> ges(L0, L1, false);
      if (ges.info() != Eigen::Success) return 0;
      const Eigen::VectorXcd al = ges.alphas();
      const Eigen::VectorXd be = ges.betas();
      const double bscale = std::max(1e-300, be.cwiseAbs().maxCoeff());
      for (int i = 0; i < S; ++i) {
        if (std::abs(be(i)) <= 1e-13 * bscale) continue;
        accept(al(i).real() / be(i), al(i).imag() / be(i));
      }
    }
  }
  std::sort(ts.begin(), ts.end());
  *t = ts;
  if (v && opt.compute_vectors)
    for (double tt : ts) v->push_back(null_vector(A, tt));
  return static_cast<int>(ts.size());
}

}  // namespace radsfm

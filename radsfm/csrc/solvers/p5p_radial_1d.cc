#include "solvers/p5p_radial_1d.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>

#include "misc/univariate.h"

namespace radsfm::radial {
namespace {

constexpr double kPlanarTol = 1e-8;      // sqrt(lambda_min / lambda_max) of the point scatter
constexpr double kRankTol = 1e-10;       // relative: smallest over largest pivot (elimination, QR)
constexpr double kRefineRelTol = 1e-12;  // relative cost decrease that ends the refinement

// Normalised world frame: Y_i = Rp (X_i - c) / sigma. Rp maps the best-fit plane to Z = 0.
struct Frame {
  Eigen::Matrix3d Rp = Eigen::Matrix3d::Identity();
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double sigma = 1.0;
  bool planar = false;
};

Frame make_frame(const Points3D& X, int n) {
  Frame fr;
  for (int i = 0; i < n; ++i) fr.c += X[i];
  fr.c /= n;
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d d = X[i] - fr.c;
    S += d * d.transpose();
  }
  const double tr = S.trace();
  fr.sigma = tr > 0 ? std::sqrt(tr / n) : 1.0;
  // Quick non-planar certificate (skips the eigensolver in the common case): with eigenvalues
  // l0 <= l1 <= l2 <= tr, l0 / l2 >= det / (l1 l2^2) >= det(S) / tr^3, so det(S) well above
  // kPlanarTol^2 tr^3 (and above its own rounding, ~1e-16 tr^3) means not planar.
  if (S.determinant() > 1e3 * kPlanarTol * kPlanarTol * tr * tr * tr) return fr;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(S);
  const Eigen::Vector3d ev = es.eigenvalues();  // ascending
  if (ev(2) > 0 && std::sqrt(std::max(ev(0), 0.0) / ev(2)) < kPlanarTol) {
    fr.planar = true;
    const Eigen::Vector3d e1 = es.eigenvectors().col(2), e2 = es.eigenvectors().col(1);
    fr.Rp.row(0) = e1.transpose();
    fr.Rp.row(1) = e2.transpose();
    fr.Rp.row(2) = e1.cross(e2).transpose();
  }
  return fr;
}

// From an (approximate) 2x4 matrix P = [r1 t1; r2 t2] in the normalised frame: orthonormalise the
// rotation rows (polar factor, applied to t as well), fix the sign by the positive radial scale.
// Returns false if the scale is not positive for all points and `require_positive` is set.
bool finish_pose(Eigen::Matrix<double, 2, 4> P, const Points2D& x,
                 const std::vector<Eigen::Vector3d>& Y, bool require_positive, Eigen::Matrix3d* R,
                 Eigen::Vector2d* t) {
  const Eigen::Matrix<double, 2, 3> M = P.leftCols<3>();
  const Eigen::Matrix2d MMt = M * M.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(MMt);
  if (!(es.eigenvalues()(0) > 1e-14 * es.eigenvalues()(1))) return false;
  const Eigen::Matrix2d inv_sqrt = es.eigenvectors() *
                                   es.eigenvalues().cwiseSqrt().cwiseInverse().asDiagonal() *
                                   es.eigenvectors().transpose();
  P = inv_sqrt * P;
  double score = 0.0;
  for (size_t i = 0; i < Y.size(); ++i) {
    const Eigen::Vector2d q = P.leftCols<3>() * Y[i] + P.col(3);
    score += x[i].dot(q) / (x[i].norm() * q.norm() + 1e-300);
  }
  if (score < 0) P = -P;
  if (require_positive) {
    for (size_t i = 0; i < Y.size(); ++i) {
      const Eigen::Vector2d q = P.leftCols<3>() * Y[i] + P.col(3);
      if (x[i].dot(q) <= 0) return false;
    }
  }
  const Eigen::Vector3d r1 = P.row(0).head<3>().transpose(), r2 = P.row(1).head<3>().transpose();
  R->row(0) = r1.transpose();
  R->row(1) = r2.transpose();
  R->row(2) = r1.cross(r2).transpose();
  *t = P.col(3);
  return true;
}

// Orthonormal basis N of the null space of the 5 x 8 minimal system A p = 0: Gauss-Jordan
// elimination with complete pivoting brings A (columns permuted by pi) to [I_5 | C], whose null
// space is spanned by the columns of [-C; I_3]; un-permuted and orthonormalised by modified
// Gram-Schmidt (any basis serves the conic intersection; an orthonormal one keeps its
// coefficients as well scaled as the QR basis did, at a fraction of its cost). False if A has
// rank < 5: a pivot below kRankTol times the first (largest) one.
bool null_space_5x8(Eigen::Matrix<double, 5, 8> A, Eigen::Matrix<double, 8, 3>* N) {
  int perm[8] = {0, 1, 2, 3, 4, 5, 6, 7};
  double first = 0;
  for (int k = 0; k < 5; ++k) {
    int pi = k, pj = k;
    double amax = -1;
    for (int i = k; i < 5; ++i)
      for (int j = k; j < 8; ++j)
        if (std::abs(A(i, j)) > amax) {
          amax = std::abs(A(i, j));
          pi = i;
          pj = j;
        }
    if (k == 0) first = amax;
    if (!(amax > kRankTol * first) || !std::isfinite(amax)) return false;
    A.row(k).swap(A.row(pi));
    A.col(k).swap(A.col(pj));
    std::swap(perm[k], perm[pj]);
    A.row(k) /= A(k, k);
    for (int i = 0; i < 5; ++i)
      if (i != k) A.row(i) -= A(i, k) * A.row(k);
  }
  for (int l = 0; l < 3; ++l) {
    Eigen::Matrix<double, 8, 1> v = Eigen::Matrix<double, 8, 1>::Zero();
    for (int j = 0; j < 5; ++j) v(perm[j]) = -A(j, 5 + l);
    v(perm[5 + l]) = 1.0;
    for (int m = 0; m < l; ++m) v -= N->col(m).dot(v) * N->col(m);
    N->col(l) = v / v.norm();
  }
  return true;
}

// Intersection of the conics w^T Q1 w = 0, w^T Q2 w = 0 with w = (a, b, 1).
int intersect_conics(const Eigen::Matrix3d& Q1, const Eigen::Matrix3d& Q2, Eigen::Vector3d w[4]) {
  // As quadratics in a: P = p2 a^2 + p1(b) a + p0(b), Q likewise. Polynomials in b, ascending.
  const double p2 = Q1(0, 0), q2 = Q2(0, 0);
  const double p1[2] = {2 * Q1(0, 2), 2 * Q1(0, 1)}, q1[2] = {2 * Q2(0, 2), 2 * Q2(0, 1)};
  const double p0[3] = {Q1(2, 2), 2 * Q1(1, 2), Q1(1, 1)},
               q0[3] = {Q2(2, 2), 2 * Q2(1, 2), Q2(1, 1)};
  double E[3], F[2], G[4] = {0, 0, 0, 0};
  for (int i = 0; i < 3; ++i) E[i] = p2 * q0[i] - q2 * p0[i];
  for (int i = 0; i < 2; ++i) F[i] = p2 * q1[i] - q2 * p1[i];
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j) G[i + j] += p1[i] * q0[j] - q1[i] * p0[j];
  // Resultant E^2 - F G (degree 4), ascending.
  double res[5] = {0, 0, 0, 0, 0};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) res[i + j] += E[i] * E[j];
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 4; ++j) res[i + j] -= F[i] * G[j];
  double bs[4];
  const int nb = solve_quartic_real(res[4], res[3], res[2], res[1], res[0], bs);
  int n = 0;
  for (int k = 0; k < nb; ++k) {
    double b = bs[k];
    const double Fb = F[0] + F[1] * b;
    const double Eb = E[0] + E[1] * b + E[2] * b * b;
    double a;
    auto evalP = [&](double aa, double bb, const Eigen::Matrix3d& Q) {
      const Eigen::Vector3d v(aa, bb, 1.0);
      return v.dot(Q * v);
    };
    if (std::abs(Fb) > 1e-12 * (std::abs(Eb) + 1e-300)) {
      a = -Eb / Fb;
    } else {
      double as[2];
      const int na =
          solve_quadratic_real(p2, p1[0] + p1[1] * b, p0[0] + b * (p0[1] + b * p0[2]), as);
      if (na == 0) continue;
      a = as[0];
      if (na == 2 && std::abs(evalP(as[1], b, Q2)) < std::abs(evalP(as[0], b, Q2))) a = as[1];
    }
    // Newton polishing on the 2x2 system.
    for (int it = 0; it < 3; ++it) {
      const Eigen::Vector3d v(a, b, 1.0);
      const Eigen::Vector2d r(v.dot(Q1 * v), v.dot(Q2 * v));
      Eigen::Matrix2d J;
      const Eigen::Vector3d g1 = 2 * Q1 * v, g2 = 2 * Q2 * v;
      J << g1(0), g1(1), g2(0), g2(1);
      const double det = J.determinant();
      if (std::abs(det) < 1e-300) break;
      const Eigen::Vector2d d = J.inverse() * r;
      if (!d.allFinite()) break;
      a -= d(0);
      b -= d(1);
    }
    w[n++] = Eigen::Vector3d(a, b, 1.0);
  }
  return n;
}

// Solutions from a basis N (8x3) of the (approximate) null space, in the normalised frame.
void solve_general(const Eigen::Matrix<double, 8, 3>& N, const Points2D& x,
                   const std::vector<Eigen::Vector3d>& Y, bool require_positive,
                   std::vector<std::pair<Eigen::Matrix3d, Eigen::Vector2d>>* sols) {
  const Eigen::Matrix3d R1 = N.topRows<3>(), R2 = N.block<3, 3>(4, 0);
  const Eigen::Matrix3d Q1 = R1.transpose() * R1 - R2.transpose() * R2;
  const Eigen::Matrix3d C = R1.transpose() * R2;
  const Eigen::Matrix3d Q2 = 0.5 * (C + C.transpose());
  Eigen::Vector3d w[4];
  const int nw = intersect_conics(Q1, Q2, w);
  for (int k = 0; k < nw; ++k) {
    const Eigen::Matrix<double, 8, 1> p = N * w[k];
    Eigen::Matrix<double, 2, 4> P;
    P.row(0) = p.head<4>().transpose();
    P.row(1) = p.tail<4>().transpose();
    Eigen::Matrix3d R;
    Eigen::Vector2d t;
    if (finish_pose(P, x, Y, require_positive, &R, &t)) sols->push_back({R, t});
  }
}

void solve_planar(const Eigen::Matrix<double, 6, 1>& p, const Points2D& x,
                  const std::vector<Eigen::Vector3d>& Y, bool require_positive,
                  std::vector<std::pair<Eigen::Matrix3d, Eigen::Vector2d>>* sols) {
  const Eigen::Vector2d a(p(0), p(1)), b(p(3), p(4));
  const std::complex<double> rhs(b.squaredNorm() - a.squaredNorm(), -2.0 * a.dot(b));
  const std::complex<double> w = std::sqrt(rhs);
  const double scale = a.squaredNorm() + b.squaredNorm();
  const int nsign = std::abs(rhs) <= 1e-14 * scale ? 1 : 2;
  for (int s = 0; s < nsign; ++s) {
    const double sg = s == 0 ? 1.0 : -1.0;
    Eigen::Matrix<double, 2, 4> P;
    P << a(0), a(1), sg * w.real(), p(2), b(0), b(1), sg * w.imag(), p(5);
    Eigen::Matrix3d R;
    Eigen::Vector2d t;
    if (finish_pose(P, x, Y, require_positive, &R, &t)) sols->push_back({R, t});
  }
}

double cost_normalised(const Points2D& x, const std::vector<Eigen::Vector3d>& Y,
                       const Eigen::Matrix3d& R, const Eigen::Vector2d& t) {
  double c = 0;
  for (size_t i = 0; i < Y.size(); ++i) {
    const Eigen::Vector2d q = R.topRows<2>() * Y[i] + t;
    const double nx = x[i].norm(), nq = q.norm();
    if (nx == 0 || nq == 0) continue;
    if (x[i].dot(q) < 0) {
      c += 1.0;
      continue;
    }
    const double s = (x[i](0) * q(1) - x[i](1) * q(0)) / (nx * nq);
    c += s * s;
  }
  return c;
}

// Levenberg-Marquardt on e_i = sin(angle(x_i, q_i)), q_i = (R Y_i)_{1:2} + t; R <- R exp([dw]).
void refine(const Points2D& x, const std::vector<Eigen::Vector3d>& Y, int iters, Eigen::Matrix3d* R,
            Eigen::Vector2d* t) {
  double cost = cost_normalised(x, Y, *R, *t);
  double lm = 1e-6;
  for (int it = 0; it < iters; ++it) {
    Eigen::Matrix<double, 5, 5> H = Eigen::Matrix<double, 5, 5>::Zero();
    Eigen::Matrix<double, 5, 1> g = Eigen::Matrix<double, 5, 1>::Zero();
    for (size_t i = 0; i < Y.size(); ++i) {
      const Eigen::Vector2d q = R->topRows<2>() * Y[i] + *t;
      const double nx = x[i].norm(), nq = q.norm();
      if (nx < 1e-300 || nq < 1e-300) continue;
      const Eigen::Vector2d xh = x[i] / nx;
      const double c = xh(0) * q(1) - xh(1) * q(0);
      const double e = c / nq;
      const Eigen::Vector2d gq(-xh(1), xh(0));
      const Eigen::RowVector2d de_dq = ((gq - (c / (nq * nq)) * q) / nq).transpose();
      Eigen::Matrix3d Yx;
      Yx << 0, -Y[i](2), Y[i](1), Y[i](2), 0, -Y[i](0), -Y[i](1), Y[i](0), 0;
      const Eigen::Matrix<double, 2, 3> dq_dw = -(R->topRows<2>() * Yx);
      Eigen::Matrix<double, 1, 5> J;
      J.head<3>() = de_dq * dq_dw;
      J.tail<2>() = de_dq;
      H += J.transpose() * J;
      g += J.transpose() * e;
    }
    if (g.norm() < 1e-16) break;
    bool improved = false;
    for (int tries = 0; tries < 5 && !improved; ++tries) {
      Eigen::Matrix<double, 5, 5> Hd = H;
      Hd.diagonal() *= (1.0 + lm);
      const Eigen::Matrix<double, 5, 1> d = -Hd.ldlt().solve(g);
      if (!d.allFinite()) return;
      // Converged when the Gauss-Newton model |e + J d|^2 = cost + 2 g.d + d.H.d predicts a
      // relative decrease below kRefineRelTol (the upgrade and the full LM refine further).
      if (-(2 * g.dot(d) + d.dot(H * d)) <= kRefineRelTol * cost) return;
      const Eigen::Vector3d dw = d.head<3>();
      const double ang = dw.norm();
      Eigen::Matrix3d dR = Eigen::Matrix3d::Identity();
      if (ang > 0) dR = Eigen::AngleAxisd(ang, dw / ang).toRotationMatrix();
      const Eigen::Matrix3d Rn = *R * dR;
      const Eigen::Vector2d tn = *t + d.tail<2>();
      const double cn = cost_normalised(x, Y, Rn, tn);
      if (cn <= cost) {
        *R = Rn;
        *t = tn;
        const double rel = (cost - cn) / (cost + 1e-300);
        cost = cn;
        lm = std::max(lm * 0.1, 1e-12);
        improved = true;
        if (rel < kRefineRelTol) return;
      } else {
        lm *= 10;
      }
    }
    if (!improved) return;
  }
}

int solve_impl(const Points2D& x_in, const Points3D& X_in, int n, bool minimal, int refine_iters,
               std::vector<RadialPose1D>* out) {
  out->clear();
  if (n < 5 || static_cast<int>(x_in.size()) < n || static_cast<int>(X_in.size()) < n) return 0;
  const Frame fr = make_frame(X_in, n);
  std::vector<Eigen::Vector3d> Y(n);
  Points2D x(x_in.begin(), x_in.begin() + n);
  for (int i = 0; i < n; ++i) Y[i] = fr.Rp * (X_in[i] - fr.c) / fr.sigma;
  std::vector<std::pair<Eigen::Matrix3d, Eigen::Vector2d>> sols;
  if (!fr.planar) {
    Eigen::Matrix<double, 8, 3> N;
    if (minimal) {
      Eigen::Matrix<double, 5, 8> A;
      for (int i = 0; i < 5; ++i)
        A.row(i) << -x[i](1) * Y[i].transpose(), -x[i](1), x[i](0) * Y[i].transpose(), x[i](0);
      if (!null_space_5x8(A, &N)) return 0;
    } else {
      Eigen::Matrix<double, 8, 8> AtA = Eigen::Matrix<double, 8, 8>::Zero();
      for (int i = 0; i < n; ++i) {
        Eigen::Matrix<double, 8, 1> a;
        a << -x[i](1) * Y[i], -x[i](1), x[i](0) * Y[i], x[i](0);
        AtA += a * a.transpose();
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 8, 8>> es(AtA);
      const auto ev = es.eigenvalues();
      if (!(std::sqrt(std::max(ev(3), 0.0)) > kRankTol * std::sqrt(ev(7)))) return 0;
      // Smallest eigenvector last: it is the solution itself for exact data with N >= 7, and the
      // conic intersection dehomogenises that coordinate to 1.
      N.col(0) = es.eigenvectors().col(2);
      N.col(1) = es.eigenvectors().col(1);
      N.col(2) = es.eigenvectors().col(0);
    }
    solve_general(N, x, Y, minimal, &sols);
    if (!minimal && n >= 7) {  // linear 7-point solution (Camposeco et al.) as an extra candidate
      const Eigen::Matrix<double, 8, 1> p = N.col(2);
      Eigen::Matrix<double, 2, 4> P;
      P.row(0) = p.head<4>().transpose();
      P.row(1) = p.tail<4>().transpose();
      Eigen::Matrix3d R;
      Eigen::Vector2d t;
      if (finish_pose(P, x, Y, false, &R, &t)) sols.push_back({R, t});
    }
  } else {
    Eigen::Matrix<double, 6, 1> p;
    if (minimal) {
      Eigen::Matrix<double, 6, 5> At;
      for (int i = 0; i < 5; ++i)
        At.col(i) << -x[i](1) * Y[i].head<2>(), -x[i](1), x[i](0) * Y[i].head<2>(), x[i](0);
      Eigen::ColPivHouseholderQR<Eigen::Matrix<double, 6, 5>> qr(At);
      const auto& Rm = qr.matrixR();
      if (!(std::abs(Rm(4, 4)) > kRankTol * std::abs(Rm(0, 0)))) return 0;
      const Eigen::Matrix<double, 6, 6> Q = qr.householderQ();
      p = Q.col(5);
    } else {
      Eigen::Matrix<double, 6, 6> AtA = Eigen::Matrix<double, 6, 6>::Zero();
      for (int i = 0; i < n; ++i) {
        Eigen::Matrix<double, 6, 1> a;
        a << -x[i](1) * Y[i].head<2>(), -x[i](1), x[i](0) * Y[i].head<2>(), x[i](0);
        AtA += a * a.transpose();
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> es(AtA);
      const auto ev = es.eigenvalues();
      if (!(std::sqrt(std::max(ev(1), 0.0)) > kRankTol * std::sqrt(ev(5)))) return 0;
      p = es.eigenvectors().col(0);
    }
    solve_planar(p, x, Y, minimal, &sols);
  }
  std::vector<std::pair<double, RadialPose1D>> scored;
  for (auto& s : sols) {
    Eigen::Matrix3d R = s.first;
    Eigen::Vector2d t = s.second;
    if (!minimal && refine_iters > 0) refine(x, Y, refine_iters, &R, &t);
    const double cost = minimal ? 0.0 : cost_normalised(x, Y, R, t);
    RadialPose1D pose;
    pose.R = R * fr.Rp;
    pose.t = fr.sigma * t - (pose.R * fr.c).head<2>();
    scored.push_back({cost, pose});
  }
  if (!minimal)
    std::stable_sort(scored.begin(), scored.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
  for (auto& s : scored) out->push_back(s.second);
  return static_cast<int>(out->size());
}

}  // namespace

int p5p_radial_1d(const Points2D& x, const Points3D& X, std::vector<RadialPose1D>* out) {
  return solve_impl(x, X, 5, true, 0, out);
}

int p5p_radial_1d_nonminimal(const Points2D& x, const Points3D& X, std::vector<RadialPose1D>* out,
                             int refine_iterations) {
  const int n = static_cast<int>(std::min(x.size(), X.size()));
  return solve_impl(x, X, n, false, refine_iterations, out);
}

double radial_1d_cost(const Points2D& x, const Points3D& X, const RadialPose1D& pose) {
  std::vector<Eigen::Vector3d> Y(X.begin(), X.end());
  return cost_normalised(x, Y, pose.R, pose.t);
}

}  // namespace radsfm::radial

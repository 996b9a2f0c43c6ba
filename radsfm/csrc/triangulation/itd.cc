#include "triangulation/itd.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include "misc/univariate.h"

namespace radsfm {

void ITDOptions::check() const {
  if (!(eps1 > 0.0)) throw std::invalid_argument("itd.eps1 must be > 0");
  if (!(eps2 >= 0.0)) throw std::invalid_argument("itd.eps2 must be >= 0");
  if (max_iterations < 1) throw std::invalid_argument("itd.max_iterations must be >= 1");
  if (max_newton_iterations < 1)
    throw std::invalid_argument("itd.max_newton_iterations must be >= 1");
}

namespace {

using Mat23 = Eigen::Matrix<double, 2, 3>;

// Any COLMAP camera: u(x) = [cam_from_img(x), 1], D from the inverse of the projection Jacobian.
struct CameraU {
  const Camera* cam;
  bool eval(const Eigen::Vector2d& x, Eigen::Vector3d* u, Mat23* D) const {
    Eigen::Vector2d uv;
    Eigen::Matrix2d J;  // J(r, c) = d uv_r / d x_c
    if (!cam_from_img_uv(*cam, x, &uv, &J)) return false;
    *u << uv(0), uv(1), 1.0;
    *D << J(0, 0), J(1, 0), 0.0, J(0, 1), J(1, 1), 0.0;
    return true;
  }
};

// (15) for any model: Newton on g(lambda) = u(x1 - lambda n1)^T F u(x2 - lambda n2) with
// g'(lambda) = -(D1^T n1)^T F u2 - u1^T F (D2^T n2). Unlike the division quartic, g can be far from
// polynomial near a lens' border, so the Newton step is backtracked (halved) until |g| decreases:
// this keeps the iteration on the root nearest its start (the smallest-|lambda| root of (18)).
bool solve_lambda_generic(const CameraU& m1, const CameraU& m2, const Eigen::Matrix3d& F,
                          const Eigen::Vector2d& x1, const Eigen::Vector2d& n1,
                          const Eigen::Vector2d& x2, const Eigen::Vector2d& n2, double lam0,
                          int max_newton, double* lambda) {
  const double nn = std::sqrt(n1.squaredNorm() + n2.squaredNorm());
  Eigen::Vector3d u1, u2;
  Mat23 D1, D2;
  auto eval = [&](double lam, double* g, double* dg) {
    if (!m1.eval(x1 - lam * n1, &u1, &D1) || !m2.eval(x2 - lam * n2, &u2, &D2)) return false;
    const Eigen::Vector3d Fu2 = F * u2;
    *g = u1.dot(Fu2);
    *dg = -(D1.transpose() * n1).dot(Fu2) - (F.transpose() * u1).dot(D2.transpose() * n2);
    return std::isfinite(*g) && std::isfinite(*dg);
  };
  double lam = lam0, g, dg;
  if (!eval(lam, &g, &dg)) {
    lam = 0.0;
    if (!eval(lam, &g, &dg)) return false;
  }
  for (int it = 0; it < max_newton; ++it) {
    if (g == 0.0) break;
    if (dg == 0.0) return false;
    double step = g / dg, gt = 0.0, dgt = 0.0;
    // Quadratic convergence: a step that moves the points by < 1e-10 px is taken without checking
    // (at round-off level |g| need not decrease) and ends the iteration.
    if (std::abs(step) * nn <= 1e-10 || std::abs(step) <= 1e-12 * std::abs(lam)) {
      lam -= step;
      break;
    }
    bool accepted = false;
    for (int half = 0; half < 12; ++half, step *= 0.5) {
      if (eval(lam - step, &gt, &dgt) && std::abs(gt) < std::abs(g)) {
        accepted = true;
        break;
      }
    }
    if (!accepted) break;  // |g| cannot decrease: lam is a root to working precision
    lam -= step;
    g = gt, dg = dgt;
  }
  *lambda = lam;
  return std::isfinite(lam);
}

// Algorithm 1 for any undistortion model, with a safeguard beyond the paper: every iterate is
// feasible (lambda solves (15) exactly for x - lambda n), so the best cost so far is kept, and when
// an iteration increases the cost (strongly non-linear u near a lens' fold or border) the next
// linearisation point is moved halfway back towards the best iterate instead of following it.
template <typename U1, typename U2, typename LambdaFn>
ITDResult run_itd(const U1& m1, const U2& m2, const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                  const Eigen::Vector2d& x2, const ITDOptions& opt, LambdaFn&& solve_lambda) {
  ITDResult res;
  Eigen::Vector2d xk1 = x1, xk2 = x2;  // linearisation point x^{k-1}
  Eigen::Vector3d u1, u2;
  Mat23 D1, D2;
  if (!m1.eval(xk1, &u1, &D1) || !m2.eval(xk2, &u2, &D2)) return res;
  double err_prev = std::numeric_limits<double>::infinity();
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector2d best1 = x1, best2 = x2;
  Eigen::Vector3d bu1 = u1, bu2 = u2;
  double lam = 0.0;
  bool found = false;
  int k = 1;
  for (; k <= opt.max_iterations; ++k) {
    const Eigen::Vector2d n1 = D1 * (F * u2);              // (16)
    const Eigen::Vector2d n2 = D2 * (F.transpose() * u1);  // (17)
    const double nn = n1.squaredNorm() + n2.squaredNorm();
    if (!(nn > 0.0) || !std::isfinite(nn)) break;  // F = 0 or degenerate gradients
    double lam_k;
    if (!solve_lambda(x1, n1, x2, n2, lam, &lam_k)) break;
    const double err = lam_k * lam_k * nn;  // (18) = (14)
    const Eigen::Vector2d xn1 = x1 - lam_k * n1, xn2 = x2 - lam_k * n2;
    Eigen::Vector3d un1, un2;
    Mat23 Dn1, Dn2;
    if (!m1.eval(xn1, &un1, &Dn1) || !m2.eval(xn2, &un2, &Dn2)) break;
    const bool converged = (k > 1 && std::abs(err - err_prev) <= opt.eps1 * err) || err < opt.eps2;
    if (err <= best) {
      best = err, best1 = xn1, best2 = xn2, bu1 = un1, bu2 = un2;
      xk1 = xn1, xk2 = xn2, u1 = un1, u2 = un2, D1 = Dn1, D2 = Dn2, lam = lam_k;
    } else if (!converged) {
      // Damped: linearise halfway between the best iterate and this one.
      xk1 = 0.5 * (best1 + xn1), xk2 = 0.5 * (best2 + xn2);
      if (!m1.eval(xk1, &u1, &D1) || !m2.eval(xk2, &u2, &D2)) break;
      lam = 0.0;
    }
    if (converged) {
      found = true;
      break;
    }
    err_prev = err;
  }
  if (!std::isfinite(best)) return res;  // no feasible iterate: kFailed
  res.x1 = best1;
  res.x2 = best2;
  res.ray1 = bu1;
  res.ray2 = bu2;
  res.cost = best;
  res.iterations = found ? k : opt.max_iterations;
  res.status = found ? ITDStatus::kConverged : ITDStatus::kMaxIterations;
  return res;
}

// Division-model parameters (a, b in (7) for centred pixels) and the principal point of a camera,
// for the models itd_division handles.
bool division_params(const Camera& cam, double* fx, double* fy, double* cx, double* cy, double* k) {
  const double* p = cam.params.data();
  switch (cam.model_id) {
    case CameraModelId::kSimplePinhole:
      *fx = *fy = p[0], *cx = p[1], *cy = p[2], *k = 0.0;
      return true;
    case CameraModelId::kPinhole:
      *fx = p[0], *fy = p[1], *cx = p[2], *cy = p[3], *k = 0.0;
      return true;
    case CameraModelId::kSimpleDivision:
      *fx = *fy = p[0], *cx = p[1], *cy = p[2], *k = p[3];
      return true;
    case CameraModelId::kDivision:
      *fx = p[0], *fy = p[1], *cx = p[2], *cy = p[3], *k = p[4];
      return true;
    default:
      return false;
  }
}

}  // namespace

bool itd_division_applies(const Camera& cam) {
  double fx, fy, cx, cy, k;
  return division_params(cam, &fx, &fy, &cx, &cy, &k);
}

// Halley's (or, with newton, Newton's) iteration on c4 l^4 + c3 l^3 + c2 l^2 + c1 l + c0 from
// *lam until a step is below rel_tol |lambda| (or moves the points by < 1e-10 solver units);
// *last_rel = |step| / |lambda|.
bool halley(double c0, double c1, double c2, double c3, double c4, double nn, double rel_tol,
            int max_steps, double* lam_io, double* last_rel, bool newton) {
  double lam = *lam_io;
  for (int it = 0; it < max_steps; ++it) {
    const double p = (((c4 * lam + c3) * lam + c2) * lam + c1) * lam + c0;
    const double dp = ((4.0 * c4 * lam + 3.0 * c3) * lam + 2.0 * c2) * lam + c1;
    const double ddp = (12.0 * c4 * lam + 6.0 * c3) * lam + 2.0 * c2;
    const double den = newton ? dp : 2.0 * dp * dp - p * ddp;
    if (den == 0.0 || !std::isfinite(den)) {
      *last_rel = 0.0;
      *lam_io = lam;
      return p == 0.0;
    }
    const double step = newton ? p / dp : 2.0 * p * dp / den;
    lam -= step;
    const double a = std::abs(step);
    *last_rel = lam != 0.0 ? a / std::abs(lam) : 0.0;
    if (a <= rel_tol * std::abs(lam) || a * a * nn <= 1e-20) break;
  }
  *lam_io = lam;
  return std::isfinite(lam);
}

// Hand-specialised Algorithm 1 for the division model (the hot path of `radsfm retriangulate`).
// With u(x) = [x, y, 1 + a x^2 + b y^2] and x(lambda) = x_meas - lambda n:
//   u(x(lambda)) = u0 + lambda A + lambda^2 B,  u0 = u(x_meas),
//   A = [-n_x, -n_y, -2 (a x n_x + b y n_y)],  B = [0, 0, a n_x^2 + b n_y^2],
// so (15), g(lambda) = U1^T F U2, has coefficients
//   c0 = u0_1^T F u0_2                     (constant over the iterations)
//   c1 = A1^T F u0_2 + u0_1^T F A2
//   c2 = B1z (F u0_2)_z + A1^T F A2 + (F^T u0_1)_z B2z
//   c3 = B1z (F A2)_z + (A1^T F e_z) B2z
//   c4 = B1z F_zz B2z.
// The quartic is solved by Halley's iteration (default: same root as Newton, cubic convergence, one
// division per step) or Newton's (Sec. 2.3), from lambda = 0 in the first ITD iteration and from
// the previous lambda afterwards, or in closed form.
ITDResult itd_division(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                       const Eigen::Vector2d& x2, double a1, double b1, double a2, double b2,
                       const ITDOptions& options) {
  ITDResult res;
  const Eigen::Vector3d u01(x1(0), x1(1), 1.0 + a1 * x1(0) * x1(0) + b1 * x1(1) * x1(1));
  const Eigen::Vector3d u02(x2(0), x2(1), 1.0 + a2 * x2(0) * x2(0) + b2 * x2(1) * x2(1));
  const Eigen::Vector3d Fu02 = F * u02;
  const Eigen::Vector3d Ftu01 = F.transpose() * u01;
  const double c0 = u01.dot(Fu02);
  const Eigen::Vector3d Fz = F.col(2);
  const double Fzz = F(2, 2);
  Eigen::Vector3d u1 = u01, Fu2 = Fu02, Ftu1 = Ftu01;  // at the current estimates
  Eigen::Vector2d xk1 = x1, xk2 = x2;
  double err_prev = std::numeric_limits<double>::infinity(), lam = 0.0;
  const bool quartic = options.lambda_solver == LambdaSolver::kQuartic;
  const bool newton = options.lambda_solver == LambdaSolver::kNewton;
  double last_rel = 1.0;  // relative size of the last Halley step
  int k = 1;
  bool found = false;
  for (; k <= options.max_iterations; ++k) {
    // (16), (17): n = D(x^{k-1}) F u(x^{k-1}_other) with D = [[1, 0, 2 a x], [0, 1, 2 b y]].
    const Eigen::Vector2d n1(Fu2(0) + 2.0 * a1 * xk1(0) * Fu2(2),
                             Fu2(1) + 2.0 * b1 * xk1(1) * Fu2(2));
    const Eigen::Vector2d n2(Ftu1(0) + 2.0 * a2 * xk2(0) * Ftu1(2),
                             Ftu1(1) + 2.0 * b2 * xk2(1) * Ftu1(2));
    const double nn = n1.squaredNorm() + n2.squaredNorm();
    if (!(nn > 0.0) || !std::isfinite(nn)) return res;  // F = 0 (zero baseline) or degenerate
    const Eigen::Vector3d A1(-n1(0), -n1(1), -2.0 * (a1 * x1(0) * n1(0) + b1 * x1(1) * n1(1)));
    const Eigen::Vector3d A2(-n2(0), -n2(1), -2.0 * (a2 * x2(0) * n2(0) + b2 * x2(1) * n2(1)));
    const double B1 = a1 * n1(0) * n1(0) + b1 * n1(1) * n1(1);
    const double B2 = a2 * n2(0) * n2(0) + b2 * n2(1) * n2(1);
    const Eigen::Vector3d FA2 = F * A2;
    const double c1 = A1.dot(Fu02) + Ftu01.dot(A2);
    const double c2 = B1 * Fu02(2) + A1.dot(FA2) + Ftu01(2) * B2;
    const double c3 = B1 * FA2(2) + A1.dot(Fz) * B2;
    const double c4 = B1 * Fzz * B2;
    if (quartic) {
      double roots[4];
      const int nr = solve_quartic_real(c4, c3, c2, c1, c0, roots);
      if (nr == 0) return res;
      double best = roots[0];  // (18): the smallest |lambda| minimises the cost
      for (int i = 1; i < nr; ++i)
        if (std::abs(roots[i]) < std::abs(best)) best = roots[i];
      lam = best;
    } else {
      // Intermediate ITD iterations need lambda only approximately (the next iteration re-solves
      // (15) from a new linearisation), so a step is accepted once it is below 1e-2 |lambda|: one
      // cubic step from a warm start at relative distance e leaves ~e^3. The final lambda is
      // polished below, so the returned points satisfy (15) to round-off.
      if (!halley(c0, c1, c2, c3, c4, nn, 1e-2, options.max_newton_iterations, &lam, &last_rel,
                  newton))
        return res;
    }
    if (!std::isfinite(lam)) return res;
    const double err = lam * lam * nn;  // (18) = (14)
    xk1 = x1 - lam * n1;
    xk2 = x2 - lam * n2;
    u1 << xk1(0), xk1(1), 1.0 + a1 * xk1(0) * xk1(0) + b1 * xk1(1) * xk1(1);
    const Eigen::Vector3d u2(xk2(0), xk2(1), 1.0 + a2 * xk2(0) * xk2(0) + b2 * xk2(1) * xk2(1));
    res.cost = err;
    if ((k > 1 && std::abs(err - err_prev) <= options.eps1 * err) || err < options.eps2) {
      found = true;
      if (!quartic && last_rel > 1e-6) {  // polish the final lambda of (15)
        if (!halley(c0, c1, c2, c3, c4, nn, 1e-12, options.max_newton_iterations, &lam, &last_rel,
                    newton))
          return res;
        res.cost = lam * lam * nn;
        xk1 = x1 - lam * n1;
        xk2 = x2 - lam * n2;
        u1 << xk1(0), xk1(1), 1.0 + a1 * xk1(0) * xk1(0) + b1 * xk1(1) * xk1(1);
        res.ray2 << xk2(0), xk2(1), 1.0 + a2 * xk2(0) * xk2(0) + b2 * xk2(1) * xk2(1);
        break;
      }
      res.ray2 = u2;
      break;
    }
    Fu2 = F * u2;
    Ftu1 = F.transpose() * u1;
    res.ray2 = u2;
    err_prev = err;
  }
  res.x1 = xk1;
  res.x2 = xk2;
  res.ray1 = u1;
  res.iterations = found ? k : options.max_iterations;
  res.status = found ? ITDStatus::kConverged : ITDStatus::kMaxIterations;
  return res;
}

ITDResult itd_cameras(const Camera& cam1, const Camera& cam2, const Eigen::Matrix3d& E12,
                      const Eigen::Vector2d& px1, const Eigen::Vector2d& px2,
                      const ITDOptions& options, bool force_generic) {
  double fx1, fy1, cx1, cy1, k1, fx2, fy2, cx2, cy2, k2;
  if (!force_generic && division_params(cam1, &fx1, &fy1, &cx1, &cy1, &k1) &&
      division_params(cam2, &fx2, &fy2, &cx2, &cy2, &k2)) {
    // Centre on the principal points and scale both views by a common s ~ 1/f. With
    // x' = s (x - c): uv_norm = M u_s(x'), M = diag(1/(s fx), 1/(s fy), 1) and the division
    // coefficients become a = k / (s fx)^2, b = k / (s fy)^2.
    const double s = 4.0 / (fx1 + fy1 + fx2 + fy2), inv_s = 0.25 * (fx1 + fy1 + fx2 + fy2);
    const Eigen::Vector3d m1(inv_s / fx1, inv_s / fy1, 1.0);
    const Eigen::Vector3d m2(inv_s / fx2, inv_s / fy2, 1.0);
    const Eigen::Matrix3d F = m1.asDiagonal() * E12 * m2.asDiagonal();
    const Eigen::Vector2d y1(s * (px1(0) - cx1), s * (px1(1) - cy1));
    const Eigen::Vector2d y2(s * (px2(0) - cx2), s * (px2(1) - cy2));
    ITDResult r = itd_division(F, y1, y2, k1 * m1(0) * m1(0), k1 * m1(1) * m1(1),
                               k2 * m2(0) * m2(0), k2 * m2(1) * m2(1), options);
    if (r.status == ITDStatus::kFailed) return r;
    r.x1 = Eigen::Vector2d(r.x1(0) * inv_s + cx1, r.x1(1) * inv_s + cy1);
    r.x2 = Eigen::Vector2d(r.x2(0) * inv_s + cx2, r.x2(1) * inv_s + cy2);
    r.cost *= inv_s * inv_s;
    const Eigen::Vector3d ray1 = m1.asDiagonal() * r.ray1, ray2 = m2.asDiagonal() * r.ray2;
    if (ray1(2) == 0.0 || ray2(2) == 0.0) {
      r.status = ITDStatus::kFailed;
      return r;
    }
    r.ray1 = ray1 * (1.0 / ray1(2));
    r.ray2 = ray2 * (1.0 / ray2(2));
    return r;
  }
  const CameraU m1{&cam1}, m2{&cam2};
  return run_itd(m1, m2, E12, px1, px2, options,
                 [&](const Eigen::Vector2d& y1, const Eigen::Vector2d& n1,
                     const Eigen::Vector2d& y2, const Eigen::Vector2d& n2, double lam0,
                     double* lam) {
                   // Warm start from the previous iteration's lambda (n changes little between
                   // iterations); the first iteration starts from 0 as Sec. 2.3.
                   return solve_lambda_generic(m1, m2, E12, y1, n1, y2, n2, lam0,
                                               options.max_newton_iterations, lam);
                 });
}

}  // namespace radsfm

namespace radsfm {

namespace {
constexpr int kLanes = 4;

// Lock-step lanes in structure-of-arrays form: every phase of an ITD iteration runs for the
// W instances together (independent operations the CPU overlaps and the compiler can
// vectorise), with a fixed number of Halley steps (two in the first iteration, from lambda = 0,
// one afterwards, from the previous lambda); lanes that have converged are frozen, a lane whose
// final step was not yet tiny is polished on its own, as in itd_division. No operation mixes
// lanes, so a lane's result does not depend on W or on its neighbours: W < kLanes serves the
// short groups (a track's first pair alone) without computing padding lanes.
template <int W>
void division_lanes(const DivisionInstance* instances, int n, const ITDOptions& options,
                    ITDResult* out) {
  const bool newton = options.lambda_solver == LambdaSolver::kNewton;
  for (int base = 0; base < n; base += W) {
    const int m = std::min(W, n - base);
    double F[9][W], x1[W], y1[W], x2[W], y2[W], a1[W], b1[W], a2[W], b2[W];
    double Fu02[3][W], Ftu01[3][W], c0[W], Fu2[3][W], Ftu1[3][W];
    double xk1[W], yk1[W], xk2[W], yk2[W], lam[W], err_prev[W], cost[W], last_rel[W];
    double n1x[W], n1y[W], n2x[W], n2y[W], nn[W], C1[W], C2[W], C3[W], C4[W];
    bool alive[W], done[W], failed[W];
    int iters[W];
    for (int l = 0; l < W; ++l) {
      const DivisionInstance& d = instances[base + std::min(l, m - 1)];  // pad with the last
      for (int r = 0; r < 9; ++r) F[r][l] = d.F(r / 3, r % 3);
      x1[l] = d.x1(0), y1[l] = d.x1(1), x2[l] = d.x2(0), y2[l] = d.x2(1);
      a1[l] = d.a1, b1[l] = d.b1, a2[l] = d.a2, b2[l] = d.b2;
      const double u1z = 1.0 + a1[l] * x1[l] * x1[l] + b1[l] * y1[l] * y1[l];
      const double u2z = 1.0 + a2[l] * x2[l] * x2[l] + b2[l] * y2[l] * y2[l];
      for (int r = 0; r < 3; ++r) {
        Fu02[r][l] = F[3 * r][l] * x2[l] + F[3 * r + 1][l] * y2[l] + F[3 * r + 2][l] * u2z;
        Ftu01[r][l] = F[r][l] * x1[l] + F[3 + r][l] * y1[l] + F[6 + r][l] * u1z;
        Fu2[r][l] = Fu02[r][l];
        Ftu1[r][l] = Ftu01[r][l];
      }
      c0[l] = x1[l] * Fu02[0][l] + y1[l] * Fu02[1][l] + u1z * Fu02[2][l];
      xk1[l] = x1[l], yk1[l] = y1[l], xk2[l] = x2[l], yk2[l] = y2[l];
      lam[l] = 0.0, err_prev[l] = std::numeric_limits<double>::infinity(), cost[l] = 0.0;
      last_rel[l] = 1.0, alive[l] = l < m, done[l] = false, failed[l] = false, iters[l] = 0;
    }
    for (int k = 1; k <= options.max_iterations; ++k) {
      bool any = false;
      for (int l = 0; l < W; ++l) any |= alive[l];
      if (!any) break;
      for (int l = 0; l < W; ++l) {  // (16), (17) and the quartic (15)
        n1x[l] = Fu2[0][l] + 2.0 * a1[l] * xk1[l] * Fu2[2][l];
        n1y[l] = Fu2[1][l] + 2.0 * b1[l] * yk1[l] * Fu2[2][l];
        n2x[l] = Ftu1[0][l] + 2.0 * a2[l] * xk2[l] * Ftu1[2][l];
        n2y[l] = Ftu1[1][l] + 2.0 * b2[l] * yk2[l] * Ftu1[2][l];
        nn[l] = n1x[l] * n1x[l] + n1y[l] * n1y[l] + n2x[l] * n2x[l] + n2y[l] * n2y[l];
        const double A1x = -n1x[l], A1y = -n1y[l];
        const double A1z = -2.0 * (a1[l] * x1[l] * n1x[l] + b1[l] * y1[l] * n1y[l]);
        const double A2x = -n2x[l], A2y = -n2y[l];
        const double A2z = -2.0 * (a2[l] * x2[l] * n2x[l] + b2[l] * y2[l] * n2y[l]);
        const double B1 = a1[l] * n1x[l] * n1x[l] + b1[l] * n1y[l] * n1y[l];
        const double B2 = a2[l] * n2x[l] * n2x[l] + b2[l] * n2y[l] * n2y[l];
        const double FA2x = F[0][l] * A2x + F[1][l] * A2y + F[2][l] * A2z;
        const double FA2y = F[3][l] * A2x + F[4][l] * A2y + F[5][l] * A2z;
        const double FA2z = F[6][l] * A2x + F[7][l] * A2y + F[8][l] * A2z;
        C1[l] = A1x * Fu02[0][l] + A1y * Fu02[1][l] + A1z * Fu02[2][l] + Ftu01[0][l] * A2x +
                Ftu01[1][l] * A2y + Ftu01[2][l] * A2z;
        C2[l] = B1 * Fu02[2][l] + A1x * FA2x + A1y * FA2y + A1z * FA2z + Ftu01[2][l] * B2;
        C3[l] = B1 * FA2z + (A1x * F[2][l] + A1y * F[5][l] + A1z * F[8][l]) * B2;
        C4[l] = B1 * F[8][l] * B2;
      }
      const int steps = k == 1 ? 2 : 1;
      for (int st = 0; st < steps; ++st) {
        for (int l = 0; l < W; ++l) {  // Halley on (15), all lanes together
          const double L = lam[l];
          const double p = (((C4[l] * L + C3[l]) * L + C2[l]) * L + C1[l]) * L + c0[l];
          const double dp = ((4.0 * C4[l] * L + 3.0 * C3[l]) * L + 2.0 * C2[l]) * L + C1[l];
          const double ddp = (12.0 * C4[l] * L + 6.0 * C3[l]) * L + 2.0 * C2[l];
          const double den = newton ? dp : 2.0 * dp * dp - p * ddp;
          const double step = den != 0.0 ? (newton ? p : 2.0 * p * dp) / den : 0.0;
          lam[l] = L - step;
          last_rel[l] = lam[l] != 0.0 ? std::abs(step) / std::abs(lam[l]) : 0.0;
          if (std::abs(step) * std::abs(step) * nn[l] <= 1e-20) last_rel[l] = 0.0;
        }
      }
      for (int l = 0; l < W; ++l) {
        if (!alive[l]) continue;
        if (!(nn[l] > 0.0) || !std::isfinite(nn[l]) || !std::isfinite(lam[l])) {
          failed[l] = true, alive[l] = false;
          continue;
        }
        iters[l] = k;
        if (k == 1 && last_rel[l] > 1e-2) {  // rare: the first solve needs more steps
          if (!halley(c0[l], C1[l], C2[l], C3[l], C4[l], nn[l], 1e-2, options.max_newton_iterations,
                      &lam[l], &last_rel[l], newton)) {
            failed[l] = true, alive[l] = false;
            continue;
          }
        }
        double err = lam[l] * lam[l] * nn[l];
        const bool converged =
            (k > 1 && std::abs(err - err_prev[l]) <= options.eps1 * err) || err < options.eps2;
        if (converged && last_rel[l] > 1e-6) {  // polish the final lambda of (15)
          if (!halley(c0[l], C1[l], C2[l], C3[l], C4[l], nn[l], 1e-12,
                      options.max_newton_iterations, &lam[l], &last_rel[l], newton)) {
            failed[l] = true, alive[l] = false;
            continue;
          }
          err = lam[l] * lam[l] * nn[l];
        }
        xk1[l] = x1[l] - lam[l] * n1x[l], yk1[l] = y1[l] - lam[l] * n1y[l];
        xk2[l] = x2[l] - lam[l] * n2x[l], yk2[l] = y2[l] - lam[l] * n2y[l];
        cost[l] = err;
        if (converged) {
          done[l] = true, alive[l] = false;
          continue;
        }
        err_prev[l] = err;
        const double u1z = 1.0 + a1[l] * xk1[l] * xk1[l] + b1[l] * yk1[l] * yk1[l];
        const double u2z = 1.0 + a2[l] * xk2[l] * xk2[l] + b2[l] * yk2[l] * yk2[l];
        for (int r = 0; r < 3; ++r) {
          Fu2[r][l] = F[3 * r][l] * xk2[l] + F[3 * r + 1][l] * yk2[l] + F[3 * r + 2][l] * u2z;
          Ftu1[r][l] = F[r][l] * xk1[l] + F[3 + r][l] * yk1[l] + F[6 + r][l] * u1z;
        }
      }
    }
    for (int l = 0; l < m; ++l) {
      ITDResult& r = out[base + l];
      r = ITDResult();
      if (failed[l]) continue;
      r.x1 << xk1[l], yk1[l];
      r.x2 << xk2[l], yk2[l];
      r.ray1 << xk1[l], yk1[l], 1.0 + a1[l] * xk1[l] * xk1[l] + b1[l] * yk1[l] * yk1[l];
      r.ray2 << xk2[l], yk2[l], 1.0 + a2[l] * xk2[l] * xk2[l] + b2[l] * yk2[l] * yk2[l];
      r.cost = cost[l];
      r.iterations = done[l] ? iters[l] : options.max_iterations;
      r.status = done[l] ? ITDStatus::kConverged : ITDStatus::kMaxIterations;
    }
  }
}

}  // namespace

void itd_division_batch(const DivisionInstance* instances, int n, const ITDOptions& options,
                        ITDResult* out) {
  if (options.lambda_solver == LambdaSolver::kQuartic) {
    for (int i = 0; i < n; ++i) {
      const DivisionInstance& d = instances[i];
      out[i] = itd_division(d.F, d.x1, d.x2, d.a1, d.b1, d.a2, d.b2, options);
    }
    return;
  }
  const int full = n / kLanes * kLanes;
  division_lanes<kLanes>(instances, full, options, out);
  const int rest = n - full;
  if (rest >= 2) division_lanes<2>(instances + full, 2, options, out + full);
  if (rest % 2) division_lanes<1>(instances + n - 1, 1, options, out + n - 1);
}

namespace {

// The centring and common scaling of itd_cameras for one pair, and its inverse.
struct DivisionScaling {
  double s, inv_s, cx1, cy1, cx2, cy2;
  Eigen::Vector3d m1, m2;
};

bool division_instance(const Camera& cam1, const Camera& cam2, const Eigen::Matrix3d& E12,
                       const Eigen::Vector2d& px1, const Eigen::Vector2d& px2, DivisionInstance* d,
                       DivisionScaling* sc) {
  double fx1, fy1, k1, fx2, fy2, k2;
  if (!division_params(cam1, &fx1, &fy1, &sc->cx1, &sc->cy1, &k1) ||
      !division_params(cam2, &fx2, &fy2, &sc->cx2, &sc->cy2, &k2))
    return false;
  sc->s = 4.0 / (fx1 + fy1 + fx2 + fy2);
  sc->inv_s = 0.25 * (fx1 + fy1 + fx2 + fy2);
  sc->m1 = Eigen::Vector3d(sc->inv_s / fx1, sc->inv_s / fy1, 1.0);
  sc->m2 = Eigen::Vector3d(sc->inv_s / fx2, sc->inv_s / fy2, 1.0);
  d->F = sc->m1.asDiagonal() * E12 * sc->m2.asDiagonal();
  d->x1 << sc->s * (px1(0) - sc->cx1), sc->s * (px1(1) - sc->cy1);
  d->x2 << sc->s * (px2(0) - sc->cx2), sc->s * (px2(1) - sc->cy2);
  d->a1 = k1 * sc->m1(0) * sc->m1(0), d->b1 = k1 * sc->m1(1) * sc->m1(1);
  d->a2 = k2 * sc->m2(0) * sc->m2(0), d->b2 = k2 * sc->m2(1) * sc->m2(1);
  return true;
}

void undo_scaling(const DivisionScaling& sc, ITDResult* r) {
  if (r->status == ITDStatus::kFailed) return;
  r->x1 = Eigen::Vector2d(r->x1(0) * sc.inv_s + sc.cx1, r->x1(1) * sc.inv_s + sc.cy1);
  r->x2 = Eigen::Vector2d(r->x2(0) * sc.inv_s + sc.cx2, r->x2(1) * sc.inv_s + sc.cy2);
  r->cost *= sc.inv_s * sc.inv_s;
  const Eigen::Vector3d ray1 = sc.m1.asDiagonal() * r->ray1, ray2 = sc.m2.asDiagonal() * r->ray2;
  if (ray1(2) == 0.0 || ray2(2) == 0.0) {
    r->status = ITDStatus::kFailed;
    return;
  }
  r->ray1 = ray1 * (1.0 / ray1(2));
  r->ray2 = ray2 * (1.0 / ray2(2));
}

}  // namespace

void itd_cameras_many(const ITDPair* pairs, int n, const ITDOptions& options, ITDResult* out) {
  constexpr int kChunk = 32;
  DivisionInstance inst[kChunk];
  DivisionScaling scale[kChunk];
  int where[kChunk];
  for (int b = 0; b < n; b += kChunk) {
    const int m = std::min(kChunk, n - b);
    int nd = 0;
    for (int i = 0; i < m; ++i) {
      const ITDPair& p = pairs[b + i];
      if (!p.force_generic &&
          division_instance(*p.cam1, *p.cam2, *p.E12, p.px1, p.px2, &inst[nd], &scale[nd])) {
        where[nd++] = b + i;
      } else {
        out[b + i] = itd_cameras(*p.cam1, *p.cam2, *p.E12, p.px1, p.px2, options, true);
      }
    }
    ITDResult res[kChunk];
    itd_division_batch(inst, nd, options, res);
    for (int i = 0; i < nd; ++i) {
      undo_scaling(scale[i], &res[i]);
      out[where[i]] = res[i];
    }
  }
}

void itd_cameras_batch(const Camera& cam1, const Camera& cam2, const Eigen::Matrix3d& E12,
                       const Eigen::Vector2d* px1, const Eigen::Vector2d* px2, int n,
                       const ITDOptions& options, ITDResult* out, bool force_generic) {
  DivisionInstance d0;
  DivisionScaling sc;
  if (force_generic || n == 0 || !division_instance(cam1, cam2, E12, px1[0], px2[0], &d0, &sc)) {
    for (int i = 0; i < n; ++i)
      out[i] = itd_cameras(cam1, cam2, E12, px1[i], px2[i], options, force_generic);
    return;
  }
  // Same cameras for every pair: the scaled F and coefficients are shared.
  constexpr int kChunk = 64;
  DivisionInstance inst[kChunk];
  for (int i = 0; i < kChunk; ++i) inst[i] = d0;
  for (int b = 0; b < n; b += kChunk) {
    const int m = std::min(kChunk, n - b);
    for (int i = 0; i < m; ++i) {
      inst[i].x1 << sc.s * (px1[b + i](0) - sc.cx1), sc.s * (px1[b + i](1) - sc.cy1);
      inst[i].x2 << sc.s * (px2[b + i](0) - sc.cx2), sc.s * (px2[b + i](1) - sc.cy2);
    }
    itd_division_batch(inst, m, options, out + b);
    for (int i = 0; i < m; ++i) undo_scaling(sc, &out[b + i]);
  }
}

}  // namespace radsfm

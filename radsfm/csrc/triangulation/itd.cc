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

// Division model u(x) = [x, y, 1 + a x^2 + b y^2] (7), with its gradient D (8).
struct DivisionU {
  double a, b;
  bool eval(const Eigen::Vector2d& x, Eigen::Vector3d* u, Mat23* D) const {
    *u << x(0), x(1), 1.0 + a * x(0) * x(0) + b * x(1) * x(1);
    *D << 1.0, 0.0, 2.0 * a * x(0), 0.0, 1.0, 2.0 * b * x(1);
    return true;
  }
  // Coefficients (ascending powers of lambda) of the three components of u(x - lambda n).
  void poly(const Eigen::Vector2d& x, const Eigen::Vector2d& n, double c[3][3]) const {
    c[0][0] = x(0), c[0][1] = -n(0), c[0][2] = 0.0;
    c[1][0] = x(1), c[1][1] = -n(1), c[1][2] = 0.0;
    c[2][0] = 1.0 + a * x(0) * x(0) + b * x(1) * x(1);
    c[2][1] = -2.0 * (a * x(0) * n(0) + b * x(1) * n(1));
    c[2][2] = a * n(0) * n(0) + b * n(1) * n(1);
  }
};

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

// (15) for the division model: g(lambda) = U1(lambda)^T F U2(lambda), a quartic.
bool solve_lambda_division(const DivisionU& m1, const DivisionU& m2, const Eigen::Matrix3d& F,
                           const Eigen::Vector2d& x1, const Eigen::Vector2d& n1,
                           const Eigen::Vector2d& x2, const Eigen::Vector2d& n2,
                           LambdaSolver solver, int max_newton, double* lambda) {
  double U1[3][3], U2[3][3];
  m1.poly(x1, n1, U1);
  m2.poly(x2, n2, U2);
  double g[5] = {0, 0, 0, 0, 0};  // ascending
  for (int i = 0; i < 3; ++i) {
    double v[3] = {0, 0, 0};  // (F U2)_i, ascending quadratic
    for (int j = 0; j < 3; ++j)
      for (int p = 0; p < 3; ++p) v[p] += F(i, j) * U2[j][p];
    for (int p = 0; p < 3; ++p)
      for (int q = 0; q < 3; ++q) g[p + q] += U1[i][p] * v[q];
  }
  const double desc[5] = {g[4], g[3], g[2], g[1], g[0]};
  if (solver == LambdaSolver::kQuartic) {
    double roots[4];
    const int n = solve_quartic_real(desc[0], desc[1], desc[2], desc[3], desc[4], roots);
    if (n == 0) return false;
    // (18): the cost is lambda^2 (|n1|^2 + |n2|^2), so the smallest |lambda| root minimises it.
    double best = roots[0];
    for (int i = 1; i < n; ++i)
      if (std::abs(roots[i]) < std::abs(best)) best = roots[i];
    *lambda = best;
    return std::isfinite(best);
  }
  // Newton from lambda = 0 on the quartic (root refinement, Sec. 2.3).
  double lam = 0.0;
  for (int it = 0; it < max_newton; ++it) {
    double p, dp;
    poly_eval(desc, 4, lam, &p, &dp);
    if (dp == 0.0 || !std::isfinite(dp)) {
      *lambda = lam;
      return p == 0.0;
    }
    const double step = p / dp;
    lam -= step;
    if (std::abs(step) <= 1e-15 * std::abs(lam) || step == 0.0) break;
  }
  *lambda = lam;
  return std::isfinite(lam);
}

// (15) for any model: Newton on g(lambda) = u(x1 - lambda n1)^T F u(x2 - lambda n2) with
// g'(lambda) = -(D1^T n1)^T F u2 - u1^T F (D2^T n2).
bool solve_lambda_generic(const CameraU& m1, const CameraU& m2, const Eigen::Matrix3d& F,
                          const Eigen::Vector2d& x1, const Eigen::Vector2d& n1,
                          const Eigen::Vector2d& x2, const Eigen::Vector2d& n2, double lam0,
                          int max_newton, double* lambda) {
  double lam = lam0;
  Eigen::Vector3d u1, u2;
  Mat23 D1, D2;
  for (int it = 0; it < max_newton; ++it) {
    if (!m1.eval(x1 - lam * n1, &u1, &D1) || !m2.eval(x2 - lam * n2, &u2, &D2)) {
      if (lam == lam0) return false;
      // Overshoot outside the model's domain: halve the last step and retry.
      lam = 0.5 * (lam + lam0);
      continue;
    }
    const Eigen::Vector3d Fu2 = F * u2;
    const double g = u1.dot(Fu2);
    const double dg = -(D1.transpose() * n1).dot(Fu2) - (F.transpose() * u1).dot(D2.transpose() * n2);
    if (dg == 0.0 || !std::isfinite(dg)) {
      *lambda = lam;
      return g == 0.0;
    }
    const double step = g / dg;
    lam0 = lam;
    lam -= step;
    if (std::abs(step) <= 1e-14 * std::abs(lam) || step == 0.0) break;
  }
  *lambda = lam;
  return std::isfinite(lam);
}

// Algorithm 1 over a pair of undistortion models.
template <typename U1, typename U2, typename LambdaFn>
ITDResult run_itd(const U1& m1, const U2& m2, const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                  const Eigen::Vector2d& x2, const ITDOptions& opt, LambdaFn&& solve_lambda) {
  ITDResult res;
  Eigen::Vector2d xk1 = x1, xk2 = x2;  // x^{k-1}
  Eigen::Vector3d u1, u2;
  Mat23 D1, D2;
  if (!m1.eval(xk1, &u1, &D1) || !m2.eval(xk2, &u2, &D2)) return res;
  double err_prev = std::numeric_limits<double>::infinity();
  double lam = 0.0;
  bool found = false;
  int k = 1;
  for (; k <= opt.max_iterations; ++k) {
    const Eigen::Vector2d n1 = D1 * (F * u2);                // (16)
    const Eigen::Vector2d n2 = D2 * (F.transpose() * u1);    // (17)
    const double nn = n1.squaredNorm() + n2.squaredNorm();
    if (!(nn > 0.0) || !std::isfinite(nn)) return res;       // F = 0 or degenerate gradients
    double lam_k;
    if (!solve_lambda(x1, n1, x2, n2, lam, &lam_k)) return res;
    const double err = lam_k * lam_k * nn;                   // (18) = (14)
    Eigen::Vector2d xn1 = x1 - lam_k * n1, xn2 = x2 - lam_k * n2;
    Eigen::Vector3d un1, un2;
    Mat23 Dn1, Dn2;
    if (!m1.eval(xn1, &un1, &Dn1) || !m2.eval(xn2, &un2, &Dn2)) return res;
    xk1 = xn1, xk2 = xn2, u1 = un1, u2 = un2, D1 = Dn1, D2 = Dn2, lam = lam_k;
    res.cost = err;
    if ((k > 1 && std::abs(err - err_prev) <= opt.eps1 * err) || err < opt.eps2) {
      found = true;
      break;
    }
    err_prev = err;
  }
  res.x1 = xk1;
  res.x2 = xk2;
  res.ray1 = u1;
  res.ray2 = u2;
  res.iterations = found ? k : opt.max_iterations;
  res.status = found ? ITDStatus::kConverged : ITDStatus::kMaxIterations;
  return res;
}

// Division-model parameters (a, b in (7) for centred pixels) and the principal point of a camera,
// for the models itd_division handles.
bool division_params(const Camera& cam, double* fx, double* fy, double* cx, double* cy,
                     double* k) {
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

ITDResult itd_division(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                       const Eigen::Vector2d& x2, double a1, double b1, double a2, double b2,
                       const ITDOptions& options) {
  const DivisionU m1{a1, b1}, m2{a2, b2};
  return run_itd(m1, m2, F, x1, x2, options,
                 [&](const Eigen::Vector2d& y1, const Eigen::Vector2d& n1,
                     const Eigen::Vector2d& y2, const Eigen::Vector2d& n2, double /*lam0*/,
                     double* lam) {
                   return solve_lambda_division(m1, m2, F, y1, n1, y2, n2, options.lambda_solver,
                                                options.max_newton_iterations, lam);
                 });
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
    const double s = 4.0 / (fx1 + fy1 + fx2 + fy2);
    const Eigen::Vector3d m1(1.0 / (s * fx1), 1.0 / (s * fy1), 1.0);
    const Eigen::Vector3d m2(1.0 / (s * fx2), 1.0 / (s * fy2), 1.0);
    const Eigen::Matrix3d F = m1.asDiagonal() * E12 * m2.asDiagonal();
    const Eigen::Vector2d y1(s * (px1(0) - cx1), s * (px1(1) - cy1));
    const Eigen::Vector2d y2(s * (px2(0) - cx2), s * (px2(1) - cy2));
    ITDResult r = itd_division(F, y1, y2, k1 * m1(0) * m1(0), k1 * m1(1) * m1(1),
                               k2 * m2(0) * m2(0), k2 * m2(1) * m2(1), options);
    if (r.status == ITDStatus::kFailed) return r;
    r.x1 = Eigen::Vector2d(r.x1(0) / s + cx1, r.x1(1) / s + cy1);
    r.x2 = Eigen::Vector2d(r.x2(0) / s + cx2, r.x2(1) / s + cy2);
    r.cost /= s * s;
    const Eigen::Vector3d ray1 = m1.asDiagonal() * r.ray1, ray2 = m2.asDiagonal() * r.ray2;
    if (ray1(2) == 0.0 || ray2(2) == 0.0) {
      r.status = ITDStatus::kFailed;
      return r;
    }
    r.ray1 = ray1 / ray1(2);
    r.ray2 = ray2 / ray2(2);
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

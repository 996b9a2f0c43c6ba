#include "solvers/rational_model.h"

#include "solvers/radial_newton_inverse.h"

#include <cmath>
#include <limits>

namespace radsfm::radial {
namespace {

// num(r), den(r) and their r-derivatives.
inline void num_den(const std::vector<double>& mu, const std::vector<double>& lambda, double r,
                    double* num, double* den, double* dnum, double* dden) {
  const double r2 = r * r;
  double n = 1, d = 1, dn = 0, dd = 0, pw = 1;  // pw = r^(2k-2)
  for (size_t k = 0; k < mu.size(); ++k) {
    dn += 2.0 * (k + 1) * mu[k] * pw * r;
    pw *= r2;
    n += mu[k] * pw;
  }
  pw = 1;
  for (size_t k = 0; k < lambda.size(); ++k) {
    dd += 2.0 * (k + 1) * lambda[k] * pw * r;
    pw *= r2;
    d += lambda[k] * pw;
  }
  *num = n;
  *den = d;
  *dnum = dn;
  *dden = dd;
}

}  // namespace

double rational_h(const std::vector<double>& mu, const std::vector<double>& lambda, double r,
                  double* dh_dr) {
  double n, d, dn, dd;
  num_den(mu, lambda, r, &n, &d, &dn, &dd);
  const double h = n / d;
  if (dh_dr) *dh_dr = (dn * d - n * dd) / (d * d);
  return h;
}

double rational_g(const std::vector<double>& mu, const std::vector<double>& lambda, double r,
                  double* dg_dr) {
  double dh;
  const double h = rational_h(mu, lambda, r, &dh);
  if (dg_dr) *dg_dr = h + r * dh;
  return r * h;
}

bool invert_rational_g(const std::vector<double>& mu, const std::vector<double>& lambda, double y,
                       double* r_out) {
  if (!(y >= 0) || !std::isfinite(y)) return false;
  if (y == 0) {
    *r_out = 0;
    return true;
  }
  if (mu.empty() && lambda.empty()) {
    *r_out = y;
    return true;
  }
  return newton_invert_g(
      y, y, 100,
      [&](double r, double* dg) {
        double dh;
        const double h = rational_h(mu, lambda, r, &dh);
        *dg = h + r * dh;
        return h;
      },
      r_out);
}

bool distort_radius(RadialModel model, const std::vector<double>& mu,
                    const std::vector<double>& lambda, double r_undist, double* r_dist) {
  if (model == RadialModel::kDistortion) {
    double dg;
    *r_dist = rational_g(mu, lambda, r_undist, &dg);
    return dg > 0 && std::isfinite(*r_dist);
  }
  return invert_rational_g(mu, lambda, r_undist, r_dist);
}

bool undistort_radius(RadialModel model, const std::vector<double>& mu,
                      const std::vector<double>& lambda, double r_dist, double* r_undist) {
  if (model == RadialModel::kUndistortion) {
    double dg;
    *r_undist = rational_g(mu, lambda, r_dist, &dg);
    return dg > 0 && std::isfinite(*r_undist);
  }
  return invert_rational_g(mu, lambda, r_dist, r_undist);
}

bool radial_scale(RadialModel model, const std::vector<double>& mu,
                  const std::vector<double>& lambda, double r, double* S, double* dS_dr,
                  double* dS_dmu, double* dS_dlambda) {
  // rr: the radius at which h is evaluated (D: r = |p|, U: rho with g(rho) = |p|).
  double rr = r;
  if (model == RadialModel::kUndistortion && !invert_rational_g(mu, lambda, r, &rr)) return false;
  double n, d, dn, dd;
  num_den(mu, lambda, rr, &n, &d, &dn, &dd);
  const double h = n / d;
  const double dh = (dn * d - n * dd) / (d * d);
  const double dg = h + rr * dh;
  if (!(h > 0) || !(dg > 0) || !std::isfinite(h)) return false;
  const double rr2 = rr * rr;
  if (model == RadialModel::kDistortion) {
    *S = h;
    if (dS_dr) *dS_dr = dh;
    double pw = 1;
    if (dS_dmu)
      for (size_t k = 0; k < mu.size(); ++k) {
        pw *= rr2;
        dS_dmu[k] = pw / d;
      }
    pw = 1;
    if (dS_dlambda)
      for (size_t k = 0; k < lambda.size(); ++k) {
        pw *= rr2;
        dS_dlambda[k] = -h * pw / d;
      }
    return true;
  }
  // U: S = 1 / h(rho), rho(r, theta) from g(rho) = r:
  //   dS/dr = -h'(rho) / (h^2 g'(rho)),  dS/dtheta = -(dh/dtheta) / (h g'(rho)).
  *S = 1.0 / h;
  if (dS_dr) *dS_dr = -dh / (h * h * dg);
  const double c = -1.0 / (h * dg);
  double pw = 1;
  if (dS_dmu)
    for (size_t k = 0; k < mu.size(); ++k) {
      pw *= rr2;
      dS_dmu[k] = c * pw / d;
    }
  pw = 1;
  if (dS_dlambda)
    for (size_t k = 0; k < lambda.size(); ++k) {
      pw *= rr2;
      dS_dlambda[k] = -c * h * pw / d;
    }
  return true;
}

bool project_camera_point(const RadialCamera& cam, const Eigen::Vector3d& Xc, Eigen::Vector2d* x) {
  if (!(Xc(2) > 0)) return false;
  const Eigen::Vector2d p = Xc.head<2>() / Xc(2);
  double S;
  if (!radial_scale(cam.model, cam.mu, cam.lambda, p.norm(), &S)) return false;
  *x = cam.f * S * p;
  return true;
}

}  // namespace radsfm::radial

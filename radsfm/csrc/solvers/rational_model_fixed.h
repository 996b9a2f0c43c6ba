// Fixed-size rational model (rational_model.h) for the hot loops of LO-RANSAC (MSAC scoring,
// Levenberg-Marquardt): U(NP, ND) / D(NP, ND) with the parameter counts as template arguments,
// so the polynomial loops unroll and nothing is allocated. Same conventions, validity rules and
// results as the runtime functions (radial_scale, project_camera_point), except that the Newton
// inverse of g (U models) starts at y / h(y) instead of y, and that the U(0,1) inverse is in
// closed form: g(rho) = rho / (1 + lambda rho^2) = y has the root on the
// branch through 0  rho = 2 y / (1 + sqrt(1 - 4 lambda y^2)), valid (g' > 0) iff
// 1 - 4 lambda y^2 > 0 (the division model of Fitzgibbon; cf. radial_types.h).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <limits>

#include "solvers/radial_newton_inverse.h"
#include "solvers/radial_types.h"

namespace radsfm::radial {

template <RadialModel M, int NP, int ND>
struct FixedRationalModel {
  static constexpr bool kUndist = M == RadialModel::kUndistortion;
  static constexpr int kParams = NP + ND;
  double mu[NP > 0 ? NP : 1] = {};
  double lam[ND > 0 ? ND : 1] = {};

  FixedRationalModel() = default;
  explicit FixedRationalModel(const RadialCamera& cam) {
    for (int k = 0; k < NP; ++k) mu[k] = cam.mu[k];
    for (int k = 0; k < ND; ++k) lam[k] = cam.lambda[k];
  }

  // num, den of h and their derivatives with respect to u = r^2.
  inline void num_den(double u, double* n, double* d, double* dn, double* dd) const {
    double a = 0, da = 0;
    for (int k = NP - 1; k >= 0; --k) {  // Horner: sum_k mu_k u^(k+1)
      da = da * u + a;
      a = a * u + mu[k];
    }
    *n = 1 + a * u;
    *dn = a + u * da;
    double b = 0, db = 0;
    for (int k = ND - 1; k >= 0; --k) {
      db = db * u + b;
      b = b * u + lam[k];
    }
    *d = 1 + b * u;
    *dd = b + u * db;
  }

  // h(r) and dg/dr at r (g = r h), with u = r^2.
  inline double h_dg(double u, double* dg, double* n_out = nullptr, double* d_out = nullptr,
                     double* dh_dr_over_r = nullptr) const {
    double n, d, dn, dd;
    num_den(u, &n, &d, &dn, &dd);
    // h = n / d, dh/du = (n' d - n d') / d^2 (dh/dr = 2 r dh/du); without a denominator
    // (ND = 0: every D model here, U(1,0)) no division, with one reciprocal otherwise.
    double h, dh_du;
    if constexpr (ND == 0) {
      h = n;
      dh_du = dn;
    } else {
      const double id = 1.0 / d;
      h = n * id;
      dh_du = (dn - h * dd) * id;
    }
    *dg = h + 2 * u * dh_du;
    if (n_out) *n_out = n;
    if (d_out) *d_out = d;
    if (dh_dr_over_r) *dh_dr_over_r = 2 * dh_du;
    return h;
  }

  // g(rho) = y for rho on the increasing branch through 0 (invert_rational_g's algorithm, at most
  // max_iter steps: the projections used for scoring stop early on points beyond the fold of
  // a wrong model, which the safeguarded iteration would otherwise bisect ~50 times).
  inline bool invert_g(double y, double* r_out, int max_iter = 100, double r_start = 0,
                       double accept_step = kAcceptStep) const {
    if (!(y >= 0) || !std::isfinite(y)) return false;
    if (y == 0) {
      *r_out = 0;
      return true;
    }
    if constexpr (NP == 0 && ND == 0) {
      *r_out = y;
      return true;
    } else if constexpr (NP == 0 && ND == 1) {
      const double disc = 1 - 4 * lam[0] * y * y;
      if (!(disc > 0)) return false;
      *r_out = 2 * y / (1 + std::sqrt(disc));
      return true;
    } else {
      // Start at the fixed-point step y / h(y) (closer than y for strong distortion; the
      // iteration and its safeguards: newton_invert_g).
      double r = y;
      if (r_start > 0) {
        r = r_start;  // caller's guess, e.g. the measured radius
      } else {
        double dg0;
        const double h0 = h_dg(y * y, &dg0);
        if (h0 > 0 && dg0 > 0 && std::isfinite(h0)) r = y / h0;
      }
      return newton_invert_g(
          y, r, max_iter, [this](double rr, double* dg) { return h_dg(rr * rr, dg); }, r_out,
          accept_step);
    }
  }

  // Radial scale S(|p|) with x = f S p (radial_scale without derivatives); U models: at most
  // kScoringIterations steps of the inverse (a valid point needs fewer than 10).
  static constexpr int kScoringIterations = 30;
  inline bool scale(double r, double* S) const {
    double rr = r;
    if constexpr (kUndist) {
      if (!invert_g(r, &rr, kScoringIterations)) return false;
    }
    double dg;
    const double h = h_dg(rr * rr, &dg);
    if (!(h > 0) || !(dg > 0) || !std::isfinite(h)) return false;
    *S = kUndist ? 1.0 / h : h;
    return true;
  }

  // radial_scale with dS/dr, dS/dmu_k, dS/dlambda_k. U models: *r_warm, if given and > 0, is
  // the start of the inverse of g (e.g. its value at a nearby camera) and receives the root.
  inline bool scale_derivs(double r, double* S, double* dS_dr, double* dS_dmu,
                           double* dS_dlam, double* r_warm = nullptr) const {
    double rr = r;
    if constexpr (kUndist) {
      if (!invert_g(r, &rr, 100, r_warm ? *r_warm : 0)) return false;
      if (r_warm) *r_warm = rr;
    }
    const double rr2 = rr * rr;
    double dg, n, d, dh_over_r;
    const double h = h_dg(rr2, &dg, &n, &d, &dh_over_r);
    if (!(h > 0) || !(dg > 0) || !std::isfinite(h)) return false;
    const double dh = dh_over_r * rr;
    if constexpr (!kUndist) {
      *S = h;
      *dS_dr = dh;
      double pw = 1;
      for (int k = 0; k < NP; ++k) {
        pw *= rr2;
        dS_dmu[k] = pw / d;
      }
      pw = 1;
      for (int k = 0; k < ND; ++k) {
        pw *= rr2;
        dS_dlam[k] = -h * pw / d;
      }
    } else {
      // S = 1 / h(rho), g(rho) = r: dS/dr = -h' / (h^2 g'), dS/dtheta = -(dh/dtheta) / (h g').
      *S = 1.0 / h;
      *dS_dr = -dh / (h * h * dg);
      const double c = -1.0 / (h * dg);
      double pw = 1;
      for (int k = 0; k < NP; ++k) {
        pw *= rr2;
        dS_dmu[k] = c * pw / d;
      }
      pw = 1;
      for (int k = 0; k < ND; ++k) {
        pw *= rr2;
        dS_dlam[k] = -c * h * pw / d;
      }
    }
    return true;
  }
};

// Camera with a fixed-size model: projection of world points (project_world_point).
template <RadialModel M, int NP, int ND>
struct FixedRadialCamera {
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  double f;
  FixedRationalModel<M, NP, ND> model;

  explicit FixedRadialCamera(const RadialCamera& cam) : R(cam.R), t(cam.t), f(cam.f), model(cam) {}

  // min(|projection - xm|^2, thr2) for a measured point xm (thr2 if not projectable). Exact: the
  // error's component across the radial line of the projection, |xm x p| / |p|, does not depend
  // on f or the distortion, so points with it above the threshold skip the radial model (and,
  // for U models, its inverse, which otherwise starts at the measured radius |xm| / f).
  inline double truncated_sq_error(const Eigen::Vector3d& X, const Eigen::Vector2d& xm,
                                   double thr2) const {
    const Eigen::Vector3d Xc = R * X + t;
    if (!(Xc(2) > 0)) return thr2;
    const Eigen::Vector2d p = Xc.head<2>() / Xc(2);
    const double r2 = p.squaredNorm();
    const double cross = xm(0) * p(1) - xm(1) * p(0);
    if (cross * cross >= thr2 * r2 && r2 > 0) return thr2;
    const double r = std::sqrt(r2);
    if constexpr (FixedRationalModel<M, NP, ND>::kUndist) {
      // The root rho of g(rho) = r is the distorted radius over f, so the projection is
      // f rho p / r (no evaluation of h at rho; h > 0, g' > 0 were checked by the iteration
      // at the point of its last step). Newton steps below kScoringAcceptStep end the
      // iteration: the projection is then exact to ~1e-12 normalised units (1e-9 px).
      double rho;
      if (!(r > 0)) return std::min(xm.squaredNorm(), thr2);
      if (!model.invert_g(r, &rho, FixedRationalModel<M, NP, ND>::kScoringIterations,
                          xm.norm() / f, kScoringAcceptStep))
        return thr2;
      return std::min((((f * rho) / r) * p - xm).squaredNorm(), thr2);
    } else {
      double dg;
      const double h = model.h_dg(r2, &dg);
      if (!(h > 0) || !(dg > 0) || !std::isfinite(h)) return thr2;
      return std::min((f * h * p - xm).squaredNorm(), thr2);
    }
  }
  static constexpr double kScoringAcceptStep = 1e-6;

  inline bool project(const Eigen::Vector3d& X, Eigen::Vector2d* x) const {
    const Eigen::Vector3d Xc = R * X + t;
    if (!(Xc(2) > 0)) return false;
    const Eigen::Vector2d p = Xc.head<2>() / Xc(2);
    double S;
    if (!model.scale(p.norm(), &S)) return false;
    *x = f * S * p;
    return true;
  }

  // project() for Levenberg-Marquardt: U models start the inverse of g at *r_warm (if > 0; the
  // root at a nearby camera converges in one or two Newton steps instead of four or five) and
  // store the root there; the full iteration budget of scale_derivs, not the scoring one.
  inline bool project_warm(const Eigen::Vector3d& X, Eigen::Vector2d* x, double* r_warm) const {
    if constexpr (!FixedRationalModel<M, NP, ND>::kUndist) {
      return project(X, x);
    } else {
      const Eigen::Vector3d Xc = R * X + t;
      if (!(Xc(2) > 0)) return false;
      const Eigen::Vector2d p = Xc.head<2>() / Xc(2);
      double rr;
      if (!model.invert_g(p.norm(), &rr, 100, *r_warm)) return false;
      *r_warm = rr;
      double dg;
      const double h = model.h_dg(rr * rr, &dg);
      if (!(h > 0) || !(dg > 0) || !std::isfinite(h)) return false;
      *x = (f / h) * p;
      return true;
    }
  }
};

}  // namespace radsfm::radial

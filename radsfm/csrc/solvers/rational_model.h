// Rational radial model of the paper's eq. (4) (conventions in radial_types.h):
//     h(r) = (1 + sum_k mu_k r^2k) / (1 + sum_k lambda_k r^2k),     g(r) = r h(r).
//   D(np, nd): x = f h(|p|) p            => |x| / f = g(|p|)
//   U(np, nd): p = h(|x| / f) x / f      => |p|     = g(|x| / f)
// where p is the pinhole projection (X_cam.xy / X_cam.z) and x the (centred, scaled) image point.
// Both models can thus be written as a radial scaling of the pinhole point,
//     x = f S(|p|) p,    S = h(|p|) (D),    S = 1 / h(rho), g(rho) = |p| (U),
// and projecting with a U model needs the inverse of g: a safeguarded 1D Newton iteration
// (radial_newton_inverse.h); the root is accepted only where g' > 0 (for a model increasing on
// [0, rho], as any usable lens model is over its image, this is the root on the branch through
// 0). D models are likewise rejected where g' <= 0 (beyond the fold the projection would wrap
// back into the image). U(0,1) is inverted in closed form: g(rho) = rho / (1 + lambda rho^2) = y
// has the root on the branch through 0  rho = 2 y / (1 + sqrt(1 - 4 lambda y^2)), valid (g' > 0)
// iff 1 - 4 lambda y^2 > 0 (the division model of Fitzgibbon).
// Everything here is scale-free: h takes |p| or |x| / f, so the same mu, lambda hold for
// normalised and pixel image coordinates (f scales with the image).
//
// ONE implementation, RationalModel<NP, ND>: with fixed counts (the hot loops of LO-RANSAC:
// MSAC scoring, Levenberg-Marquardt) the coefficients are stored inline and the polynomial loops
// unroll; with NP = ND = kDynamicSize (RuntimeRationalModel) it is a view on the std::vector
// coefficients of a RadialCamera, used by the runtime-sized free functions below.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <vector>

#include "solvers/radial_newton_inverse.h"
#include "solvers/radial_types.h"

namespace radsfm::radial {

inline constexpr int kDynamicSize = -1;

// Coefficient storage: inline arrays for fixed counts...
template <int NP, int ND>
struct RationalCoefficients {
  double mu[NP > 0 ? NP : 1] = {};
  double lam[ND > 0 ? ND : 1] = {};
  static constexpr int np() { return NP; }
  static constexpr int nd() { return ND; }
  RationalCoefficients() = default;
  explicit RationalCoefficients(const RadialCamera& cam) {
    for (int k = 0; k < NP; ++k) mu[k] = cam.mu[k];
    for (int k = 0; k < ND; ++k) lam[k] = cam.lambda[k];
  }
};

// ... or a non-owning view on runtime-sized vectors.
template <>
struct RationalCoefficients<kDynamicSize, kDynamicSize> {
  const double* mu = nullptr;
  const double* lam = nullptr;
  int np_ = 0, nd_ = 0;
  int np() const { return np_; }
  int nd() const { return nd_; }
  RationalCoefficients(const std::vector<double>& m, const std::vector<double>& l)
      : mu(m.data()),
        lam(l.data()),
        np_(static_cast<int>(m.size())),
        nd_(static_cast<int>(l.size())) {}
  explicit RationalCoefficients(const RadialCamera& cam)
      : RationalCoefficients(cam.mu, cam.lambda) {}
};

template <int NP, int ND>
struct RationalModel : RationalCoefficients<NP, ND> {
  using Coefficients = RationalCoefficients<NP, ND>;
  using Coefficients::Coefficients;
  using Coefficients::lam;
  using Coefficients::mu;
  using Coefficients::nd;
  using Coefficients::np;
  static constexpr int kParams = NP + ND;  // fixed counts only

  // Newton iterations of the U inverse in scale(): the projections used for scoring stop early
  // on points beyond the fold of a wrong model (a valid point needs fewer than 10), which the
  // safeguarded iteration would otherwise bisect ~50 times.
  static constexpr int kScoringIterations = 30;
  static constexpr int kFullIterations = 100;

  // num, den of h and their derivatives with respect to u = r^2.
  inline void num_den(double u, double* n, double* d, double* dn, double* dd) const {
    double a = 0, da = 0;
    for (int k = np() - 1; k >= 0; --k) {  // Horner: sum_k mu_k u^(k+1)
      da = da * u + a;
      a = a * u + mu[k];
    }
    *n = 1 + a * u;
    *dn = a + u * da;
    double b = 0, db = 0;
    for (int k = nd() - 1; k >= 0; --k) {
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
    // (every D model of the catalogue, U(1,0)) no division, with one reciprocal otherwise.
    double h, dh_du;
    bool no_denominator;
    if constexpr (ND != kDynamicSize) {
      no_denominator = ND == 0;
    } else {
      no_denominator = nd() == 0;
    }
    if (no_denominator) {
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

  // g(rho) = y for rho on the increasing branch through 0, at most max_iter Newton steps, started
  // at r_start if > 0, else at the fixed-point step y / h(y) (closer than y for strong
  // distortion). False if no such root was found (e.g. y beyond the fold of a non-monotone model)
  // or if g' <= 0 at the root.
  inline bool invert_g(double y, double* r_out, int max_iter = kFullIterations, double r_start = 0,
                       double accept_step = kAcceptStep) const {
    if (!(y >= 0) || !std::isfinite(y)) return false;
    if (y == 0) {
      *r_out = 0;
      return true;
    }
    // The case of the inverse: fixed at compile time for fixed counts.
    if constexpr (NP != kDynamicSize) {
      constexpr int kCase = inverse_case(NP, ND);
      if constexpr (kCase == kIdentity) {
        *r_out = y;
        return true;
      } else if constexpr (kCase == kDivision) {
        return invert_division(y, r_out);
      } else {
        return invert_newton(y, r_out, max_iter, r_start, accept_step);
      }
    } else {
      switch (inverse_case(np(), nd())) {
        case kIdentity:
          *r_out = y;
          return true;
        case kDivision:
          return invert_division(y, r_out);
        default:
          return invert_newton(y, r_out, max_iter, r_start, accept_step);
      }
    }
  }

  // How g is inverted: identity (no coefficients), closed form (U(0,1), the division model) or
  // Newton.
  static constexpr int kIdentity = 0, kDivision = 1, kNewton = 2;
  static constexpr int inverse_case(int np, int nd) {
    return np == 0 && nd == 0 ? kIdentity : (np == 0 && nd == 1 ? kDivision : kNewton);
  }
  inline bool invert_division(double y, double* r_out) const {
    const double disc = 1 - 4 * lam[0] * y * y;
    if (!(disc > 0)) return false;
    *r_out = 2 * y / (1 + std::sqrt(disc));
    return true;
  }
  inline bool invert_newton(double y, double* r_out, int max_iter, double r_start,
                            double accept_step) const {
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

  // Radial scale S(|p|) with x = f S p, and optionally dS/d|p| and dS/dmu_k, dS/dlambda_k
  // (arrays of size np and nd). False if the model is not invertible at this radius (U) or not
  // increasing there (g' <= 0: D, the point would fold back into the image). U models: the
  // inverse of g takes at most max_iter steps and starts at *r_warm if given and > 0 (e.g. its
  // value at a nearby camera), which then receives the root.
  template <RadialModel M>
  inline bool scale_impl(double r, double* S, double* dS_dr, double* dS_dmu, double* dS_dlam,
                         int max_iter, double* r_warm) const {
    constexpr bool kUndist = M == RadialModel::kUndistortion;
    double rr = r;
    if constexpr (kUndist) {
      if (!invert_g(r, &rr, max_iter, r_warm ? *r_warm : 0)) return false;
      if (r_warm) *r_warm = rr;
    }
    const double rr2 = rr * rr;
    double dg, n, d, dh_over_r;
    const double h = h_dg(rr2, &dg, &n, &d, &dh_over_r);
    if (!(h > 0) || !(dg > 0) || !std::isfinite(h)) return false;
    const double dh = dh_over_r * rr;
    // D: S = h. U: S = 1 / h(rho), g(rho) = r: dS/dr = -h' / (h^2 g'),
    // dS/dtheta = -(dh/dtheta) / (h g'), c = -1 / (h g').
    const double c = kUndist ? -1.0 / (h * dg) : 1.0;
    *S = kUndist ? 1.0 / h : h;
    if (dS_dr) *dS_dr = kUndist ? -dh / (h * h * dg) : dh;
    double pw = 1;
    if (dS_dmu)
      for (int k = 0; k < np(); ++k) {
        pw *= rr2;
        dS_dmu[k] = c * pw / d;
      }
    pw = 1;
    if (dS_dlam)
      for (int k = 0; k < nd(); ++k) {
        pw *= rr2;
        dS_dlam[k] = -c * h * pw / d;
      }
    return true;
  }

  // scale_impl without derivatives, kScoringIterations steps of the U inverse.
  template <RadialModel M>
  inline bool scale(double r, double* S) const {
    return scale_impl<M>(r, S, nullptr, nullptr, nullptr, kScoringIterations, nullptr);
  }
  // scale_impl with all derivatives and the full iteration budget.
  template <RadialModel M>
  inline bool scale_derivs(double r, double* S, double* dS_dr, double* dS_dmu, double* dS_dlam,
                           double* r_warm = nullptr) const {
    return scale_impl<M>(r, S, dS_dr, dS_dmu, dS_dlam, kFullIterations, r_warm);
  }
};

// The runtime-sized model (a view on std::vector coefficients).
using RuntimeRationalModel = RationalModel<kDynamicSize, kDynamicSize>;

// ---------------------------------------------------------------------------------------------
// Runtime-sized free functions (RuntimeRationalModel; the U inverse starts at y, with the full
// iteration budget).

// h(r) and optionally dh/dr.
double rational_h(const std::vector<double>& mu, const std::vector<double>& lambda, double r,
                  double* dh_dr = nullptr);

// g(r) = r h(r) and optionally dg/dr.
double rational_g(const std::vector<double>& mu, const std::vector<double>& lambda, double r,
                  double* dg_dr = nullptr);

// Solves g(r) = y for r >= 0 on the increasing branch through 0 (RationalModel::invert_g started
// at r = y). Returns false if no such root was found or if g' <= 0 at the root.
bool invert_rational_g(const std::vector<double>& mu, const std::vector<double>& lambda, double y,
                       double* r);

// Radius maps in units of f (distorted radius |x| / f <-> pinhole radius |p|).
//   distort_radius:   |p|     -> |x| / f     (D: g,      U: g^-1)
//   undistort_radius: |x| / f -> |p|         (D: g^-1,   U: g)
// Return false where the inverse does not exist (see invert_rational_g).
bool distort_radius(RadialModel model, const std::vector<double>& mu,
                    const std::vector<double>& lambda, double r_undist, double* r_dist);
bool undistort_radius(RadialModel model, const std::vector<double>& mu,
                      const std::vector<double>& lambda, double r_dist, double* r_undist);

// RationalModel::scale_impl for runtime-sized coefficients (derivative pointers may be null).
bool radial_scale(RadialModel model, const std::vector<double>& mu,
                  const std::vector<double>& lambda, double r, double* S, double* dS_dr = nullptr,
                  double* dS_dmu = nullptr, double* dS_dlambda = nullptr);

// Projects a camera-frame point to normalised image coordinates (centred, divided by the caller's
// scale; with the camera's f in the same units). Returns false if the point is not in front of the
// camera (z <= 0) or the radial model is not invertible there.
bool project_camera_point(const RadialCamera& cam, const Eigen::Vector3d& Xc, Eigen::Vector2d* x);

// Same for a world point (X_cam = R X + t).
inline bool project_world_point(const RadialCamera& cam, const Eigen::Vector3d& X,
                                Eigen::Vector2d* x) {
  return project_camera_point(cam, cam.R * X + cam.t, x);
}

}  // namespace radsfm::radial

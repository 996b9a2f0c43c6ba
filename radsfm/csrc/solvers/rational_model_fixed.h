// The fixed-size rational models of the hot loops of LO-RANSAC (MSAC scoring, Levenberg-Marquardt):
// U(NP, ND) / D(NP, ND) with the kind and the parameter counts as template arguments, so the
// polynomial loops unroll and nothing is allocated. The model itself is RationalModel<NP, ND> of
// rational_model.h (the one implementation, also behind the runtime-sized functions); here it
// only gets its kind, and a camera (projection of world points, MSAC's truncated error).
// Differences to the runtime-sized functions (radial_scale, project_camera_point): the Newton
// inverse of g (U models) starts at y / h(y) instead of y, and scale() stops it after
// kScoringIterations steps.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>

#include "solvers/radial_types.h"
#include "solvers/rational_model.h"

namespace radsfm::radial {

template <RadialModel M, int NP, int ND>
struct FixedRationalModel : RationalModel<NP, ND> {
  using Base = RationalModel<NP, ND>;
  static constexpr bool kUndist = M == RadialModel::kUndistortion;
  static_assert(NP >= 0 && ND >= 0, "FixedRationalModel: fixed coefficient counts");

  FixedRationalModel() = default;
  explicit FixedRationalModel(const RadialCamera& cam) : Base(cam) {}

  // Radial scale S(|p|) with x = f S p, without derivatives (U models: at most
  // kScoringIterations steps of the inverse, a valid point needs fewer than 10).
  inline bool scale(double r, double* S) const { return Base::template scale<M>(r, S); }

  // With dS/dr, dS/dmu_k, dS/dlambda_k. U models: *r_warm, if given and > 0, is the start of the
  // inverse of g (e.g. its value at a nearby camera) and receives the root.
  inline bool scale_derivs(double r, double* S, double* dS_dr, double* dS_dmu, double* dS_dlam,
                           double* r_warm = nullptr) const {
    return Base::template scale_derivs<M>(r, S, dS_dr, dS_dmu, dS_dlam, r_warm);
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
      if (!model.invert_g(r, &rho, FixedRationalModel<M, NP, ND>::kScoringIterations, xm.norm() / f,
                          kScoringAcceptStep))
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

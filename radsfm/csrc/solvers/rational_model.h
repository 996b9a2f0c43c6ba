// Rational radial model of the paper's eq. (4) (conventions in radial_types.h):
//     h(r) = (1 + sum_k mu_k r^2k) / (1 + sum_k lambda_k r^2k),     g(r) = r h(r).
//   D(np, nd): x = f h(|p|) p            => |x| / f = g(|p|)
//   U(np, nd): p = h(|x| / f) x / f      => |p|     = g(|x| / f)
// where p is the pinhole projection (X_cam.xy / X_cam.z) and x the (centred, scaled) image point.
// Both models can thus be written as a radial scaling of the pinhole point,
//     x = f S(|p|) p,    S = h(|p|) (D),    S = 1 / h(rho), g(rho) = |p| (U),
// and projecting with a U model needs the inverse of g: a safeguarded 1D Newton iteration started
// at rho_0 = |p| (the usual way to invert a radial model, as COLMAP does when undistorting); the
// root is accepted only where g' > 0 (for a model increasing on [0, rho], as any usable lens model
// is over its image, this is the root on the branch through 0). D models are likewise rejected
// where g' <= 0 (beyond the fold the projection would wrap back into the image).
// Everything here is scale-free: h takes |p| or |x| / f, so the same mu, lambda hold for
// normalised and pixel image coordinates (f scales with the image).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "solvers/radial_types.h"

namespace radsfm::radial {

// h(r) and optionally dh/dr.
double rational_h(const std::vector<double>& mu, const std::vector<double>& lambda, double r,
                  double* dh_dr = nullptr);

// g(r) = r h(r) and optionally dg/dr.
double rational_g(const std::vector<double>& mu, const std::vector<double>& lambda, double r,
                  double* dg_dr = nullptr);

// Solves g(r) = y for r >= 0 on the increasing branch through 0 (Newton from r = y, step halving
// when the residual grows, bracketed below by 0). Returns false if no such root was found (e.g. y
// beyond the fold of a non-monotone model) or if g' <= 0 at the root.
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

// Radial scale S(|p|) with x = f S p, and optionally dS/d|p| and dS/dmu_k, dS/dlambda_k (arrays of
// size np and nd). Returns false if the model is not invertible at this radius (U) or not
// increasing there (D: g'(|p|) <= 0, the point would fold back into the image).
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

#include "solvers/rational_model.h"

#include <cmath>

namespace radsfm::radial {

// The runtime-sized functions: RuntimeRationalModel (a view on the vectors), the U inverse
// started at y with the full iteration budget.

double rational_h(const std::vector<double>& mu, const std::vector<double>& lambda, double r,
                  double* dh_dr) {
  const RuntimeRationalModel m(mu, lambda);
  double dg, dh_over_r;
  const double h = m.h_dg(r * r, &dg, nullptr, nullptr, &dh_over_r);
  if (dh_dr) *dh_dr = dh_over_r * r;
  return h;
}

double rational_g(const std::vector<double>& mu, const std::vector<double>& lambda, double r,
                  double* dg_dr) {
  const RuntimeRationalModel m(mu, lambda);
  double dg;
  const double h = m.h_dg(r * r, &dg);
  if (dg_dr) *dg_dr = dg;
  return r * h;
}

bool invert_rational_g(const std::vector<double>& mu, const std::vector<double>& lambda, double y,
                       double* r) {
  const RuntimeRationalModel m(mu, lambda);
  return m.invert_g(y, r, RuntimeRationalModel::kFullIterations, y);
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
  const RuntimeRationalModel m(mu, lambda);
  double start = r;  // the U inverse starts at y = r
  constexpr int kIter = RuntimeRationalModel::kFullIterations;
  return model == RadialModel::kDistortion
             ? m.scale_impl<RadialModel::kDistortion>(r, S, dS_dr, dS_dmu, dS_dlambda, kIter,
                                                      nullptr)
             : m.scale_impl<RadialModel::kUndistortion>(r, S, dS_dr, dS_dmu, dS_dlambda, kIter,
                                                        &start);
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

#include "optim/point_refinement.h"

#include <Eigen/Dense>
#include <cmath>
#include <limits>

namespace radsfm {
namespace {

// Cost and (optionally) normal equations at X; +inf if any view cannot project it.
double evaluate(const ViewSet& views, const int* obs_image, const Eigen::Vector2d* obs_xy, int n,
                const Eigen::Vector3d& X, Eigen::Matrix3d* JtJ, Eigen::Vector3d* Jtr) {
  double cost = 0.0;
  if (JtJ) JtJ->setZero(), Jtr->setZero();
  for (int i = 0; i < n; ++i) {
    const int im = obs_image[i];
    Eigen::Vector2d px;
    Eigen::Matrix<double, 2, 3> J;
    if (!img_from_cam(views.camera(im), views.R[im] * X + views.t[im], &px, JtJ ? &J : nullptr))
      return std::numeric_limits<double>::infinity();
    const Eigen::Vector2d r = px - obs_xy[i];
    cost += r.squaredNorm();
    if (JtJ) {
      const Eigen::Matrix<double, 2, 3> JR = J * views.R[im];
      JtJ->noalias() += JR.transpose() * JR;
      Jtr->noalias() += JR.transpose() * r;
    }
  }
  return std::isfinite(cost) ? cost : std::numeric_limits<double>::infinity();
}

}  // namespace

bool refine_point(const ViewSet& views, const int* obs_image, const Eigen::Vector2d* obs_xy, int n,
                  const PointRefinementOptions& options, Eigen::Vector3d* X, double* final_cost,
                  int* iterations) {
  Eigen::Matrix3d JtJ;
  Eigen::Vector3d Jtr;
  double cost = evaluate(views, obs_image, obs_xy, n, *X, &JtJ, &Jtr);
  if (!std::isfinite(cost)) return false;
  double mu = 1e-4;
  int it = 0;
  for (; it < options.max_iterations; ++it) {
    bool accepted = false;
    for (int tries = 0; tries < 10 && !accepted; ++tries) {
      Eigen::Matrix3d A = JtJ;
      A.diagonal() += mu * JtJ.diagonal().cwiseMax(1e-12);
      const Eigen::Vector3d dX = A.ldlt().solve(-Jtr);
      if (!dX.allFinite()) {
        mu *= 10.0;
        continue;
      }
      const Eigen::Vector3d Xn = *X + dX;
      Eigen::Matrix3d JtJn;
      Eigen::Vector3d Jtrn;
      const double cn = evaluate(views, obs_image, obs_xy, n, Xn, &JtJn, &Jtrn);
      if (cn <= cost) {
        const double decrease = cost - cn;
        *X = Xn;
        JtJ = JtJn;
        Jtr = Jtrn;
        const bool small_step = dX.norm() <= options.step_tolerance * (X->norm() + 1e-300);
        const bool small_decrease = decrease <= options.cost_tolerance * (cost + 1e-300);
        cost = cn;
        mu = std::max(mu * 0.1, 1e-12);
        accepted = true;
        if (small_step || small_decrease) {
          if (final_cost) *final_cost = cost;
          if (iterations) *iterations = it + 1;
          return true;
        }
      } else {
        mu *= 10.0;
      }
    }
    if (!accepted) break;  // no descent direction left: at a minimum to working precision
  }
  if (final_cost) *final_cost = cost;
  if (iterations) *iterations = it;
  return true;
}

}  // namespace radsfm

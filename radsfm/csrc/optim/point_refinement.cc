#include "optim/point_refinement.h"

#include <Eigen/Dense>
#include <cmath>
#include <limits>

namespace radsfm {
namespace {

using Mat23 = Eigen::Matrix<double, 2, 3, Eigen::RowMajor>;

// Cost and normal equations (JtJ, Jtr) at X; +inf if any view cannot project it.
double evaluate(const ViewKernel* views, const int* obs_image, const Eigen::Vector2d* obs_xy, int n,
                const Eigen::Vector3d& X, Eigen::Matrix3d* JtJ, Eigen::Vector3d* Jtr) {
  double cost = 0.0;
  // Upper triangle of JtJ accumulated in scalars, mirrored at the end.
  double a00 = 0, a01 = 0, a02 = 0, a11 = 0, a12 = 0, a22 = 0, g0 = 0, g1 = 0, g2 = 0;
  for (int i = 0; i < n; ++i) {
    const ViewKernel& v = views[obs_image[i]];
    Eigen::Vector2d px;
    Mat23 J;
    if (!v.camera.project(v.R, v.t, X, &px, &J)) return std::numeric_limits<double>::infinity();
    const double r0 = px(0) - obs_xy[i](0), r1 = px(1) - obs_xy[i](1);
    cost += r0 * r0 + r1 * r1;
    const double* j = J.data();  // d pixel / d X, rows (j0 j1 j2), (j3 j4 j5)
    a00 += j[0] * j[0] + j[3] * j[3], a01 += j[0] * j[1] + j[3] * j[4];
    a02 += j[0] * j[2] + j[3] * j[5], a11 += j[1] * j[1] + j[4] * j[4];
    a12 += j[1] * j[2] + j[4] * j[5], a22 += j[2] * j[2] + j[5] * j[5];
    g0 += j[0] * r0 + j[3] * r1, g1 += j[1] * r0 + j[4] * r1, g2 += j[2] * r0 + j[5] * r1;
  }
  *JtJ << a00, a01, a02, a01, a11, a12, a02, a12, a22;
  *Jtr << g0, g1, g2;
  return std::isfinite(cost) ? cost : std::numeric_limits<double>::infinity();
}

}  // namespace

bool refine_point(const ViewKernel* views, const int* obs_image, const Eigen::Vector2d* obs_xy,
                  int n, const PointRefinementOptions& options, Eigen::Vector3d* X,
                  PointRefinementSummary* summary) {
  PointRefinementSummary sum;
  Eigen::Matrix3d JtJ;
  Eigen::Vector3d Jtr;
  double cost = evaluate(views, obs_image, obs_xy, n, *X, &JtJ, &Jtr);
  sum.evaluations = 1;
  if (!std::isfinite(cost)) {
    if (summary) *summary = sum;
    return false;
  }
  double mu = 1e-4;
  int it = 0;
  for (; it < options.max_iterations && !sum.converged; ++it) {
    bool accepted = false;
    for (int tries = 0; tries < 10 && !accepted; ++tries) {
      Eigen::Matrix3d A = JtJ;
      A.diagonal() += mu * JtJ.diagonal().cwiseMax(1e-12);
      const Eigen::Vector3d dX = A.ldlt().solve(-Jtr);
      if (!dX.allFinite()) {
        mu *= 10.0;
        continue;
      }
      // Decrease predicted by the Gauss-Newton model: cost - sum |r + J dX|^2
      // = -(2 dX.Jtr + dX^T JtJ dX) (> 0 for the damped step). Below the tolerance the optimum is
      // reached to working precision: stop without evaluating a step that changes nothing. (Only
      // for mild damping: a heavily damped step can predict little away from the optimum too.)
      const double predicted = -(2.0 * dX.dot(Jtr) + dX.dot(JtJ * dX));
      if (mu <= 1.0 && !(predicted > options.cost_tolerance * cost)) {
        sum.converged = true;
        break;
      }
      const Eigen::Vector3d Xn = *X + dX;
      Eigen::Matrix3d JtJn;
      Eigen::Vector3d Jtrn;
      const double cn = evaluate(views, obs_image, obs_xy, n, Xn, &JtJn, &Jtrn);
      ++sum.evaluations;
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
        ++sum.iterations;
        sum.converged = small_step || small_decrease;
      } else {
        mu *= 10.0;
      }
    }
    if (!accepted && !sum.converged) {
      sum.converged = true;  // no descent direction left: at a minimum to working precision
      break;
    }
  }
  sum.cost = cost;
  if (summary) *summary = sum;
  return true;
}

bool refine_point(const ViewSet& views, const int* obs_image, const Eigen::Vector2d* obs_xy, int n,
                  const PointRefinementOptions& options, Eigen::Vector3d* X, double* final_cost,
                  int* iterations) {
  const std::vector<ViewKernel> k = views.kernels();
  PointRefinementSummary s;
  const bool ok = refine_point(k.data(), obs_image, obs_xy, n, options, X, &s);
  if (final_cost) *final_cost = s.cost;
  if (iterations) *iterations = s.iterations;
  return ok;
}

}  // namespace radsfm

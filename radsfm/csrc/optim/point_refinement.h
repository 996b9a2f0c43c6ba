// Levenberg-Marquardt refinement of one 3D point on the distorted reprojection error (pixels):
//   min_X  sum_i | img_from_cam(cam_i, R_i X + t_i) - x_i |^2
// with the exact Jacobian J_i = d img_from_cam / d p * R_i (3 unknowns, 3x3 normal equations).
// A step that puts the point behind a camera is rejected like a cost increase. The iteration stops
// when a step is below step_tolerance relative to |X|, or when the cost decrease, actual or
// predicted by the Gauss-Newton model (sum_i |r_i + J_i dX|^2), is below cost_tolerance relative
// to the cost: the predicted test ends the iteration at the optimum without the trial evaluations
// (and rejections) of steps that can only change the cost by round-off. Returns false if the
// initial point cannot be projected into every given view.
#pragma once

#include <Eigen/Core>

#include "triangulation/views.h"

namespace radsfm {

struct PointRefinementOptions {
  int max_iterations = 20;
  double step_tolerance = 1e-10;  // relative |dX| / |X| to stop (1e-10 of 10 m = 1 nm)
  double cost_tolerance = 1e-12;  // relative cost decrease to stop
};

struct PointRefinementSummary {
  double cost = 0.0;       // final sum of squared residuals (px^2)
  int iterations = 0;      // accepted steps
  int evaluations = 0;     // cost + Jacobian evaluations over all observations
  bool converged = false;  // stopped by a tolerance (not by max_iterations)
};

// views[obs_image[i]], obs_xy[i] for the n observations to use (views: ViewSet::kernels()).
bool refine_point(const ViewKernel* views, const int* obs_image, const Eigen::Vector2d* obs_xy,
                  int n, const PointRefinementOptions& options, Eigen::Vector3d* X,
                  PointRefinementSummary* summary = nullptr);

// The same on a ViewSet (resolves its kernels first).
bool refine_point(const ViewSet& views, const int* obs_image, const Eigen::Vector2d* obs_xy, int n,
                  const PointRefinementOptions& options, Eigen::Vector3d* X,
                  double* final_cost = nullptr, int* iterations = nullptr);

}  // namespace radsfm

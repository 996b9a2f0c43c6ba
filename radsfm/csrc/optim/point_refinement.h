// Levenberg-Marquardt refinement of one 3D point on the distorted reprojection error (pixels):
//   min_X  sum_i | img_from_cam(cam_i, R_i X + t_i) - x_i |^2
// with the exact Jacobian J_i = d img_from_cam / d p * R_i (3 unknowns, 3x3 normal equations).
// A step that puts the point behind a camera is rejected like a cost increase. Returns false if the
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

// obs_image[i], obs_xy[i] for the n observations to use.
bool refine_point(const ViewSet& views, const int* obs_image, const Eigen::Vector2d* obs_xy, int n,
                  const PointRefinementOptions& options, Eigen::Vector3d* X,
                  double* final_cost = nullptr, int* iterations = nullptr);

}  // namespace radsfm

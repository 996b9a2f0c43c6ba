// Lindstrom's niter2: two-view optimal triangulation in *undistorted* coordinates (IT).
// P. Lindstrom, "Triangulation made easy", CVPR 2010, the two-iteration closed form (niter2).
//
// Minimises |x1 - x^1|^2 + |x2 - x^2|^2 subject to [x^1;1]^T F [x^2;1] = 0 for points already
// undistorted (pinhole). Exact for pinhole cameras up to its (non-)convergence after two steps;
// with distortion the undistorted metric differs from the image one, which is what ITD fixes.
// Degenerate: F = 0 or a point on an epipole with b^2 < ac returns false.
#pragma once

#include <Eigen/Core>

#include "camera/models.h"

namespace radsfm {

bool lindstrom_niter2(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                      const Eigen::Vector2d& x2, Eigen::Vector2d* x1_corr,
                      Eigen::Vector2d* x2_corr);

// IT on COLMAP cameras: undistort both pixels (cam_from_img), express them as undistorted pixels
// f * uv (common scale for conditioning), correct with niter2, and return the corrected normalised
// rays [u, v, 1]. E12 as in itd_cameras.
bool lindstrom_cameras(const Camera& cam1, const Camera& cam2, const Eigen::Matrix3d& E12,
                       const Eigen::Vector2d& px1, const Eigen::Vector2d& px2,
                       Eigen::Vector3d* ray1, Eigen::Vector3d* ray2);

}  // namespace radsfm

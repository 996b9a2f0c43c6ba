// Linear (DLT) and midpoint triangulation from normalised rays, any number of views.
// Hartley & Zisserman, Multiple View Geometry, Sec. 12.2 (DLT) and the midpoint method.
//
// Views are cam_from_world poses (R, t); rays are normalised camera-frame directions [u, v, 1] (or
// any scaling). DLT solves the homogeneous 2n x 4 system by SVD (smallest right singular vector);
// midpoint minimises the sum of squared distances to the rays (3x3 normal equations).
// Degenerate: fewer than two views, parallel rays (zero baseline or zero angle), or a point at
// infinity return false.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace radsfm {

struct RayView {
  Eigen::Matrix3d R;    // cam_from_world rotation
  Eigen::Vector3d t;    // cam_from_world translation
  Eigen::Vector3d ray;  // camera-frame direction of the observation
};

bool triangulate_dlt(const RayView* views, int n, Eigen::Vector3d* X);
bool triangulate_midpoint(const RayView* views, int n, Eigen::Vector3d* X);

// Two rays that satisfy the epipolar constraint exactly (output of ITD / niter2) intersect; this is
// the closed-form intersection (the two-view midpoint).
bool triangulate_two_rays(const RayView& v1, const RayView& v2, Eigen::Vector3d* X);

}  // namespace radsfm

// The registered images a set of tracks is seen from: camera intrinsics and cam_from_world poses,
// indexed by a dense image index (the Python side maps COLMAP image ids to it).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <limits>
#include <vector>

#include "camera/models.h"

namespace radsfm {

// One image resolved for the inner loops (scoring, point refinement): pose, camera centre and the
// camera's projector (model dispatched once, see CameraProjector). Built from a ViewSet by
// ViewSet::kernels(), valid while the ViewSet lives.
struct ViewKernel {
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  Eigen::Vector3d center;
  CameraProjector camera;
  // Distorted reprojection error (px) of world point X at observation xy; +inf if X cannot be
  // projected (as ViewSet::reprojection_error).
  double reprojection_error(const Eigen::Vector3d& X, const Eigen::Vector2d& xy) const {
    Eigen::Vector2d px;
    if (!camera.project(R, t, X, &px)) return std::numeric_limits<double>::infinity();
    const double e = (px - xy).norm();
    return std::isfinite(e) ? e : std::numeric_limits<double>::infinity();
  }
};

struct ViewSet {
  std::vector<Camera> cameras;     // distinct cameras
  std::vector<int> image_camera;   // image index -> index into cameras
  std::vector<Eigen::Matrix3d> R;  // image index -> cam_from_world rotation
  std::vector<Eigen::Vector3d> t;  // image index -> cam_from_world translation

  int num_images() const { return static_cast<int>(image_camera.size()); }
  const Camera& camera(int image) const { return cameras[image_camera[image]]; }
  Eigen::Vector3d center(int image) const { return -R[image].transpose() * t[image]; }
  // Essential matrix E12 with uvh1^T E12 uvh2 = 0 for normalised homogeneous points of images i, j.
  Eigen::Matrix3d essential(int i, int j) const;
  // Distorted reprojection error (px) of world point X in image i at observation xy; +inf if the
  // point is behind the camera or cannot be projected.
  double reprojection_error(int image, const Eigen::Vector3d& X, const Eigen::Vector2d& xy) const;
  // One ViewKernel per image (index as the images).
  std::vector<ViewKernel> kernels() const;
};

}  // namespace radsfm

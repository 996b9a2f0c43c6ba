// Shared types of the radial-distortion absolute pose solvers (Larsson, Sattler, Kukelova,
// Pollefeys, "Revisiting Radial Distortion Absolute Pose", ICCV 2019; "the paper" below).
//
// Conventions (all solvers):
//   * COLMAP-style cam_from_world: X_cam = R X + t.
//   * Image points x are centred on the principal point (= distortion centre) and divided by a
//     scale chosen by the caller (e.g. the image half-diagonal). Focal lengths, poses and
//     distortion parameters are returned in these normalised image units.
//   * Rational radial model of the paper's eq. (4):
//         h(r) = (1 + mu_1 r^2 + ... + mu_np r^(2 np)) / (1 + lambda_1 r^2 + ... + lambda_nd r^(2
//         nd)).
//     D(np, nd), distortion model, eq. (2) with K = diag(f, f, 1):
//         x = f * h(|p|) * p,            p = (X_cam.x, X_cam.y) / X_cam.z   (pinhole projection).
//     U(np, nd), undistortion model, eq. (3):
//         p = h(|x| / f) * x / f.
//     So D(2,0) is COLMAP's RADIAL / OpenCV k1,k2 (mu = k1,k2), D(3,3) OpenCV's rational model
//     (mu = k1,k2,k3, lambda = k4,k5,k6) and U(0,1) the one-parameter division model
//     p = x / (f (1 + lambda_1 |x|^2 / f^2)), all without tangential terms.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace radsfm::radial {

// 1D radial camera: the first two rows of [R | t] (t3 is unobservable from radial constraints).
// R is a full rotation: its third row is r1 x r2.
struct RadialPose1D {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
};

enum class RadialModel { kUndistortion = 0, kDistortion = 1 };

// Full camera: pose (t3 included), focal length and rational model parameters (see above).
struct RadialCamera {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double f = 1.0;
  RadialModel model = RadialModel::kDistortion;
  std::vector<double> mu;      // numerator coefficients, np entries
  std::vector<double> lambda;  // denominator coefficients, nd entries
};

using Points2D = std::vector<Eigen::Vector2d>;
using Points3D = std::vector<Eigen::Vector3d>;

}  // namespace radsfm::radial

#include "triangulation/lindstrom.h"

#include <cmath>

namespace radsfm {

bool lindstrom_niter2(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                      const Eigen::Vector2d& x2, Eigen::Vector2d* x1_corr,
                      Eigen::Vector2d* x2_corr) {
  const Eigen::Vector3d h1(x1(0), x1(1), 1.0), h2(x2(0), x2(1), 1.0);
  const Eigen::Matrix2d Ft = F.topLeftCorner<2, 2>();   // S F S^T
  Eigen::Vector2d n1 = (F * h2).head<2>();              // S F x2
  Eigen::Vector2d n2 = (F.transpose() * h1).head<2>();  // S F^T x1
  const double a = n1.dot(Ft * n2);
  const double b = 0.5 * (n1.squaredNorm() + n2.squaredNorm());
  const double c = h1.dot(F * h2);
  const double disc = b * b - a * c;
  if (!(disc >= 0.0) || !(b > 0.0)) return false;
  const double d = std::sqrt(disc);
  double lambda = c / (b + d);
  Eigen::Vector2d dx1 = lambda * n1, dx2 = lambda * n2;
  n1 -= Ft * dx2;
  n2 -= Ft.transpose() * dx1;
  const double nn = n1.squaredNorm() + n2.squaredNorm();
  if (!(nn > 0.0)) return false;
  lambda *= 2.0 * d / nn;
  dx1 = lambda * n1;
  dx2 = lambda * n2;
  *x1_corr = x1 - dx1;
  *x2_corr = x2 - dx2;
  return std::isfinite((*x1_corr)(0) + (*x2_corr)(0));
}

bool lindstrom_cameras(const Camera& cam1, const Camera& cam2, const Eigen::Matrix3d& E12,
                       const Eigen::Vector2d& px1, const Eigen::Vector2d& px2,
                       Eigen::Vector3d* ray1, Eigen::Vector3d* ray2) {
  Eigen::Vector2d uv1, uv2;
  if (!cam_from_img_uv(cam1, px1, &uv1) || !cam_from_img_uv(cam2, px2, &uv2)) return false;
  const Eigen::Vector2d f1 = focal_lengths(cam1), f2 = focal_lengths(cam2);
  // Undistorted pixels y = s f uv with a common s, so the metric is the undistorted image's.
  const double s = 4.0 / (f1.sum() + f2.sum());
  const Eigen::Vector3d m1(1.0 / (s * f1(0)), 1.0 / (s * f1(1)), 1.0);
  const Eigen::Vector3d m2(1.0 / (s * f2(0)), 1.0 / (s * f2(1)), 1.0);
  const Eigen::Matrix3d F = m1.asDiagonal() * E12 * m2.asDiagonal();
  const Eigen::Vector2d y1 = uv1.cwiseQuotient(m1.head<2>()), y2 = uv2.cwiseQuotient(m2.head<2>());
  Eigen::Vector2d c1, c2;
  if (!lindstrom_niter2(F, y1, y2, &c1, &c2)) return false;
  *ray1 << c1.cwiseProduct(m1.head<2>()), 1.0;
  *ray2 << c2.cwiseProduct(m2.head<2>()), 1.0;
  return true;
}

}  // namespace radsfm

#include "triangulation/linear.h"

#include <Eigen/Dense>
#include <cmath>

namespace radsfm {

bool triangulate_dlt(const RayView* views, int n, Eigen::Vector3d* X) {
  if (n < 2) return false;
  Eigen::Matrix4d AtA = Eigen::Matrix4d::Zero();
  for (int i = 0; i < n; ++i) {
    Eigen::Matrix<double, 3, 4> P;
    P << views[i].R, views[i].t;
    const Eigen::Vector3d r = views[i].ray.normalized();
    // Two independent rows of [r]_x P X = 0 (choose by the dominant ray component).
    Eigen::Matrix<double, 2, 4> A;
    if (std::abs(r(2)) >= std::abs(r(0)) && std::abs(r(2)) >= std::abs(r(1))) {
      A.row(0) = r(0) * P.row(2) - r(2) * P.row(0);
      A.row(1) = r(1) * P.row(2) - r(2) * P.row(1);
    } else if (std::abs(r(0)) >= std::abs(r(1))) {
      A.row(0) = r(1) * P.row(0) - r(0) * P.row(1);
      A.row(1) = r(2) * P.row(0) - r(0) * P.row(2);
    } else {
      A.row(0) = r(0) * P.row(1) - r(1) * P.row(0);
      A.row(1) = r(2) * P.row(1) - r(1) * P.row(2);
    }
    AtA.noalias() += A.transpose() * A;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> es(AtA);
  const Eigen::Vector4d h = es.eigenvectors().col(0);
  // Reject (near) points at infinity and rank-deficient systems (parallel rays).
  const Eigen::Vector4d ev = es.eigenvalues();
  if (!(ev(1) > 1e-14 * ev(3))) return false;
  if (std::abs(h(3)) < 1e-12 * h.head<3>().norm()) return false;
  *X = h.head<3>() / h(3);
  return X->allFinite();
}

bool triangulate_midpoint(const RayView* views, int n, Eigen::Vector3d* X) {
  if (n < 2) return false;
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d d = (views[i].R.transpose() * views[i].ray).normalized();
    const Eigen::Vector3d C = -views[i].R.transpose() * views[i].t;
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += P;
    b += P * C;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(A);
  if (!(es.eigenvalues()(0) > 1e-12 * es.eigenvalues()(2))) return false;
  *X = A.ldlt().solve(b);
  return X->allFinite();
}

bool triangulate_two_rays(const RayView& v1, const RayView& v2, Eigen::Vector3d* X) {
  const Eigen::Vector3d d1 = v1.R.transpose() * v1.ray, d2 = v2.R.transpose() * v2.ray;
  const Eigen::Vector3d C1 = -v1.R.transpose() * v1.t, C2 = -v2.R.transpose() * v2.t;
  // Closest points C1 + s1 d1 and C2 + s2 d2: 2x2 normal equations.
  const double a = d1.dot(d1), b = d1.dot(d2), c = d2.dot(d2);
  const Eigen::Vector3d w = C1 - C2;
  const double d = d1.dot(w), e = d2.dot(w);
  const double den = a * c - b * b;
  if (!(den > 1e-14 * a * c)) return false;  // parallel rays
  const double s1 = (b * e - c * d) / den;
  const double s2 = (a * e - b * d) / den;
  *X = 0.5 * ((C1 + s1 * d1) + (C2 + s2 * d2));
  return X->allFinite();
}

}  // namespace radsfm

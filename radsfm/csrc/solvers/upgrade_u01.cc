#include "solvers/upgrade_u01.h"

#include <Eigen/Dense>
#include <cmath>
#include <limits>

namespace radsfm::radial {

int upgrade_u01(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, double damping) {
  out->clear();
  const size_t n = std::min(x.size(), X.size());
  if (n < 3) return 0;
  // Normalisation: shift by mean depth, scale by RMS distance to the centroid.
  Eigen::Vector3d cen = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) cen += pose.R * X[i];
  cen /= static_cast<double>(n);
  double ss = 0;
  for (size_t i = 0; i < n; ++i) ss += (pose.R * X[i] - cen).squaredNorm();
  const double sigma = std::sqrt(ss / n);
  if (!(sigma > 0)) return 0;
  const double inv = 1.0 / sigma;
  const Eigen::Vector2d t12 = pose.t;
  const double zbar = cen(2);
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  double zmin = std::numeric_limits<double>::infinity(), zvar = 0;
  int used = 0;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d Xc = pose.R * X[i];
    const double z = (Xc(2) - zbar) * inv;
    zmin = std::min(zmin, z);
    zvar += z * z;
    const double s = x[i].norm();
    if (s <= 1e-12) continue;
    const double beta = x[i].dot(Xc.head<2>() + t12) * inv / s;
    const Eigen::Vector3d a(s, -beta, -beta * s * s);  // unknowns (tau, f, lambda')
    H += a * a.transpose();
    g += a * (-s * z);
    ++used;
  }
  if (used < 3 || std::sqrt(zvar / n) < 1e-8) return 0;
  if (damping > 0) H(2, 2) += damping * H.trace() / 3.0;
  // Rank check on the normal matrix (condition number below 1e20 <=> system cond below 1e10).
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(H, Eigen::EigenvaluesOnly);
  if (!(es.eigenvalues()(0) > 1e-20 * es.eigenvalues()(2))) return 0;
  const Eigen::Vector3d sol = H.ldlt().solve(g);
  const double tau = sol(0), f = sol(1);
  if (!sol.allFinite() || !(f > 0) || !(tau + zmin > 0)) return 0;
  RadialCamera cam;
  cam.R = pose.R;
  cam.t << pose.t, sigma * tau - zbar;
  cam.f = f;
  cam.model = RadialModel::kUndistortion;
  cam.lambda = {sol(2) * f};
  out->push_back(cam);
  return 1;
}

}  // namespace radsfm::radial

#include "solvers/upgrade_u01.h"

#include <Eigen/Dense>
#include <cmath>
#include <limits>

namespace radsfm::radial {

int upgrade_u01(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, double damping) {
  const size_t n = std::min(x.size(), X.size());
  if (n < 3) {
    out->clear();
    return 0;
  }
  // Normalisation: shift by mean depth, scale by RMS distance to the centroid.
  constexpr int kInline = 16;
  Eigen::Vector3d buf[kInline];
  std::vector<Eigen::Vector3d> heap;
  Eigen::Vector3d* Y = buf;
  if (n > kInline) {
    heap.resize(n);
    Y = heap.data();
  }
  Eigen::Vector3d cen = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    Y[i] = pose.R * X[i];
    cen += Y[i];
  }
  cen /= static_cast<double>(n);
  double ss = 0;
  for (size_t i = 0; i < n; ++i) ss += (Y[i] - cen).squaredNorm();
  const double sigma = std::sqrt(ss / n);
  if (!(sigma > 0)) {
    out->clear();
    return 0;
  }
  const double inv = 1.0 / sigma;
  const Eigen::Vector2d t12 = pose.t;
  const double zbar = cen(2);
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  double zmin = std::numeric_limits<double>::infinity(), zvar = 0;
  int used = 0;
  for (size_t i = 0; i < n; ++i) {
    const double z = (Y[i](2) - zbar) * inv;
    zmin = std::min(zmin, z);
    zvar += z * z;
    const double s = x[i].norm();
    if (s <= 1e-12) continue;
    const double beta = x[i].dot(Y[i].head<2>() + t12) * inv / s;
    const Eigen::Vector3d a(s, -beta, -beta * s * s);  // unknowns (tau, f, lambda')
    H.selfadjointView<Eigen::Lower>().rankUpdate(a);
    g += a * (-s * z);
    ++used;
  }
  H.triangularView<Eigen::StrictlyUpper>() = H.transpose();
  if (used < 3 || std::sqrt(zvar / n) < 1e-8) {
    out->clear();
    return 0;
  }
  if (damping > 0) H(2, 2) += damping * H.trace() / 3.0;
  // Rank check on the normal matrix: condition number below 1e14 (system below 1e7). The
  // closed-form 3x3 eigenvalues resolve lambda_min only to ~1e-16 lambda_max, hence not lower.
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
  es.computeDirect(H, Eigen::EigenvaluesOnly);
  if (!(es.eigenvalues()(0) > 1e-14 * es.eigenvalues()(2))) {
    out->clear();
    return 0;
  }
  const Eigen::Vector3d sol = H.ldlt().solve(g);
  const double tau = sol(0), f = sol(1);
  if (!sol.allFinite() || !(f > 0) || !(tau + zmin > 0)) {
    out->clear();
    return 0;
  }
  out->resize(1);  // reuses the element (and its lambda's capacity) of the previous call
  RadialCamera& cam = (*out)[0];
  cam.R = pose.R;
  cam.t << pose.t, sigma * tau - zbar;
  cam.f = f;
  cam.model = RadialModel::kUndistortion;
  cam.mu.clear();
  cam.lambda.assign(1, sol(2) * f);
  return 1;
}

}  // namespace radsfm::radial

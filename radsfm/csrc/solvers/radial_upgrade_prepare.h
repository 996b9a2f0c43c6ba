// The point preparation shared by the runtime-sized (radial_upgrade.cc) and fixed-size
// (radial_upgrade_impl.h) upgrade solvers of radial_upgrade.h: camera-frame points, the
// normalisation (shift by the mean depth z_bar, scale by the RMS spread sigma), the cheirality
// bound and the selection of the informative points. Each solver turns the informative points
// into its own per-point data through `emit`.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "solvers/radial_upgrade.h"

namespace radsfm::radial {

// A vector of T with inline storage for up to S elements (heap beyond). Not copyable.
template <class T, int S>
class SmallBuffer {
 public:
  SmallBuffer() = default;
  SmallBuffer(const SmallBuffer&) = delete;
  SmallBuffer& operator=(const SmallBuffer&) = delete;
  void resize(int n) {
    n_ = n;
    if (n > S) {
      heap_.resize(n);
      p_ = heap_.data();
    } else {
      p_ = buf_;
    }
  }
  int size() const { return n_; }
  T& operator[](int i) { return p_[i]; }
  const T& operator[](int i) const { return p_[i]; }

 private:
  T buf_[S];
  std::vector<T> heap_;
  T* p_ = buf_;
  int n_ = 0;
};

inline constexpr int kInlinePoints = 16;  // points kept on the stack (minimal samples have <= 8)

// Normalisation of a prepared sample.
struct UpgradeFrame {
  double zmin = 0;   // min normalised z over all points (cheirality: t3 > -zmin)
  double zbar = 0;   // mean camera-frame depth
  double sigma = 1;  // RMS distance of the camera-frame points to their centroid
};

// For every informative point i (|x_i| > kMinRadius and its image direction not orthogonal to
// its radial line: |x . q| > kMinAlign |x| |q|), calls emit(s, beta, q, z) with s = |x_i|,
// q = the camera-frame (X, Y) over sigma, beta = (x_i / s) . q and z = the normalised depth
// (z - z_bar) / sigma. Returns false on an empty sample, a zero spread or a fronto-parallel
// scene (std of z below kFrontoTol, Sec. 4.3), the degenerate cases of radial_upgrade.h.
template <class Emit>
inline bool prepare_upgrade_points(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                                   UpgradeFrame* F, Emit&& emit) {
  using namespace upgrade_tol;
  const int N = static_cast<int>(std::min(x.size(), X.size()));
  if (N == 0) return false;
  SmallBuffer<Eigen::Vector3d, kInlinePoints> Xc;
  Xc.resize(N);
  Eigen::Vector3d cen = Eigen::Vector3d::Zero();
  for (int i = 0; i < N; ++i) {
    Xc[i] = pose.R * X[i];
    Xc[i].template head<2>() += pose.t;
    cen += Xc[i];
  }
  cen /= static_cast<double>(N);
  double ss = 0;
  for (int i = 0; i < N; ++i) ss += (Xc[i] - cen).squaredNorm();
  F->sigma = std::sqrt(ss / N);
  if (!(F->sigma > 0)) return false;
  F->zbar = cen(2);
  const double inv_sigma = 1.0 / F->sigma;
  double zvar = 0;
  F->zmin = std::numeric_limits<double>::infinity();
  for (int i = 0; i < N; ++i) {
    const double z = (Xc[i](2) - F->zbar) * inv_sigma;
    zvar += z * z;
    F->zmin = std::min(F->zmin, z);
    const double s = x[i].norm();
    if (s <= kMinRadius) continue;
    const Eigen::Vector2d q = Xc[i].template head<2>() * inv_sigma;
    const double beta = x[i].dot(q) / s;
    // direction orthogonal to the radial line: no information (squared: no square root)
    if (!(beta * beta > kMinAlign * kMinAlign * q.squaredNorm())) continue;
    emit(s, beta, q, z);
  }
  if (std::sqrt(zvar / N) < kFrontoTol) return false;  // Sec. 4.3 degeneracy
  return true;
}

}  // namespace radsfm::radial

// Sparse reduced camera system; see the header.
#include "optim/reduced_camera_system.h"

#include <Eigen/Core>
#include <limits>
#include <stdexcept>

namespace radsfm {

ReducedCameraSystem::ReducedCameraSystem(int dc, int dp, int num_cameras, int64_t num_points,
                                         const int64_t* obs_cam, const int64_t* obs_point,
                                         int64_t num_obs)
    : dc_(dc), dp_(dp), ni_(num_cameras), num_obs_(num_obs) {
  if (dc < 1 || dp < 1 || num_cameras < 1 || num_points < 0)
    throw std::invalid_argument("ReducedCameraSystem: dc, dp, num_cameras >= 1");
  if (num_obs > std::numeric_limits<int32_t>::max())
    throw std::invalid_argument("ReducedCameraSystem: more than 2^31 observations");
  for (int64_t m = 0; m < num_obs; ++m)
    if (obs_cam[m] < 0 || obs_cam[m] >= ni_ || obs_point[m] < 0 || obs_point[m] >= num_points)
      throw std::invalid_argument("ReducedCameraSystem: camera or point index out of range");
  // Observations grouped by point (counting sort).
  std::vector<int64_t> start(num_points + 1, 0);
  for (int64_t m = 0; m < num_obs; ++m) ++start[obs_point[m] + 1];
  for (int64_t j = 0; j < num_points; ++j) start[j + 1] += start[j];
  std::vector<int32_t> by_point(num_obs);
  {
    std::vector<int64_t> fill(start.begin(), start.end() - 1);
    for (int64_t m = 0; m < num_obs; ++m) by_point[fill[obs_point[m]]++] = static_cast<int32_t>(m);
  }
  std::vector<int64_t> keys;
  for (int64_t j = 0; j < num_points; ++j)
    for (int64_t a = start[j]; a < start[j + 1]; ++a)
      for (int64_t b = start[j]; b < start[j + 1]; ++b) {
        const int32_t m = by_point[a], n = by_point[b];
        if (obs_cam[m] < obs_cam[n]) continue;
        pair_m_.push_back(m);
        pair_n_.push_back(n);
        keys.push_back(obs_cam[m] * ni_ + obs_cam[n]);
      }
  schur_ = std::make_unique<lp::SparseCameraSchur>(dc, ni_, keys);
  pair_block_.resize(pair_m_.size());
  for (size_t p = 0; p < pair_m_.size(); ++p)
    pair_block_[p] =
        schur_->block_id(static_cast<int>(keys[p] / ni_), static_cast<int>(keys[p] % ni_));
}

bool ReducedCameraSystem::solve(const double* U, const double* Y, const double* W,
                                const double* rhs, double* x) {
  // Blocks are stored column-major (lp::SparseCameraSchur): entry (a, b) at b * dc + a.
  schur_->set_zero();
  const int dd = dc_ * dc_, dw = dc_ * dp_;
  for (int i = 0; i < ni_; ++i) {
    double* blk = schur_->block(schur_->diagonal_block(i));
    for (int a = 0; a < dc_; ++a)
      for (int b = 0; b < dc_; ++b)
        blk[b * dc_ + a] += U[static_cast<size_t>(i) * dd + a * dc_ + b];
  }
  for (size_t p = 0; p < pair_m_.size(); ++p) {
    double* blk = schur_->block(pair_block_[p]);
    const double* y = Y + static_cast<size_t>(pair_m_[p]) * dw;
    const double* w = W + static_cast<size_t>(pair_n_[p]) * dw;
    for (int a = 0; a < dc_; ++a)
      for (int b = 0; b < dc_; ++b) {
        double s = 0.0;
        for (int c = 0; c < dp_; ++c) s += y[a * dp_ + c] * w[b * dp_ + c];
        blk[b * dc_ + a] -= s;
      }
  }
  const int n = dc_ * ni_;
  // No border (b = 0, corner 1): the bordered solve of SparseCameraSchur is then S^{-1} rhs.
  if (!schur_->factorise(Eigen::VectorXd::Zero(n), 1.0)) return false;
  Eigen::VectorXd ru(n + 1);
  ru.head(n) = Eigen::Map<const Eigen::VectorXd>(rhs, n);
  ru[n] = 0.0;
  schur_->solve(ru);
  Eigen::Map<Eigen::VectorXd>(x, n) = ru.head(n);
  return true;
}

}  // namespace radsfm

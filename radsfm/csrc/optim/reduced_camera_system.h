// Reduced camera system of a bundle adjustment whose points are eliminated (Schur complement),
// sparse: used by the L2 radial bundle adjustment of known-rotation SfM
// (radsfm.known_rotation.radial_ba) at sizes where the dense system does not fit.
//
// With U_i the (dc x dc) camera blocks of the damped normal equations, V_j the (dp x dp) point
// blocks and W_m the (dc x dp) coupling of observation m (camera i(m), point j(m)), eliminating the
// points leaves
//   S = blockdiag(U_i) - sum_j sum_{m, n observe j} Y_m W_n^T,   Y_m = W_m V_j^{-1},
// whose block (i, k) is non-zero only where cameras i and k see a common point. The pairs of
// observations of each point, their block and the sparse Cholesky's ordering are set up once (the
// pattern depends only on which cameras see which points); each Levenberg-Marquardt step then
// assembles the lower blocks from the per-observation Y and W and factorises
// (lp::SparseCameraSchur, AMD ordering).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "lp/sparse_camera_schur.h"

namespace radsfm {

class ReducedCameraSystem {
 public:
  // obs_cam[m] in [0, num_cameras), obs_point[m] in [0, num_points); throws std::invalid_argument
  // otherwise.
  ReducedCameraSystem(int dc, int dp, int num_cameras, int64_t num_points, const int64_t* obs_cam,
                      const int64_t* obs_point, int64_t num_obs);

  // x = S^{-1} rhs, with U (num_cameras, dc, dc), Y and W (num_obs, dc, dp), row-major, rhs and x
  // of dc * num_cameras entries. False when S is not positive definite (after the factorisation's
  // relative diagonal shift of at most 1e-6).
  bool solve(const double* U, const double* Y, const double* W, const double* rhs, double* x);

  int num_cameras() const { return ni_; }
  int camera_unknowns() const { return dc_; }
  int point_unknowns() const { return dp_; }
  int64_t num_observations() const { return num_obs_; }
  int num_blocks() const { return schur_->num_blocks(); }
  int64_t num_pairs() const { return static_cast<int64_t>(pair_m_.size()); }

 private:
  int dc_, dp_, ni_;
  int64_t num_obs_;
  // Ordered pairs (m, n) of observations of one point with i(m) >= i(n), m == n included, and
  // the lower block (i(m), i(n)) each adds to.
  std::vector<int32_t> pair_m_, pair_n_, pair_block_;
  std::unique_ptr<lp::SparseCameraSchur> schur_;
};

}  // namespace radsfm

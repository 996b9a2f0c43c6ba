// ITD: two-view triangulation that is L2-optimal in the *distorted* image.
// Kukelova & Larsson, "Radial Distortion Triangulation", CVPR 2019 (paper 000), Algorithm 1.
//
// Problem 1: given F with u(x1)^T F u(x2) = 0 for the undistorted homogeneous points u(.), and
// measured distorted points x1, x2, find corrected distorted points x^1, x^2 minimising
// |x1 - x^1|^2 + |x2 - x^2|^2 subject to u(x^1)^T F u(x^2) = 0.
//
// Iteration (Alg. 1): with the current estimates x^{k-1},
//   n1 = D(x1^{k-1}) F u(x2^{k-1}),  n2 = D(x2^{k-1}) F^T u(x1^{k-1})          (16), (17)
//   lambda solves  u(x1 - lambda n1)^T F u(x2 - lambda n2) = 0,                  (15)
//   the root of smallest |lambda| (cost (18) = lambda^2 (|n1|^2 + |n2|^2));
//   x_i^k = x_i - lambda n_i;  stop when the relative change of the cost < eps1 (k > 1) or the cost
//   < eps2, or after max_iterations (Alg. 1 lines 9 and 16-17).
// D(x) is the 2x3 gradient of u (row r = d u / d x_r).
//
// itd_division: the one-parameter division model (7), u(x) = [x, y, 1 + k (x^2 + y^2)], extended to
//   u(x) = [x, y, 1 + a x^2 + b y^2] so that COLMAP's DIVISION model (fx != fy) is exact too; then
//   (15) is a quartic in lambda, solved in closed form (smallest-|lambda| real root) or by Newton
//   from lambda = 0 (Sec. 2.3). With a = b = 0 (pinhole) it is a quadratic and ITD is
//   Lindstrom-optimal. Coordinates: centred on the principal point, any common scale for both views
//   (the caller picks one near 1/f for conditioning; a common scale leaves the minimiser
//   unchanged).
//
// itd_generic: any model with an undistortion u(x) = [cam_from_img(x), 1] and its Jacobian (beyond
//   the paper): (5)-(17) unchanged, lambda by Newton on (15) with u evaluated exactly at each step.
//
// Degenerate cases: F = 0 (zero baseline) or n1 = n2 = 0 gives status kFailed; measured points
// already on the constraint give zero cost after one iteration (kConverged).
#pragma once

#include <Eigen/Core>

#include "camera/models.h"

namespace radsfm {

// Root of (15) in each ITD iteration (division model): Halley's iteration (cubic convergence, the
// default), Newton's (Sec. 2.3), both from lambda = 0 in the first iteration and warm-started
// afterwards, or the closed-form quartic with the smallest-|lambda| root (18). The generic-model
// ITD always uses a safeguarded Newton iteration.
enum class LambdaSolver : int { kHalley = 0, kNewton = 1, kQuartic = 2 };

struct ITDOptions {
  double eps1 = 1e-10;      // stop when |err^k - err^{k-1}| / err^k < eps1 (Alg. 1 line 9)
  double eps2 = 1e-18;      // stop when err^k < eps2 (squared px)
  int max_iterations = 10;  // Alg. 1 "maxiter"
  LambdaSolver lambda_solver = LambdaSolver::kHalley;
  int max_newton_iterations = 30;  // root refinement of (15), not an optimisation of the cost
  void check() const;              // throws std::invalid_argument naming the option
};

enum class ITDStatus : int { kConverged = 0, kMaxIterations = 1, kFailed = 2 };

struct ITDResult {
  Eigen::Vector2d x1 = Eigen::Vector2d::Zero();  // corrected distorted points (input coordinates)
  Eigen::Vector2d x2 = Eigen::Vector2d::Zero();
  Eigen::Vector3d ray1 = Eigen::Vector3d::Zero();  // u(x^1), u(x^2) in the caller's frame for F
  Eigen::Vector3d ray2 = Eigen::Vector3d::Zero();
  double cost = 0.0;  // |x1 - x^1|^2 + |x2 - x^2|^2 in input units
  int iterations = 0;
  ITDStatus status = ITDStatus::kFailed;
};

// Division model in centred, commonly scaled coordinates (see above).
ITDResult itd_division(const Eigen::Matrix3d& F, const Eigen::Vector2d& x1,
                       const Eigen::Vector2d& x2, double a1, double b1, double a2, double b2,
                       const ITDOptions& options);

// Two-view ITD in pixels for any supported COLMAP camera. E12 satisfies uv1h^T E12 uv2h = 0 for the
// normalised homogeneous points uvh = [cam_from_img(x), 1]. Division and pinhole cameras use
// itd_division (unless force_generic), every other model itd_generic. ray1/ray2 of the result are
// the normalised rays [u, v, 1] (sign fixed to z > 0) at the corrected points.
ITDResult itd_cameras(const Camera& cam1, const Camera& cam2, const Eigen::Matrix3d& E12,
                      const Eigen::Vector2d& px1, const Eigen::Vector2d& px2,
                      const ITDOptions& options, bool force_generic = false);

// One division-model instance for itd_division_batch (the arguments of itd_division).
struct DivisionInstance {
  Eigen::Matrix3d F;
  Eigen::Vector2d x1, x2;
  double a1, b1, a2, b2;
};

// itd_division on n independent instances, run in groups of interleaved lanes so that the
// latency-bound iterations of different instances overlap (higher throughput on one core).
// Same algorithm and stopping rules per instance; results equal itd_division's to round-off.
void itd_division_batch(const DivisionInstance* instances, int n, const ITDOptions& options,
                        ITDResult* out);

// One two-view problem of itd_cameras (pointers must outlive the call).
struct ITDPair {
  const Camera* cam1;
  const Camera* cam2;
  const Eigen::Matrix3d* E12;
  Eigen::Vector2d px1, px2;
  bool force_generic = false;
};

// itd_cameras on n independent pairs: division and pinhole cameras through itd_division_batch
// (lock-step lanes), the other models one by one through the generic solver.
void itd_cameras_many(const ITDPair* pairs, int n, const ITDOptions& options, ITDResult* out);

// itd_cameras_many for n pixel pairs between the same two cameras.
void itd_cameras_batch(const Camera& cam1, const Camera& cam2, const Eigen::Matrix3d& E12,
                       const Eigen::Vector2d* px1, const Eigen::Vector2d* px2, int n,
                       const ITDOptions& options, ITDResult* out, bool force_generic = false);

// True if a camera model is handled by itd_division (SIMPLE_PINHOLE, PINHOLE, SIMPLE_DIVISION,
// DIVISION).
bool itd_division_applies(const Camera& cam);

}  // namespace radsfm

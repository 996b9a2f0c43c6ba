// A primal-dual interior point method (Mehrotra predictor-corrector) for the feasibility LP of
// known-rotation L-infinity SfM (paper 002, Sec. 4.4, the sublevel set (16) of the residual (4)),
// exploiting its bundle-adjustment structure.
//
// Unknowns: per camera t_i (d = 2 for radial cameras, 3 for the pinhole baseline), per point X_j
// (3), one slack s. Observation o = (i, j) sees v_o = R_i[:d] X_j + t_i. Rows, as G y <= h:
//   cone rows        g_ok^T v_o - s_ok s <= 0     g_ok = (a_ok - c_o b_ok) / |a_ok - c_o b_ok|,
//                                                  s_ok = 1 / |a_ok - c_o b_ok|  (row scaled to
//                                                  unit norm in v: same feasible set, same sign
//                                                  of the optimal s, better conditioned)
//   cheirality       -h_o^T v_o <= -b_o              (b_o > 0 per observation, cheir_rhs; 1 if
//                                                  not given)
//   slack bound      -s <= 1                       (the "margin 1" face: central solutions)
//   box              +-X, +-t <= U                  (X of the gauge point fixed at 0)
// minimise s. The eps-sublevel set is non-empty iff s* <= 0.
//
// L1 mode (outlier removal by duality, Olsson, Eriksson & Hartley, CVPR 2010): no common s;
// one slack s_o >= 0 per observation shared by all its rows, minimise sum_o s_o:
//   cone rows        g_ok^T v_o - s_o <= 0          (g_ok scaled to unit norm as above)
//   cheirality       -h_o^T v_o - s_o <= -b_o        (b_o > 0 per observation, cheir_rhs)
//   box              as above
// Its optimum is 0 iff the eps-sublevel set meets the box. In the Newton system the slacks add
// a diagonal entry a_o and a coupling e_o (in v_o) per observation; s_o is eliminated per
// observation before the points (Q_o <- Q_o - e_o e_o^T / a_o, still PSD by Cauchy-Schwarz as
// a_o >= sum of the row weights), so the point and camera Schur complements keep their
// structure. (The common s is kept as an inert variable of its own: min s s.t. s >= -1.)
//
// Each Newton step solves N dy = r with N = G^T diag(lam / w) G. N is block-arrow: 3x3 blocks
// per point, d x d per camera, point-camera blocks where a camera sees a point, a dense row for
// s. The points are eliminated (Schur complement, as in bundle adjustment), leaving an SPD
// system of d I + 1 unknowns factorised once per iteration (Cholesky) and used by both the
// predictor and the corrector. Dense: cost per iteration O(sum over points of track length^2)
// plus O((d I)^3), memory O(m + (d I)^2). Sparse (lp/sparse_camera_schur.h): cameras couple only
// through shared points, so the camera block is factorised by a sparse Cholesky (AMD ordering,
// analysed once per LP) and s by a bordered solve; cost per iteration O(sum of track length^2)
// plus the factor's flops. Scenes with more camera than point unknowns (video) are cheaper the
// other way round: the cameras' blocks are eliminated (no camera-camera coupling either) and the
// dense system of 3J + 1 unknowns is factorised. IpmOptions::schur picks one, by default the
// cheapest estimate.
#pragma once

#include <cstdint>
#include <vector>

namespace radsfm::lp {

struct KnownRotationLPData {
  int d = 2;   // 2: radial cameras, 3: pinhole
  int nc = 2;  // cone rows per observation
  int num_cameras = 0;
  int num_points = 0;
  std::vector<int64_t> cam, pt;  // (m)
  std::vector<double> Rd;        // (m, d, 3): R_i[:d] of the observation's camera
  std::vector<double> A, B;      // (m, nc, d): cone row k is (A_ok - c_o B_ok)^T v_o
  std::vector<double> H;         // (m, d): cheirality H_o^T v_o >= b_o
  int gauge = 0;                 // point whose X is fixed at 0
  double box = 1e3;
  bool l1 = false;                // L1 mode (see above)
  std::vector<double> cheir_rhs;  // (m) b_o of the cheirality rows (empty: 1)
  int num_observations() const { return static_cast<int>(cam.size()); }
};

struct IpmOptions {
  int max_iterations = 100;
  double tolerance = 1e-9;  // primal / dual residuals and relative gap
  bool verbose = false;     // one line per iteration on stderr
  // Stop as soon as the multipliers certify s* > 0 (stop_reason 2).
  bool early_stop = false;
  bool mehrotra_start = true;  // else: rows 1 inside, uniform multipliers
  // Iterative refinement of each normal-equations solve: at least one step, more while the
  // residual stays above 1e-13 relative (measured: with the box active, one step let the dual
  // residual drift to 1e-4 and left levels near eps* undecided; three certified them on BAL,
  // eight more of them on hloc-sacre-coeur).
  int refinement_steps = 8;
  // Schur complement: 0 auto (the cheapest by a flop estimate, from the symbolic analysis for
  // the sparse one), 1 dense on the cameras, 2 sparse on the cameras, 3 dense on the points
  // (cameras eliminated first).
  int schur = 0;
};

struct IpmResult {
  std::vector<double> t;  // (I, d)
  std::vector<double> X;  // (J, 3)
  double s = 0.0;
  std::vector<double> lam_obs;    // (m): sum of each observation's row multipliers
  std::vector<double> slack_obs;  // (m): L1 mode: s_o (empty otherwise)
  bool converged = false;
  // 0: iteration limit or numerical end, 1: converged, 2: infeasible certified by the
  // multipliers (lower_bound > 0, with early_stop)
  int stop_reason = 0;
  double lower_bound = 0.0;  // weak-duality bound on s* of the last iterate
  int iterations = 0;
  bool sparse_schur = false;  // the camera Schur complement was factorised sparse
  bool point_schur = false;   // the cameras were eliminated (dense Schur complement on the points)
  double primal_residual = 0.0, dual_residual = 0.0, gap = 0.0;
};

// c: (m) cone constants at eps; void_obs: (m) 1 where the observation has no cone rows
// (eps >= |x|).
IpmResult solve_known_rotation_lp(const KnownRotationLPData& data, const double* c,
                                  const uint8_t* void_obs, const IpmOptions& options);

}  // namespace radsfm::lp

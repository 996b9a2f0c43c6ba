// Generic machinery of the upgrade solvers (paper Sec. 4): given a 1D radial pose (R, t1, t2),
// recover t3, f and the rational model parameters. Used by upgrade_u01/u10/d10/d20 (and usable for
// any U(np, nd) / D(np, nd) of small size). See each solver's header for its equations.
//
// Camera-frame points X_c = R X + (t1, t2, 0) = (xc, yc, z) (paper eq. (7)); for image point x with
// s = |x| > 0 and direction u = x / s:  beta = u . (xc, yc)  (radial component), rho = |(xc, yc)|,
// d = z + t3 (depth). One equation per point, linear in the unknowns theta once t3 is fixed:
//
//   U(np, nd), eq. (11) multiplied by s (mu'_k = mu_k / f^2k, lambda'_k = lambda_k / f^(2k-1)):
//       s d (1 + sum_k mu'_k s^2k) - beta (f + sum_k lambda'_k s^2k) = 0
//   D(np, nd), eq. (16) (mu'_k = f mu_k), n = max(2 np + 1, 2 nd):
//       s d^n + sum_k lambda_k s rho^2k d^(n-2k) - beta f d^(n-1) - sum_k mu'_k beta rho^2k
//       d^(n-1-2k) = 0
//   (eq. (16) as printed has +alpha mu; dotting (15) with x gives the minus sign used here, which
//   only flips the sign convention of mu').
//
// With theta = (f, lambda, mu') and t3 hidden, the minimal sample (2 + np + nd points) gives the
// square system A(t3) [theta; 1] = 0, A(t3) = sum_k t3^k A_k (eqs. (12), (17)). Columns whose
// coefficient does not depend on t3 (f, lambda' for U; mu'_np when n = 2np+1, lambda_nd when
// n = 2nd for D) are eliminated linearly by projecting onto the left null space of that constant
// block; det of the remaining small polynomial matrix (Laplace expansion) is the univariate
// polynomial (13), whose real roots in the cheirality interval t3 > -min z_i are bracketed by
// Sturm sequences (misc/sturm.h). For each root, f, lambda, mu are recovered linearly (Sec. 4.4):
// the point equations divided by d^n (D) or d (U), i.e. residuals in image units, solved in least
// squares with the damping of eq. (19):
//       min |M theta - b|^2 + eps * m * |(lambda, mu')|^2,   m = mean diagonal of M^T M
// (eps is relative so that it does not depend on the image/scene scale).
//
// Normalisation: camera-frame points are shifted by the mean depth z_bar and scaled by the RMS
// distance sigma to their centroid (t3 -> (t3 + z_bar) / sigma; f, mu, lambda are invariant).
//
// Non-minimal samples (N > minimal): the N equations are compressed to a square system by the
// dominant left singular vectors of [A_0 ... A_n]; each root is then polished by Gauss-Newton on
// (t3, theta) over all N (weighted) equations, and theta recovered as above.
//
// Filters: f > 0 and d_i > 0 (points in front) for all points; rank-deficient recovery systems are
// rejected. Degenerate (0 solutions): fewer than `minimal` informative points (|x| > 0, and the
// image direction not orthogonal to the point's radial line: |x . q| > 1e-8 |x| |q|, q the
// camera-frame (X, Y) of the point, else every theta column of (18) is ~0); fronto-parallel
// planar scenes (std of z below 1e-8 sigma, Sec. 4.3: t3 and f, mu, lambda trade off exactly);
// identically vanishing det polynomial.
#pragma once

#include "solvers/radial_types.h"

namespace radsfm::radial {

// Tolerances shared by the runtime-sized (radial_upgrade.cc) and fixed-size
// (radial_upgrade_impl.h) implementations.
namespace upgrade_tol {
inline constexpr double kMinRadius = 1e-12;    // image points closer to the centre: no direction
inline constexpr double kMinAlign = 1e-8;      // |cos| of image direction vs radial line, below
inline constexpr double kFrontoTol = 1e-8;     // std(z) / sigma below this: fronto-parallel plane
inline constexpr double kZeroPolyTol = 1e-11;  // det polynomial relative to its Hadamard scale
inline constexpr double kRankTol = 1e-10;      // recovery (18): rank threshold
}  // namespace upgrade_tol

struct UpgradeOptions {
  double damping = 0.0;       // eps of eq. (19), relative (see above); 0 = plain least squares
  int polish_iterations = 5;  // Gauss-Newton steps on (t3, theta) for non-minimal samples
  // Solve the hidden-variable system (17) as a polynomial eigenvalue problem (14) (solvers/pep.h)
  // instead of via det(A(t3)) + Sturm; upgrade_rational then forwards to upgrade_rational_pep.
  bool use_pep = false;
  double pep_imag_tol = 1e-6;  // relative |Im t| accepted as real in the PEP route
};

// Generic hidden-variable upgrade for U(np, nd) or D(np, nd) via the univariate polynomial (13).
// Supported sizes: the eliminated polynomial matrix must be at most 4x4 (U: np <= 3; D: np + nd
// minus the eliminated column <= 4, e.g. D(1,0), D(2,0), D(3,0), D(0,1), D(1,1), D(2,1), D(0,2)).
// Returns the number of solutions appended to `out` (cleared first).
int upgrade_rational(RadialModel model, int np, int nd, const Points2D& x, const Points3D& X,
                     const RadialPose1D& pose, std::vector<RadialCamera>* out,
                     const UpgradeOptions& opt = UpgradeOptions());

// Same upgrade via the polynomial eigenvalue formulation (14) (Sec. 4.1.2; solvers/pep.h): the
// (compressed) K x K system A(t3) [theta; 1] = 0 is linearised in column-degree companion form of
// size sum_j m_j (the constant columns are deflated), i.e. exactly the number of solutions of
// Table 1 (D(3,0): 19, D(3,3): 28), with no size limit. Real eigenvalues (|Im| <= pep_imag_tol
// relative) in front of the camera are polished, deduplicated and recovered as above.
int upgrade_rational_pep(RadialModel model, int np, int nd, const Points2D& x, const Points3D& X,
                         const RadialPose1D& pose, std::vector<RadialCamera>* out,
                         const UpgradeOptions& opt = UpgradeOptions());

// Linear recovery of (f, mu, lambda) for a known t3 (Sec. 4.4, eqs. (18)-(19)). Returns false if
// the system is rank deficient or the cheirality / f > 0 checks fail.
bool recover_intrinsics(RadialModel model, int np, int nd, const Points2D& x, const Points3D& X,
                        const RadialPose1D& pose, double t3, double damping, RadialCamera* cam);

}  // namespace radsfm::radial

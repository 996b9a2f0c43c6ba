// Upgrade U(0,1): one-parameter division undistortion model (Kukelova et al. ICCV 2013, paper
// Sec. 4.1 with np = 0, nd = 1). Linear.
//
// Model (radial_types.h): p = x / (f (1 + lambda |x|^2 / f^2)), p = pinhole projection.
// With X_c = R X + (t1, t2, 0), s = |x|, beta = (x / s) . (xc, yc), d = z + t3, eq. (11) times s:
//     s (z + t3) - beta f - beta s^2 lambda' = 0,      lambda' = lambda / f,
// linear in (t3, f, lambda'): 3 points give a 3x3 system (1 solution), N > 3 points are solved in
// least squares (eq. (18); optional damping of eq. (19) on lambda', relative to the mean diagonal
// of the normal matrix). Normalised as in radial_upgrade.h (depth shift and scene scale).
//
// Degenerate / rejected: fewer than 3 points with |x| > 0, rank-deficient system (e.g. all image
// radii equal and fronto-parallel plane, Sec. 4.3), f <= 0 or a point with d <= 0.
// Returns 0 or 1 solution.
#pragma once

#include "solvers/radial_types.h"

namespace radsfm::radial {

int upgrade_u01(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, double damping = 0.0);

}  // namespace radsfm::radial

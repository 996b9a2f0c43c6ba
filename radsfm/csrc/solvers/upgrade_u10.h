// Upgrade U(1,0): one-parameter polynomial undistortion model (paper Sec. 4.1, np = 1, nd = 0;
// used by VisualSfM). Hidden variable t3, univariate polynomial (13) of degree 2.
//
// Model (radial_types.h): p = (1 + mu |x|^2 / f^2) x / f, p = pinhole projection.
// With X_c = R X + (t1, t2, 0), s = |x|, beta = (x / s) . (xc, yc), d = z + t3, eq. (11) times s:
//     s d (1 + mu' s^2) - beta f = 0,       mu' = mu / f^2.
// Minimal: 3 points. Hiding t3, A(t3) [f; mu'; 1] = 0 is 3x3 (eq. (12)); the f column is constant
// and eliminated, leaving a 2x2 matrix linear in t3 whose determinant is a quadratic: at most 2
// solutions (Table 1). Roots with t3 > -min z (cheirality) are found by Sturm bracketing; f and mu'
// are then recovered linearly (Sec. 4.4), optionally damped (eq. (19)). N > 3: see
// radial_upgrade.h.
//
// Degenerate: fronto-parallel plane (Sec. 4.3), < 3 points with |x| > 0, rank-deficient recovery.
// Solutions with f <= 0 or points behind the camera are dropped.
#pragma once

#include "solvers/radial_upgrade.h"

namespace radsfm::radial {

int upgrade_u10(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt = UpgradeOptions());

}  // namespace radsfm::radial

// Upgrade D(1,0): one-parameter polynomial distortion model (paper Sec. 4.2, np = 1, nd = 0).
//
// Model (radial_types.h): x = f (1 + mu |p|^2) p, p = (xc, yc) / d pinhole projection.
// With X_c = R X + (t1, t2, 0), s = |x|, beta = (x / s) . (xc, yc), rho = |(xc, yc)|, d = z + t3,
// eq. (16) with n = 3 (sign of the mu term as derived in radial_upgrade.h):
//     s d^3 - beta f d^2 - beta rho^2 mu' = 0,       mu' = f mu.
// Minimal: 3 points. Hiding t3: A(t3) [f; mu'; 1] = 0 (eq. (17)), the mu' column is constant and
// eliminated; det of the remaining 2x2 polynomial matrix is the univariate polynomial (13) of
// degree 5 (Table 1: 5 solutions). Real roots with t3 > -min z by Sturm bisection + Newton; f, mu'
// recovered linearly (Sec. 4.4, eq. (19) damping optional). N > 3: see radial_upgrade.h.
//
// Degenerate: fronto-parallel plane (Sec. 4.3), < 3 points with |x| > 0. Solutions with f <= 0 or
// points behind the camera are dropped.
#pragma once

#include "solvers/radial_upgrade.h"

namespace radsfm::radial {

int upgrade_d10(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt = UpgradeOptions());

}  // namespace radsfm::radial

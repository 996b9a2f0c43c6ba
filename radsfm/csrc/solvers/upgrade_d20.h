// Upgrade D(2,0): two-parameter polynomial distortion model (paper Sec. 4.2, np = 2, nd = 0; COLMAP
// RADIAL / Bundler, k1 = mu_1, k2 = mu_2).
//
// Model (radial_types.h): x = f (1 + mu_1 |p|^2 + mu_2 |p|^4) p, p = (xc, yc) / d.
// With X_c = R X + (t1, t2, 0), s = |x|, beta = (x / s) . (xc, yc), rho = |(xc, yc)|, d = z + t3,
// eq. (16) with n = 5 (sign of the mu terms as derived in radial_upgrade.h):
//     s d^5 - beta f d^4 - beta rho^2 mu'_1 d^2 - beta rho^4 mu'_2 = 0,      mu'_k = f mu_k.
// Minimal: 4 points. Hiding t3: A(t3) [f; mu'_1; mu'_2; 1] = 0 (eq. (17)); the mu'_2 column is
// constant and eliminated, det of the remaining 3x3 polynomial matrix (column degrees 4, 2, 5) is
// the univariate polynomial (13) of degree 11 (Table 1: 11 solutions). Real roots with
// t3 > -min z by Sturm bisection + Newton; f, mu' recovered linearly (Sec. 4.4, eq. (19) damping
// optional). N > 4: see radial_upgrade.h.
//
// Degenerate: fronto-parallel plane (Sec. 4.3), < 4 points with |x| > 0. Solutions with f <= 0 or
// points behind the camera are dropped.
#pragma once

#include "solvers/radial_upgrade.h"

namespace radsfm::radial {

int upgrade_d20(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt = UpgradeOptions());

}  // namespace radsfm::radial

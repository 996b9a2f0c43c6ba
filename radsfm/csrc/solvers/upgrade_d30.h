// Upgrade D(3,0): three-parameter polynomial distortion model (paper Sec. 4.2, np = 3, nd = 0;
// Bouguet's toolbox without tangential terms), via the univariate polynomial (13) -- not the PEP
// formulation (14) that the paper recommends for this model (Fig. 2); measured accuracy on
// noise-free data is still ~1e-9 at the 99th percentile thanks to the Newton polishing.
//
// Model (radial_types.h): x = f (1 + mu_1 |p|^2 + mu_2 |p|^4 + mu_3 |p|^6) p, p = (xc, yc) / d.
// Eq. (16) with n = 7:  s d^7 - beta f d^6 - sum_k beta rho^2k mu'_k d^(6-2k) = 0, mu'_k = f mu_k.
// Minimal: 5 points. The mu'_3 column is constant and eliminated; det of the remaining 4x4
// polynomial matrix (column degrees 6, 4, 2, 7) has degree 19 (Table 1: 19 solutions).
// Degenerate cases and filters as in radial_upgrade.h.
#pragma once

#include "solvers/radial_upgrade.h"

namespace radsfm::radial {

int upgrade_d30(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt = UpgradeOptions());

}  // namespace radsfm::radial

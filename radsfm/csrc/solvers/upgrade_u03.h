// Upgrade U(0,3): three-parameter division undistortion model (Kukelova et al. ICCV 2013; paper
// Sec. 4.1 with np = 0, nd = 3). Linear, 1 solution from 5 points:
//     s (z + t3) - beta (f + lambda'_1 s^2 + lambda'_2 s^4 + lambda'_3 s^6) = 0,
// lambda'_k = lambda_k / f^(2k-1). Via the generic code in radial_upgrade.h.
#pragma once

#include "solvers/radial_upgrade.h"

namespace radsfm::radial {

int upgrade_u03(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt = UpgradeOptions());

}  // namespace radsfm::radial

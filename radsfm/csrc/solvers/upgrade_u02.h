// Upgrade U(0,2): two-parameter division undistortion model (Kukelova et al. ICCV 2013; paper
// Sec. 4.1 with np = 0, nd = 2). Linear: p = x / (f (1 + lambda_1 |x|^2/f^2 + lambda_2 |x|^4/f^4)).
// Eq. (11) times s:  s (z + t3) - beta (f + lambda'_1 s^2 + lambda'_2 s^4) = 0, lambda'_k =
// lambda_k / f^(2k-1); all columns but the constant one are t3-free, so after elimination the
// 'polynomial' (13) is linear in t3: 1 solution from 4 points. Via the generic code in
// radial_upgrade.h (degenerate cases and filters as documented there).
#pragma once

#include "solvers/radial_upgrade.h"

namespace radsfm::radial {

int upgrade_u02(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt = UpgradeOptions());

}  // namespace radsfm::radial

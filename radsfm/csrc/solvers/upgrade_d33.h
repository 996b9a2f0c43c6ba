// Upgrade D(3,3): OpenCV's rational radial model (COLMAP FULL_OPENCV without tangential terms;
// k1..k3 = mu_1..3 numerator, k4..k6 = lambda_1..3 denominator), paper Sec. 4.2 with np = nd = 3,
// solved with the polynomial eigenvalue formulation (14) (Sec. 4.1.2; the paper found the
// univariate route numerically insufficient for D(3,0) and D(3,3), Fig. 2).
//
// Model (radial_types.h): x = f (1 + sum_k mu_k |p|^2k) / (1 + sum_k lambda_k |p|^2k) p,
// p = (xc, yc) / d, d = z + t3. Eq. (16) with n = max(2 np + 1, 2 nd) = 7, per point (s = |x|,
// beta = radial component of (xc, yc) along x, rho = |(xc, yc)|, mu'_k = f mu_k):
//     s d^7 + sum_k lambda_k s rho^2k d^(7-2k) - beta f d^6 - sum_k mu'_k beta rho^2k d^(6-2k) = 0.
// Unknowns theta = (f, lambda_1..3, mu'_1..3) (7) plus t3 (hidden): one equation per point, so the
// upgrade needs 8 points (minimal count 2 + np + nd = 8; more than the 5 of the 1D radial pose,
// hence D(3,3) is not minimal for the full problem: 8 points give 16 equations for 13 unknowns).
// The system (17) A(t3) [theta; 1] = 0 is 8 x 8 with column degrees (6, 5, 3, 1, 4, 2, 0, 7);
// the constant mu'_3 column is deflated and the remaining 7 x 7 PEP linearised in column-degree
// companion form of size 6+5+3+1+4+2+7 = 28 = number of solutions (Table 1: 28).
// Normalisation (shift by the mean depth, scale by the RMS spread), recovery of (f, mu, lambda)
// (Sec. 4.4, damping eq. (19)), Newton/Gauss-Newton polishing, filters (f > 0, all points in
// front) and non-minimal samples (N > 8: compression + polishing) as in radial_upgrade.h.
// Degenerate (0 solutions): fewer than 8 points with |x| > 0, fronto-parallel planar scene
// (Sec. 4.3), rank-deficient constant block or recovery system.
#pragma once

#include "solvers/radial_upgrade.h"

namespace radsfm::radial {

constexpr int kUpgradeD33Minimal = 8;

int upgrade_d33(const Points2D& x, const Points3D& X, const RadialPose1D& pose,
                std::vector<RadialCamera>* out, const UpgradeOptions& opt = UpgradeOptions());

}  // namespace radsfm::radial

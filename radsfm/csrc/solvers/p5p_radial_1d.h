// P5P for the 1D radial camera (paper Sec. 3.2; Kukelova, Bujnak, Pajdla ICCV 2013, Sec. 3).
//
// Constraint: the projection of X_i lies on the radial line of x_i, with positive scale:
//     x_i = s_i * P_{1:2} [X_i; 1],   s_i > 0,     P_{1:2} = [r1^T t1; r2^T t2]   (2x4)
// i.e. the 2D cross product  x_i1 (r2.X_i + t2) - x_i2 (r1.X_i + t1) = 0,  one linear equation per
// point in p = (r1, t1, r2, t2) in R^8. This is invariant to f, radial distortion and t3.
//
// General (non-planar) scene, 5 points: the 5x8 system has a 3-dimensional null space,
// p = a n1 + b n2 + c n3. The rotation constraints |r1|^2 = |r2|^2 and r1.r2 = 0 are two conics in
// (a : b : c); their intersection (quartic resultant in b after setting c = 1, solved in closed
// form with Newton polishing) gives at most 4 solutions (on average ~1.7 real ones). The global
// sign is then fixed by the positive radial scale and r3 = r1 x r2.
//
// Planar scene (all X_i on one plane, detected by the SVD of the centred points; world points are
// rotated into the plane frame so that Z = 0): the third column of R is unobservable in the linear
// system, which becomes 5x6 in (r11 r12 t1 r21 r22 t2) with a 1-D null space (one linear
// solution). Completing the 2x2 block to two orthonormal rows gives (r13 + i r23)^2 =
// (|b|^2 - |a|^2) - 2i a.b with a = (r11, r12), b = (r21, r22): a sign ambiguity, so 2 solutions
// (1 when the right-hand side vanishes). The upgrade step (t3, f, distortion) disambiguates them.
//
// Degenerate: fewer than 5 points; rank of the linear system below 5 (resp. 5 for the planar
// system), e.g. collinear 3D points or repeated points; image points at the principal point carry
// no radial direction and make the system rank deficient. Then 0 solutions are returned.
//
// Non-minimal (N >= 5, for LO-RANSAC): the 3 (planar: 1) smallest right singular vectors replace
// the exact null space, each candidate is then refined by Gauss-Newton on the angular radial
// residual sin(angle(x_i, P_{1:2} X_i)); candidates are returned sorted by that cost.
#pragma once

#include "solvers/radial_types.h"

namespace radsfm::radial {

// Minimal (exactly 5 correspondences; extra ones are ignored). Returns the number of solutions.
int p5p_radial_1d(const Points2D& x, const Points3D& X, std::vector<RadialPose1D>* out);

// Least squares for N >= 5 correspondences. Returns the number of solutions (sorted by cost).
int p5p_radial_1d_nonminimal(const Points2D& x, const Points3D& X, std::vector<RadialPose1D>* out,
                             int refine_iterations = 10);

// Sum of squared angular residuals sin^2(angle(x_i, P_{1:2} X_i)); a negative scale counts 1.
double radial_1d_cost(const Points2D& x, const Points3D& X, const RadialPose1D& pose);

}  // namespace radsfm::radial

"""Outlier removal of the known-rotation LP (``bisection.solve_known_rotation``): the rounds at
``max_error`` remove observations until the LP at ``max_error`` is feasible, by one of two
rules (``known_rotation.outliers``):

``duality`` (default; Olsson, Eriksson & Hartley, "Outlier removal using duality", CVPR 2010):
one L1 LP per round, the feasibility LP at max_error with a slack s_o >= 0 per observation in
all of its rows, minimising sum_o s_o (``lp._KnownRotationLP.solve_l1``). Every observation with
s_o > ``duality_tol`` x (median |v_o|, the solution's scale) is removed at once; at most
``duality_rounds`` rounds, then witness rounds if the LP is still infeasible. What it guarantees:
the L1 optimum is 0 iff the LP at max_error is feasible, so nothing is removed from a feasible
set, and the rounds stop at the first feasible one. At an infeasible level the dual of the L1
LP has multipliers lam >= 0 with sum_{rows of o} lam <= 1 (the cost of s_o is 1) whose weak-
duality bound is > 0; restricted to their support S they are a feasible dual point of the LP of
S alone with the same positive bound, so S by itself cannot be fitted within max_error: S holds
at least one observation outside every max_error-feasible subset (Sim & Hartley 2006's argument,
with the L1 dual as certificate). The removed set K = {s_o > 0} lies inside S (s_o > 0 forces
its rows' multipliers to sum to 1 by complementary slackness), but K alone carries no such
guarantee: for one unknown x with rows x <= 0 and x >= 1 (each feasible alone), the vertex
x = 0 has K = {second row}, inside the feasible set {second row}. The interior point solution
is central (strictly complementary in the limit), where K is the set of observations that some
L1-optimal solution cannot fit (x = 0.5 above: both rows). So the rule is a relaxation that
removes many outliers per LP (and some inliers next to them), not a certificate per removed
observation. Inliers removed in passing are mostly recovered by ``readmit``
(``readmit_removed``), twice per component:

1. once a round's LP is feasible, every removed observation of the component that its (L1,
   central) solution fits within max_error and in front of the camera is put back, and so are
   the points the rounds left with no LP observation at all (an L1 round removes whole points
   next to an outlier): each is triangulated radially against the solution's cameras
   (``triangulate_dropped``) and comes back with its observations within max_error if >=
   min_views of them fit;
2. after the bisection, the removed observations its optimum fits within max_error (it fits
   tighter than the first feasible solution) are put back and the bisection is resumed from
   that optimum with its lower bound (a lower bound of a subset's optimum is one of the
   superset's: adding observations can only raise the optimum).

What this guarantees: the solution before each readmission fits the enlarged set within
max_error, so the LP at max_error stays feasible, the final L-infinity error is <= max_error and
the bisection's bracket is that of the final set (the reported optimum is certified for the
observations kept). What it does not: readmission is a test against one solution, not a search
for the largest consistent set; an observation that another solution would fit within
max_error may stay removed, and a gross outlier that happens to lie within max_error of the
solution's line is readmitted (it is consistent with it; no test on this data can tell).
Measured on the synthetic 16k-observation scene of the bench with 2% random pixels: good
observations removed 659 -> 144 (4.1% -> 0.9%), injected outliers removed 323 -> 318.

``witness`` (Sim & Hartley, "Removing outliers using the L-infinity norm", CVPR 2006, as in
paper 002 Sec. 2): the infeasible feasibility LP at max_error; the observations whose
multipliers exceed ``witness_rel`` x the largest are removed and the round repeated, at most
``max_outlier_rounds`` times. Guarantee: the support of the multipliers (witness_rel -> 0)
certifies by the same weak-duality bound that it cannot be fitted within max_error, so it holds
at least one observation outside every max_error-feasible subset: each round removes at least
one outlier relative to any inlier set. With witness_rel > 0 only the largest part of the
support is taken (fewer inliers lost, no guarantee for that part). Each round removes only a
handful of observations (k outliers cost ~k/5 LPs).
"""

from __future__ import annotations

import numpy as np

from radsfm.known_rotation.lp import L1Solution, _KnownRotationLP
from radsfm.known_rotation.problem import local_indices, pinhole_residuals, radial_residuals


def positive_slacks(lp: _KnownRotationLP, sol: L1Solution, tol: float) -> tuple[np.ndarray, float]:
    """Local indices of the observations whose L1 slack exceeds tol x the solution's scale
    (median |v_o|: the LP is homogeneous but for the cheirality bounds, so slacks are only
    comparable to the size of the solution), and that scale."""
    v = np.einsum("mab,mb->ma", lp.R[lp.obs_cam, : lp.d, :], sol.X[lp.obs_point])
    v += sol.t[lp.obs_cam]
    scale = float(np.median(np.linalg.norm(v, axis=1)))
    return np.flatnonzero(sol.slack > tol * scale), scale


def readmit_fitted(problem, model, max_error, removed, ucam, upt, t, X) -> np.ndarray:
    """Removed observations of the component (camera and point in it) that the solution
    (t, X) (local arrays) fits within max_error, in front of the camera."""
    cam, pt = problem.obs_cam, problem.obs_point
    cand = np.flatnonzero(removed & np.isin(cam, ucam) & np.isin(pt, upt))
    if not len(cand):
        return cand
    lc = np.searchsorted(ucam, cam[cand])
    lpt = np.searchsorted(upt, pt[cand])
    x = problem.centred()[cand]
    if model == "radial":
        r = radial_residuals(problem.R[ucam], t, X, lc, lpt, x)
    else:
        r = pinhole_residuals(problem.R[ucam], t, X, lc, lpt, x, problem.focal[ucam])
    return cand[r <= max_error]


# Rounds of the triangulation of dropped points: each drops the worst observation of every point
# whose worst radial residual exceeds max_error.
TRIANGULATION_ROUNDS = 6
# A point's normal matrix (rows: unit line normals in R^3) must have its smallest eigenvalue at
# least this fraction of its trace: the planes of its views must meet in a point, not a line.
MIN_PLANE_SPREAD = 1e-4


def triangulate_dropped(problem, max_error, min_views, cand, ucam, t) -> tuple[np.ndarray, dict]:
    """Points that the outlier rounds left with no LP observation, triangulated radially against
    the fixed cameras of a max_error-feasible solution (ucam: global indices, t (len(ucam), 2)),
    from their observations ``cand`` (global indices, cameras in ucam). Each observation is the
    plane through camera's optical axis and its image line: xp^T (R_12 X + t_c) = 0 with xp the
    unit normal of the observed direction, linear in X. Least squares weighted by |x| / |v| (the
    radial residual at the current point: the algebraic one is |xp^T v| = |sin| |v|), then
    rounds dropping each point's worst observation above max_error. Kept: points with
    >= min_views observations, all within max_error and on the observed side (v^T x > 0), planes
    not sharing a line (MIN_PLANE_SPREAD). Returns (the readmitted observations, {point: X})."""
    if not len(cand):
        return cand, {}
    cam_l = np.searchsorted(ucam, problem.obs_cam[cand])
    pts, pl = np.unique(problem.obs_point[cand], return_inverse=True)
    x = problem.centred()[cand]
    nx = np.linalg.norm(x, axis=1)
    xp = np.stack([x[:, 1], -x[:, 0]], axis=1) / np.maximum(nx, 1e-300)[:, None]
    Rc = problem.R[ucam][cam_l][:, :2, :]  # (m, 2, 3)
    a = np.einsum("ma,mac->mc", xp, Rc)  # xp^T R_12: the plane's normal in the world
    b = -np.einsum("ma,ma->m", xp, t[cam_l])
    n = len(pts)
    active = np.ones(len(cand), bool)
    w = np.ones(len(cand))
    X = np.zeros((n, 3))
    ok = np.zeros(n, bool)
    r = np.full(len(cand), np.inf)
    for _ in range(TRIANGULATION_ROUNDS):
        for _irls in range(3):
            A = np.zeros((n, 3, 3))
            rhs = np.zeros((n, 3))
            aw = a * w[:, None]
            np.add.at(A, pl[active], aw[active, :, None] * aw[active, None, :])
            np.add.at(rhs, pl[active], aw[active] * (b * w)[active, None])
            lam = np.linalg.eigvalsh(A)
            ok = (np.bincount(pl[active], minlength=n) >= min_views) & (
                lam[:, 0] > MIN_PLANE_SPREAD * lam.sum(1)
            )
            X[ok] = np.linalg.solve(A[ok], rhs[ok][:, :, None])[:, :, 0]
            v = np.einsum("mac,mc->ma", Rc, X[pl]) + t[cam_l]
            w = nx / np.maximum(np.linalg.norm(v, axis=1), 1e-300)
        r = radial_residuals(problem.R[ucam], t, X, cam_l, pl, x)
        over = active & ~(r <= max_error)
        if not over.any():
            break
        # Each point with an active observation above max_error loses its worst one.
        worst = np.full(n, -1.0)
        np.maximum.at(worst, pl[over], r[over])
        active &= ~(over & (r >= worst[pl]))
    keep = ok & (np.bincount(pl[active & (r <= max_error)], minlength=n) >= min_views)
    keep &= np.bincount(pl[active & ~(r <= max_error)], minlength=n) == 0
    back = active & keep[pl] & (r <= max_error)
    return cand[back], {int(pts[j]): X[j] for j in np.flatnonzero(keep)}


def readmit_removed(problem, model, options, flags, obs, ucam, upt, t, X, triangulate):
    """Readmission into a component whose LP at max_error is feasible with the solution (t, X)
    (local arrays of ``ucam``, ``upt``): the removed observations it fits within max_error
    (``readmit_fitted``) and, with ``triangulate`` (radial), the observations of points the
    rounds left with no LP observation that fit it once their point is triangulated against its
    cameras (``triangulate_dropped``). The solution then fits the enlarged set within max_error,
    so the LP at max_error stays feasible. ``flags`` = (removed, readmitted, dropped) (M,) are
    updated in place. Returns (obs, upt, X (len(upt), 3), readmitted count, triangulated)."""
    removed, readmitted, dropped = flags
    cam, pt = problem.obs_cam, problem.obs_point
    back = readmit_fitted(problem, model, options.max_error, removed, ucam, upt, t, X)
    tri = np.zeros(0, np.int64)
    new_X: dict[int, np.ndarray] = {}
    if triangulate and model == "radial":
        lost = ~np.isin(pt, pt[~(removed | dropped)])  # no observation in any LP
        cand = np.flatnonzero((removed | dropped) & lost & np.isin(cam, ucam))
        tri, new_X = triangulate_dropped(problem, options.max_error, options.min_views, cand,
                                         ucam, t)  # fmt: skip
    back = np.union1d(back, tri).astype(np.int64)
    if not len(back):
        return obs, upt, X, 0, 0
    removed[back] = False
    readmitted[back] = True
    dropped[back] = False
    obs = np.union1d(obs, back)
    # Their cameras are in the component (ucam unchanged); new points get local indices.
    full_X = np.full((problem.num_points, 3), np.nan)
    full_X[upt] = X
    for j, xj in new_X.items():
        full_X[j] = xj
    _, upt, _, _ = local_indices(obs, cam, pt)
    return obs, upt, full_X[upt], int(len(back)), int(len(tri))

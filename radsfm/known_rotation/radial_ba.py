"""L2 bundle adjustment of 1D radial cameras with known rotations (paper 002, before the upgrade).

The L-infinity LP of ``radsfm.known_rotation.bisection`` returns the minimax solution, which is not
the maximum-likelihood one: its typical residual is close to its maximum. This module minimises the
sum of squared radial residuals (4) over the same unknowns, the first two translation components
t_i of every camera and every point X_j, with the rotations R_i held fixed:

    r_ij = (v_1 x_2 - v_2 x_1) / |v|,   v = R_i[:2] X_j + t_i,   x = pixel - principal point,

the signed distance (px) of the observation from the radial line through the principal point with
direction v. Its derivative with respect to v is ``(J_c - r v / |v|) / |v|`` with
``J_c = (x_2, -x_1)``; v is linear in t_i (identity) and X_j (R_i[:2]).

Levenberg-Marquardt with the Schur complement on the points (each point block is 3x3): the reduced
camera system has 2 unknowns per camera. It is formed by one dense product and solved densely
where the stacked point-camera coupling fits (small scenes), else assembled on the pattern of camera
pairs that share a point and solved by a sparse Cholesky in the core
(``_core.ReducedCameraSystem``, on the LP's sparse camera Schur complement). Its off-diagonal
blocks are summed over the pairs of observations of each point, so an image that observes a point
twice is handled like any other pair. The problem has a 4-dimensional gauge (a global
translation of the points, absorbed by t_i = t_i - R_i[:2] d, and a global scale: r is invariant
to scaling t and X together): the damping keeps the steps finite and the gradient has no gauge
component; the result is rescaled so that the mean of ``xh^T v`` (xh = x / |x|) is that of the
start (the LP's scale).

Cheirality (``x^T v > 0`` for every observation, the radial camera's "in front") is kept: a step
that breaks it is rejected like a step that increases the cost.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from radsfm import _core
from radsfm.known_rotation.problem import KnownRotationProblem, radial_residuals

# Largest stacked point-camera coupling (3 J x 2 I entries, two of them in memory) for which the
# camera Schur complement is one dense product and a dense solve (measured, 13 iterations on a
# synthetic 49-camera 24k-observation ring scene, one BLAS thread: 6.0 s CPU with einsum over the
# pairs of each track, 1.4 s with the product); above it, the sparse system of the core (5,000
# cameras / 476k observations: 10,000 camera unknowns, 65k non-zero blocks).
MAX_STACKED_COUPLING = 2.5e7

__all__ = [
    "RadialBAResult",
    "adjust_lp_solution",
    "radial_bundle_adjust",
    "radial_points",
    "radial_residuals_signed",
]


@dataclass
class RadialBAResult:
    t: np.ndarray  # (I, 2)
    X: np.ndarray  # (J, 3)
    residuals: np.ndarray  # (M,) signed radial residuals (px) at the solution
    initial_cost: float  # 0.5 sum r^2 at the start
    final_cost: float
    iterations: int
    converged: bool
    termination: str


def radial_residuals_signed(R, t, X, obs_cam, obs_point, x) -> tuple[np.ndarray, np.ndarray]:
    """(signed residual (M,), v (M, 2)) for the given unknowns."""
    v = np.einsum("mab,mb->ma", R[obs_cam, :2, :], X[obs_point]) + t[obs_cam]
    nv = np.linalg.norm(v, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (v[:, 0] * x[:, 1] - v[:, 1] * x[:, 0]) / nv
    return r, v


def _scatter_sum(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """out[k] = sum of values[m] over index[m] == k, for values (M, ...): np.add.at by one
    bincount (np.add.at is ~10x slower on these sizes)."""
    k = int(np.prod(values.shape[1:], dtype=np.int64))
    flat = (index[:, None] * k + np.arange(k)).ravel()
    out = np.bincount(flat, values.reshape(-1), minlength=n * k)
    return out.reshape((n, *values.shape[1:]))


def radial_bundle_adjust(
    R: np.ndarray,
    t: np.ndarray,
    X: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    x_centred: np.ndarray,
    *,
    max_iterations: int = 50,
    function_tolerance: float = 1e-8,
    initial_lambda: float = 1e-4,
) -> RadialBAResult:
    """Minimise sum r_ij^2 over t (I, 2) and X (J, 3) with R (I, 3, 3) fixed.

    Only the given observations are used (pass the LP's inliers); cameras and points without
    observations are returned unchanged. Raises ValueError if the start breaks cheirality."""
    R = np.asarray(R, float)
    t = np.array(t, float).reshape(-1, 2)
    X = np.array(X, float).reshape(-1, 3)
    obs_cam = np.asarray(obs_cam, np.int64)
    obs_point = np.asarray(obs_point, np.int64)
    x = np.asarray(x_centred, float).reshape(-1, 2)
    ni, nj, m = len(t), len(X), len(obs_cam)
    r, v = radial_residuals_signed(R, t, X, obs_cam, obs_point, x)
    cost0 = 0.5 * float(r @ r)
    if m == 0:
        return RadialBAResult(t, X, r, cost0, cost0, 0, True, "no observations")
    if not (np.all(np.isfinite(r)) and np.all(np.einsum("ma,ma->m", v, x) > 0)):
        raise ValueError("radial bundle adjustment: the start has points behind a radial camera")
    nx = np.linalg.norm(x, axis=1)
    xh = x / np.maximum(nx, 1e-300)[:, None]
    scale0 = float(np.mean(np.einsum("ma,ma->m", xh, v)))
    n2 = 2 * ni
    # The camera Schur complement by one dense product where the stacked point-camera coupling
    # fits (as the C++ IPM's dense path), else sparse, from the pairs of observations of each track.
    stacked = 3 * nj * n2 <= MAX_STACKED_COUPLING
    if stacked:
        # entry (3 j + a, 2 i + b) of the stacked (3J, 2I) coupling, per observation (m, 3, 2)
        flat = ((3 * obs_point[:, None, None] + np.arange(3)[None, :, None]) * n2
                + 2 * obs_cam[:, None, None] + np.arange(2)[None, None, :]).ravel()  # fmt: skip
    else:
        # Sparse: the blocks of camera pairs that share a point, assembled and factorised in the
        # core (pairs of observations of each point set up once).
        system = _core.ReducedCameraSystem(2, 3, ni, nj, obs_cam, obs_point)
    R2 = R[obs_cam, :2, :]  # (m, 2, 3)
    Jc = np.stack([x[:, 1], -x[:, 0]], axis=1)
    cost = cost0
    lam = initial_lambda
    converged = False
    termination = "max_iterations"
    it = 0
    while it < max_iterations:
        it += 1
        nv = np.linalg.norm(v, axis=1)
        gv = (Jc - r[:, None] * v / nv[:, None]) / nv[:, None]  # dr/dv (m, 2)
        Jt = gv
        JX = np.einsum("ma,mab->mb", gv, R2)  # (m, 3)
        U = _scatter_sum(obs_cam, Jt[:, :, None] * Jt[:, None, :], ni)
        V = _scatter_sum(obs_point, JX[:, :, None] * JX[:, None, :], nj)
        bt = _scatter_sum(obs_cam, Jt * r[:, None], ni)
        bX = _scatter_sum(obs_point, JX * r[:, None], nj)
        W = Jt[:, :, None] * JX[:, None, :]  # (m, 2, 3) per observation
        if stacked:
            # Cw: the stacked coupling, block (j, i) = sum of W_m^T over the observations.
            Cw = np.bincount(flat, W.transpose(0, 2, 1).ravel(), minlength=3 * nj * n2)
            Cw = Cw.reshape(3 * nj, n2)
        while True:
            # LM damping on the diagonal (plus a floor: unobserved directions stay put).
            dU = np.einsum("iaa->ia", U)
            dV = np.einsum("jaa->ja", V)
            Ud = U.copy()
            Vd = V.copy()
            Ud[:, [0, 1], [0, 1]] += lam * dU + 1e-12 * (1 + dU)
            Vd[:, [0, 1, 2], [0, 1, 2]] += lam * dV + 1e-12 * (1 + dV)
            try:
                Vinv = np.linalg.inv(Vd)
            except np.linalg.LinAlgError:
                lam *= 10
                if lam > 1e12:
                    break
                continue
            # Batched products by matmul: 1.6-2.5x faster than einsum on these small blocks
            # (numpy's einsum does not dispatch them to BLAS).
            Y = W @ Vinv[obs_point]  # W_m V_j^-1 (m, 2, 3)
            # S = blockdiag(Ud) - sum over pairs (m, n) of the same point of Y_m W_n^T.
            rhs = -bt.ravel() + np.bincount(
                (2 * obs_cam[:, None] + np.arange(2)).ravel(),
                (Y @ bX[obs_point][:, :, None]).ravel(),
                minlength=n2,
            )
            if not stacked:
                sol = system.solve(Ud, Y, W, np.asarray(rhs, float))
                if sol is None:
                    lam *= 10
                    if lam > 1e12:
                        break
                    continue
                dt = sol.reshape(ni, 2)
            else:
                # = blockdiag(Ud) - Cy^T Cw, Cy stacked as Cw from Y_m^T = V_j^-1 W_m^T.
                Cy = np.bincount(flat, Y.transpose(0, 2, 1).ravel(), minlength=3 * nj * n2)
                S = -(Cy.reshape(3 * nj, n2).T @ Cw)
                for i in range(2):
                    for j in range(2):
                        S[2 * np.arange(ni) + i, 2 * np.arange(ni) + j] += Ud[:, i, j]
                try:
                    dt = np.linalg.solve(S, rhs).reshape(ni, 2)
                except np.linalg.LinAlgError:
                    lam *= 10
                    if lam > 1e12:
                        break
                    continue
            gX = -bX - _scatter_sum(obs_point, np.einsum("mab,ma->mb", W, dt[obs_cam]), nj)
            dX = np.einsum("jab,jb->ja", Vinv, gX)
            t_new, X_new = t + dt, X + dX
            r_new, v_new = radial_residuals_signed(R, t_new, X_new, obs_cam, obs_point, x)
            ok = np.all(np.isfinite(r_new)) and np.all(np.einsum("ma,ma->m", v_new, x) > 0)
            cost_new = 0.5 * float(r_new @ r_new) if ok else np.inf
            if cost_new < cost:
                rel = (cost - cost_new) / max(cost, 1e-300)
                t, X, r, v, cost = t_new, X_new, r_new, v_new, cost_new
                lam = max(lam / 3, 1e-12)
                if rel < function_tolerance:
                    converged, termination = True, "function_tolerance"
                break
            lam *= 4
            if lam > 1e12:
                break
        if converged:
            break
        if lam > 1e12:
            converged, termination = True, "no_further_decrease"
            break
    # Back to the start's scale (the residuals are scale invariant).
    scale = float(np.mean(np.einsum("ma,ma->m", xh, v)))
    if scale > 0 and np.isfinite(scale):
        t, X = t * (scale0 / scale), X * (scale0 / scale)
    r, _ = radial_residuals_signed(R, t, X, obs_cam, obs_point, x)
    return RadialBAResult(t, X, r, cost0, 0.5 * float(r @ r), it, converged, termination)


def radial_points(R, t, obs_cam, obs_point, x_centred, num_points) -> np.ndarray:
    """Points from their radial lines with the cameras fixed: each observation says
    ``x_2 v_1 - x_1 v_2 = 0`` with v = R_i[:2] X + t_i, linear in X (rows scaled by 1/|x|, so
    each is the point-to-line distance in px times |v|). Linear least squares per point
    (batched 3x3 normal equations); NaN where fewer than 3 observations or singular."""
    R = np.asarray(R, float)
    x = np.asarray(x_centred, float)
    nx = np.maximum(np.linalg.norm(x, axis=1), 1e-300)
    R2 = R[obs_cam, :2, :]
    a = (x[:, 1, None] * R2[:, 0, :] - x[:, 0, None] * R2[:, 1, :]) / nx[:, None]
    b = -(x[:, 1] * t[obs_cam, 0] - x[:, 0] * t[obs_cam, 1]) / nx
    N = np.zeros((num_points, 3, 3))
    np.add.at(N, obs_point, a[:, :, None] * a[:, None, :])
    rhs = np.zeros((num_points, 3))
    np.add.at(rhs, obs_point, a * b[:, None])
    n = np.bincount(obs_point, minlength=num_points)
    X = np.full((num_points, 3), np.nan)
    ok = n >= 3
    ok[ok] &= np.linalg.cond(N[ok]) < 1e12
    X[ok] = np.linalg.solve(N[ok], rhs[ok][:, :, None])[:, :, 0]
    return X


def adjust_lp_solution(
    problem: KnownRotationProblem,
    point_solved: np.ndarray,
    camera_solved: np.ndarray,
    use: np.ndarray,
    t12: np.ndarray,
    X: np.ndarray,
    max_iterations: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """The L2 radial adjustment of an LP solution (``t12`` (I, 2), ``X`` (J, 3)) on the used
    observations ``use``, before the upgrade (which reads t3 and f off these points): minimax is
    not maximum likelihood.

    A radial view gives one equation per point: a point seen by 3 views is exactly determined,
    fits any perturbation of the cameras and drifts along its ill-conditioned direction. The
    adjustment therefore runs on the points seen by >= 4 views; the others are then re-solved on
    their radial lines with the adjusted cameras (``radial_points``), keeping the LP position
    where the linear one would put the point behind a view.

    Returns (t12, X, radial residuals per observation (NaN where unused), stats); raises
    ValueError when the adjustment cannot run (the caller keeps the LP solution)."""
    R, cam, pt, xc = problem.R, problem.obs_cam, problem.obs_point, problem.centred()
    n_views = np.bincount(pt[use], minlength=problem.num_points)
    rb = use & (n_views[pt] >= 4)
    rba = radial_bundle_adjust(R, t12, X, cam[rb], pt[rb], xc[rb], max_iterations=max_iterations)
    t12 = np.where(camera_solved[:, None], rba.t, 0.0)
    X = np.where(point_solved[:, None], rba.X, 0.0)
    few = use & (n_views[pt] < 4)
    if few.any():
        Xf = radial_points(R, t12, cam[few], pt[few], xc[few], problem.num_points)
        fix = np.flatnonzero(np.isfinite(Xf[:, 0]) & point_solved & (n_views < 4))
        Xtry = X.copy()
        Xtry[fix] = Xf[fix]
        r_try = radial_residuals(R, t12, Xtry, cam, pt, xc)
        bad_pt = np.zeros(problem.num_points, bool)
        bad_pt[pt[few & ~np.isfinite(r_try)]] = True
        fix = fix[~bad_pt[fix]]
        X[fix] = Xf[fix]
    radial_res = np.full(problem.num_observations, np.nan)
    radial_res[use] = radial_residuals(R, t12, X, cam, pt, xc)[use]
    n_rb = max(int(rb.sum()), 1)
    stats = {
        "run": True,
        "observations": int(rb.sum()),
        "points_seen_by_3_views": int(np.sum(n_views == 3)),
        "iterations": rba.iterations,
        "termination": rba.termination,
        "rms_before_px": float(np.sqrt(2 * rba.initial_cost / n_rb)),
        "rms_after_px": float(np.sqrt(2 * rba.final_cost / n_rb)),
        "max_after_px": float(np.max(np.abs(rba.residuals), initial=0.0)),
    }
    return t12, X, radial_res, stats

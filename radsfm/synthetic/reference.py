"""Independent reference optimum of the two-view distorted reprojection error.

min_X |pi_1(X) - x1|^2 + |pi_2(X) - x2|^2 by a vectorised Levenberg-Marquardt over all points at
once, projecting with pycolmap (not radsfm's camera code) and differentiating by central
differences, from several starting points; the best result per point is the reference. Used by
the tests and the benchmark to check that ITD reaches the optimum (Problem 1 of paper 000 equals
this minimum: the corrected points of the optimum are the projections of the optimal X).
"""

from __future__ import annotations

import numpy as np
import pycolmap


def _project(camera: pycolmap.Camera, R: np.ndarray, t: np.ndarray, X: np.ndarray) -> np.ndarray:
    Xc = X @ R.T + t
    q = camera.img_from_cam(Xc)  # NaN rows behind the camera
    q[~(Xc[:, 2] > 1e-12)] = np.nan
    return q


def two_view_cost(
    camera: pycolmap.Camera,
    R: np.ndarray,
    t: np.ndarray,
    X: np.ndarray,
    px1: np.ndarray,
    px2: np.ndarray,
) -> np.ndarray:
    eye, z = np.eye(3), np.zeros(3)
    r1 = _project(camera, eye, z, X) - px1
    r2 = _project(camera, R, t, X) - px2
    c = np.sum(r1 * r1, axis=1) + np.sum(r2 * r2, axis=1)
    c[~np.isfinite(c)] = np.inf
    return c


def _residuals(camera, R, t, X, px1, px2):
    eye, z = np.eye(3), np.zeros(3)
    return np.concatenate([_project(camera, eye, z, X) - px1, _project(camera, R, t, X) - px2], 1)


def refine_two_view(
    camera: pycolmap.Camera,
    R: np.ndarray,
    t: np.ndarray,
    X0: np.ndarray,
    px1: np.ndarray,
    px2: np.ndarray,
    iterations: int = 50,
) -> np.ndarray:
    """LM from X0 (N, 3); returns the refined points (rows that never improve stay at X0)."""
    X = X0.copy()
    mu = np.full(len(X), 1e-3)
    cost = two_view_cost(camera, R, t, X, px1, px2)
    for _ in range(iterations):
        r = _residuals(camera, R, t, X, px1, px2)  # (N, 4)
        h = 1e-6 * np.maximum(np.linalg.norm(X, axis=1), 1.0)
        J = np.empty((len(X), 4, 3))
        for k in range(3):
            d = np.zeros_like(X)
            d[:, k] = h
            J[:, :, k] = (
                _residuals(camera, R, t, X + d, px1, px2)
                - _residuals(camera, R, t, X - d, px1, px2)
            ) / (2 * h[:, None])
        JtJ = np.einsum("nik,nil->nkl", J, J)
        Jtr = np.einsum("nik,ni->nk", J, r)
        A = (
            JtJ
            + mu[:, None, None]
            * np.eye(3)
            * np.maximum(np.diagonal(JtJ, axis1=1, axis2=2), 1e-12)[:, :, None]
        )
        ok = np.all(np.isfinite(A), axis=(1, 2)) & np.all(np.isfinite(Jtr), axis=1)
        step = np.zeros_like(X)
        step[ok] = -np.linalg.solve(A[ok], Jtr[ok][:, :, None])[:, :, 0]
        Xn = X + step
        cn = two_view_cost(camera, R, t, Xn, px1, px2)
        better = cn < cost
        X[better] = Xn[better]
        cost[better] = cn[better]
        mu = np.where(better, np.maximum(mu * 0.2, 1e-12), mu * 10.0)
    return X


def reference_optimum(
    camera: pycolmap.Camera,
    R: np.ndarray,
    t: np.ndarray,
    starts: list[np.ndarray],
    px1: np.ndarray,
    px2: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Best of LM runs from each start (list of (N, 3)); returns (X, cost)."""
    best: tuple[np.ndarray, np.ndarray] | None = None
    for X0 in starts:
        X = refine_two_view(camera, R, t, X0, px1, px2)
        c = two_view_cost(camera, R, t, X, px1, px2)
        if best is None:
            best = (X, c)
        else:
            b = c < best[1]
            best[0][b], best[1][b] = X[b], c[b]
    assert best is not None, "no start"
    return best

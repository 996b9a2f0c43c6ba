"""Degeneracy analysis of a localisation (paper 001 Sec. 4.3).

A planar scene seen nearly face-on lets f, depth and distortion trade off; ``degeneracy_warnings``
flags it, together with a focal length that the normal equations do not determine
(``focal_relative_std``: the Gauss-Newton covariance at the inliers) or that is implausible for
the image size.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from radsfm import _core
from radsfm.config import LocalizeConfig
from radsfm.geometry import rotation_from_vector
from radsfm.rational import MIN_SIGMA_PX, project


def scene_planarity(X: np.ndarray) -> tuple[float, np.ndarray]:
    """(smallest / largest principal extent of the points, unit normal of their best plane)."""
    X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
    if len(X) < 3:
        return 1.0, np.array([0.0, 0.0, 1.0])
    _, s, Vt = np.linalg.svd(X - X.mean(axis=0), full_matrices=False)
    ratio = float(s[2] / s[0]) if s[0] > 0 else 1.0
    return ratio, Vt[2]


def _numeric_normal_matrix(x, X, R, t, f, mu, lam, code, pp) -> tuple[np.ndarray, np.ndarray]:
    """(J^T J, r) of the reprojection residuals r (pixels) over (rotation-vector update dw with
    R <- exp(dw) R, t, f, mu, lambda) with J by central differences through ``project``; rows of
    unprojectable points dropped. The fallback of ``focal_relative_std`` (and the independent
    reference of its analytic ``_core.radial_normal_equations`` in the tests)."""
    n_mu = len(mu)
    theta0 = np.concatenate([np.zeros(3), t, [f], mu, lam])
    t_scale = max(float(np.linalg.norm(t)), 1e-9)
    steps = np.concatenate(
        [
            np.full(3, 1e-6),
            np.full(3, 1e-6 * t_scale),
            [1e-6 * f],
            np.full(len(mu) + len(lam), 1e-6),
        ]
    )

    def proj(theta: np.ndarray) -> np.ndarray:
        Rj = rotation_from_vector(theta[:3]) @ R
        uv, _ = project(
            X, Rj, theta[3:6], theta[6], theta[7 : 7 + n_mu], theta[7 + n_mu :], code, pp
        )
        return uv.ravel()

    r0 = proj(theta0) - np.asarray(x, dtype=np.float64).ravel()
    J = np.empty((r0.size, theta0.size))
    for j in range(theta0.size):
        d = np.zeros_like(theta0)
        d[j] = steps[j]
        J[:, j] = (proj(theta0 + d) - proj(theta0 - d)) / (2 * steps[j])
    ok = np.isfinite(r0) & np.all(np.isfinite(J), axis=1)
    return J[ok].T @ J[ok], r0[ok]


def focal_relative_std(
    x: np.ndarray,
    X: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    f: float,
    mu,
    lam,
    code: str,
    pp: np.ndarray,
    min_sigma_px: float = MIN_SIGMA_PX,
) -> float:
    """Relative standard deviation of f from the Gauss-Newton normal equations of the model at its
    inliers (x (N,2) pixels, X (N,3) points): cov = sigma^2 (J^T J)^-1 over (rotation, t, f, mu,
    lambda), J^T J from the analytic Jacobian of the C++ refinement
    (``_core.radial_normal_equations``; central differences through ``project`` if a point is
    not projectable), sigma the per-axis residual RMS (floored at ``min_sigma_px`` so that
    noise-free data still measures the conditioning). inf when J is rank deficient."""
    mu = [float(v) for v in mu]
    lam = [float(v) for v in lam]
    x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 2)
    X = np.ascontiguousarray(X, dtype=np.float64).reshape(-1, 3)
    R = np.ascontiguousarray(R, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    pp = np.asarray(pp, dtype=np.float64)
    H, _, cost, ok = _core.radial_normal_equations(x - pp, X, R, t, f, mu, lam, code)
    n_res = 2 * len(x)
    if not ok:
        H, r0 = _numeric_normal_matrix(x, X, R, t, f, mu, lam, code, pp)
        cost, n_res = float(r0 @ r0), r0.size
    dof = n_res - H.shape[0]
    if dof <= 0:
        return math.inf
    sigma = max(math.sqrt(cost / dof), min_sigma_px)
    norms = np.sqrt(np.diag(H))
    if not np.all(norms > 0):
        return math.inf
    # Column-scaled normal equations (p x p eigendecomposition): with Jn = J / norms,
    # (Jn^T Jn)^-1 = V W^-1 V^T, entry (f, f) rescaled.
    w, V = np.linalg.eigh(H / np.outer(norms, norms))
    if not w[0] > 1e-14 * w[-1]:
        return math.inf
    var_f = float(np.sum(V[6] ** 2 / w)) / norms[6] ** 2 * sigma**2
    return math.sqrt(var_f) / f


def degeneracy_warnings(
    cfg: LocalizeConfig,
    X_inl: np.ndarray,
    R: np.ndarray,
    f: float,
    focal_rel_std: float,
    width: int,
    height: int,
) -> tuple[list[str], dict[str, Any]]:
    """Warnings (empty: well conditioned) and the measures behind them: planarity of the inlier
    points, angle between their plane's normal and the optical axis, f's relative std and f
    against the image size."""
    ratio, normal = scene_planarity(X_inl)
    planar = ratio < cfg.planar_ratio
    axis_cos = abs(float((R @ normal)[2]))  # normal in the camera frame . optical axis (0, 0, 1)
    angle = float(np.degrees(np.arccos(min(axis_cos, 1.0))))
    diag = math.hypot(width, height)
    info: dict[str, Any] = {
        "planarity": ratio,
        "planar_scene": bool(planar),
        "plane_normal_to_axis_deg": angle if planar else None,
        "focal_rel_std": focal_rel_std,
        "focal_over_diagonal": f / diag,
    }
    warnings: list[str] = []
    if planar and angle < cfg.fronto_parallel_deg:
        warnings.append(
            f"near fronto-parallel planar scene ({angle:.1f} deg < fronto_parallel_deg "
            f"{cfg.fronto_parallel_deg:g}): focal length and distortion poorly determined "
            "(paper 001 Sec. 4.3)"
        )
    if not math.isfinite(focal_rel_std):
        warnings.append("focal length undetermined (singular normal equations at the inliers)")
    elif focal_rel_std > cfg.max_focal_rel_std:
        warnings.append(
            f"focal length poorly conditioned (relative std {100 * focal_rel_std:.3g} % > "
            f"max_focal_rel_std {100 * cfg.max_focal_rel_std:g} %)"
        )
    lo, hi = cfg.focal_range
    if not lo <= f / diag <= hi:
        warnings.append(
            f"implausible focal length {f:.4g} px ({f / diag:.3g} x the image diagonal, outside "
            f"focal_range [{lo:g}, {hi:g}])"
        )
    return warnings, info

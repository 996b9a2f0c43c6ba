"""Configurations where 1D radial cameras with known rotations do not determine the answer
(paper 002 solves the LP regardless; these checks say when its solution is not unique).

- Parallel optical axes (every camera looks the same way): positions along the common axis
  and the focal lengths are free.
- Every optical axis through one point (zero baseline, or a capture aimed at one point): the
  depths along the rays from that point are free.
"""

from __future__ import annotations

import numpy as np

# Optical axes closer than this (deg) for every pair of cameras: the degenerate configuration.
PARALLEL_AXES_DEG = 1.0
# Every radial axis within this fraction of the scene's size (median point distance) of one point:
# the depths along the rays from that point are not determined (zero baseline, or a turntable
# capture aimed at one point).
COMMON_AXIS_POINT_RATIO = 0.02


def axis_spread_deg(R: np.ndarray) -> float:
    """The largest angle (deg) between an optical axis and their mean direction, x2: 0 when
    every camera looks the same way (rotations (I, 3, 3) cam_from_world; the axis is row 3)."""
    z = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)[:, 2, :]
    if len(z) < 2:
        return 0.0
    m = z.mean(axis=0)
    m /= max(float(np.linalg.norm(m)), 1e-300)
    return 2.0 * float(np.degrees(np.arccos(np.clip(np.min(z @ m), -1.0, 1.0))))


def axes_common_point(
    R: np.ndarray, t12: np.ndarray, X: np.ndarray
) -> tuple[np.ndarray, float] | None:
    """The point C closest to every radial camera's optical axis, and the largest distance of an
    axis from it relative to the median distance of the points ``X`` from C.

    A 1D radial camera (R, t1, t2) observes only the direction of R[:2] X + t (paper 002 Sec.
    3); its optical axis is the line R[:2] X + t = 0 (rows of R[:2] orthonormal, so
    |R[:2] C + t| is the distance of C from it). When every axis passes through C, a point
    X = C + d u projects to the direction of R[:2] u for every camera, whatever d: the depths
    along the rays from C are free. C is the least-squares solution of the stacked R[:2] C = -t;
    None when it is not determined (parallel axes, handled on their own) or there are no points.
    """
    R = np.asarray(R, np.float64).reshape(-1, 3, 3)
    if len(R) < 2 or len(X) == 0:
        return None
    A = R[:, :2, :].reshape(-1, 3)
    b = -np.asarray(t12, np.float64).reshape(-1)
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[-1] < 1e-6 * sv[0]:
        return None
    C = np.linalg.lstsq(A, b, rcond=None)[0]
    dist = np.linalg.norm(np.einsum("ikl,l->ik", R[:, :2, :], C) + t12, axis=1)
    scale = float(np.median(np.linalg.norm(X - C, axis=1)))
    if not scale > 0:
        return None
    return C, float(dist.max() / scale)


# A point is determined by its radial views when a perturbation of its observations within the
# L-infinity bound moves it by at most this fraction of the scene's size (median distance of the
# points from their median) along its worst direction, the cameras held.
POINT_DETERMINED_RATIO = 0.1


def point_uncertainty(
    R: np.ndarray,
    t12: np.ndarray,
    X: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    x_centred: np.ndarray,
) -> np.ndarray:
    """Per point, the displacement (in the units of X) along its worst-determined direction per
    px of radial error, the cameras held: 1 / sqrt(lambda_min(N_j)), N_j = sum_i a_i a_i^T over
    its observations, a_i = d r_i / d X the gradient of the radial residual (4) in px,
    ``(x_2 R_i[0] - x_1 R_i[1]) / |v_i|`` at the solution (v_i = R_i[:2] X + t_i). inf for points
    with fewer than 3 observations (NaN where X is not finite).

    One radial view says only that X lies on the plane through the camera's optical axis and
    its image line: the normals a_i of a point's planes must span R^3. They do not when the
    optical axes of its views (nearly) meet in one line, e.g. cameras moving forward along their
    own optical axes (then every radial line of a point is one of its epipolar lines, all planes
    contain the path, and the point is free along its plane), or the common-point case of
    ``axes_common_point``; more views in that configuration do not help."""
    R = np.asarray(R, np.float64)
    x = np.asarray(x_centred, np.float64)
    num_points = len(X)
    v = np.einsum("mab,mb->ma", R[obs_cam, :2, :], X[obs_point]) + t12[obs_cam]
    nv = np.maximum(np.linalg.norm(v, axis=1), 1e-300)
    a = (x[:, 1, None] * R[obs_cam, 0, :] - x[:, 0, None] * R[obs_cam, 1, :]) / nv[:, None]
    N = np.zeros((num_points, 3, 3))
    np.add.at(N, obs_point, a[:, :, None] * a[:, None, :])
    n = np.bincount(obs_point, minlength=num_points)
    out = np.full(num_points, np.inf)
    ok = (n >= 3) & np.all(np.isfinite(N.reshape(num_points, -1)), axis=1)
    lam = np.linalg.eigvalsh(N[ok])[:, 0]
    with np.errstate(divide="ignore"):
        out[ok] = np.where(lam > 0, 1.0 / np.sqrt(np.maximum(lam, 0.0)), np.inf)
    out[~np.all(np.isfinite(X), axis=1)] = np.nan
    return out


def determined_points(
    R: np.ndarray,
    t12: np.ndarray,
    X: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    x_centred: np.ndarray,
    solved: np.ndarray,
    eps: float,
    ratio: float = POINT_DETERMINED_RATIO,
) -> tuple[np.ndarray, np.ndarray]:
    """(determined (J,) bool, relative uncertainty (J,)): the solved points whose worst-direction
    displacement at the radial error eps (``point_uncertainty`` x eps) is at most ``ratio`` x
    the scene's size (median distance of the solved points from their coordinate-wise median:
    robust to the undetermined points themselves, which can lie anywhere)."""
    solved = np.asarray(solved, bool)
    rel = np.full(len(X), np.inf)
    if not solved.any():
        return np.zeros(len(X), bool), rel
    Xs = X[solved]
    scale = float(np.median(np.linalg.norm(Xs - np.median(Xs, axis=0), axis=1)))
    if not scale > 0:
        return np.zeros(len(X), bool), rel
    sig = point_uncertainty(R, t12, X, obs_cam, obs_point, x_centred)
    rel[solved] = sig[solved] * max(float(eps), 1e-12) / scale
    return solved & (rel <= ratio), rel

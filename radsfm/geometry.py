"""Geometry shared by the library, the tests and the benchmarks: rotations (angle, Rodrigues),
look-at poses and the similarity fit; one of each."""

from __future__ import annotations

import numpy as np


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = True):
    """Least-squares similarity dst ~ s Q src + d (Umeyama 1991) for (N, 3) point sets;
    returns (s, Q, d) with Q a proper rotation."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    cov = b.T @ a / len(src)
    U, S, Vt = np.linalg.svd(cov)
    D = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2, 2] = -1
    Q = U @ D @ Vt
    s = np.trace(np.diag(S) @ D) / (a * a).sum(1).mean() if with_scale else 1.0
    return s, Q, mu_d - s * Q @ mu_s


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle (deg) of the rotation Ra Rb^T."""
    c = (np.trace(np.asarray(Ra) @ np.asarray(Rb).T) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix [v]_x (3, 3)."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """Rodrigues: angle-axis w (3,) -> rotation matrix (3, 3)."""
    return rotations_from_vectors(np.asarray(w, dtype=np.float64).reshape(1, 3))[0]


def rotations_from_vectors(w: np.ndarray) -> np.ndarray:
    """(N, 3) angle-axis vectors -> (N, 3, 3) rotation matrices by Rodrigues' formula
    R = I + sin(a) / a [w]_x + (1 - cos(a)) / a^2 [w]_x^2, a = |w| (its second-order series
    I + [w]_x + [w]_x^2 / 2 below a = 1e-12)."""
    w = np.asarray(w, dtype=np.float64).reshape(-1, 3)
    a = np.linalg.norm(w, axis=1)
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    small = a < 1e-12
    safe = np.where(small, 1.0, a)
    s = np.where(small, 1.0, np.sin(safe) / safe)
    c = np.where(small, 0.5, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + s[:, None, None] * K + c[:, None, None] * (K @ K)


def look_at(
    center: np.ndarray,
    target: np.ndarray,
    up=(0.0, -1.0, 0.0),
    roll: float = 0.0,
    parallel_tol: float = 0.99,
    fallback_up=(1.0, 0.0, 0.0),
) -> np.ndarray:
    """Rotation cam_from_world of a camera at ``center`` whose optical axis (z) points at
    ``target``: x = up x z, y = z x x (rows: the camera axes in world coordinates), ``fallback_up``
    when |z . up| > ``parallel_tol`` (up nearly along the axis), then a ``roll`` (rad) about z."""
    z = np.asarray(target, dtype=np.float64) - np.asarray(center, dtype=np.float64)
    z = z / np.linalg.norm(z)
    u = np.asarray(up, dtype=np.float64)
    if abs(z @ u) > parallel_tol * np.linalg.norm(u):
        u = np.asarray(fallback_up, dtype=np.float64)
    x = np.cross(u, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rot = np.stack([x, y, z])
    if roll == 0.0:
        return rot
    c, s = np.cos(roll), np.sin(roll)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ rot

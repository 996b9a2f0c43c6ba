"""Small geometry utilities shared by the library, the tests and the benchmarks."""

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

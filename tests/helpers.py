"""Test helpers shared by the solver tests (independent of the code under test where it matters)."""

from __future__ import annotations

import numpy as np

from radsfm import _core


def intersect_rays(R: np.ndarray, t: np.ndarray, ray1: np.ndarray, ray2: np.ndarray) -> np.ndarray:
    """Closest-point intersection of camera 1 ([I|0]) rays with camera 2 (cam2_from_cam1 = R, t)
    rays, vectorised (numpy only)."""
    C1 = np.zeros(3)
    C2 = -R.T @ t
    d1 = ray1
    d2 = ray2 @ R  # R^T ray2 row-wise
    a = np.sum(d1 * d1, 1)
    b = np.sum(d1 * d2, 1)
    c = np.sum(d2 * d2, 1)
    w = C1 - C2
    d = d1 @ w
    e = d2 @ w
    den = a * c - b * b
    s1 = (b * e - c * d) / den
    s2 = (a * e - b * d) / den
    return 0.5 * ((C1 + s1[:, None] * d1) + (C2 + s2[:, None] * d2))


def run_itd(
    data,
    solver: str = "newton",
    force_generic: bool = False,
    method: str = "itd",
    max_iterations: int = 10,
):
    cam = data.camera
    opt = _core.ITDOptions()
    opt.lambda_solver = solver
    opt.max_iterations = max_iterations
    p = np.asarray(cam.params, dtype=float)
    return _core.itd_cameras(
        int(cam.model),
        cam.width,
        cam.height,
        p,
        int(cam.model),
        cam.width,
        cam.height,
        p,
        data.E12,
        data.px1,
        data.px2,
        opt,
        force_generic,
        method,
    )

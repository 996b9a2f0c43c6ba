"""Two-view triangulation on pycolmap cameras (library API over the C++ core).

``correct(camera1, camera2, E12, px1, px2)`` runs ITD (paper 000, optimal in the distorted image)
or Lindstrom's niter2 (optimal after undistortion) on N pixel pairs with uvh1^T E12 uvh2 = 0 and
returns the corrected pixels, the normalised rays, the cost, the iteration count and the status;
``intersect_rays`` turns the rays into 3D points; ``triangulate_linear`` is the DLT baseline.
"""

from __future__ import annotations

import numpy as np

from radsfm import _core


def _camera_args(camera) -> tuple[int, int, int, np.ndarray]:
    return int(camera.model), camera.width, camera.height, np.asarray(camera.params, dtype=float)


def correct(
    camera1,
    camera2,
    E12: np.ndarray,
    px1: np.ndarray,
    px2: np.ndarray,
    method: str = "itd",
    lambda_solver: str = "halley",
    force_generic: bool = False,
    batch: bool = True,
    max_iterations: int = 10,
) -> dict[str, np.ndarray]:
    """Corrected pixel pairs; status 0 converged, 1 max iterations, 2 failed (e.g. E = 0)."""
    opt = _core.ITDOptions()
    opt.lambda_solver = lambda_solver
    opt.max_iterations = max_iterations
    return _core.itd_cameras(
        *_camera_args(camera1),
        *_camera_args(camera2),
        np.asarray(E12, dtype=float),
        np.ascontiguousarray(px1, dtype=float),
        np.ascontiguousarray(px2, dtype=float),
        opt,
        force_generic,
        method,
        batch,
    )


def intersect_rays(R: np.ndarray, t: np.ndarray, ray1: np.ndarray, ray2: np.ndarray) -> np.ndarray:
    """3D points (in camera 1's frame) closest to camera-1 rays and camera-2 rays, where
    x_cam2 = R x_cam1 + t; vectorised. Rays from ITD or niter2 intersect exactly."""
    C2 = -R.T @ t
    d1, d2 = ray1, ray2 @ R  # R^T ray2, row-wise
    a, b, c = np.sum(d1 * d1, 1), np.sum(d1 * d2, 1), np.sum(d2 * d2, 1)
    d, e = d1 @ (-C2), d2 @ (-C2)
    den = a * c - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s1, s2 = (b * e - c * d) / den, (a * e - b * d) / den
    return 0.5 * (s1[:, None] * d1 + (C2 + s2[:, None] * d2))


def triangulate_linear(
    camera1,
    camera2,
    R: np.ndarray,
    t: np.ndarray,
    px1: np.ndarray,
    px2: np.ndarray,
    fallback: np.ndarray | None = None,
) -> np.ndarray:
    """DLT from undistorted rays (pycolmap's cam_from_img), camera 1 = [I | 0]; rows that are
    degenerate get ``fallback`` (NaN if None)."""
    uv1, uv2 = camera1.cam_from_img(px1), camera2.cam_from_img(px2)
    Rs, ts = np.stack([np.eye(3), R]), np.stack([np.zeros(3), t])
    out = np.full((len(uv1), 3), np.nan) if fallback is None else np.array(fallback, dtype=float)
    for i in range(len(uv1)):
        X = _core.triangulate_dlt(Rs, ts, np.array([[*uv1[i], 1.0], [*uv2[i], 1.0]]))
        if X is not None:
            out[i] = X
    return out

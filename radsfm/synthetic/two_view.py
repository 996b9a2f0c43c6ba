"""Seeded two-view triangulation instances, as in Sec. 3 of paper 000 (Kukelova & Larsson 2019).

Camera 1 is [I | 0]; 3D points are back-projections of pixels drawn uniformly over camera 1's image
at depths uniform in ``depth_range``; camera 2 has a random feasible pose (looks at the points'
centroid from a random position); points are kept where they project inside image 2. Projection uses
pycolmap, so the data are independent of radsfm's own camera code. Gaussian noise ``noise_px`` is
added to both observations, and the camera handed to the solvers carries a relative error
``distortion_error`` on its distortion parameters (the paper's "5% error on k").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pycolmap

from radsfm.geometry import look_at, skew
from radsfm.synthetic.scenes import default_distortion


@dataclass
class TwoViewData:
    camera_true: pycolmap.Camera
    camera: pycolmap.Camera  # what the solvers are given (distortion with error)
    R: np.ndarray  # cam2_from_cam1 rotation (camera 1 is the world frame)
    t: np.ndarray
    E12: np.ndarray  # uvh1^T E12 uvh2 = 0
    X: np.ndarray  # (N, 3) true points
    px1: np.ndarray  # (N, 2) noisy observations
    px2: np.ndarray
    px1_true: np.ndarray
    px2_true: np.ndarray


def essential_from_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """E12 with uvh1^T E12 uvh2 = 0 for x2 = R x1 + t (the transpose of [t]_x R)."""
    return (skew(t) @ R).T


def default_camera(
    model: str = "SIMPLE_DIVISION", width: int = 3000, height: int = 3000, focal: float = 1300.0
) -> pycolmap.Camera:
    """GoPro-Wide-like camera of the paper (f = 1300, 3000 x 3000, k = -0.3 normalised) or the
    strong-distortion counterpart in another COLMAP model (radsfm.synthetic's defaults, one-to-one
    out to the image corners)."""
    cam = pycolmap.Camera.create_from_model_name(1, model, focal, width, height)
    extra = list(default_distortion(model))
    if extra:
        p = np.array(cam.params, dtype=float)
        p[-len(extra) :] = extra
        cam.params = p
    return cam


def perturb_distortion(
    camera: pycolmap.Camera, rel_error: float, rng: np.random.Generator
) -> pycolmap.Camera:
    """Copy of the camera with each distortion parameter scaled by U[1 - e, 1 + e]."""
    cam = pycolmap.Camera.create_from_model_id(
        camera.camera_id, camera.model, camera.mean_focal_length(), camera.width, camera.height
    )
    p = np.array(camera.params, dtype=float)
    idx = list(camera.extra_params_idxs())
    if idx and rel_error > 0:
        p[idx] *= 1.0 + rng.uniform(-rel_error, rel_error, size=len(idx))
    cam.params = p
    return cam


def make_two_view(
    n: int = 2000,
    camera: pycolmap.Camera | None = None,
    noise_px: float = 1.0,
    distortion_error: float = 0.05,
    depth_range: tuple[float, float] = (2.0, 20.0),
    seed: int = 0,
) -> TwoViewData:
    rng = np.random.default_rng(seed)
    cam = camera if camera is not None else default_camera()
    w, h = cam.width, cam.height
    Xs: list[np.ndarray] = []
    p1s: list[np.ndarray] = []
    p2s: list[np.ndarray] = []
    R: np.ndarray | None = None
    t: np.ndarray | None = None
    while sum(int(len(x)) for x in Xs) < n:
        m = 2 * n
        px = np.column_stack([rng.uniform(0, w, m), rng.uniform(0, h, m)])
        uv = cam.cam_from_img(px)
        ok = np.all(np.isfinite(uv), axis=1)
        # Keep pixels that really are images of a ray in front (beyond a fold or past 90 degrees
        # pycolmap returns values that do not map back to the pixel).
        back = cam.img_from_cam(np.column_stack([np.nan_to_num(uv), np.ones(len(uv))]))
        ok &= np.all(np.isfinite(back), axis=1)
        ok[ok] &= np.linalg.norm(back[ok] - px[ok], axis=1) < 1e-6
        px, uv = px[ok], uv[ok]
        d = rng.uniform(*depth_range, size=len(uv))
        X = np.column_stack([uv * d[:, None], d])
        if R is None:
            # Second camera: random position around the scene, looking at its centroid.
            target = np.array([0.0, 0.0, np.mean(depth_range)])
            direction = rng.normal(size=3)
            direction[2] = -abs(direction[2]) - 0.3
            direction /= np.linalg.norm(direction)
            center = target + direction * np.mean(depth_range) * rng.uniform(0.6, 1.0)
            center = 0.5 * center  # keep the baseline moderate (wide overlap, as in the paper)
            # random roll: a random up vector (never along the axis almost surely)
            R = look_at(center, target, up=rng.normal(size=3), parallel_tol=np.inf)
            t = -R @ center
        Xc2 = X @ R.T + t
        q = cam.img_from_cam(Xc2)
        inside = (
            np.all(np.isfinite(q), axis=1)
            & (Xc2[:, 2] > 0)
            & (q[:, 0] >= 0)
            & (q[:, 0] < w)
            & (q[:, 1] >= 0)
            & (q[:, 1] < h)
        )
        # Only where the lens is one-to-one: the pixel must undistort back to the same ray (a
        # polynomial model beyond its fold maps rays onto pixels that belong to other rays).
        back2 = cam.cam_from_img(np.nan_to_num(q))
        with np.errstate(divide="ignore", invalid="ignore"):
            inside &= np.linalg.norm(back2 - Xc2[:, :2] / Xc2[:, 2:3], axis=1) < 1e-6
        Xs.append(X[inside])
        p1s.append(px[inside])
        p2s.append(q[inside])
    X = np.concatenate(Xs)[:n]
    p1 = np.concatenate(p1s)[:n]
    p2 = np.concatenate(p2s)[:n]
    noisy1 = p1 + rng.normal(scale=noise_px, size=p1.shape)
    noisy2 = p2 + rng.normal(scale=noise_px, size=p2.shape)
    used = perturb_distortion(cam, distortion_error, rng)
    assert R is not None and t is not None
    return TwoViewData(
        camera_true=cam,
        camera=used,
        R=R,
        t=t,
        E12=essential_from_pose(R, t),
        X=X,
        px1=noisy1,
        px2=noisy2,
        px1_true=p1,
        px2_true=p2,
    )

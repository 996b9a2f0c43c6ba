"""BAL ("Bundle Adjustment in the Large", Agarwal et al., ECCV 2010) text problems -> COLMAP models.

The BAL text format (plain, or ``.bz2`` as distributed, ``.xz`` / ``.gz``)::

    <num_cameras> <num_points> <num_observations>
    <camera_index> <point_index> <x> <y>          num_observations lines
    <9 camera parameters>                         num_cameras blocks (one value per line)
    <3 point coordinates>                         num_points blocks

Camera parameters: angle-axis rotation w (3), translation t (3), f, k1, k2. BAL's camera:
``P = R(w) X + t``, ``p = -P / P_z`` (the camera looks down **-z**, y up),
``p' = f (1 + k1 |p|^2 + k2 |p|^4) p``; the observation (x, y) is p' in pixels, **centred** on the
principal point, x right, **y up**.

Conversion (COLMAP: x right, y down, z forward; pixel centres at +0.5, top-left pixel (0.5, 0.5)):

* Axes: the BAL camera frame is COLMAP's rotated by 180 degrees about x, i.e.
  ``P_colmap = diag(1, -1, -1) P_bal``, hence ``R_colmap = diag(1, -1, -1) R(w)`` and
  ``t_colmap = diag(1, -1, -1) t``. Then ``u = P_x / P_z(colmap) = -P_x / P_z(bal) = p_x`` and
  ``v = -p_y``: the normalised point keeps x and flips y, its radius (hence the distortion) is
  unchanged.
* Camera: COLMAP ``RADIAL`` (f, cx, cy, k1, k2), the same polynomial on the same normalised
  coordinates, one camera per BAL camera (image and camera id = BAL index + 1).
* Pixels: ``x_colmap = x + cx``, ``y_colmap = cy - y`` with the principal point at the image centre
  (cx, cy) = (W/2, H/2). BAL files carry no image size: by default it is made up so that every
  observation lies inside (``W = 2 ceil(max|x| + 1)``, ``H = 2 ceil(max|y| + 1)`` over all
  observations; Ladybug 824 x 1198, Trafalgar 3482 x 2272), or ``image_size=(W, H)`` is used.
  ``principal_point="zero"`` keeps the centred coordinates instead (cx = cy = 0, x_colmap = x,
  y_colmap = -y): the same geometry, but most pixels have negative coordinates.
* Images are named ``cam0000.jpg`` ... (no pixels exist); point ids are BAL index + 1; the points2D
  of an image are that camera's observations in file order; colours are 128 (BAL has none).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

from radsfm.datasets.common import (
    CameraSpec,
    DatasetError,
    ImageSpec,
    Tokens,
    build_reconstruction,
    centred_image_size,
    model_summary,
    read_text,
)
from radsfm.geometry import rotations_from_vectors

__all__ = ["BALError", "BALProblem", "bal_model", "read_bal"]

# BAL (x right, y up, z backward) -> COLMAP (x right, y down, z forward): 180 deg about x.
FLIP_YZ = np.diag([1.0, -1.0, -1.0])


class BALError(DatasetError):
    """A missing, truncated or garbled BAL file (the message names the file and line)."""


class BALProblem:
    """A BAL problem as read: observations (camera index, point index, centred x, y up) and the
    raw parameters (cameras: w(3) t(3) f k1 k2; points: X Y Z)."""

    def __init__(
        self,
        path: Path,
        obs_camera: np.ndarray,
        obs_point: np.ndarray,
        obs_xy: np.ndarray,
        cameras: np.ndarray,
        points: np.ndarray,
    ) -> None:
        self.path = path
        self.obs_camera = obs_camera
        self.obs_point = obs_point
        self.obs_xy = obs_xy
        self.cameras = cameras
        self.points = points

    @property
    def num_cameras(self) -> int:
        return len(self.cameras)

    @property
    def num_points(self) -> int:
        return len(self.points)

    @property
    def num_observations(self) -> int:
        return len(self.obs_xy)


def read_bal(path: str | Path) -> BALProblem:
    """Parse a BAL text problem; raises BALError (file and line) on bad input."""
    path = Path(path)
    text = read_text(path, BALError)
    tok = Tokens(text, path, BALError)
    if len(tok) == 0:
        raise BALError(f"{path}: empty file (expected a BAL problem)")
    nc, npt, nobs = (int(v) for v in tok.ints(3, "the header (cameras points observations)"))
    if nc <= 0 or npt < 0 or nobs < 0:
        raise tok.fail(f"bad header counts {nc} cameras, {npt} points, {nobs} observations", 0)
    need = 4 * nobs + 9 * nc + 3 * npt
    if tok.remaining < need:
        raise tok.fail(
            f"expected {need} values after the header ({nobs} observations, {nc} cameras, "
            f"{npt} points), the file has {tok.remaining}",
            len(tok),
        )
    obs_start = tok.pos
    obs = tok.floats(4 * nobs, "the observations").reshape(nobs, 4)
    cams = tok.floats(9 * nc, "the camera parameters").reshape(nc, 9)
    pts = tok.floats(3 * npt, "the points").reshape(npt, 3)
    if tok.remaining:
        raise tok.fail(f"{tok.remaining} unexpected values after the {npt} points")
    idx = obs[:, :2]
    bad = np.flatnonzero(
        (idx != np.round(idx)).any(axis=1)
        | (idx[:, 0] < 0)
        | (idx[:, 0] >= nc)
        | (idx[:, 1] < 0)
        | (idx[:, 1] >= npt)
    )
    if len(bad):
        o = int(bad[0])
        raise tok.fail(
            f"observation {o} refers to camera {obs[o, 0]:g} / point {obs[o, 1]:g} "
            f"(the problem has {nc} cameras, {npt} points)",
            obs_start + 4 * o,
        )
    if np.any(cams[:, 6] == 0):
        c = int(np.flatnonzero(cams[:, 6] == 0)[0])
        raise tok.fail(f"camera {c} has focal length 0", obs_start + 4 * nobs + 9 * c + 6)
    return BALProblem(
        path,
        obs[:, 0].astype(np.int64),
        obs[:, 1].astype(np.int64),
        np.ascontiguousarray(obs[:, 2:4]),
        cams,
        pts,
    )


def bal_model(
    path: str | Path,
    image_size: tuple[int, int] | None = None,
    principal_point: str = "center",
) -> tuple[pycolmap.Reconstruction, dict[str, Any]]:
    """A COLMAP model of the BAL problem at ``path`` (see the module docstring) and a JSON-able
    info dict (sizes, the image size used, reprojection error of the converted model).

    ``image_size`` (W, H) None: the made-up size holding every observation. ``principal_point``
    "center": (W/2, H/2); "zero": (0, 0) (centred pixel coordinates, y flipped)."""
    if principal_point not in ("center", "zero"):
        raise BALError(f"principal_point must be 'center' or 'zero', got {principal_point!r}")
    prob = read_bal(path)
    if image_size is None:
        width, height = centred_image_size(prob.obs_xy)
        size_source = "made up: W = 2 ceil(max|x| + 1), H = 2 ceil(max|y| + 1)"
    else:
        width, height = (int(v) for v in image_size)
        if width <= 0 or height <= 0:
            raise BALError(f"image_size must be positive, got {image_size!r}")
        size_source = "given"
    cx, cy = (width / 2.0, height / 2.0) if principal_point == "center" else (0.0, 0.0)

    R_bal = rotations_from_vectors(prob.cameras[:, 0:3])
    R = FLIP_YZ[None] @ R_bal
    t = prob.cameras[:, 3:6] @ FLIP_YZ  # diag(1,-1,-1) t (diagonal: same as row-vector form)
    # Centred, y-up pixels -> COLMAP pixels (y down, origin at the top-left corner).
    xy = np.column_stack([prob.obs_xy[:, 0] + cx, cy - prob.obs_xy[:, 1]])

    # points2D of an image: that camera's observations in file order.
    order = np.argsort(prob.obs_camera, kind="stable")
    counts = np.bincount(prob.obs_camera, minlength=prob.num_cameras)
    starts = np.concatenate([[0], np.cumsum(counts)])
    p2d_idx = np.empty(prob.num_observations, dtype=np.int64)
    p2d_idx[order] = np.arange(prob.num_observations) - np.repeat(starts[:-1], counts)

    cameras, images = [], []
    for c in range(prob.num_cameras):
        f, k1, k2 = prob.cameras[c, 6:9]
        cameras.append(CameraSpec(c + 1, "RADIAL", width, height, np.array([f, cx, cy, k1, k2])))
        sel = order[starts[c] : starts[c + 1]]
        images.append(ImageSpec(c + 1, f"cam{c:04d}.jpg", c + 1, R[c], t[c], xy[sel]))
    rec = build_reconstruction(
        cameras,
        images,
        np.arange(1, prob.num_points + 1),
        prob.points,
        None,
        prob.obs_point,
        prob.obs_camera + 1,
        p2d_idx,
    )
    outside = int(
        np.sum((xy[:, 0] < 0) | (xy[:, 0] > width) | (xy[:, 1] < 0) | (xy[:, 1] > height))
    )
    info: dict[str, Any] = {
        "source": str(prob.path),
        "format": "BAL",
        "bal_cameras": prob.num_cameras,
        "bal_points": prob.num_points,
        "bal_observations": prob.num_observations,
        "width": width,
        "height": height,
        "image_size": size_source,
        "principal_point": [cx, cy],
        "observations_outside_image": outside,
        "points_without_observations": int(prob.num_points - len(np.unique(prob.obs_point))),
        **model_summary(rec),
    }
    return rec, info

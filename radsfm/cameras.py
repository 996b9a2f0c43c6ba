"""COLMAP camera models: validation and thin numpy wrappers around the C++ core.

All functions take a ``pycolmap.Camera`` and float64 arrays, vectorised over points:

* ``img_from_cam(camera, points_cam (N,3)) -> (pixels (N,2), valid (N,))``
* ``img_from_cam_uv(camera, uv (N,2)) -> (pixels, valid)``
* ``cam_from_img(camera, pixels (N,2)) -> (uv (N,2), valid)``  (normalised coordinates, as
  ``pycolmap.Camera.cam_from_img``)
* ``*_jacobian`` variants additionally return exact Jacobians (N,2,3) / (N,2,2) / (N,2,P).

Invalid rows (behind the camera, outside the model's domain, failed undistortion) are NaN with
``valid`` False. Models follow COLMAP 4.2.1 exactly (see ``radsfm/csrc/camera_models.h``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from radsfm import _core
from radsfm.errors import ConfigError, InvalidCameraError, UnsupportedCameraModelError

__all__ = [
    "SUPPORTED_MODELS",
    "UnsupportedCameraModelError",
    "InvalidCameraError",
    "check_camera",
    "check_camera_model",
    "colmap_project",
    "model_id_of",
    "model_name_of",
    "img_from_cam",
    "img_from_cam_uv",
    "cam_from_img",
    "cam_ray_from_img",
    "img_from_cam_jacobian",
    "img_from_cam_uv_jacobian",
    "cam_from_img_jacobian",
    "params_jacobian",
]

SUPPORTED_MODELS: tuple[str, ...] = tuple(
    _core.camera_model_name(i) for i in range(64) if _core.camera_model_supported(i)
)


def check_camera_model(name: Any, key: str = "localize.camera_model") -> str:
    """A supported COLMAP model name (any case) -> its upper-case name; ConfigError naming
    ``key`` otherwise."""
    if not isinstance(name, str) or name.upper() not in SUPPORTED_MODELS:
        raise ConfigError(
            f"{key} must be a COLMAP camera model ({', '.join(SUPPORTED_MODELS)}), got {name!r}"
        )
    return name.upper()


def colmap_project(camera, X_cam: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) of camera-frame points through a ``pycolmap.Camera`` (NaN behind it)."""
    X_cam = np.ascontiguousarray(X_cam, dtype=np.float64).reshape(-1, 3)
    if len(X_cam) == 0:
        return np.zeros((0, 2))
    uv = np.array(camera.img_from_cam(X_cam), dtype=np.float64).reshape(-1, 2)
    uv[X_cam[:, 2] <= 0] = np.nan
    return uv


def model_id_of(camera) -> int:
    """COLMAP model id of a ``pycolmap.Camera`` (``int(camera.model)``)."""
    return int(camera.model)


def model_name_of(camera) -> str:
    model = camera.model
    name = getattr(model, "name", None)
    return str(name) if name else _core.camera_model_name(int(model))


def check_camera(camera) -> None:
    """Raise if the camera cannot be used: unsupported model (UnsupportedCameraModelError), wrong
    number of params, non-finite params, non-positive focal length or image size
    (InvalidCameraError). Messages are one line naming the camera id and model."""
    model_id = model_id_of(camera)
    where = f"camera {camera.camera_id} ({model_name_of(camera)})"
    if not _core.camera_model_supported(model_id):
        raise UnsupportedCameraModelError(
            f"{where}: unsupported camera model; supported: {', '.join(SUPPORTED_MODELS)}"
        )
    params = np.asarray(camera.params, dtype=np.float64).ravel()
    expected = _core.camera_num_params(model_id)
    if params.size != expected:
        raise InvalidCameraError(f"{where}: expected {expected} params, got {params.size}")
    if not np.all(np.isfinite(params)):
        raise InvalidCameraError(f"{where}: non-finite params {params.tolist()}")
    num_focal = 1 if _is_single_focal(model_id) else 2
    focal = params[:num_focal]
    if not np.all(focal > 0):
        raise InvalidCameraError(f"{where}: non-positive focal length {focal.tolist()}")
    if not (camera.width > 0 and camera.height > 0):
        raise InvalidCameraError(f"{where}: non-positive image size {camera.width}x{camera.height}")


def _is_single_focal(model_id: int) -> bool:
    # Models whose params start with "f, cx, cy" (COLMAP's order).
    return _core.camera_model_name(model_id) in (
        "SIMPLE_PINHOLE",
        "SIMPLE_RADIAL",
        "RADIAL",
        "SIMPLE_RADIAL_FISHEYE",
        "RADIAL_FISHEYE",
        "SIMPLE_DIVISION",
        "SIMPLE_FISHEYE",
    )


def _args(camera):
    model_id = model_id_of(camera)
    if not _core.camera_model_supported(model_id):
        raise UnsupportedCameraModelError(
            f"camera {camera.camera_id} ({model_name_of(camera)}): unsupported camera model"
        )
    params = np.ascontiguousarray(camera.params, dtype=np.float64)
    return model_id, int(camera.width), int(camera.height), params


def _points(a, cols: int) -> np.ndarray:
    """float64 C-contiguous; a single point (cols,) becomes (1, cols)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a.reshape(1, cols) if a.shape == (cols,) else a


def img_from_cam(camera, points_cam):
    """Camera-frame points (N,3) -> (pixels (N,2), valid (N,)). z <= 1e-12 is invalid."""
    return _core.camera_img_from_cam(*_args(camera), _points(points_cam, 3))


def img_from_cam_uv(camera, uv):
    """Normalised coordinates (N,2) -> (pixels (N,2), valid (N,))."""
    return _core.camera_img_from_cam_uv(*_args(camera), _points(uv, 2))


def cam_from_img(camera, pixels):
    """Pixels (N,2) -> (normalised uv (N,2), valid (N,))."""
    return _core.camera_cam_from_img(*_args(camera), _points(pixels, 2))


def cam_ray_from_img(camera, pixels):
    """Pixels (N,2) -> (unit rays (N,3), valid (N,)), rays = normalise((u, v, 1))."""
    uv, valid = cam_from_img(camera, pixels)
    rays = np.concatenate([uv, np.ones((uv.shape[0], 1))], axis=1)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    return rays, valid


def img_from_cam_jacobian(camera, points_cam):
    """Points (N,3) -> (pixels (N,2), d pixel / d point (N,2,3), valid (N,))."""
    return _core.camera_img_from_cam_jacobian(*_args(camera), _points(points_cam, 3))


def img_from_cam_uv_jacobian(camera, uv):
    """uv (N,2) -> (pixels (N,2), d pixel / d uv (N,2,2), valid (N,))."""
    return _core.camera_img_from_cam_uv_jacobian(*_args(camera), _points(uv, 2))


def cam_from_img_jacobian(camera, pixels):
    """Pixels (N,2) -> (uv (N,2), d uv / d pixel (N,2,2), valid (N,))."""
    return _core.camera_cam_from_img_jacobian(*_args(camera), _points(pixels, 2))


def params_jacobian(camera, uv):
    """uv (N,2) -> (pixels (N,2), d pixel / d params (N,2,P), valid (N,))."""
    return _core.camera_params_jacobian(*_args(camera), _points(uv, 2))


FOLD_AZIMUTHS = 8  # radial lines the fold check follows
FOLD_SAMPLES = 256  # incidence angles per line
FOLD_MAX_ANGLE = np.radians(89.5)  # in front of the camera (COLMAP projects z > 0 only)


def fold_angle(camera, max_angle: float) -> float | None:
    """The smallest incidence angle (rad from the optical axis) in (0, max_angle] at which the
    camera's image radius stops growing along one of FOLD_AZIMUTHS radial lines, or its
    projection becomes invalid; None where it grows throughout. A real lens images a wider ray
    farther out: a radius that shrinks or jumps (a zero of a rational model's denominator,
    1 + k4 r^2 + k5 r^4 + k6 r^6 for FULL_OPENCV; a polynomial's fold-over) means two rays meet
    at one pixel, where every point the camera observes beyond it is imaged wrongly."""
    theta = np.linspace(0.0, min(float(max_angle), FOLD_MAX_ANGLE), FOLD_SAMPLES)[1:]
    pp = np.array([camera.principal_point_x, camera.principal_point_y])
    first: float | None = None
    for phi in np.linspace(0.0, 2.0 * np.pi, FOLD_AZIMUTHS, endpoint=False):
        s = np.sin(theta)
        X = np.column_stack([s * np.cos(phi), s * np.sin(phi), np.cos(theta)])
        r = np.linalg.norm(colmap_project(camera, X) - pp, axis=1)
        grows = np.isfinite(r) & (np.diff(np.concatenate([[0.0], r])) > 0)
        if not np.all(grows):
            a = float(theta[int(np.argmin(grows))])
            first = a if first is None else min(first, a)
    return first


FIELD_QUANTILE = 0.999  # of the observed incidence angles: the field a camera must image


def fold_in_field(camera, points_cam: np.ndarray) -> str | None:
    """Why ``camera`` cannot image the field its camera-frame points ``points_cam`` reach (the
    FIELD_QUANTILE quantile of their incidence angles, so a few wrong matches do not widen
    it): ``fold_angle`` inside it; None where it can (or without points)."""
    X = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    n = np.linalg.norm(X, axis=1)
    ok = n > 0
    if not np.any(ok):
        return None
    angle = np.arccos(np.clip(X[ok, 2] / n[ok], -1.0, 1.0))
    field = float(np.quantile(angle, FIELD_QUANTILE))
    at = fold_angle(camera, field)
    if at is None:
        return None
    return (
        f"its image radius stops growing at {np.degrees(at):.1f} deg from the axis, inside the "
        f"{np.degrees(field):.1f} deg its observations reach (a pole or fold of the distortion)"
    )

"""Chessboard photo sets -> COLMAP models with exact 3D points (planar target, Z = 0).

``detect_chessboard`` finds the inner corners of a chessboard in each photo (OpenCV
``findChessboardCorners`` with ADAPTIVE_THRESH | NORMALIZE_IMAGE, then ``cornerSubPix``) and returns
them in **COLMAP's pixel convention**: COLMAP puts the centre of the top-left pixel at (0.5, 0.5),
OpenCV at (0, 0), so 0.5 is added to OpenCV's coordinates (and to the principal point of an OpenCV
calibration).

``chessboard_model`` turns the detections into a COLMAP 4 model (pycolmap 4.2.1): one 3D point per
board corner in the board frame (X right along a row of ``pattern[0]`` corners, Y down the
``pattern[1]`` rows, Z = 0, unit = ``square_size``; OpenCV's corner order), one image per photo
where the board was found (its points2D are the corners, every one linked to its 3D point), one
shared camera and the board poses from an OpenCV calibration of all the detections:

* ``calibration="fisheye"``: ``cv2.fisheye.calibrate`` (Kannala-Brandt k1..k4, skew fixed at 0),
  written as ``OPENCV_FISHEYE`` (fx fy cx cy k1 k2 k3 k4; the two models are the same function).
* ``calibration="opencv"``: ``cv2.calibrateCamera``, written as ``OPENCV`` (k1 k2 p1 p2; k3 fixed at
  0) or ``FULL_OPENCV`` (k1 k2 p1 p2 k3, rational k4..k6 = 0).
* ``calibration="none"``: no intrinsics are estimated. The camera is COLMAP's default guess
  (``SIMPLE_PINHOLE``, f = 1.2 max(width, height), principal point at the image centre) and each
  pose is a planar PnP (IPPE) with that camera: a placeholder model for tools that only need the
  2D-3D matches (``radsfm localize`` ignores poses and focal length, but uses the principal point).

A board whose square counts are both odd (inner corners both even, as 8 x 6: 9 x 7 squares) looks
the same after a half turn, so OpenCV may order its corners from either end: a view's pose is the
pose of *its* corner order. Every image is consistent with its own 2D-3D matches (what calibration
and localisation use), but the images need not form one rigid multi-view scene.

OpenCV is imported lazily, inside the functions; without it they raise ``ChessboardError`` with
``OPENCV_MISSING``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

__all__ = [
    "IMAGE_EXTENSIONS",
    "OPENCV_MISSING",
    "ChessboardError",
    "board_points",
    "chessboard_model",
    "detect_chessboard",
    "list_images",
    "write_and_verify",
]

OPENCV_MISSING = "OpenCV is needed for chessboard detection: pip install opencv-python-headless"
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
CALIBRATIONS = ("fisheye", "opencv", "none")
DEFAULT_CAMERA_MODEL = {
    "fisheye": "OPENCV_FISHEYE",
    "opencv": "FULL_OPENCV",
    "none": "SIMPLE_PINHOLE",
}
CAMERA_MODELS = {
    "fisheye": ("OPENCV_FISHEYE",),
    "opencv": ("OPENCV", "FULL_OPENCV"),
    "none": ("SIMPLE_PINHOLE", "PINHOLE"),
}
# OpenCV (0, 0) = centre of the top-left pixel; COLMAP (0.5, 0.5).
PIXEL_SHIFT = 0.5


class ChessboardError(ValueError):
    """Unusable input (no images, no board found, OpenCV missing, calibration failed)."""


def _cv2():
    try:
        import cv2
    except ImportError:  # pragma: no cover - depends on the environment
        raise ChessboardError(OPENCV_MISSING) from None
    return cv2


def _check_pattern(pattern: Sequence[int]) -> tuple[int, int]:
    try:
        cols, rows = (int(v) for v in pattern)
    except (TypeError, ValueError):
        raise ChessboardError(
            f"pattern must be two integers (inner corners), got {pattern!r}"
        ) from None
    if cols < 2 or rows < 2:
        raise ChessboardError(f"pattern must have >= 2 inner corners per side, got {cols}x{rows}")
    return cols, rows


def board_points(pattern: Sequence[int] = (8, 6), square_size: float = 1.0) -> np.ndarray:
    """(cols*rows, 3) board corners in OpenCV's detection order: row-major, ``pattern[0]`` per row,
    (i, j, 0) * square_size."""
    cols, rows = _check_pattern(pattern)
    if not (square_size > 0 and math.isfinite(square_size)):
        raise ChessboardError(f"square_size must be a finite number > 0, got {square_size!r}")
    ij = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float64)
    return np.column_stack([ij * float(square_size), np.zeros(len(ij))])


def list_images(image_dir: str | Path, glob: str = "*") -> list[Path]:
    """Image files (by extension) of ``image_dir`` matching ``glob``, sorted by name."""
    image_dir = Path(image_dir)
    if not image_dir.is_dir():
        raise ChessboardError(f"image folder {image_dir} does not exist or is not a folder")
    paths = sorted(
        p for p in image_dir.glob(glob) if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS
    )
    if not paths:
        raise ChessboardError(
            f"no image ({', '.join(IMAGE_EXTENSIONS)}) matching {glob!r} in {image_dir}"
        )
    return paths


def detect_chessboard(
    image_paths: Iterable[str | Path],
    pattern: Sequence[int] = (8, 6),
    subpix_window: int = 5,
) -> dict[str, np.ndarray | None]:
    """File name -> (cols*rows, 2) inner corners in COLMAP pixels (OpenCV's order), or None where
    the board was not found.

    ``cv2.findChessboardCorners`` (ADAPTIVE_THRESH | NORMALIZE_IMAGE) on the grayscale image, then
    ``cv2.cornerSubPix`` with a (2 * subpix_window + 1)^2 window; 0.5 is added to OpenCV's
    coordinates. The default window of 5 matches the small squares of an 800 px fisheye view (on
    the ROS fisheye set it gives the 0.50 px calibration RMS; 3 and 7 give 0.76 and 0.69 px).
    Raises ChessboardError for an unreadable image or without OpenCV."""
    cv2 = _cv2()
    cols, rows = _check_pattern(pattern)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    win = (int(subpix_window), int(subpix_window))
    out: dict[str, np.ndarray | None] = {}
    for p in image_paths:
        p = Path(p)
        gray = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise ChessboardError(f"cannot read image {p}")
        found, corners = cv2.findChessboardCorners(gray, (cols, rows), flags)
        if not found or corners is None or len(corners) != cols * rows:
            out[p.name] = None
            continue
        corners = cv2.cornerSubPix(gray, corners, win, (-1, -1), criteria)
        out[p.name] = corners.reshape(-1, 2).astype(np.float64) + PIXEL_SHIFT
    return out


def _image_size(paths: list[Path]) -> tuple[int, int]:
    cv2 = _cv2()
    sizes = set()
    for p in paths:
        im = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if im is None:
            raise ChessboardError(f"cannot read image {p}")
        sizes.add((int(im.shape[1]), int(im.shape[0])))
    if len(sizes) != 1:
        raise ChessboardError(
            f"the images have different sizes {sorted(sizes)}: one shared camera needs one size "
            "(select them with glob)"
        )
    return sizes.pop()


def _calibrate(
    calibration: str,
    camera_model: str,
    obj: np.ndarray,
    corners: list[np.ndarray],
    width: int,
    height: int,
) -> tuple[np.ndarray, list[np.ndarray], dict[str, Any]]:
    """COLMAP camera params, per view 3x4 cam_from_board, info. Corners in COLMAP pixels."""
    cv2 = _cv2()
    # OpenCV works in its own convention; the principal point is shifted back afterwards.
    img_cv = [(c - PIXEL_SHIFT).reshape(-1, 1, 2).astype(np.float64) for c in corners]
    poses: list[np.ndarray] = []
    info: dict[str, Any] = {}
    try:
        if calibration == "fisheye":
            objs = [obj.reshape(-1, 1, 3).astype(np.float64)] * len(img_cv)
            flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
            criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
            rms, K, D, rvecs, tvecs = cv2.fisheye.calibrate(
                objs, img_cv, (width, height), None, None, flags=flags, criteria=criteria
            )
            D = np.asarray(D, dtype=np.float64).ravel()
            params = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], *D[:4]])
            info["opencv_model"] = "fisheye (Kannala-Brandt k1..k4)"
        elif calibration == "opencv":
            objs = [obj.astype(np.float32)] * len(img_cv)
            flags = cv2.CALIB_FIX_K3 if camera_model == "OPENCV" else 0
            rms, K, D, rvecs, tvecs = cv2.calibrateCamera(
                objs, [c.astype(np.float32) for c in img_cv], (width, height), None, None,
                flags=flags,
            )  # fmt: skip
            D = np.asarray(D, dtype=np.float64).ravel()
            d = np.zeros(5)
            d[: min(5, len(D))] = D[:5]
            if camera_model == "OPENCV":
                params = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], *d[:4]])
            else:
                params = np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2], *d[:4], d[4], 0, 0, 0])
            info["opencv_model"] = "pinhole + k1 k2 p1 p2" + ("" if flags else " k3")
        else:
            f = 1.2 * max(width, height)
            K = np.array(
                [[f, 0, width / 2 - PIXEL_SHIFT], [0, f, height / 2 - PIXEL_SHIFT], [0, 0, 1]]
            )
            D = np.zeros(0)
            rvecs, tvecs = [], []
            for c in img_cv:
                ok, rv, tv = cv2.solvePnP(obj, c, K, None, flags=cv2.SOLVEPNP_IPPE)
                if not ok:
                    raise ChessboardError("planar PnP failed on a view")
                rvecs.append(rv)
                tvecs.append(tv)
            rms = float("nan")
            if camera_model == "PINHOLE":
                params = np.array([f, f, width / 2, height / 2])
            else:
                params = np.array([f, width / 2, height / 2])
            info["opencv_model"] = "none (COLMAP default guess, planar PnP poses)"
    except cv2.error as e:
        msg = str(e).strip().splitlines()[-1] if str(e).strip() else "cv2.error"
        raise ChessboardError(f"OpenCV {calibration} calibration failed: {msg}") from None
    if calibration != "none":
        params[2:4] += PIXEL_SHIFT  # principal point to COLMAP's convention
    for rv, tv in zip(rvecs, tvecs, strict=True):
        R, _ = cv2.Rodrigues(np.asarray(rv, dtype=np.float64))
        poses.append(np.hstack([R, np.asarray(tv, dtype=np.float64).reshape(3, 1)]))
    info.update(
        {
            "opencv_rms_px": float(rms),
            "opencv_K": np.asarray(K, dtype=np.float64).tolist(),
            "opencv_distortion": [float(v) for v in D],
        }
    )
    return params, poses, info


def chessboard_model(
    image_dir: str | Path,
    pattern: Sequence[int] = (8, 6),
    square_size: float = 1.0,
    calibration: str = "fisheye",
    camera_model: str | None = None,
    glob: str = "*",
    subpix_window: int = 5,
) -> tuple[pycolmap.Reconstruction, dict[str, Any]]:
    """A COLMAP model of a chessboard photo set (see the module docstring) and a JSON-able info
    dict: detections, the OpenCV calibration, the camera, per-image and overall reprojection error
    of the model (px, every observation).

    ``camera_model`` None: OPENCV_FISHEYE for "fisheye", FULL_OPENCV for "opencv", SIMPLE_PINHOLE
    for "none". ``glob`` selects the photos of ``image_dir`` (e.g. "left*.jpg"). Raises
    ChessboardError when nothing usable is found or OpenCV is missing."""
    if calibration not in CALIBRATIONS:
        raise ChessboardError(
            f"calibration must be one of {', '.join(CALIBRATIONS)}, got {calibration!r}"
        )
    camera_model = (camera_model or DEFAULT_CAMERA_MODEL[calibration]).upper()
    if camera_model not in CAMERA_MODELS[calibration]:
        raise ChessboardError(
            f"calibration {calibration!r} writes {' or '.join(CAMERA_MODELS[calibration])}, "
            f"not {camera_model}"
        )
    obj = board_points(pattern, square_size)
    paths = list_images(image_dir, glob)
    width, height = _image_size(paths)
    detections = detect_chessboard(paths, pattern, subpix_window)
    found = [p for p in paths if detections[p.name] is not None]
    missing = [p.name for p in paths if detections[p.name] is None]
    min_views = 1 if calibration == "none" else 3
    if len(found) < min_views:
        raise ChessboardError(
            f"the {pattern[0]}x{pattern[1]} board was found in {len(found)} of {len(paths)} "
            f"images of {image_dir}; {calibration} calibration needs >= {min_views}"
        )
    corners: list[np.ndarray] = [detections[p.name] for p in found]  # type: ignore[misc]
    params, poses, cal_info = _calibrate(calibration, camera_model, obj, corners, width, height)

    camera = pycolmap.Camera.create_from_model_name(1, camera_model, 1.0, width, height)
    camera.params = params
    rec = pycolmap.Reconstruction()
    rec.add_camera_with_trivial_rig(camera)
    rel = [p.relative_to(Path(image_dir)).as_posix() for p in found]
    for k, (name, uv, pose) in enumerate(zip(rel, corners, poses, strict=True)):
        image = pycolmap.Image(
            name=name, keypoints=np.ascontiguousarray(uv), camera_id=1, image_id=k + 1
        )
        rec.add_image_with_trivial_frame(image, pycolmap.Rigid3d(pose))
    for j, xyz in enumerate(obj):
        track = pycolmap.Track()
        for k in range(len(found)):
            track.add_element(k + 1, j)
        rec.add_point3D(xyz, track)
    rec.update_point_3d_errors()

    per_image = {}
    all_err = []
    cam = rec.cameras[1]
    for k, (name, uv, pose) in enumerate(zip(rel, corners, poses, strict=True)):
        Xc = obj @ pose[:, :3].T + pose[:, 3]
        proj = np.asarray(cam.img_from_cam(np.ascontiguousarray(Xc)), dtype=np.float64)
        e = np.linalg.norm(proj - uv, axis=1)
        all_err.append(e)
        per_image[name] = {
            "image_id": k + 1,
            "mean_error_px": float(np.mean(e)),
            "max_error_px": float(np.max(e)),
            "cam_from_world": pose.tolist(),
        }
    err = np.concatenate(all_err)
    info: dict[str, Any] = {
        "image_dir": str(image_dir),
        "pattern": [int(pattern[0]), int(pattern[1])],
        "square_size": float(square_size),
        "width": width,
        "height": height,
        "images": len(paths),
        "images_with_board": len(found),
        "images_without_board": missing,
        "calibration": calibration,
        "camera_model": camera_model,
        "camera_params": [float(v) for v in cam.params],
        **cal_info,
        "reprojection_error_mean_px": float(np.mean(err)),
        "reprojection_error_rms_px": float(np.sqrt(np.mean(err**2))),
        "reprojection_error_max_px": float(np.max(err)),
        "per_image": per_image,
    }
    return rec, info


def write_and_verify(rec: pycolmap.Reconstruction, path: str | Path) -> pycolmap.Reconstruction:
    """Writes ``rec`` as a binary COLMAP model into the folder ``path`` (created), reads it back
    with pycolmap and checks that cameras, images, points and observations survived. Returns the
    model read back."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    rec.write_binary(str(path))
    back = pycolmap.Reconstruction()
    back.read_binary(str(path))
    counts = lambda r: (  # noqa: E731
        r.num_cameras(),
        r.num_reg_images(),
        r.num_points3D(),
        sum(p.track.length() for p in r.points3D.values()),
    )
    if counts(back) != counts(rec):
        raise ChessboardError(
            f"the model read back from {path} differs: (cameras, registered images, points, "
            f"observations) {counts(back)} != {counts(rec)}"
        )
    return back

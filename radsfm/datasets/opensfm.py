"""OpenSfM reconstructions (``reconstruction.json`` + ``tracks.csv``) -> COLMAP models.

``reconstruction.json`` is a list of reconstructions, each with ``cameras``, ``shots`` and
``points``; it has **no 2D observations**: those are in the dataset's ``tracks.csv`` (OpenSfM's
``OPENSFM_TRACKS_VERSION_v1`` / ``_v2`` tab-separated rows ``image track_id feature_id x y scale r
g b [segmentation instance]``; v0 files have no header and no scale). Without a tracks file the
model has the cameras, the posed images (no points2D) and the 3D points with empty tracks
(positions and colours only), and the info warns about it: nothing is invented.

Conventions and their conversion:

* Shot poses: ``rotation`` is an angle-axis vector and ``translation`` a vector of the world-to-
  camera transform, ``x_cam = R(rotation) X + translation``, camera looking down +z with y down
  (OpenCV's axes = COLMAP's): ``cam_from_world`` is copied (Rodrigues' formula, no axis change).
  The shot pose already composes any rig (``rig_instances`` / ``rig_cameras``), so every image gets
  a trivial COLMAP rig.
* Pixels: OpenSfM's normalised image coordinates are ``(px + 0.5 - W/2) / s`` and
  ``(py + 0.5 - H/2) / s`` with ``s = max(W, H)`` and integer pixel indices px, py; COLMAP puts the
  centre of pixel (px, py) at (px + 0.5, py + 0.5), so ``x_colmap = s x_n + W/2``,
  ``y_colmap = s y_n + H/2``. Focal lengths scale by s and a principal-point offset (c_x, c_y)
  (normalised, relative to the centre) becomes ``(W/2 + s c_x, H/2 + s c_y)``.
* Camera projection types (OpenSfM parameter names -> COLMAP model and parameter order); every
  mapping is the same function:

  - ``perspective`` (focal, k1, k2: ``focal (1 + k1 r^2 + k2 r^4) (x/z, y/z)``) -> ``RADIAL``
    (f, cx, cy, k1, k2)
  - ``brown`` (focal_x, focal_y, c_x, c_y, k1, k2, k3, p1, p2; OpenCV's radial-tangential) ->
    ``OPENCV`` when k3 = 0, else ``FULL_OPENCV`` (k3 in its r^6 slot, rational k4..k6 = 0)
  - ``radial`` (focal_x, focal_y, c_x, c_y, k1, k2) -> ``RADIAL`` when focal_x = focal_y, else
    ``OPENCV`` with p1 = p2 = 0
  - ``simple_radial`` (focal_x, focal_y, c_x, c_y, k1) -> ``SIMPLE_RADIAL`` when focal_x =
    focal_y, else ``OPENCV`` with k2 = p1 = p2 = 0
  - ``fisheye`` (focal, k1, k2: ``theta (1 + k1 theta^2 + k2 theta^4)`` on the angle theta from
    the axis) -> ``RADIAL_FISHEYE`` (f, cx, cy, k1, k2)
  - ``fisheye_opencv`` (focal_x, focal_y, c_x, c_y, k1..k4: Kannala-Brandt) -> ``OPENCV_FISHEYE``
  - ``fisheye62`` / ``fisheye624`` (k1..k6 on theta, p1 p2, [s0..s3]) ->
    ``RAD_TAN_THIN_PRISM_FISHEYE`` only when p1 = p2 = 0 (and s0..s3 = 0): with tangential or
    thin-prism terms the two models differ (OpenSfM applies them to the undistorted angle-scaled
    point, COLMAP to the radially distorted one), so those cameras are refused;
  - ``dual``, ``spherical`` / ``equirectangular``: no COLMAP equivalent, refused.

Ids: cameras 1, 2, ... in JSON order; images 1, 2, ... in the order of the shot names (sorted);
points 1, 2, ... in the JSON order of ``points``. The points2D of an image are its rows of the
tracks file in file order; rows whose track is not a reconstructed point stay 2D points without a
3D point; rows of images that are not shots of the reconstruction are skipped (counted).
GPS, GCPs, biases and ``reference_lla`` are not converted.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

from radsfm.datasets.common import (
    CameraSpec,
    DatasetError,
    ImageSpec,
    build_reconstruction,
    model_summary,
    read_text,
)
from radsfm.geometry import rotations_from_vectors

__all__ = [
    "OpenSfMError",
    "opensfm_camera",
    "opensfm_model",
    "read_opensfm_tracks",
    "tracks_path_for",
]

UNSUPPORTED = ("dual", "spherical", "equirectangular")


class OpenSfMError(DatasetError):
    """A missing, garbled or unconvertible OpenSfM file (the message names the file and line)."""


def _num(obj: dict, key: str, where: str, default: float | None = None) -> float:
    if key not in obj:
        if default is None:
            raise OpenSfMError(f"{where}: missing {key!r}")
        return default
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise OpenSfMError(f"{where}: {key!r} must be a finite number, got {v!r}")
    return float(v)


def opensfm_camera(
    camera_id: int, obj: dict, where: str = "camera"
) -> tuple[CameraSpec, dict[str, Any]]:
    """COLMAP camera of one OpenSfM camera JSON object (see the module docstring)."""
    if not isinstance(obj, dict):
        raise OpenSfMError(f"{where}: a camera must be a JSON object")
    pt = obj.get("projection_type", "perspective")
    w = int(_num(obj, "width", where, 0.0))
    h = int(_num(obj, "height", where, 0.0))
    if w <= 0 or h <= 0:
        raise OpenSfMError(f"{where}: width and height must be > 0, got {w} x {h}")
    s = float(max(w, h))
    cx0, cy0 = w / 2.0, h / 2.0
    g = lambda k: _num(obj, k, where, 0.0)  # noqa: E731  optional coefficient
    if pt in ("perspective", "fisheye"):
        f = _num(obj, "focal", where) * s
        model = "RADIAL" if pt == "perspective" else "RADIAL_FISHEYE"
        params = [f, cx0, cy0, g("k1"), g("k2")]
    elif pt in ("brown", "radial", "simple_radial", "fisheye_opencv", "fisheye62", "fisheye624"):
        fx, fy = _num(obj, "focal_x", where) * s, _num(obj, "focal_y", where) * s
        cx, cy = cx0 + g("c_x") * s, cy0 + g("c_y") * s
        if pt == "brown":
            if g("k3") == 0:
                model, params = "OPENCV", [fx, fy, cx, cy, g("k1"), g("k2"), g("p1"), g("p2")]
            else:
                model = "FULL_OPENCV"
                params = [fx, fy, cx, cy, g("k1"), g("k2"), g("p1"), g("p2"), g("k3"), 0, 0, 0]
        elif pt == "radial":
            if fx == fy:
                model, params = "RADIAL", [fx, cx, cy, g("k1"), g("k2")]
            else:
                model, params = "OPENCV", [fx, fy, cx, cy, g("k1"), g("k2"), 0.0, 0.0]
        elif pt == "simple_radial":
            if fx == fy:
                model, params = "SIMPLE_RADIAL", [fx, cx, cy, g("k1")]
            else:
                model, params = "OPENCV", [fx, fy, cx, cy, g("k1"), 0.0, 0.0, 0.0]
        elif pt == "fisheye_opencv":
            model = "OPENCV_FISHEYE"
            params = [fx, fy, cx, cy, g("k1"), g("k2"), g("k3"), g("k4")]
        else:
            extra = ["p1", "p2"] + (["s0", "s1", "s2", "s3"] if pt == "fisheye624" else [])
            nonzero = [k for k in extra if g(k) != 0]
            if nonzero:
                raise OpenSfMError(
                    f"{where}: {pt} camera with non-zero {', '.join(nonzero)} has no exact COLMAP "
                    "equivalent (COLMAP's RAD_TAN_THIN_PRISM_FISHEYE applies tangential and "
                    "thin-prism terms after the radial distortion, OpenSfM before)"
                )
            model = "RAD_TAN_THIN_PRISM_FISHEYE"
            params = [fx, fy, cx, cy, *(g(f"k{i}") for i in range(1, 7)), 0, 0, 0, 0, 0, 0]
    elif pt in UNSUPPORTED:
        raise OpenSfMError(f"{where}: projection type {pt!r} has no COLMAP camera model")
    else:
        raise OpenSfMError(f"{where}: unknown projection type {pt!r}")
    spec = CameraSpec(camera_id, model, w, h, np.array(params, dtype=np.float64))
    return spec, {"projection_type": pt, "colmap_model": model}


def tracks_path_for(reconstruction_json: str | Path) -> Path | None:
    """The tracks file that goes with a reconstruction file: ``tracks<suffix>.csv`` beside
    ``reconstruction<suffix>.json`` (``tracks.csv`` for ``reconstruction.json``,
    ``tracks_example.csv`` for ``reconstruction_example.json``); None if it does not exist."""
    p = Path(reconstruction_json)
    stem = p.stem
    suffix = stem[len("reconstruction") :] if stem.startswith("reconstruction") else ""
    cand = p.with_name(f"tracks{suffix}.csv")
    if cand.is_file():
        return cand
    plain = p.with_name("tracks.csv")
    return plain if plain.is_file() else None


def read_opensfm_tracks(path: str | Path) -> list[tuple[str, str, float, float, int]]:
    """Rows (image, track_id, x, y, line number) of an OpenSfM tracks file (v0, v1 or v2)."""
    path = Path(path)
    text = read_text(path, OpenSfMError)
    lines = text.splitlines()
    start = 0
    if lines and lines[0].startswith("OPENSFM_TRACKS_VERSION"):
        version = lines[0].strip()
        if version not in ("OPENSFM_TRACKS_VERSION_v1", "OPENSFM_TRACKS_VERSION_v2"):
            raise OpenSfMError(f"{path}, line 1: unknown tracks version {version!r}")
        start = 1
    rows = []
    for i in range(start, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        fields = line.split("\t")
        if len(fields) < 5:
            raise OpenSfMError(
                f"{path}, line {i + 1}: expected tab-separated 'image track_id feature_id x y ...',"
                f" got {len(fields)} fields"
            )
        try:
            x, y = float(fields[3]), float(fields[4])
        except ValueError:
            raise OpenSfMError(
                f"{path}, line {i + 1}: x, y must be numbers, got {fields[3]!r}, {fields[4]!r}"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise OpenSfMError(f"{path}, line {i + 1}: non-finite x, y")
        rows.append((fields[0], fields[1], x, y, i + 1))
    return rows


def _vec3(obj: dict, key: str, where: str) -> np.ndarray:
    v = obj.get(key)
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise OpenSfMError(f"{where}: {key!r} must be 3 finite numbers, got {v!r}")
    return a


def opensfm_model(
    reconstruction_json: str | Path,
    tracks: str | Path | None = None,
    index: int = 0,
) -> tuple[pycolmap.Reconstruction, dict[str, Any]]:
    """A COLMAP model of reconstruction ``index`` of an OpenSfM ``reconstruction.json`` with the 2D
    observations of ``tracks`` (None: no observations, see the module docstring) and a JSON-able
    info dict."""
    path = Path(reconstruction_json)
    text = read_text(path, OpenSfMError)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise OpenSfMError(f"{path}, line {e.lineno}: invalid JSON ({e.msg})") from None
    if isinstance(data, dict):
        data = [data]
    if not isinstance(data, list) or not data:
        raise OpenSfMError(f"{path}: expected a list of reconstructions")
    if not 0 <= index < len(data):
        raise OpenSfMError(f"{path}: has {len(data)} reconstructions, no index {index}")
    recj = data[index]
    if not isinstance(recj, dict):
        raise OpenSfMError(f"{path}: reconstruction {index} is not a JSON object")
    for key in ("cameras", "shots"):
        if not isinstance(recj.get(key), dict) or not recj[key]:
            raise OpenSfMError(f"{path}: reconstruction {index} has no {key!r}")
    pts = recj.get("points", {})
    if not isinstance(pts, dict):
        raise OpenSfMError(f"{path}: 'points' must be a JSON object")

    cam_ids: dict[str, int] = {}
    cameras = []
    cam_info = {}
    for k, (key, obj) in enumerate(recj["cameras"].items()):
        spec, ci = opensfm_camera(k + 1, obj, f"{path}: camera {key!r}")
        cam_ids[key] = k + 1
        cameras.append(spec)
        cam_info[key] = ci
    shot_names = sorted(recj["shots"])
    image_id_of = {name: k + 1 for k, name in enumerate(shot_names)}
    rot, trans, shot_cam = [], [], []
    for name in shot_names:
        shot = recj["shots"][name]
        where = f"{path}: shot {name!r}"
        if not isinstance(shot, dict):
            raise OpenSfMError(f"{where}: a shot must be a JSON object")
        if shot.get("camera") not in cam_ids:
            raise OpenSfMError(f"{where}: unknown camera {shot.get('camera')!r}")
        rot.append(_vec3(shot, "rotation", where))
        trans.append(_vec3(shot, "translation", where))
        shot_cam.append(cam_ids[shot["camera"]])
    # OpenSfM's shot pose is world -> camera with OpenCV axes: copied as cam_from_world.
    R = rotations_from_vectors(np.array(rot))
    point_keys = list(pts)
    point_index = {key: k for k, key in enumerate(point_keys)}
    xyz = np.zeros((len(point_keys), 3))
    colors = np.full((len(point_keys), 3), 128.0)
    for k, key in enumerate(point_keys):
        where = f"{path}: point {key!r}"
        if not isinstance(pts[key], dict):
            raise OpenSfMError(f"{where}: a point must be a JSON object")
        xyz[k] = _vec3(pts[key], "coordinates", where)
        if "color" in pts[key]:
            colors[k] = _vec3(pts[key], "color", where)

    per_image: dict[int, list[tuple[float, float]]] = {i: [] for i in image_id_of.values()}
    obs_point, obs_image, obs_p2d = [], [], []
    skipped_rows = unreconstructed = 0
    duplicates = 0
    warnings = []
    if tracks is not None:
        seen: set[tuple[int, int]] = set()
        for image, track_id, x, y, _line in read_opensfm_tracks(tracks):
            image_id = image_id_of.get(image)
            if image_id is None:
                skipped_rows += 1
                continue
            cam = cameras[shot_cam[image_id - 1] - 1]
            s = max(cam.width, cam.height)
            # OpenSfM normalised -> COLMAP pixels: x s + W/2, y s + H/2 (see the docstring).
            per_image[image_id].append((x * s + cam.width / 2.0, y * s + cam.height / 2.0))
            k_or_none = point_index.get(track_id)
            if k_or_none is None:
                unreconstructed += 1
                continue
            k = k_or_none
            if (k, image_id) in seen:
                duplicates += 1  # a track seen twice in one image: keep the first as its 3D link
                continue
            seen.add((k, image_id))
            obs_point.append(k)
            obs_image.append(image_id)
            obs_p2d.append(len(per_image[image_id]) - 1)
    else:
        warnings.append(
            "no tracks file: the model has no 2D observations (3D points with empty tracks)"
        )
    images = []
    for name in shot_names:
        i = image_id_of[name]
        xy = np.array(per_image[i], dtype=np.float64).reshape(-1, 2)
        images.append(ImageSpec(i, name, shot_cam[i - 1], R[i - 1], trans[i - 1], xy))
    rec = build_reconstruction(
        cameras,
        images,
        np.arange(1, len(point_keys) + 1),
        xyz,
        colors,
        np.asarray(obs_point, dtype=np.int64),
        np.asarray(obs_image, dtype=np.int64),
        np.asarray(obs_p2d, dtype=np.int64),
    )
    observed = len(set(obs_point))
    info: dict[str, Any] = {
        "source": str(path),
        "format": "OpenSfM reconstruction.json",
        "reconstruction_index": index,
        "reconstructions_in_file": len(data),
        "tracks": str(tracks) if tracks is not None else None,
        "opensfm_cameras": cam_info,
        "opensfm_shots": len(shot_names),
        "opensfm_points": len(point_keys),
        "points_without_observations": len(point_keys) - observed,
        "track_rows_of_other_images": skipped_rows,
        "track_rows_without_3D_point": unreconstructed,
        "track_rows_duplicate_in_image": duplicates,
        "warnings": warnings,
        **model_summary(rec),
    }
    return rec, info

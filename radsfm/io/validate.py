"""One validation of a COLMAP model, before any command does work.

``validate_model`` checks what the core and the commands rely on, and raises ``ModelError`` with
a one-line message naming the file (when known) and the camera, image or point at fault:

* cameras: a supported model, its number of params, finite params, positive focal length, an
  image size in [1, MAX_IMAGE_SIZE] (the core's sizes are int32);
* images: unique names; for every registered image a unit rotation quaternion (|q| within
  QUATERNION_TOL of 1: COLMAP normalises on write, so anything else is a damaged or hand-made
  file and its rotation matrix would not be a rotation) and a finite pose;
* points: finite coordinates;
* tracks, vectorised over every observation (no Python loop per observation): each
  (image, point2D) listed once over all tracks, the point2D index inside its image, and the
  image's point2D linking back to the point whose track lists it.

The track checks read the bulk arrays of the core's binary parse (``_core.read_images_bin`` /
``read_points3D_bin``), which ``read_model`` makes anyway.
"""

from __future__ import annotations

import numpy as np
import pycolmap

from radsfm import _core
from radsfm.cameras import check_camera
from radsfm.errors import InvalidCameraError, ModelError, UnsupportedCameraModelError

MAX_IMAGE_SIZE = 2**31 - 1
QUATERNION_TOL = 1e-6


def _file(path, name: str) -> str:
    return f"{path}/{name}: " if path is not None else ""


def validate_cameras(rec: pycolmap.Reconstruction, path=None) -> None:
    where = _file(path, "cameras")
    for cam in rec.cameras.values():
        try:
            check_camera(cam)
        except (UnsupportedCameraModelError, InvalidCameraError) as e:
            raise ModelError(f"{where}{e}") from None
        if cam.width > MAX_IMAGE_SIZE or cam.height > MAX_IMAGE_SIZE:
            raise ModelError(
                f"{where}camera {cam.camera_id}: image size {cam.width}x{cam.height} is beyond "
                f"the largest supported ({MAX_IMAGE_SIZE} px a side)"
            )


def validate_images(rec: pycolmap.Reconstruction, path=None) -> None:
    where = _file(path, "images")
    seen: dict[str, int] = {}
    for image_id, im in rec.images.items():
        if im.name in seen:
            raise ModelError(
                f"{where}images {seen[im.name]} and {image_id} have the same name {im.name!r} "
                "(image names must be unique)"
            )
        seen[im.name] = image_id
        if not im.has_pose:
            continue
        pose = im.cam_from_world()
        q = np.asarray(pose.rotation.quat, dtype=np.float64)
        norm = float(np.linalg.norm(q))
        if not np.isfinite(norm) or abs(norm - 1.0) > QUATERNION_TOL:
            raise ModelError(
                f"{_file(path, 'frames' if rec.num_frames() else 'images')}image {image_id} "
                f"({im.name}): its rotation quaternion has norm {norm:.6g}, not 1 (a damaged or "
                "hand-edited pose)"
            )
        if not np.all(np.isfinite(pose.translation)):
            raise ModelError(f"{where}image {image_id} ({im.name}) has a non-finite pose")


MAX_ID_TABLE = 1 << 24  # image ids up to this are looked up in a table (4 bytes an id)


def image_rows(image_ids: np.ndarray, obs_image_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each observation's image id, the row of that id in ``image_ids`` and whether it is
    there at all (the row is then meaningless). Ids are small in practice: a table from id to
    row makes this one gather per observation (a binary search per observation, the general
    way, taken for large or negative ids, costs ~10x more on a million observations)."""
    ids = np.asarray(image_ids, dtype=np.int64)
    obs = np.asarray(obs_image_ids, dtype=np.int64)
    if obs.size == 0 or ids.size == 0:
        return np.zeros(obs.size, np.int64), np.zeros(obs.size, bool)
    lo, hi = int(min(ids.min(), obs.min())), int(max(ids.max(), obs.max()))
    if lo >= 0 and hi < MAX_ID_TABLE:
        table = np.full(hi + 1, -1, np.int32)
        table[ids] = np.arange(len(ids), dtype=np.int32)
        row = table[obs].astype(np.int64)
        known = row >= 0
        return np.maximum(row, 0), known
    sort = np.argsort(ids)
    pos = np.minimum(np.searchsorted(ids[sort], obs), len(ids) - 1)
    known = ids[sort][pos] == obs
    return sort[pos], known


def validate_tracks(images: dict, points: dict, path=None, rec=None) -> None:
    """The track checks of the module docstring on the core's bulk arrays: one pass per kind in
    the core (``_core.check_tracks``), which returns the first offence of the first kind found;
    the message is made here."""
    where = _file(path, "points3D")
    xyz = np.ascontiguousarray(points["xyz"], dtype=np.float64).reshape(-1, 3)
    pids = np.ascontiguousarray(points["point3D_ids"], dtype=np.int64)
    offsets = np.ascontiguousarray(points["track_offsets"], dtype=np.int64)
    obs_img = np.ascontiguousarray(points["track_image_ids"], dtype=np.uint32)
    obs_p2d = np.ascontiguousarray(points["track_point2D_idxs"], dtype=np.uint32)
    p2d_offsets = np.ascontiguousarray(images["points2D_offsets"], dtype=np.int64)
    code, k, other = _core.check_tracks(
        np.ascontiguousarray(images["image_ids"], dtype=np.uint32),
        p2d_offsets,
        np.ascontiguousarray(images["point3D_ids"], dtype=np.int64),
        pids,
        xyz,
        offsets,
        obs_img,
        obs_p2d,
    )
    if code == 0:
        return
    if code == 1:
        raise ModelError(
            f"{where}point3D {int(pids[k])} has non-finite coordinates "
            f"{xyz[k].tolist()} ({other} point(s) in all)"
        )

    def owner(o: int) -> int:  # the point whose track holds element o
        return int(pids[int(np.searchsorted(offsets, o, side="right")) - 1])

    img, p2d = int(obs_img[k]), int(obs_p2d[k])
    if code == 2:
        if rec is not None and img in rec.images and not rec.images[img].has_pose:
            # in memory only: pycolmap does not write images without a pose
            raise ModelError(
                f"3D points are observed in image {img} ({rec.images[img].name}), which has no pose"
            )
        raise ModelError(
            f"{where}point3D {owner(k)} is observed in image {img}, which is not in the model"
        )
    row = int(np.flatnonzero(np.asarray(images["image_ids"]) == img)[0])
    if code == 3:
        count = int(p2d_offsets[row + 1] - p2d_offsets[row])
        raise ModelError(
            f"{where}point3D {owner(k)} refers to point2D {p2d} of image {img}, which has only "
            f"{count} points2D"
        )
    if code == 4:
        pa, pb = owner(k), owner(other)
        what = (
            f"point3D {pa} lists the observation (image {img}, point2D {p2d}) twice"
            if pa == pb
            else f"points3D {pa} and {pb} both list the observation (image {img}, point2D {p2d})"
        )
        raise ModelError(f"{where}{what} (an observation belongs to one track, once)")
    back = int(np.asarray(images["point3D_ids"])[p2d_offsets[row] + p2d])
    raise ModelError(
        f"{where}point3D {owner(k)} lists (image {img}, point2D {p2d}), but that point2D links "
        + ("no 3D point" if back < 0 else f"point3D {back}")
        + " (the model's images and points3D disagree)"
    )


def validate_model(
    rec: pycolmap.Reconstruction, images: dict | None, points: dict | None, path=None
) -> None:
    """Every check of the module docstring; ``images`` / ``points`` are the core's bulk arrays
    (the track checks are skipped without them). ``path``: the model folder, for messages."""
    validate_cameras(rec, path)
    validate_images(rec, path)
    if images is not None and points is not None:
        validate_tracks(images, points, path, rec)

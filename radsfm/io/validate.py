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
    """The track checks of the module docstring on the core's bulk arrays."""
    where = _file(path, "points3D")
    xyz = np.asarray(points["xyz"], dtype=np.float64).reshape(-1, 3)
    pids = np.asarray(points["point3D_ids"], dtype=np.int64)
    bad = np.flatnonzero(~np.all(np.isfinite(xyz), axis=1))
    if bad.size:
        raise ModelError(
            f"{where}point3D {int(pids[bad[0]])} has non-finite coordinates "
            f"{xyz[bad[0]].tolist()} ({bad.size} point(s) in all)"
        )
    offsets = np.asarray(points["track_offsets"], dtype=np.int64)
    obs_img = np.asarray(points["track_image_ids"], dtype=np.int64)
    obs_p2d = np.asarray(points["track_point2D_idxs"], dtype=np.int64)
    if obs_img.size == 0:
        return
    owner = np.repeat(np.arange(len(pids)), np.diff(offsets))
    # The image's point2D exists and links back to the point whose track lists it.
    image_ids = np.asarray(images["image_ids"], dtype=np.int64)
    p2d_offsets = np.asarray(images["points2D_offsets"], dtype=np.int64)
    links = np.asarray(images["point3D_ids"], dtype=np.int64)
    row, known = image_rows(image_ids, obs_img)
    if not known.all():
        k = int(np.flatnonzero(~known)[0])
        iid = int(obs_img[k])
        if rec is not None and iid in rec.images and not rec.images[iid].has_pose:
            # in memory only: pycolmap does not write images without a pose
            raise ModelError(
                f"3D points are observed in image {iid} ({rec.images[iid].name}), which has no pose"
            )
        raise ModelError(
            f"{where}point3D {int(pids[owner[k]])} is observed in image {int(obs_img[k])}, "
            "which is not in the model"
        )
    count = p2d_offsets[row + 1] - p2d_offsets[row]
    inside = (obs_p2d >= 0) & (obs_p2d < count)
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        raise ModelError(
            f"{where}point3D {int(pids[owner[k]])} refers to point2D {int(obs_p2d[k])} of image "
            f"{int(obs_img[k])}, which has only {int(count[k])} points2D"
        )
    # Each (image, point2D) once over all tracks: a count per point2D slot (no sort).
    pos = p2d_offsets[row] + obs_p2d
    uses = np.bincount(pos, minlength=len(links))
    if uses.max(initial=0) > 1:
        a, b = np.flatnonzero(pos == int(np.argmax(uses > 1)))[:2]
        img, p2d = int(obs_img[a]), int(obs_p2d[a])
        pa, pb = int(pids[owner[a]]), int(pids[owner[b]])
        what = (
            f"point3D {pa} lists the observation (image {img}, point2D {p2d}) twice"
            if pa == pb
            else f"points3D {pa} and {pb} both list the observation (image {img}, point2D {p2d})"
        )
        raise ModelError(f"{where}{what} (an observation belongs to one track, once)")
    linked = links[pos]
    wrong = np.flatnonzero(linked != pids[owner])
    if wrong.size:
        k = int(wrong[0])
        back = int(linked[k])
        raise ModelError(
            f"{where}point3D {int(pids[owner[k]])} lists (image {int(obs_img[k])}, point2D "
            f"{int(obs_p2d[k])}), but that point2D links "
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

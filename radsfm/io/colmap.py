"""COLMAP sparse models in and out: the only module that touches pycolmap's model I/O.

Reading goes through pycolmap (binary or text, COLMAP 3.x models without rigs/frames too). The bulk
path to the C++ core does not loop over observations in Python: the model's binary files (the
input's own, or a binary copy written by pycolmap for text input) are parsed by the core into flat
arrays, and tracks are gathered with numpy. Output is written to a temporary folder beside the
target and renamed into place, so a failed run leaves nothing half-written and the input is never
touched.
"""

from __future__ import annotations

import shutil
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pycolmap

from radsfm import _core
from radsfm.cameras import check_camera
from radsfm.errors import InvalidCameraError, ModelError, UnsupportedCameraModelError
from radsfm.io.output import check_utf8_path
from radsfm.io.validate import validate_model, validate_tracks

MODEL_FILES = ("cameras", "images", "points3D")
MAX_CAMERA_PARAMS = 16


@dataclass
class Model:
    """A model in memory; ``path`` is the folder it was read from (None if built in memory).

    ``reconstruction`` is the whole pycolmap model. A binary model read by
    ``read_model(path, points=False)`` holds only its ``skeleton`` at first: its cameras, rigs,
    frames and images with their poses, without points2D or points3D (pycolmap's read of those is
    the largest part of reading a big model, and ``radsfm retriangulate`` takes them from the
    core's arrays and writes from the arrays too). The whole model is then read on first access
    of ``reconstruction``."""

    _reconstruction: pycolmap.Reconstruction | None
    path: Path | None = None
    format: str = "bin"  # "bin" or "txt": the format of the files at ``path`` (and of the output)
    # The core's parse of images.bin / points3D.bin made while validating (reused by
    # extract_arrays, so the big files are parsed once).
    binary_arrays: tuple[dict, dict] | None = field(default=None, repr=False)
    skeleton: pycolmap.Reconstruction | None = field(default=None, repr=False)

    @classmethod
    def from_reconstruction(cls, rec: pycolmap.Reconstruction) -> Model:
        return cls(rec, None, "bin")

    @property
    def reconstruction(self) -> pycolmap.Reconstruction:
        if self._reconstruction is None:
            assert self.path is not None, "a model built in memory has its reconstruction"
            self._reconstruction = _read_pycolmap(self.path, self.format)
        return self._reconstruction

    @property
    def cameras_and_poses(self) -> pycolmap.Reconstruction:
        """A pycolmap model with the cameras, rigs, frames and image poses: the skeleton when
        the whole model was not read (its images have no points2D, it has no points3D)."""
        if self._reconstruction is not None or self.skeleton is None:
            return self.reconstruction
        return self.skeleton

    @property
    def num_points3D(self) -> int:
        if self._reconstruction is None and self.binary_arrays is not None:
            return len(self.binary_arrays[1]["point3D_ids"])
        return self.reconstruction.num_points3D()


@dataclass
class ViewArrays:
    """Registered images and their cameras, densely indexed for the core."""

    image_ids: np.ndarray  # (I,) COLMAP image ids, sorted
    camera_ids: np.ndarray  # (C,)
    model_ids: np.ndarray  # (C,) int32
    widths: np.ndarray  # (C,) int32
    heights: np.ndarray  # (C,) int32
    params: np.ndarray  # (C, 16) zero padded
    image_camera: np.ndarray  # (I,) int32 index into the cameras
    R: np.ndarray  # (I, 3, 3) cam_from_world
    t: np.ndarray  # (I, 3)

    def core(self) -> _core.ViewSet:
        return _core.ViewSet(
            self.model_ids,
            self.widths,
            self.heights,
            self.params,
            self.image_camera,
            self.R,
            self.t,
        )


@dataclass
class TrackArrays:
    """Every point3D's track in CSR form (observations of point k: offsets[k]:offsets[k+1])."""

    point3D_ids: np.ndarray  # (T,) int64
    xyz: np.ndarray  # (T, 3)
    offsets: np.ndarray  # (T + 1,) int64
    obs_image_ids: np.ndarray  # (M,) COLMAP image id
    obs_point2D_idxs: np.ndarray  # (M,)
    obs_image_index: np.ndarray  # (M,) int32 dense index into ViewArrays
    obs_xy: np.ndarray  # (M, 2) pixels

    @property
    def num_tracks(self) -> int:
        return len(self.point3D_ids)

    @property
    def track_lengths(self) -> np.ndarray:
        return np.diff(self.offsets)


def detect_format(path: Path) -> str:
    if not path.exists():
        raise ModelError(f"input model folder {path} does not exist")
    if not path.is_dir():
        raise ModelError(f"input {path} is not a folder (expected a COLMAP sparse model folder)")
    for ext in ("bin", "txt"):
        present = [(path / f"{n}.{ext}").is_file() for n in MODEL_FILES]
        if all(present):
            return ext
        if any(present):
            missing = [f"{n}.{ext}" for n, p in zip(MODEL_FILES, present, strict=True) if not p]
            raise ModelError(f"{path} is an incomplete COLMAP model: missing {', '.join(missing)}")
    raise ModelError(
        f"{path} is not a COLMAP model folder (no cameras/images/points3D .bin or .txt)"
    )


def _check_rigs_frames(path: Path, fmt: str) -> None:
    """COLMAP 4.x models have both rigs and frames, COLMAP 3.x models neither."""
    rigs, frames = (path / f"rigs.{fmt}").is_file(), (path / f"frames.{fmt}").is_file()
    if rigs != frames:
        missing = f"frames.{fmt}" if rigs else f"rigs.{fmt}"
        raise ModelError(
            f"{path} is an incomplete COLMAP model: missing {missing} (COLMAP "
            f"4.x models have rigs.{fmt} and frames.{fmt}, 3.x models neither)"
        )


def _camera_num_params(model_id: int) -> int | None:
    try:
        cam = pycolmap.Camera.create_from_model_id(0, pycolmap.CameraModelId(model_id), 1.0, 1, 1)
    except (ValueError, RuntimeError, TypeError):
        return None
    return len(cam.params)


def _validate_cameras_bin(file: Path) -> None:
    """cameras.bin: uint64 count, then per camera uint32 id, int32 model, uint64 w, h, params."""
    data = file.read_bytes()
    if len(data) < 8:
        raise ModelError(f"{file} is truncated or corrupt (no camera count)")
    (count,) = struct.unpack_from("<Q", data, 0)
    pos = 8
    for k in range(count):
        if pos + 24 > len(data):
            raise ModelError(
                f"{file} is truncated or corrupt (camera {k + 1} of {count} is "
                "beyond the end of the file)"
            )
        cam_id, model_id, width, height = struct.unpack_from("<IiQQ", data, pos)
        n = _camera_num_params(model_id)
        if n is None:
            raise ModelError(
                f"{file} is corrupt: camera {cam_id} has unknown camera model id {model_id}"
            )
        pos += 24 + 8 * n
        if pos > len(data):
            raise ModelError(f"{file} is truncated or corrupt (params of camera {cam_id})")
    if pos != len(data):
        raise ModelError(f"{file} is corrupt ({len(data) - pos} bytes after the {count} cameras)")


def _validate_binary(path: Path) -> tuple[dict, dict]:
    """Bounds-checked parse of the binary files, for clear messages on truncation; returns the
    parsed images.bin and points3D.bin arrays."""
    _validate_cameras_bin(path / "cameras.bin")
    out = []
    for name, reader in (
        ("images.bin", _core.read_images_bin),
        ("points3D.bin", _core.read_points3D_bin),
    ):
        try:
            out.append(reader(str(path / name)))
        except RuntimeError as e:
            raise ModelError(str(e)) from None
    return out[0], out[1]


def read_model(path: str | Path, points: bool = True) -> Model:
    """Read a COLMAP model folder; raises ModelError with a one-line message on bad input.

    ``points=False``: a binary model is read as its skeleton and bulk arrays, validated the
    same way (see ``Model``); a text model is read whole either way."""
    path = Path(path)
    check_utf8_path(path, "the model")
    fmt = detect_format(path)
    _check_rigs_frames(path, fmt)
    arrays = _validate_binary(path) if fmt == "bin" else None
    if arrays is not None:  # before pycolmap's reader, whose checks end in raw C++ messages
        validate_tracks(arrays[0], arrays[1], path)
        if not points:
            try:
                skeleton = _read_skeleton(path, arrays[0])
            except OSError:  # no room for the temporary files: the whole model, as usual
                skeleton = None
            if skeleton is not None:
                validate_model(skeleton, None, None, path)
                return Model(None, path, fmt, arrays, skeleton)
    rec = _read_pycolmap(path, fmt)
    if arrays is None:  # text: the bulk arrays of its binary form (extract_arrays reuses them)
        arrays = _binary_arrays(rec)
        validate_model(rec, arrays[0], arrays[1], path)
    else:  # binary: its tracks were checked above, on the same arrays
        validate_model(rec, None, None, path)
    return Model(rec, path, fmt, arrays)


def _read_pycolmap(path: Path, fmt: str, shown: Path | None = None) -> pycolmap.Reconstruction:
    """pycolmap's reader, its exceptions as one-line ModelErrors naming ``shown`` (or path)."""
    try:
        rec = pycolmap.Reconstruction()
        if fmt == "bin":
            rec.read_binary(str(path))
        else:
            rec.read_text(str(path))
    except (RuntimeError, ValueError, IndexError, KeyError, MemoryError, OSError) as e:
        msg = _reader_message(str(e).strip().splitlines()[-1] if str(e).strip() else "", fmt)
        raise ModelError(
            f"cannot read the COLMAP model in {shown or path}: {msg} (corrupt or truncated?)"
        ) from None
    return rec


def _read_skeleton(path: Path, images: dict) -> pycolmap.Reconstruction:
    """pycolmap's read of the model's cameras, rigs and frames with its images' poses, cameras
    and names (images.bin re-emitted without points2D, an empty points3D.bin)."""
    from radsfm.io.bulk_write import write_images_bin

    with tempfile.TemporaryDirectory(prefix="radsfm-skeleton-") as d:
        for name in ("cameras.bin", "rigs.bin", "frames.bin"):
            if (path / name).is_file():
                shutil.copyfile(path / name, Path(d) / name)
        write_images_bin(Path(d) / "images.bin", images, None)
        (Path(d) / "points3D.bin").write_bytes(struct.pack("<Q", 0))
        return _read_pycolmap(Path(d), "bin", shown=path)


def _reader_message(msg: str, fmt: str) -> str:
    """pycolmap's / COLMAP's reader exceptions in the model's terms (its texts name C++ source
    lines and containers, not the file at fault)."""
    import re

    m = re.search(r"(Rig|Camera|Frame|Image|Point3D) with ID (\d+) does not exist", msg)
    if m:
        kind, ident = m.group(1), m.group(2)
        files = {"Rig": "rigs", "Camera": "cameras", "Frame": "frames", "Image": "images"}
        where = files.get(kind, "points3D")
        return f"{kind.lower()} {ident} is referred to but not defined in {where}.{fmt}"
    if msg.endswith("map::at") or "_M_range_check" in msg or "out of range" in msg:
        return (
            "an id or index referenced in the model (camera, rig, frame, image or point2D) does "
            "not exist"
        )
    m = re.search(r"Check failed: (.*)$", msg)
    if m:
        return f"COLMAP's consistency check failed ({m.group(1).strip()})"
    return msg or "unreadable"


def _binary_arrays(rec: pycolmap.Reconstruction, tmp_dir: str | Path | None = None):
    """The core's parse of images.bin / points3D.bin of an in-memory model (written to a
    temporary folder)."""
    with tempfile.TemporaryDirectory(dir=tmp_dir) as d:
        rec.write_binary(d)
        return (
            _core.read_images_bin(str(Path(d) / "images.bin")),
            _core.read_points3D_bin(str(Path(d) / "points3D.bin")),
        )


def check_model(model: Model | pycolmap.Reconstruction) -> list[str]:
    """Checks a model for the core; raises ModelError, returns warnings for what it tolerates.
    A ``Model`` is checked on its cameras and poses (the skeleton will do) and its points' count."""
    warnings: list[str] = []
    if isinstance(model, Model):
        num_points, rec = model.num_points3D, model.cameras_and_poses
    else:
        num_points, rec = model.num_points3D(), model
    if num_points == 0:
        raise ModelError("the model has no 3D points to re-triangulate")
    for _cam_id, cam in rec.cameras.items():
        try:
            check_camera(cam)
        except (UnsupportedCameraModelError, InvalidCameraError) as e:
            raise ModelError(str(e)) from None
    registered = [i for i, im in rec.images.items() if im.has_pose]
    if not registered:
        raise ModelError("the model has no registered images (no image has a pose)")
    for image_id in registered:
        pose = rec.images[image_id].cam_from_world()
        m = pose.matrix()
        if not np.all(np.isfinite(m)):
            raise ModelError(
                f"image {image_id} ({rec.images[image_id].name}) has a non-finite pose"
            )
    return warnings


def extract_arrays(
    model: Model, tmp_dir: str | Path | None = None
) -> tuple[ViewArrays, TrackArrays]:
    """Views and tracks as flat arrays, without a per-observation Python loop."""
    if model.binary_arrays is not None:
        rec = model.cameras_and_poses
        images, points = model.binary_arrays
    else:  # built in memory: validated here, as read_model validates what it reads
        rec = model.reconstruction
        images, points = _binary_arrays(rec, tmp_dir)
        validate_model(rec, images, points)

    # Cameras and poses: one Python step per camera / image (few), never per observation.
    cam_ids = np.array(sorted(rec.cameras.keys()), dtype=np.int64)
    cam_index = {int(c): k for k, c in enumerate(cam_ids)}
    params = np.zeros((len(cam_ids), MAX_CAMERA_PARAMS))
    model_ids = np.zeros(len(cam_ids), np.int32)
    widths = np.zeros(len(cam_ids), np.int32)
    heights = np.zeros(len(cam_ids), np.int32)
    for k, c in enumerate(cam_ids):
        cam = rec.cameras[int(c)]
        p = np.asarray(cam.params, dtype=float)
        params[k, : len(p)] = p
        model_ids[k] = int(cam.model)
        widths[k], heights[k] = cam.width, cam.height
    reg_ids = np.array(sorted(i for i, im in rec.images.items() if im.has_pose), dtype=np.int64)
    R = np.zeros((len(reg_ids), 3, 3))
    t = np.zeros((len(reg_ids), 3))
    image_camera = np.zeros(len(reg_ids), np.int32)
    for k, i in enumerate(reg_ids):
        im = rec.images[int(i)]
        m = im.cam_from_world().matrix()
        R[k], t[k] = m[:, :3], m[:, 3]
        image_camera[k] = cam_index[int(im.camera_id)]
    views = ViewArrays(reg_ids, cam_ids, model_ids, widths, heights, params, image_camera, R, t)

    # Tracks: (image_id, point2D_idx) -> dense image index and pixel, gathered in the core.
    obs_img = points["track_image_ids"]
    obs_p2d = points["track_point2D_idxs"]
    code, bad, dense, obs_xy = _core.gather_observations(
        np.ascontiguousarray(images["image_ids"], dtype=np.uint32),
        images["points2D_offsets"],
        images["xy"],
        reg_ids,
        obs_img,
        obs_p2d,
    )
    if code:
        img_id, p2d = int(obs_img[bad]), int(obs_p2d[bad])
        if code == 1 and img_id in rec.images and not rec.images[img_id].has_pose:
            code = 3  # in memory only: pycolmap does not write images without pose
        if code == 1:
            raise ModelError(f"a track refers to image {img_id}, which is not in the model")
        if code == 2:
            row = int(np.flatnonzero(images["image_ids"] == img_id)[0])
            n2d = int(images["points2D_offsets"][row + 1] - images["points2D_offsets"][row])
            raise ModelError(
                f"a track refers to point2D {p2d} of image {img_id}, which has only {n2d} points2D"
            )
        if code == 3:
            raise ModelError(
                f"3D points are observed in image {img_id} "
                f"({rec.images[img_id].name}), which has no pose"
            )
        raise ModelError("the model has non-finite 2D observations")
    tracks = TrackArrays(
        point3D_ids=points["point3D_ids"],
        xyz=points["xyz"],
        offsets=points["track_offsets"],
        obs_image_ids=obs_img.astype(np.int64),
        obs_point2D_idxs=obs_p2d.astype(np.int64),
        obs_image_index=dense,
        obs_xy=obs_xy,
    )
    return views, tracks


def apply_points(
    rec: pycolmap.Reconstruction,
    tracks: TrackArrays,
    xyz: np.ndarray,
    keep_point: np.ndarray,
    keep_obs: np.ndarray,
) -> np.ndarray:
    """Write new positions into ``rec``; delete failed points and detach outlier observations
    (``detach_observations``). Returns the points actually kept."""
    ids = tracks.point3D_ids
    for k in np.flatnonzero(~keep_point):
        rec.delete_point3D(int(ids[k]))
    every = np.ones(len(keep_obs), bool)
    keep_point = detach_observations(rec, tracks, keep_point, every, ~keep_obs)
    pts = rec.points3D
    for k in np.flatnonzero(keep_point):
        pts[int(ids[k])].xyz = xyz[k]
    rec.update_point_3d_errors()
    return keep_point


def detach_observations(
    rec: pycolmap.Reconstruction,
    tracks: TrackArrays,
    keep_point: np.ndarray,
    attached: np.ndarray,
    drop: np.ndarray,
) -> np.ndarray:
    """Detach the observations ``drop`` from ``rec``, whose points ``keep_point`` hold the
    observations ``attached``. A point left with fewer than 2 is deleted (COLMAP would delete it
    on the detach that leaves it with one, and the next detach would fail). Returns the points
    kept. One Python step per removed point or observation; never per kept observation."""
    ids = tracks.point3D_ids
    owner = np.repeat(np.arange(tracks.num_tracks), tracks.track_lengths)
    attached = attached & keep_point[owner]
    left = np.bincount(owner[attached & ~drop], minlength=tracks.num_tracks)
    gone = keep_point & (left < 2)
    for k in np.flatnonzero(gone):
        rec.delete_point3D(int(ids[k]))
    for o in np.flatnonzero(drop & attached & ~gone[owner]):
        rec.delete_observation(int(tracks.obs_image_ids[o]), int(tracks.obs_point2D_idxs[o]))
    return keep_point & ~gone


def write_model(rec: pycolmap.Reconstruction, path: Path, fmt: str) -> None:
    path.mkdir(parents=True, exist_ok=True)
    if fmt == "txt":
        rec.write_text(str(path))
    else:
        rec.write_binary(str(path))

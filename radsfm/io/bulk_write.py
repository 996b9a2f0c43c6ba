"""COLMAP binary model files written from flat arrays, without building a pycolmap model.

``radsfm retriangulate`` changes only the points and their tracks: its output is the input's
cameras.bin, rigs.bin and frames.bin byte for byte, images.bin with the point3D links of the
detached observations cleared, and a new points3D.bin. Both files are variable-length records
(COLMAP's ``WriteImagesBinary`` / ``WritePoints3DBinary`` layout, little endian):

  points3D.bin  u64 n; n x [u64 id, 3 f64 xyz, 3 u8 rgb, f64 error, u64 L, L x (u32 image, u32 p2d)]
  images.bin    u64 n; n x [u32 id, 4 f64 qvec, 3 f64 tvec, u32 camera, name NUL,
                            u64 P, P x (f64 x, f64 y, u64 point3D id; 2^64 - 1: none)]

The core writes them (``_core.write_images_bin`` / ``_core.write_points3D_bin``: one pass
over the arrays into one buffer, one write), so nothing here steps per point or observation.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from radsfm import _core
from radsfm.io.validate import image_rows


def write_images_bin(path: Path, images: dict, point3D_ids: np.ndarray | None) -> None:
    """images.bin: ``images`` as ``_core.read_images_bin`` returns it, with the point3D link of
    every point2D replaced by ``point3D_ids`` (-1: none); with None, the images without their
    points2D (the poses, cameras and names only: ``io.colmap``'s skeleton read)."""
    offsets = None
    links = np.zeros(0, np.int64)
    xy = np.zeros((0, 2))
    if point3D_ids is not None:
        offsets = np.ascontiguousarray(images["points2D_offsets"], dtype=np.int64)
        links = np.ascontiguousarray(point3D_ids, dtype=np.int64)
        xy = np.ascontiguousarray(images["xy"], dtype=np.float64).reshape(-1, 2)
    _core.write_images_bin(
        str(path),
        np.ascontiguousarray(images["image_ids"], dtype=np.uint32),
        np.ascontiguousarray(images["qvec"], dtype=np.float64).reshape(-1, 4),
        np.ascontiguousarray(images["tvec"], dtype=np.float64).reshape(-1, 3),
        np.ascontiguousarray(images["camera_ids"], dtype=np.uint32),
        list(images["names"]),
        offsets,
        xy,
        links,
    )


def write_retriangulated_binary(
    input_dir: Path,
    out_dir: Path,
    images: dict,
    points: dict,
    keep_point: np.ndarray,
    keep_obs: np.ndarray,
    xyz: np.ndarray,
    point_error: np.ndarray,
) -> None:
    """The model of ``input_dir`` (binary; ``images`` / ``points`` its bulk arrays) with new
    positions ``xyz`` and errors ``point_error`` for the points ``keep_point`` and only the
    observations ``keep_obs`` (track order of ``points``); the others are deleted / detached."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in ("cameras.bin", "rigs.bin", "frames.bin"):
        if (input_dir / name).is_file():
            shutil.copyfile(input_dir / name, out_dir / name)
    offsets = np.asarray(points["track_offsets"], np.int64)
    lengths = np.diff(offsets)
    owner = np.repeat(np.arange(len(lengths)), lengths)
    kept = keep_obs & keep_point[owner]
    new_len = np.bincount(owner[kept], minlength=len(lengths))
    keep_point = keep_point & (new_len >= 2)  # COLMAP keeps no point seen fewer than twice
    kept &= keep_point[owner]
    _core.write_points3D_bin(
        str(out_dir / "points3D.bin"),
        np.ascontiguousarray(points["point3D_ids"], dtype=np.int64),
        np.ascontiguousarray(xyz, dtype=np.float64),
        np.ascontiguousarray(points["rgb"], dtype=np.uint8),
        np.ascontiguousarray(point_error, dtype=np.float64),
        offsets,
        np.ascontiguousarray(points["track_image_ids"], dtype=np.uint32),
        np.ascontiguousarray(points["track_point2D_idxs"], dtype=np.uint32),
        keep_point,
        kept,
    )
    # images: every observation not kept loses its point3D link
    row, _ = image_rows(images["image_ids"], points["track_image_ids"])  # all known (validated)
    at = np.asarray(images["points2D_offsets"], np.int64)[row] + points["track_point2D_idxs"]
    links = np.asarray(images["point3D_ids"], np.int64).copy()
    links[at[~kept]] = -1
    write_images_bin(out_dir / "images.bin", images, links)

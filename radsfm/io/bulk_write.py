"""COLMAP binary model files written from flat arrays, without building a pycolmap model.

``radsfm retriangulate`` changes only the points and their tracks: its output is the input's
cameras.bin, rigs.bin and frames.bin byte for byte, images.bin with the point3D links of the
detached observations cleared, and a new points3D.bin. Both files are variable-length records
(COLMAP's ``WriteImagesBinary`` / ``WritePoints3DBinary`` layout, little endian):

  points3D.bin  u64 n; n x [u64 id, 3 f64 xyz, 3 u8 rgb, f64 error, u64 L, L x (u32 image, u32 p2d)]
  images.bin    u64 n; n x [u32 id, 4 f64 qvec, 3 f64 tvec, u32 camera, name NUL,
                            u64 P, P x (f64 x, f64 y, u64 point3D id; 2^64 - 1: none)]

They are assembled with numpy: one structured array per record kind, put into one byte buffer
(no Python step per point or observation; one per image).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from radsfm.io.validate import image_rows

_POINT_HEADER = np.dtype(
    [("id", "<u8"), ("xyz", "<f8", 3), ("rgb", "u1", 3), ("error", "<f8"), ("length", "<u8")]
)  # 51 bytes, packed
_TRACK_ELEMENT = np.dtype([("image_id", "<u4"), ("point2D_idx", "<u4")])
_POINT2D = np.dtype([("xy", "<f8", 2), ("point3D_id", "<u8")])
_IMAGE_HEADER = np.dtype(
    [("id", "<u4"), ("qvec", "<f8", 4), ("tvec", "<f8", 3), ("camera_id", "<u4")]
)


def points3D_bin_bytes(
    point3D_ids: np.ndarray,
    xyz: np.ndarray,
    rgb: np.ndarray,
    error: np.ndarray,
    track_offsets: np.ndarray,
    track_image_ids: np.ndarray,
    track_point2D_idxs: np.ndarray,
) -> np.ndarray:
    """points3D.bin as bytes (uint8 array) from CSR tracks.

    Each point's record is its 51-byte header followed by its track's 8-byte elements, so the
    file is the headers and the track elements, each in order, interleaved: a mask of the header
    bytes (a running sum of +1 at each header's start and -1 at its end) puts both in place with
    two masked assignments (a scatter with one index per byte was 3x slower)."""
    n = len(point3D_ids)
    offsets = np.asarray(track_offsets, np.int64)
    lengths = np.diff(offsets).astype(np.int64)
    head = np.zeros(n, _POINT_HEADER)
    head["id"], head["xyz"], head["rgb"] = point3D_ids, xyz, rgb
    head["error"], head["length"] = error, lengths
    track = np.zeros(len(track_image_ids), _TRACK_ELEMENT)
    track["image_id"], track["point2D_idx"] = track_image_ids, track_point2D_idxs
    hsize, tsize = _POINT_HEADER.itemsize, _TRACK_ELEMENT.itemsize
    total = 8 + hsize * n + tsize * len(track)
    buf = np.empty(total, np.uint8)
    buf[:8] = np.array([n], "<u8").view(np.uint8)
    starts = 8 + hsize * np.arange(n, dtype=np.int64) + tsize * offsets[:-1]
    edge = np.zeros(total + 1, np.int8)
    edge[starts] = 1
    edge[starts + hsize] -= 1
    in_header = np.cumsum(edge[:-1], dtype=np.int8).view(bool)
    buf[in_header] = head.view(np.uint8)
    in_header[:8] = True  # the count, written above
    buf[~in_header] = track.view(np.uint8)
    return buf


def images_bin_bytes(images: dict, point3D_ids: np.ndarray | None) -> bytes:
    """images.bin as bytes: ``images`` as ``_core.read_images_bin`` returns it, with the point3D
    link of every point2D replaced by ``point3D_ids`` (-1: none); with None, the images without
    their points2D (the poses, cameras and names only: ``io.colmap``'s skeleton read)."""
    if point3D_ids is None:
        offsets = np.zeros(len(images["image_ids"]) + 1, np.int64)
        p2d = np.zeros(0, _POINT2D)
    else:
        offsets = np.asarray(images["points2D_offsets"], np.int64)
        p2d = np.zeros(len(point3D_ids), _POINT2D)
        p2d["xy"] = images["xy"]
        p2d["point3D_id"] = np.where(
            point3D_ids < 0, np.uint64(2**64 - 1), point3D_ids.astype(np.uint64)
        )
    head = np.zeros(len(images["image_ids"]), _IMAGE_HEADER)
    head["id"], head["qvec"], head["tvec"] = images["image_ids"], images["qvec"], images["tvec"]
    head["camera_id"] = images["camera_ids"]
    pieces = [np.array([len(head)], "<u8").tobytes()]
    for i in range(len(head)):  # one step per image, none per point2D
        pieces.append(head[i : i + 1].tobytes())
        pieces.append(images["names"][i].encode("utf-8") + b"\0")
        pieces.append(np.array([offsets[i + 1] - offsets[i]], "<u8").tobytes())
        pieces.append(p2d[offsets[i] : offsets[i + 1]].tobytes())
    return b"".join(pieces)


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
    new_len = np.where(keep_point, new_len, 0)
    sel = np.flatnonzero(keep_point)
    points_bytes = points3D_bin_bytes(
        points["point3D_ids"][sel],
        xyz[sel],
        points["rgb"][sel],
        point_error[sel],
        np.concatenate([[0], np.cumsum(new_len[sel])]),
        points["track_image_ids"][kept],
        points["track_point2D_idxs"][kept],
    )
    points_bytes.tofile(out_dir / "points3D.bin")
    # images: every observation not kept loses its point3D link
    row, _ = image_rows(images["image_ids"], points["track_image_ids"])  # all known (validated)
    at = np.asarray(images["points2D_offsets"], np.int64)[row] + points["track_point2D_idxs"]
    links = np.asarray(images["point3D_ids"], np.int64).copy()
    links[at[~kept]] = -1
    (out_dir / "images.bin").write_bytes(images_bin_bytes(images, links))

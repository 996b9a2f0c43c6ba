"""libmv / Blender camera-tracking problems (ceres ``examples/libmv_bundle_adjuster.cc``) -> COLMAP.

Binary layout (every number 4 bytes, the byte order given by the first byte):

1. 1 byte: ``v`` little endian, ``V`` big endian.
2. 1 byte: marker space, ``P`` pixels (from the top-left corner), ``N`` normalised.
3. 8 float32 intrinsics: f, cx, cy, k1, k2, k3, p1, p2 (one camera shared by every image).
4. int32 camera count; per camera: int32 image number, 9 float32 rotation (**column-major**),
   3 float32 translation.
5. int32 point count; per point: int32 track number, 3 float32 position.
6. int32 marker count; per marker: int32 image, int32 track, 2 float32 (x, y).

libmv's camera is OpenCV's: ``x_cam = R X + t`` (looking down +z, y down, the same axes as
COLMAP), ``u = x/z``, ``v = y/z``, ``d = 1 + k1 r^2 + k2 r^4 + k3 r^6``,
``ud = u d + 2 p1 u v + p2 (r^2 + 2 u^2)``, ``vd = v d + 2 p2 u v + p1 (r^2 + 2 v^2)``,
pixel ``f (ud, vd) + (cx, cy)``.

Conversion:

* Poses are copied (same axes; the column-major matrix is transposed into place when read).
* Camera: ``RADIAL`` (f, cx, cy, k1, k2) when k3 = p1 = p2 = 0 (true for the Tears of Steel
  problems), else ``OPENCV`` (f, f, cx, cy, k1, k2, p1, p2) when k3 = 0, else ``FULL_OPENCV`` (k3
  in its r^6 slot, k4..k6 = 0): each is exactly libmv's function. Image size: ``image_size`` if
  given, else (2 cx, 2 cy) (the principal point at the centre).
* Markers are copied without a +-0.5 shift: libmv's pixel-centre convention is not documented, and
  as the principal point is copied the same way, the reprojection errors do not depend on it.
  Problems with normalised markers (``N``) are refused: the file does not say whether they are
  distortion-free, so there is no exact pixel position to write.
* Image ids 1, 2, ... in increasing image number, named ``frameNNNNN.png`` (the libmv image number);
  point ids 1, 2, ... in increasing track number; the points2D of an image are its markers in
  file order. Markers whose image has no camera or whose track has no point are dropped (as the
  ceres example does) and counted. Every number is float32 in the file and exact in float64.
"""

from __future__ import annotations

import struct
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
    read_bytes,
)

__all__ = ["LibmvError", "LibmvProblem", "libmv_model", "read_libmv", "write_libmv"]


class LibmvError(DatasetError):
    """A missing, truncated or garbled libmv problem file (the message names the byte offset)."""


class LibmvProblem:
    """A libmv problem as read (libmv's conventions; markers in pixels)."""

    def __init__(self, path, intrinsics, image_numbers, R, t, tracks, xyz, markers, marker_space):
        self.path = path
        self.intrinsics = intrinsics  # (8,) f cx cy k1 k2 k3 p1 p2
        self.image_numbers = image_numbers  # (C,)
        self.R = R  # (C, 3, 3)
        self.t = t  # (C, 3)
        self.tracks = tracks  # (P,)
        self.xyz = xyz  # (P, 3)
        self.markers = markers  # (M,) structured: image, track, x, y
        self.marker_space = marker_space  # "P"


class _Reader:
    def __init__(self, data: bytes, path: Path, endian: str) -> None:
        self.data, self.path, self.endian, self.pos = data, path, endian, 2

    def array(self, dtype: np.dtype, count: int, what: str) -> np.ndarray:
        size = np.dtype(dtype).itemsize * count
        if count < 0 or self.pos + size > len(self.data):
            raise LibmvError(
                f"{self.path}: truncated at byte offset {self.pos}: {what} needs {size} bytes, "
                f"{len(self.data) - self.pos} left"
            )
        out = np.frombuffer(self.data, dtype=dtype, count=count, offset=self.pos).copy()
        self.pos += size
        return out

    def count(self, what: str) -> int:
        at = self.pos
        n = int(self.array(np.dtype(self.endian + "i4"), 1, f"the {what} count")[0])
        if n < 0:
            raise LibmvError(f"{self.path}, byte offset {at}: negative {what} count {n}")
        return n


def read_libmv(path: str | Path) -> LibmvProblem:
    """Parse a libmv binary problem; raises LibmvError (file and byte offset) on bad input."""
    path = Path(path)
    data = read_bytes(path, LibmvError)
    if len(data) < 2:
        raise LibmvError(f"{path}: truncated at byte offset {len(data)} (no header)")
    flag, space = chr(data[0]), chr(data[1])
    if flag not in "vV":
        raise LibmvError(
            f"{path}, byte offset 0: unknown byte-order flag {flag!r} (expected 'v' or 'V'): "
            "not a libmv problem file"
        )
    if space not in "PN":
        raise LibmvError(f"{path}, byte offset 1: unknown marker space {space!r} ('P' or 'N')")
    if space == "N":
        raise LibmvError(
            f"{path}, byte offset 1: the markers are in normalised coordinates ('N'); only pixel "
            "markers ('P') are converted"
        )
    e = "<" if flag == "v" else ">"
    r = _Reader(data, path, e)
    f4, i4 = np.dtype(e + "f4"), np.dtype(e + "i4")
    intr = r.array(f4, 8, "the intrinsics").astype(np.float64)
    nc = r.count("camera")
    cam_dt = np.dtype([("image", i4), ("R", f4, (9,)), ("t", f4, (3,))])
    at = r.pos
    cams = r.array(cam_dt, nc, f"{nc} cameras")
    npt = r.count("point")
    pt_at = r.pos
    pts = r.array(np.dtype([("track", i4), ("X", f4, (3,))]), npt, f"{npt} points")
    nm = r.count("marker")
    mk_at = r.pos
    markers = r.array(
        np.dtype([("image", i4), ("track", i4), ("x", f4), ("y", f4)]), nm, f"{nm} markers"
    )
    if r.pos != len(data):
        raise LibmvError(
            f"{path}, byte offset {r.pos}: {len(data) - r.pos} unexpected bytes after the "
            f"{nm} markers"
        )
    # A column-major 3x3: element i is (row i % 3, column i // 3), i.e. the transpose of
    # numpy's row-major reshape.
    R = cams["R"].astype(np.float64).reshape(nc, 3, 3).transpose(0, 2, 1)
    for what, arr, base, size in (
        ("camera", cams["image"], at, cam_dt.itemsize),
        ("point", pts["track"], pt_at, pts.dtype.itemsize),
    ):
        neg = np.flatnonzero(arr < 0)
        if len(neg):
            k = int(neg[0])
            raise LibmvError(
                f"{path}, byte offset {base + k * size}: {what} {k} has number {arr[k]}"
            )
        _, first, cnt = np.unique(arr, return_index=True, return_counts=True)
        if np.any(cnt > 1):
            k = int(np.sort(first[cnt > 1])[0])
            dup = [j for j in range(len(arr)) if arr[j] == arr[k]][1]
            raise LibmvError(
                f"{path}, byte offset {base + dup * size}: {what} number {arr[k]} appears twice"
            )
    for what, arr, base, size in (
        ("the intrinsics", intr.reshape(1, -1), 2, 32),
        ("camera", np.column_stack([cams["R"], cams["t"]]), at, cam_dt.itemsize),
        ("point", pts["X"].reshape(npt, 3), pt_at, pts.dtype.itemsize),
        ("marker", np.column_stack([markers["x"], markers["y"]]), mk_at, markers.dtype.itemsize),
    ):
        bad = np.flatnonzero(~np.isfinite(np.asarray(arr, dtype=np.float64)).all(axis=1))
        if len(bad):
            k = int(bad[0])
            raise LibmvError(
                f"{path}, byte offset {base + k * size}: {what} {k} has a non-finite value"
            )
    return LibmvProblem(
        path,
        intr,
        cams["image"].astype(np.int64),
        R,
        cams["t"].astype(np.float64),
        pts["track"].astype(np.int64),
        pts["X"].astype(np.float64),
        markers,
        space,
    )


def write_libmv(
    path: str | Path,
    intrinsics: np.ndarray,
    cameras: list[tuple[int, np.ndarray, np.ndarray]],
    points: list[tuple[int, np.ndarray]],
    markers: list[tuple[int, int, float, float]],
    big_endian: bool = False,
) -> None:
    """Writes a libmv problem (pixel markers) in the layout above: for tests and tools that make
    small problems. ``cameras``: (image number, R 3x3 row-major array, t); ``points``: (track, X);
    ``markers``: (image, track, x, y)."""
    e = ">" if big_endian else "<"
    out = bytearray(b"V" if big_endian else b"v")
    out += b"P"
    out += struct.pack(e + "8f", *np.asarray(intrinsics, dtype=np.float64).ravel()[:8])
    out += struct.pack(e + "i", len(cameras))
    for image, R, t in cameras:
        col_major = np.asarray(R, dtype=np.float64).T.ravel()
        out += struct.pack(e + "i9f3f", int(image), *col_major, *np.asarray(t).ravel())
    out += struct.pack(e + "i", len(points))
    for track, X in points:
        out += struct.pack(e + "i3f", int(track), *np.asarray(X).ravel())
    out += struct.pack(e + "i", len(markers))
    for image, track, x, y in markers:
        out += struct.pack(e + "ii2f", int(image), int(track), float(x), float(y))
    Path(path).write_bytes(bytes(out))


def libmv_model(
    path: str | Path, image_size: tuple[int, int] | None = None
) -> tuple[pycolmap.Reconstruction, dict[str, Any]]:
    """A COLMAP model of the libmv problem at ``path`` (see the module docstring) and a JSON-able
    info dict. ``image_size`` (W, H) None: (2 cx, 2 cy)."""
    prob = read_libmv(path)
    f, cx, cy, k1, k2, k3, p1, p2 = (float(v) for v in prob.intrinsics)
    if image_size is None:
        if cx <= 0 or cy <= 0:
            raise LibmvError(
                f"{prob.path}: the principal point ({cx:g}, {cy:g}) does not give an image size "
                "(2 cx, 2 cy); pass image_size"
            )
        width, height = round(2 * cx), round(2 * cy)
        size_source = "(2 cx, 2 cy)"
    else:
        width, height = (int(v) for v in image_size)
        size_source = "given"
    if k3 == 0 and p1 == 0 and p2 == 0:
        model, params = "RADIAL", [f, cx, cy, k1, k2]
    elif k3 == 0:
        model, params = "OPENCV", [f, f, cx, cy, k1, k2, p1, p2]
    else:
        model, params = "FULL_OPENCV", [f, f, cx, cy, k1, k2, p1, p2, k3, 0.0, 0.0, 0.0]

    frame_order = np.argsort(prob.image_numbers, kind="stable")
    image_id_of = {int(prob.image_numbers[c]): k + 1 for k, c in enumerate(frame_order)}
    track_order = np.argsort(prob.tracks, kind="stable")
    point_index_of = {int(prob.tracks[p]): k for k, p in enumerate(track_order)}

    mk = prob.markers
    m_img = np.array([image_id_of.get(int(i), 0) for i in mk["image"]], dtype=np.int64)
    m_pt = np.array([point_index_of.get(int(t), -1) for t in mk["track"]], dtype=np.int64)
    keep = (m_img > 0) & (m_pt >= 0)
    kept = np.flatnonzero(keep)
    xy = np.column_stack([mk["x"], mk["y"]]).astype(np.float64)
    order = kept[np.argsort(m_img[kept], kind="stable")]
    n_img = len(frame_order)
    counts = np.bincount(m_img[kept] - 1, minlength=n_img)
    starts = np.concatenate([[0], np.cumsum(counts)])
    p2d = np.zeros(len(mk), dtype=np.int64)
    p2d[order] = np.arange(len(order)) - np.repeat(starts[:-1], counts)

    images = []
    for k, c in enumerate(frame_order):
        sel = order[starts[k] : starts[k + 1]]
        name = f"frame{int(prob.image_numbers[c]):05d}.png"
        images.append(ImageSpec(k + 1, name, 1, prob.R[c], prob.t[c], xy[sel]))
    rec = build_reconstruction(
        [CameraSpec(1, model, width, height, np.array(params))],
        images,
        np.arange(1, len(track_order) + 1),
        prob.xyz[track_order],
        None,
        m_pt[kept],
        m_img[kept],
        p2d[kept],
    )
    rot_err = np.abs(np.einsum("nij,nkj->nik", prob.R, prob.R) - np.eye(3)).max(initial=0.0)
    info: dict[str, Any] = {
        "source": str(prob.path),
        "format": "libmv problem (pixel markers)",
        "intrinsics": dict(
            zip(("f", "cx", "cy", "k1", "k2", "k3", "p1", "p2"), prob.intrinsics, strict=True)
        ),
        "width": width,
        "height": height,
        "image_size": size_source,
        "libmv_cameras": len(prob.image_numbers),
        "libmv_points": len(prob.tracks),
        "libmv_markers": len(mk),
        "markers_dropped": int(len(mk) - len(kept)),
        "max_rotation_orthonormality_error": float(rot_err),
        **model_summary(rec),
    }
    info["intrinsics"] = {k: float(v) for k, v in info["intrinsics"].items()}
    return rec, info

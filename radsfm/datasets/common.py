"""Shared pieces of the dataset converters (BAL, Bundler, libmv, OpenSfM -> COLMAP models).

* ``DatasetError`` (a ValueError): bad input. Each format has a subclass; the message always names
  the file and the line (text formats) or byte offset (binary formats) of the problem, so that
  the data-scripts can print it as one line.
* ``read_text`` reads a text file, plain or compressed (``.xz``, ``.bz2``, ``.gz``: BAL is
  distributed as ``.bz2``, the shared copy as ``.xz``).
* ``Tokens``: whitespace-separated numbers of a text file, converted in bulk with numpy, with the
  line number of any token recovered for error messages.
* angle-axis vectors become rotation matrices by ``radsfm.geometry.rotations_from_vectors`` (the
  convention of ceres' ``AngleAxisToRotationMatrix``, OpenCV's ``Rodrigues`` and OpenSfM: a
  right-handed rotation by ``|w|`` radians about ``w / |w|``).
* ``build_reconstruction``: a pycolmap 4 model from flat arrays (one camera per entry, a trivial
  rig and frame per image, 3D points with given ids whose tracks link the points2D).
* ``reprojection_errors``: per-observation reprojection errors of any pycolmap model, computed
  independently of pycolmap's stored errors (``Camera.img_from_cam`` on ``cam_from_world * X``),
  used both for the converters' info and to compare a conversion with a reference model.
* ``image_size``: (width, height) from a JPEG / PNG header (no image library needed).
* ``parse_size`` and ``run_converter``: the common part of the ``data-scripts/*_to_colmap.py``
  shells (``--image-size`` parsing; refuse an existing OUTPUT_MODEL, build, write atomically and
  verified, optional ``--info`` JSON, one-line errors and exit codes, the "wrote ..." line).
"""

from __future__ import annotations

import argparse
import bz2
import gzip
import json
import lzma
import math
import re
import struct
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

from radsfm.io.colmap import read_model, write_model
from radsfm.io.output import atomic_output_dir
from radsfm.report.stats import error_stats

__all__ = [
    "CameraSpec",
    "DatasetError",
    "ImageSpec",
    "Observations",
    "Tokens",
    "build_reconstruction",
    "centred_image_size",
    "image_size",
    "model_summary",
    "natural_key",
    "parse_size",
    "read_bytes",
    "read_text",
    "reprojection_errors",
    "run_converter",
    "write_verified",
]


class DatasetError(ValueError):
    """Unusable dataset input (missing, truncated or garbled file); the message names the file
    and the line or byte offset."""


def read_bytes(path: str | Path, error: type[DatasetError] = DatasetError) -> bytes:
    """The bytes of ``path`` (decompressed for .xz / .bz2 / .gz)."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: file not found")
    try:
        data = path.read_bytes()
        suffix = path.suffix.lower()
        if suffix == ".xz":
            data = lzma.decompress(data)
        elif suffix == ".bz2":
            data = bz2.decompress(data)
        elif suffix == ".gz":
            data = gzip.decompress(data)
    except (lzma.LZMAError, OSError, EOFError) as e:
        raise error(f"{path}: cannot read or decompress the file ({e})") from None
    return data


def read_text(path: str | Path, error: type[DatasetError] = DatasetError) -> str:
    """The text of ``path`` (decompressed for .xz / .bz2 / .gz), UTF-8 (Latin-1 fallback)."""
    data = read_bytes(path, error)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


class Tokens:
    """The whitespace-separated tokens of a text file, read front to back.

    ``floats(n, what)`` / ``ints(n, what)`` return the next ``n`` tokens as a numpy array; a
    missing (truncated file) or non-numeric token raises ``error`` naming the file, the line and
    ``what`` was being read."""

    def __init__(
        self, text: str, path: str | Path, error: type[DatasetError], start_line: int = 1
    ) -> None:
        self.text = text
        self.path = Path(path)
        self.error = error
        self.start_line = start_line
        self.tokens = text.split()
        self.pos = 0
        self._line_ends: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.tokens)

    @property
    def remaining(self) -> int:
        return len(self.tokens) - self.pos

    def line_of(self, k: int) -> int:
        """1-based line number (in the file) of token ``k``."""
        if self._line_ends is None:
            counts = [len(line.split()) for line in self.text.splitlines()]
            self._line_ends = np.cumsum(counts) if counts else np.zeros(1, dtype=np.int64)
        return int(np.searchsorted(self._line_ends, k, side="right")) + self.start_line

    def fail(self, msg: str, k: int | None = None) -> DatasetError:
        if k is None:
            k = self.pos
        if k >= len(self.tokens):
            last = self.line_of(len(self.tokens) - 1) if self.tokens else self.start_line
            return self.error(f"{self.path}: truncated at line {last}: {msg}")
        return self.error(f"{self.path}, line {self.line_of(k)}: {msg}")

    def _take(self, n: int, what: str) -> list[str]:
        if n < 0 or self.pos + n > len(self.tokens):
            have = len(self.tokens) - self.pos
            raise self.fail(
                f"expected {n} more values for {what}, the file has {have}", len(self.tokens)
            )
        out = self.tokens[self.pos : self.pos + n]
        self.pos += n
        return out

    def floats(self, n: int, what: str) -> np.ndarray:
        start = self.pos
        toks = self._take(n, what)
        try:
            arr = np.asarray(toks, dtype=np.float64)
        except ValueError:
            arr = None
        if arr is None or not np.all(np.isfinite(arr)):
            for j, tok in enumerate(toks):
                try:
                    ok = math.isfinite(float(tok))
                except ValueError:
                    ok = False
                if not ok:
                    raise self.fail(f"{tok!r} is not a finite number (reading {what})", start + j)
        return arr  # type: ignore[return-value]

    def ints(self, n: int, what: str) -> np.ndarray:
        start = self.pos
        toks = self._take(n, what)
        try:
            return np.asarray(toks, dtype=np.int64)
        except ValueError:
            for j, tok in enumerate(toks):
                try:
                    int(tok)
                except ValueError:
                    raise self.fail(
                        f"{tok!r} is not an integer (reading {what})", start + j
                    ) from None
            raise  # pragma: no cover - numpy and int() disagree

    def int(self, what: str) -> int:
        return int(self.ints(1, what)[0])


def natural_key(name: str) -> list[Any]:
    """Sort key that puts 'img-2' before 'img-10'."""
    return [int(s) if s.isdigit() else s.lower() for s in re.split(r"(\d+)", name)]


def centred_image_size(xy: np.ndarray) -> tuple[int, int]:
    """The made-up image size for centred observations without a known size (BAL, Bundler with
    no images): ``W = 2 ceil(max|x| + 1)``, ``H = 2 ceil(max|y| + 1)``, the smallest even size
    with a 1 px margin that holds every observation once the principal point is put at
    (W/2, H/2). The rule of the data providers' ``colmap_converted`` models."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(xy) == 0:
        return 2, 2
    m = np.max(np.abs(xy), axis=0)
    return 2 * math.ceil(float(m[0]) + 1.0), 2 * math.ceil(float(m[1]) + 1.0)


def image_size(path: str | Path) -> tuple[int, int] | None:
    """(width, height) from the header of a JPEG or PNG file; None if unreadable or another
    format (PIL, when installed, is tried for other formats)."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(26)
            if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
                w, h = struct.unpack(">II", head[16:24])
                return int(w), int(h)
            if head[:2] == b"\xff\xd8":
                f.seek(2)
                while True:
                    b = f.read(1)
                    while b and b != b"\xff":
                        b = f.read(1)
                    while b == b"\xff":
                        b = f.read(1)
                    if not b:
                        return None
                    marker = b[0]
                    if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
                        continue
                    seg = f.read(2)
                    if len(seg) < 2:
                        return None
                    (length,) = struct.unpack(">H", seg)
                    # SOF0..SOF15 except DHT (C4), JPG (C8), DAC (CC) hold the frame size.
                    if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
                        data = f.read(5)
                        if len(data) < 5:
                            return None
                        h, w = struct.unpack(">HH", data[1:5])
                        return int(w), int(h)
                    f.seek(length - 2, 1)
    except OSError:
        return None
    try:  # pragma: no cover - depends on the environment
        from PIL import Image

        with Image.open(path) as im:
            return int(im.size[0]), int(im.size[1])
    except Exception:  # pragma: no cover
        return None


@dataclass
class CameraSpec:
    camera_id: int
    model: str  # COLMAP model name, e.g. "RADIAL"
    width: int
    height: int
    params: np.ndarray  # in COLMAP's order for ``model``


@dataclass
class ImageSpec:
    image_id: int
    name: str
    camera_id: int
    R: np.ndarray  # (3, 3) cam_from_world rotation (COLMAP: x right, y down, z forward)
    t: np.ndarray  # (3,)
    xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # points2D, COLMAP pixels


def build_reconstruction(
    cameras: Sequence[CameraSpec],
    images: Sequence[ImageSpec],
    point_ids: np.ndarray,
    xyz: np.ndarray,
    colors: np.ndarray | None,
    obs_point: np.ndarray,
    obs_image_id: np.ndarray,
    obs_point2D_idx: np.ndarray,
) -> pycolmap.Reconstruction:
    """A COLMAP 4 model: ``cameras``, ``images`` (each with a trivial rig and frame and its
    pose), 3D point ``point_ids[k]`` at ``xyz[k]`` whose track is every observation o with
    ``obs_point[o] == k`` (image ``obs_image_id[o]``, point2D ``obs_point2D_idx[o]``), in the
    order given. Points with no observation are kept (empty track)."""
    rec = pycolmap.Reconstruction()
    for c in cameras:
        cam = pycolmap.Camera.create_from_model_name(
            int(c.camera_id), c.model, 1.0, int(c.width), int(c.height)
        )
        cam.params = np.asarray(c.params, dtype=np.float64)
        rec.add_camera_with_trivial_rig(cam)
    for im in images:
        image = pycolmap.Image(
            name=im.name,
            keypoints=np.ascontiguousarray(np.asarray(im.xy, dtype=np.float64).reshape(-1, 2)),
            camera_id=int(im.camera_id),
            image_id=int(im.image_id),
        )
        pose = pycolmap.Rigid3d(
            np.hstack([np.asarray(im.R, np.float64), np.asarray(im.t, np.float64).reshape(3, 1)])
        )
        rec.add_image_with_trivial_frame(image, pose)
    n = len(point_ids)
    if colors is None:
        colors = np.full((n, 3), 128, dtype=np.uint8)
    colors = np.clip(np.rint(np.asarray(colors, dtype=np.float64)), 0, 255).astype(np.uint8)
    order = np.argsort(obs_point, kind="stable")
    starts = np.searchsorted(obs_point[order], np.arange(n + 1))
    img_ids = np.asarray(obs_image_id, dtype=np.int64)[order]
    p2d = np.asarray(obs_point2D_idx, dtype=np.int64)[order]
    for k in range(n):
        track = pycolmap.Track()
        for o in range(starts[k], starts[k + 1]):
            track.add_element(int(img_ids[o]), int(p2d[o]))
        p = pycolmap.Point3D()
        p.xyz = np.asarray(xyz[k], dtype=np.float64)
        p.color = colors[k]
        p.track = track
        rec.add_point3D_with_id(int(point_ids[k]), p)
    return rec


@dataclass
class Observations:
    """Every observation of a model's 3D points, in point-id then track order."""

    point3D_ids: np.ndarray  # (M,)
    image_ids: np.ndarray  # (M,)
    point2D_idxs: np.ndarray  # (M,)
    xy: np.ndarray  # (M, 2) observed pixel
    projected: np.ndarray  # (M, 2) reprojection (NaN behind the camera)
    depth: np.ndarray  # (M,) z in the camera frame

    @property
    def errors(self) -> np.ndarray:
        """(M,) reprojection error in px; NaN for observations behind the camera."""
        return np.linalg.norm(self.projected - self.xy, axis=1)


def reprojection_errors(rec: pycolmap.Reconstruction) -> Observations:
    """Reprojection of every observation: ``cam.img_from_cam(R X + t)`` against the point2D."""
    pids, iids, p2ds = [], [], []
    xyz_by_id = {}
    for pid in sorted(rec.point3D_ids()):
        p = rec.points3D[pid]
        xyz_by_id[pid] = p.xyz
        for el in p.track.elements:
            pids.append(pid)
            iids.append(el.image_id)
            p2ds.append(el.point2D_idx)
    pids_a = np.asarray(pids, dtype=np.int64)
    iids_a = np.asarray(iids, dtype=np.int64)
    p2d_a = np.asarray(p2ds, dtype=np.int64)
    m = len(pids_a)
    xy = np.zeros((m, 2))
    proj = np.full((m, 2), np.nan)
    depth = np.full(m, np.nan)
    for image_id in np.unique(iids_a):
        sel = np.flatnonzero(iids_a == image_id)
        image = rec.images[int(image_id)]
        cam = rec.cameras[image.camera_id]
        kp = np.array([p.xy for p in image.points2D]).reshape(-1, 2)
        xy[sel] = kp[p2d_a[sel]]
        pose = image.cam_from_world().matrix()
        X = np.array([xyz_by_id[int(q)] for q in pids_a[sel]]).reshape(-1, 3)
        Xc = X @ pose[:, :3].T + pose[:, 3]
        depth[sel] = Xc[:, 2]
        front = Xc[:, 2] > 1e-12
        if np.any(front):
            proj[sel[front]] = np.asarray(
                cam.img_from_cam(np.ascontiguousarray(Xc[front])), dtype=np.float64
            )
    return Observations(pids_a, iids_a, p2d_a, xy, proj, depth)


def model_summary(rec: pycolmap.Reconstruction) -> dict[str, Any]:
    """Counts and reprojection-error statistics of a model (JSON-able)."""
    obs = reprojection_errors(rec)
    return {
        "cameras": rec.num_cameras(),
        "images": rec.num_reg_images(),
        "points3D": rec.num_points3D(),
        "observations": int(len(obs.point3D_ids)),
        "camera_models": sorted({c.model.name for c in rec.cameras.values()}),
        "reprojection_error": error_stats(obs.errors),
    }


def write_verified(rec: pycolmap.Reconstruction, path: str | Path, fmt: str = "bin") -> None:
    """Writes ``rec`` into the folder ``path`` (``radsfm.io.colmap.write_model``, "bin" or "txt"),
    reads it back (``read_model``) and checks that cameras, registered images, points and
    observations survived; raises DatasetError otherwise."""
    if fmt not in ("bin", "txt"):
        raise DatasetError(f"format must be 'bin' or 'txt', got {fmt!r}")
    path = Path(path)
    write_model(rec, path, fmt)
    back = read_model(path).reconstruction

    def counts(r: pycolmap.Reconstruction) -> tuple[int, int, int, int]:
        obs = sum(p.track.length() for p in r.points3D.values())
        return r.num_cameras(), r.num_reg_images(), r.num_points3D(), obs

    if counts(back) != counts(rec):
        raise DatasetError(
            f"the model read back from {path} differs: (cameras, registered images, points, "
            f"observations) {counts(back)} != {counts(rec)}"
        )


def parse_size(s: str) -> tuple[int, int]:
    """argparse ``type`` of the converters' ``--image-size``: "WxH" (or "W,H"), both > 0."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX,]\s*(\d+)\s*", s)
    if not m or int(m.group(1)) <= 0 or int(m.group(2)) <= 0:
        raise argparse.ArgumentTypeError(f"image size must look like 1920x1080, got {s!r}")
    return int(m.group(1)), int(m.group(2))


def run_converter(
    output: str | Path,
    build: Callable[[], tuple[pycolmap.Reconstruction, dict[str, Any]]],
    summary: Callable[[pycolmap.Reconstruction, dict[str, Any]], str],
    *,
    fmt: str = "bin",
    info_path: str | Path | None = None,
    write: Callable[[pycolmap.Reconstruction, Path], Any] | None = None,
) -> int:
    """The body of a ``data-scripts/*_to_colmap.py`` converter; returns its exit code.

    Refuses an existing ``output`` (or a dangling symlink there) with ``error: OUTPUT_MODEL ...
    exists; not overwriting it`` (exit 1). Otherwise ``rec, info = build()``, writes ``rec`` into
    ``output`` atomically (``radsfm.io.colmap.atomic_output_dir``) with ``write(rec, tmp)`` or by
    default ``write_verified(rec, tmp, fmt)``, and ``info`` as indented JSON to ``info_path`` if
    given. A ValueError (every DatasetError) or OSError is printed as ``error: <its first line>``
    on stderr (exit 1) and leaves no model behind; on success prints ``wrote <output>:
    <summary(rec, info)>`` on stdout (exit 0). ``summary`` may print warnings to stderr first."""
    out = Path(output)
    if out.exists() or out.is_symlink():
        print(f"error: OUTPUT_MODEL {out} exists; not overwriting it", file=sys.stderr)
        return 1
    try:
        rec, info = build()
        with atomic_output_dir(out) as tmp:
            if write is None:
                write_verified(rec, tmp, fmt)
            else:
                write(rec, tmp)
        if info_path:
            Path(info_path).write_text(json.dumps(info, indent=2) + "\n")
    except (ValueError, OSError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"error: {msg}", file=sys.stderr)
        return 1
    print(f"wrote {out}: {summary(rec, info)}")
    return 0

"""Bundler (Snavely et al.) bundle files ``*.out`` -> COLMAP models.

Bundle file v0.3::

    # Bundle file v0.3
    <num_cameras> <num_points>
    <f> <k1> <k2>                 per camera: intrinsics,
    <R row 1> <R row 2> <R row 3>   rotation (3 rows of 3),
    <t>                             translation
    <X Y Z> / <R G B> / <n> (<camera> <key> <x> <y>) x n      per point

Bundler's camera: ``P = R X + t``, ``p = -P / P_z`` (looking down **-z**, y up),
``p' = f (1 + k1 |p|^2 + k2 |p|^4) p``; the observation (x, y) is p' in pixels relative to the
image centre, x right, **y up**. A camera that Bundler did not reconstruct is written with f = 0
(and a zero rotation): it is left out of the model (its observations, if any, are dropped and
counted in the info).

Conversion (as for BAL, see ``radsfm.datasets.bal``):

* Axes: the Bundler camera frame is COLMAP's rotated by 180 degrees about x:
  ``R_colmap = diag(1, -1, -1) R``, ``t_colmap = diag(1, -1, -1) t`` (x kept, y and z negated;
  the normalised radius, hence the distortion, is unchanged).
* Camera: ``RADIAL`` (f, W/2, H/2, k1, k2), one per Bundler camera (image and camera id = Bundler
  index + 1).
* Pixels: ``x_colmap = x + W/2``, ``y_colmap = H/2 - y`` (COLMAP puts the centre of the top-left
  pixel at (0.5, 0.5), so the image centre is (W/2, H/2)).
* Image names and sizes: the names come from a Bundler list file (``list.txt``: one image path per
  line, optionally followed by ``0 <focal>``) when given, else from the images of ``image_dir``
  (natural sort: ``a-2.jpg`` before ``a-10.jpg``), else ``image0000.jpg`` ...; the size of each
  image is read from its file (JPEG / PNG header) when it is found. Without the file: the
  ``image_size`` given, else the made-up size that holds every observation (``W = 2 ceil(max|x| +
  1)``, ``H = 2 ceil(max|y| + 1)`` over all observations), the rule used for BAL.
* Point ids are Bundler index + 1 (colours copied); the points2D of an image are its
  observations in file order (the ``<key>`` indices are not kept: they index a SIFT file).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

from radsfm.datasets.common import (
    CameraSpec,
    DatasetError,
    ImageSpec,
    Tokens,
    build_reconstruction,
    centred_image_size,
    image_size,
    model_summary,
    natural_key,
    read_text,
)

__all__ = ["BundlerError", "BundlerProblem", "bundler_model", "read_bundler", "read_list_file"]

# Bundler (x right, y up, z backward) -> COLMAP (x right, y down, z forward): 180 deg about x.
FLIP_YZ = np.diag([1.0, -1.0, -1.0])
IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


class BundlerError(DatasetError):
    """A missing, truncated or garbled Bundler file (the message names the file and line)."""


class BundlerProblem:
    """A bundle file as read (Bundler's conventions)."""

    def __init__(self, path, intrinsics, R, t, xyz, colors, obs_point, obs_camera, obs_key, obs_xy):
        self.path = path
        self.intrinsics = intrinsics  # (C, 3) f k1 k2
        self.R = R  # (C, 3, 3)
        self.t = t  # (C, 3)
        self.xyz = xyz  # (P, 3)
        self.colors = colors  # (P, 3)
        self.obs_point = obs_point  # (M,)
        self.obs_camera = obs_camera  # (M,)
        self.obs_key = obs_key  # (M,)
        self.obs_xy = obs_xy  # (M, 2) centred, y up

    @property
    def num_cameras(self) -> int:
        return len(self.intrinsics)

    @property
    def registered(self) -> np.ndarray:
        """(C,) bool: the camera was reconstructed (f != 0)."""
        return self.intrinsics[:, 0] != 0


def read_bundler(path: str | Path) -> BundlerProblem:
    """Parse a Bundler v0.3 bundle file; raises BundlerError (file and line) on bad input."""
    path = Path(path)
    text = read_text(path, BundlerError)
    lines = text.splitlines()
    start = 0
    while start < len(lines) and lines[start].lstrip().startswith("#"):
        start += 1
    header = " ".join(lines[:start])
    if start and "Bundle file" not in header:
        raise BundlerError(f"{path}, line 1: not a Bundler bundle file (header {lines[0]!r})")
    tok = Tokens("\n".join(lines[start:]), path, BundlerError, start_line=start + 1)
    if len(tok) == 0:
        raise BundlerError(f"{path}: no data (expected '<num_cameras> <num_points>')")
    nc, npt = (int(v) for v in tok.ints(2, "the counts (cameras points)"))
    if nc <= 0 or npt < 0:
        raise tok.fail(f"bad counts {nc} cameras, {npt} points", 0)
    cams = tok.floats(15 * nc, f"the {nc} cameras").reshape(nc, 15)
    xyz = np.zeros((npt, 3))
    colors = np.zeros((npt, 3))
    obs_point, obs_camera, obs_key, obs_xy = [], [], [], []
    for k in range(npt):
        xyz[k] = tok.floats(3, f"the position of point {k}")
        colors[k] = tok.floats(3, f"the colour of point {k}")
        n_at = tok.pos
        n = tok.int(f"the view count of point {k}")
        if n < 0:
            raise tok.fail(f"point {k} has a negative view count {n}", n_at)
        v_at = tok.pos
        views = tok.floats(4 * n, f"the {n} views of point {k}").reshape(n, 4)
        idx = views[:, :2]
        bad = np.flatnonzero(
            (idx != np.round(idx)).any(axis=1) | (idx[:, 0] < 0) | (idx[:, 0] >= nc)
        )
        if len(bad):
            raise tok.fail(
                f"point {k} is seen by camera {views[bad[0], 0]:g} (the file has {nc} cameras)",
                v_at + 4 * int(bad[0]),
            )
        obs_point.append(np.full(n, k, dtype=np.int64))
        obs_camera.append(views[:, 0].astype(np.int64))
        obs_key.append(views[:, 1].astype(np.int64))
        obs_xy.append(views[:, 2:4])
    if tok.remaining:
        raise tok.fail(f"{tok.remaining} unexpected values after the {npt} points")
    cat = lambda a, shape: np.concatenate(a) if a else np.zeros(shape)  # noqa: E731
    return BundlerProblem(
        path,
        cams[:, 0:3].copy(),
        cams[:, 3:12].reshape(nc, 3, 3).copy(),  # rows of R
        cams[:, 12:15].copy(),
        xyz,
        colors,
        cat(obs_point, (0,)).astype(np.int64),
        cat(obs_camera, (0,)).astype(np.int64),
        cat(obs_key, (0,)).astype(np.int64),
        cat(obs_xy, (0, 2)).reshape(-1, 2),
    )


def read_list_file(path: str | Path) -> list[str]:
    """Image names of a Bundler list file (first field of every non-empty line)."""
    path = Path(path)
    text = read_text(path, BundlerError)
    names = []
    for i, line in enumerate(text.splitlines()):
        fields = line.split()
        if not fields:
            continue
        if len(fields) not in (1, 3):
            raise BundlerError(
                f"{path}, line {i + 1}: expected '<image> [0 <focal>]', got {line.strip()!r}"
            )
        names.append(fields[0])
    return names


def _image_names(
    nc: int, image_list: str | Path | None, image_dir: str | Path | None
) -> tuple[list[str], str]:
    if image_list is not None:
        names = read_list_file(image_list)
        if len(names) != nc:
            raise BundlerError(
                f"{image_list} lists {len(names)} images but the bundle file has {nc} cameras"
            )
        return names, f"list file {image_list}"
    if image_dir is not None:
        d = Path(image_dir)
        if not d.is_dir():
            raise BundlerError(f"image folder {d} does not exist or is not a folder")
        files = sorted(
            (p.name for p in d.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS),
            key=natural_key,
        )
        if len(files) != nc:
            raise BundlerError(
                f"{d} holds {len(files)} images but the bundle file has {nc} cameras "
                "(give the Bundler list file to name them)"
            )
        return files, f"images of {d} (natural sort)"
    return [f"image{c:04d}.jpg" for c in range(nc)], "generated (image0000.jpg, ...)"


def bundler_model(
    path: str | Path,
    image_list: str | Path | None = None,
    image_dir: str | Path | None = None,
    image_size_fallback: tuple[int, int] | None = None,
) -> tuple[pycolmap.Reconstruction, dict[str, Any]]:
    """A COLMAP model of the bundle file at ``path`` (see the module docstring) and a JSON-able
    info dict. ``image_list``: Bundler list file naming the cameras' images; ``image_dir``: folder
    of the images (names when there is no list, sizes from the files); ``image_size_fallback``:
    (W, H) for images whose file is not found (None: the made-up size)."""
    prob = read_bundler(path)
    nc = prob.num_cameras
    names, names_source = _image_names(nc, image_list, image_dir)
    reg = prob.registered
    keep_obs = reg[prob.obs_camera]
    dropped = int(np.sum(~keep_obs))

    if image_size_fallback is not None:
        fallback = tuple(int(v) for v in image_size_fallback)
        if min(fallback) <= 0:
            raise BundlerError(f"image size must be positive, got {image_size_fallback!r}")
        fallback_source = "given"
    else:
        fallback = centred_image_size(prob.obs_xy[keep_obs])
        fallback_source = "made up: W = 2 ceil(max|x| + 1), H = 2 ceil(max|y| + 1)"
    sizes: list[tuple[int, int]] = []
    size_from_file = 0
    root = Path(image_dir) if image_dir is not None else None
    if root is None and image_list is not None:
        root = Path(image_list).parent
    for name in names:
        wh = image_size(root / name) if root is not None else None
        if wh is None:
            sizes.append(fallback)  # type: ignore[arg-type]
        else:
            sizes.append(wh)
            size_from_file += 1

    R = FLIP_YZ[None] @ prob.R
    t = prob.t @ FLIP_YZ
    cam_w = np.array([s[0] for s in sizes], dtype=np.float64)
    cam_h = np.array([s[1] for s in sizes], dtype=np.float64)
    oc = prob.obs_camera
    # Centred, y-up pixels -> COLMAP pixels (origin at the top-left corner, y down).
    xy = np.column_stack([prob.obs_xy[:, 0] + cam_w[oc] / 2, cam_h[oc] / 2 - prob.obs_xy[:, 1]])

    obs = np.flatnonzero(keep_obs)
    order = obs[np.argsort(oc[obs], kind="stable")]
    counts = np.bincount(oc[obs], minlength=nc)
    starts = np.concatenate([[0], np.cumsum(counts)])
    p2d_idx = np.zeros(len(oc), dtype=np.int64)
    p2d_idx[order] = np.arange(len(order)) - np.repeat(starts[:-1], counts)

    cameras, images = [], []
    for c in np.flatnonzero(reg):
        w, h = sizes[c]
        f, k1, k2 = prob.intrinsics[c]
        cameras.append(CameraSpec(c + 1, "RADIAL", w, h, np.array([f, w / 2, h / 2, k1, k2])))
        sel = order[starts[c] : starts[c + 1]]
        images.append(ImageSpec(c + 1, names[c], c + 1, R[c], t[c], xy[sel]))
    rec = build_reconstruction(
        cameras,
        images,
        np.arange(1, len(prob.xyz) + 1),
        prob.xyz,
        prob.colors,
        prob.obs_point[obs],
        oc[obs] + 1,
        p2d_idx[obs],
    )
    info: dict[str, Any] = {
        "source": str(prob.path),
        "format": "Bundler v0.3",
        "bundler_cameras": nc,
        "unregistered_cameras": [names[c] for c in np.flatnonzero(~reg)],
        "bundler_points": len(prob.xyz),
        "bundler_observations": len(oc),
        "observations_dropped": dropped,
        "image_names": names_source,
        "image_sizes_from_files": size_from_file,
        "image_size_fallback": list(fallback),
        "image_size_fallback_source": fallback_source,
        **model_summary(rec),
    }
    return rec, info

"""Dataset converters (radsfm.datasets: BAL, Bundler, libmv, OpenSfM) on tiny hand-written inputs.

Every input is written to tmp_path by the test, from seeded random scenes projected with the
SOURCE format's own camera model (implemented here from the format's documentation, independently
of the converters): a correct conversion then reprojects every observation with ~0 error in COLMAP
(pycolmap's ``Camera.img_from_cam``), and hand-computed values (pixels, sizes, ids) are checked
directly. Bad input must raise the format's DatasetError with the file and line / byte offset;
the data-scripts must turn it into a one-line message and exit 1. No shared data or network is
needed (the comparisons with the data providers' reference models are in
tests/test_datasets_reference.py).
"""

from __future__ import annotations

import bz2
import importlib.util
import json
import lzma
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pycolmap
import pytest

from radsfm.datasets.bal import BALError, bal_model, read_bal
from radsfm.datasets.bundler import BundlerError, bundler_model
from radsfm.datasets.common import (
    DatasetError,
    centred_image_size,
    image_size,
    reprojection_errors,
    write_verified,
)
from radsfm.datasets.fetch import Asset, FetchError, fetch, sha256_file, verify_file
from radsfm.datasets.libmv import LibmvError, libmv_model, write_libmv
from radsfm.datasets.opensfm import (
    OpenSfMError,
    opensfm_camera,
    opensfm_model,
    tracks_path_for,
)
from radsfm.geometry import rotations_from_vectors
from radsfm.io.colmap import read_model

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "data-scripts"
FLIP = np.diag([1.0, -1.0, -1.0])


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name.replace("-", "_"), SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def max_error(rec: pycolmap.Reconstruction) -> float:
    e = reprojection_errors(rec).errors
    assert np.all(np.isfinite(e))
    return float(np.max(e)) if len(e) else 0.0


# ---------------------------------------------------------------------------------------- common


def test_rodrigues_matches_pycolmap():
    rng = np.random.default_rng(0)
    w = np.vstack([rng.normal(size=(50, 3)), rng.normal(size=(5, 3)) * 1e-9, np.zeros((1, 3))])
    R = rotations_from_vectors(w)
    for wi, Ri in zip(w, R, strict=True):
        ref = pycolmap.Rotation3d(wi.reshape(3, 1)).matrix()
        assert np.allclose(Ri, ref, atol=1e-12)
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-12)
    # A quarter turn about z maps x to y (right-handed, counter-clockwise).
    assert np.allclose(
        rotations_from_vectors(np.array([0, 0, np.pi / 2]))[0] @ [1, 0, 0], [0, 1, 0]
    )


def test_centred_image_size_rule():
    # W = 2 ceil(max|x| + 1), H = 2 ceil(max|y| + 1)
    assert centred_image_size(np.array([[10.2, -3.0], [-20.5, 4.9]])) == (44, 12)


def _png(path: Path, w: int, h: int) -> Path:
    ihdr = b"IHDR" + struct.pack(">II", w, h) + b"\x08\x02\x00\x00\x00"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + ihdr)
    return path


def _jpeg(path: Path, w: int, h: int) -> Path:
    app0 = b"\xff\xe0" + struct.pack(">H", 16) + b"JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00"
    sof = (
        b"\xff\xc0"
        + struct.pack(">HBHHB", 17, 8, h, w, 3)
        + b"\x01\x22\x00\x02\x11\x01\x03\x11\x01"
    )
    path.write_bytes(b"\xff\xd8" + app0 + sof + b"\xff\xd9")
    return path


def test_image_size_from_headers(tmp_path):
    assert image_size(_png(tmp_path / "a.png", 640, 427)) == (640, 427)
    assert image_size(_jpeg(tmp_path / "b.jpg", 3264, 2448)) == (3264, 2448)
    (tmp_path / "c.jpg").write_bytes(b"not an image")
    assert image_size(tmp_path / "c.jpg") is None
    assert image_size(tmp_path / "missing.jpg") is None


# ------------------------------------------------------------------------------------------ BAL


def _scene(rng, n_cams: int, n_pts: int):
    """Points around the origin, cameras on a circle looking at it (COLMAP cam_from_world)."""
    X = rng.uniform(-1, 1, (n_pts, 3))
    Rs, ts = [], []
    for k in range(n_cams):
        a = 2 * np.pi * k / n_cams + 0.1
        centre = np.array([6 * np.sin(a), 0.3 * k, -6 * np.cos(a)])
        z = -centre / np.linalg.norm(centre)
        x = np.cross([0, 1, 0], z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.vstack([x, y, z])
        Rs.append(R)
        ts.append(-R @ centre)
    return X, np.array(Rs), np.array(ts)


def _log_rotation(R: np.ndarray) -> np.ndarray:
    """Angle-axis vector of a rotation matrix (through its unit quaternion x y z w)."""
    x, y, z, w = np.asarray(pycolmap.Rotation3d(R).quat, dtype=np.float64)
    v = np.array([x, y, z])
    s = np.linalg.norm(v)
    return v if s < 1e-15 else v / s * 2 * np.arctan2(s, w)


def _bal_project(w, t, f, k1, k2, X):
    """BAL's camera (SOURCE.md): P = R X + t, p = -P / P_z, p' = f (1 + k1 r^2 + k2 r^4) p."""
    P = X @ rotations_from_vectors(w)[0].T + t
    p = -P[:, :2] / P[:, 2:3]
    r2 = np.sum(p**2, axis=1, keepdims=True)
    return f * (1 + k1 * r2 + k2 * r2**2) * p


def _write_bal(path: Path, seed: int = 1, n_cams: int = 3, n_pts: int = 12):
    """A BAL problem of a random scene (cameras given in BAL's frame) with exact observations."""
    rng = np.random.default_rng(seed)
    X, Rc, tc = _scene(rng, n_cams, n_pts)
    cams, obs = [], []
    for c in range(n_cams):
        R_bal, t_bal = FLIP @ Rc[c], FLIP @ tc[c]  # COLMAP -> BAL: 180 deg about x
        w = _log_rotation(R_bal)
        f, k1, k2 = 500 + 50 * c, -0.05 * c, 0.01
        cams.append([*w, *t_bal, f, k1, k2])
        xy = _bal_project(w, t_bal, f, k1, k2, X)
        for j in range(n_pts):
            if (j + c) % 4 != 0:  # not every point in every camera
                obs.append((c, j, *xy[j]))
    lines = [f"{n_cams} {n_pts} {len(obs)}"]
    lines += [f"{c} {j} {x:.17g} {y:.17g}" for c, j, x, y in obs]
    lines += [f"{v:.17g}" for cam in cams for v in cam]
    lines += [f"{v:.17g}" for p in X for v in p]
    path.write_text("\n".join(lines) + "\n")
    return path, np.array(cams), X, obs


def test_bal_synthetic_exact(tmp_path):
    path, cams, X, obs = _write_bal(tmp_path / "problem.txt")
    rec, info = bal_model(path)
    assert (info["cameras"], info["images"], info["points3D"]) == (3, 3, 12)
    assert info["observations"] == len(obs) and info["reprojection_error"]["non_finite"] == 0
    xy = np.array([o[2:] for o in obs])
    W, H = centred_image_size(xy)
    assert (info["width"], info["height"]) == (W, H) and info["observations_outside_image"] == 0
    for c in range(3):
        cam = rec.cameras[c + 1]
        assert cam.model.name == "RADIAL" and (cam.width, cam.height) == (W, H)
        assert np.allclose(cam.params, [cams[c, 6], W / 2, H / 2, cams[c, 7], cams[c, 8]])
        assert rec.images[c + 1].name == f"cam{c:04d}.jpg"
        # R_colmap = diag(1,-1,-1) R_bal
        pose = rec.images[c + 1].cam_from_world().matrix()
        assert np.allclose(pose[:, :3], FLIP @ rotations_from_vectors(cams[c, :3])[0], atol=1e-12)
        assert np.allclose(pose[:, 3], FLIP @ cams[c, 3:6], atol=1e-12)
    # First observation of camera 0, hand-converted: x + W/2, H/2 - y; point id = index + 1.
    c0 = [o for o in obs if o[0] == 0]
    p = rec.images[1].points2D[0]
    assert np.allclose(p.xy, [c0[0][2] + W / 2, H / 2 - c0[0][3]])
    assert p.point3D_id == c0[0][1] + 1
    assert np.allclose(rec.points3D[1].xyz, X[0])
    assert max_error(rec) < 1e-9
    assert abs(info["reprojection_error"]["mean"]) < 1e-9


def test_bal_principal_point_zero_and_size(tmp_path):
    path, _, _, obs = _write_bal(tmp_path / "problem.txt")
    rec, info = bal_model(path, image_size=(4000, 3000), principal_point="zero")
    assert (info["width"], info["height"]) == (4000, 3000)
    assert np.allclose(rec.cameras[1].params[1:3], 0)
    c0 = [o for o in obs if o[0] == 0]
    assert np.allclose(rec.images[1].points2D[0].xy, [c0[0][2], -c0[0][3]])
    assert max_error(rec) < 1e-9
    with pytest.raises(BALError, match="principal_point"):
        bal_model(path, principal_point="corner")


def test_bal_compressed(tmp_path):
    path, *_ = _write_bal(tmp_path / "problem.txt")
    raw = path.read_bytes()
    (tmp_path / "p.txt.bz2").write_bytes(bz2.compress(raw))
    (tmp_path / "p.txt.xz").write_bytes(lzma.compress(raw))
    ref = read_bal(path)
    for name in ("p.txt.bz2", "p.txt.xz"):
        prob = read_bal(tmp_path / name)
        assert np.array_equal(prob.obs_xy, ref.obs_xy) and np.array_equal(prob.points, ref.points)
    (tmp_path / "bad.txt.xz").write_bytes(b"garbage")
    with pytest.raises(BALError, match="decompress"):
        read_bal(tmp_path / "bad.txt.xz")


def test_bal_bad_input(tmp_path):
    with pytest.raises(BALError, match="file not found"):
        read_bal(tmp_path / "missing.txt")
    path, *_ = _write_bal(tmp_path / "problem.txt")
    lines = path.read_text().splitlines()
    bad = tmp_path / "truncated.txt"
    bad.write_text("\n".join(lines[:-5]) + "\n")
    with pytest.raises(BALError, match=r"truncated.txt: truncated at line \d+"):
        read_bal(bad)
    garbled = lines.copy()
    garbled[5] = "0 3 12.5 1.2.3"
    bad.write_text("\n".join(garbled) + "\n")
    with pytest.raises(BALError, match=r"line 6: '1\.2\.3' is not a finite number"):
        read_bal(bad)
    garbled = lines.copy()
    garbled[2] = "7 1 0.5 0.5"  # camera 7 of 3
    bad.write_text("\n".join(garbled) + "\n")
    with pytest.raises(BALError, match=r"line 3: observation 1 refers to camera 7"):
        read_bal(bad)
    bad.write_text("")
    with pytest.raises(BALError, match="empty file"):
        read_bal(bad)
    bad.write_text("3 x 2\n")
    with pytest.raises(BALError, match=r"line 1: 'x' is not an integer"):
        read_bal(bad)
    assert issubclass(BALError, DatasetError) and issubclass(BALError, ValueError)


# -------------------------------------------------------------------------------------- Bundler


def _write_bundler(tmp_path: Path, seed: int = 2, unregistered: int | None = 2):
    """A bundle file of a random scene (4 cameras; camera ``unregistered`` written with f = 0),
    observations projected exactly with Bundler's model in each image's own size."""
    rng = np.random.default_rng(seed)
    X, Rc, tc = _scene(rng, 4, 10)
    sizes = [(640, 480), (800, 600), (640, 480), (1024, 768)]
    intr = [(520.0 + 5 * c, -0.1 + 0.01 * c, 0.02) for c in range(4)]
    lines = ["# Bundle file v0.3", f"4 {len(X)}"]
    for c in range(4):
        if c == unregistered:
            lines += ["0 0 0"] + ["0 0 0"] * 4
            continue
        R, t = FLIP @ Rc[c], FLIP @ tc[c]  # COLMAP -> Bundler axes
        lines.append(" ".join(f"{v:.17g}" for v in intr[c]))
        lines += [" ".join(f"{v:.17g}" for v in row) for row in R]
        lines.append(" ".join(f"{v:.17g}" for v in t))
    obs = []
    for j, Xj in enumerate(X):
        views = []
        for c in range(4):
            if c == unregistered or (j + c) % 3 == 0:
                continue
            R, t = FLIP @ Rc[c], FLIP @ tc[c]
            P = R @ Xj + t
            p = -P[:2] / P[2]
            f, k1, k2 = intr[c]
            r2 = p @ p
            x, y = f * (1 + k1 * r2 + k2 * r2**2) * p
            views.append(f"{c} {100 + j} {x:.17g} {y:.17g}")
            obs.append((j, c, x, y))
        lines += [" ".join(f"{v:.17g}" for v in Xj), f"{j} {2 * j} {3 * j}"]
        lines.append(f"{len(views)} " + " ".join(views))
    path = tmp_path / "bundle.out"
    path.write_text("\n".join(lines) + "\n")
    return path, sizes, intr, obs


def test_bundler_synthetic_with_images(tmp_path):
    path, sizes, intr, obs = _write_bundler(tmp_path)
    img = tmp_path / "images"
    img.mkdir()
    # Natural order: view-2 before view-10.
    for c, name in enumerate(["view-1.png", "view-2.jpg", "view-3.png", "view-10.jpg"]):
        (_jpeg if name.endswith("jpg") else _png)(img / name, *sizes[c])
    rec, info = bundler_model(path, image_dir=img)
    assert info["unregistered_cameras"] == ["view-3.png"] and info["images"] == 3
    assert sorted(rec.images) == [1, 2, 4] and rec.images[4].name == "view-10.jpg"
    assert info["image_sizes_from_files"] == 4
    for c in (0, 1, 3):
        cam = rec.cameras[c + 1]
        W, H = sizes[c]
        assert (cam.width, cam.height) == (W, H)
        assert np.allclose(cam.params, [intr[c][0], W / 2, H / 2, intr[c][1], intr[c][2]])
    j, c, x, y = next(o for o in obs if o[1] == 1)
    p = rec.images[2].points2D[0]
    assert np.allclose(p.xy, [x + 400, 300 - y]) and p.point3D_id == j + 1
    assert rec.points3D[2].color.tolist() == [1, 2, 3]
    assert info["observations"] == len(obs) and max_error(rec) < 1e-9


def test_bundler_list_file_and_fallback_size(tmp_path):
    path, _, _, obs = _write_bundler(tmp_path, unregistered=None)
    lst = tmp_path / "list.txt"
    lst.write_text("a.jpg 0 520\nb.jpg\nc.jpg 0 530\nd.jpg\n")
    rec, info = bundler_model(path, image_list=lst)
    assert [rec.images[i].name for i in sorted(rec.images)] == ["a.jpg", "b.jpg", "c.jpg", "d.jpg"]
    W, H = centred_image_size(np.array([o[2:] for o in obs]))
    assert info["image_size_fallback"] == [W, H] and info["image_sizes_from_files"] == 0
    assert all((c.width, c.height) == (W, H) for c in rec.cameras.values())
    assert max_error(rec) < 1e-9
    rec2, _ = bundler_model(path, image_size_fallback=(2000, 1000))
    assert rec2.cameras[1].width == 2000 and rec2.images[1].name == "image0000.jpg"
    assert max_error(rec2) < 1e-9


def test_bundler_bad_input(tmp_path):
    with pytest.raises(BundlerError, match="file not found"):
        bundler_model(tmp_path / "nope.out")
    path, *_ = _write_bundler(tmp_path)
    lines = path.read_text().splitlines()
    bad = tmp_path / "bad.out"
    bad.write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(BundlerError, match=r"bad.out: truncated at line \d+"):
        bundler_model(bad)
    g = lines.copy()
    g[3] = "1 0 zero"
    bad.write_text("\n".join(g) + "\n")
    with pytest.raises(BundlerError, match=r"line 4: 'zero' is not a finite number"):
        bundler_model(bad)
    bad.write_text("# not a bundle\n1 0\n")
    with pytest.raises(BundlerError, match="line 1: not a Bundler bundle file"):
        bundler_model(bad)
    lst = tmp_path / "list.txt"
    lst.write_text("a.jpg\n")
    with pytest.raises(BundlerError, match="lists 1 images but the bundle file has 4 cameras"):
        bundler_model(path, image_list=lst)


# ---------------------------------------------------------------------------------------- libmv


def _libmv_project(intr, R, t, X):
    """libmv / ceres: x = R X + t, OpenCV radial-tangential distortion, f (xd, yd) + (cx, cy)."""
    f, cx, cy, k1, k2, k3, p1, p2 = intr
    P = X @ R.T + t
    u, v = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2]
    r2 = u * u + v * v
    d = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    ud = u * d + 2 * p1 * u * v + p2 * (r2 + 2 * u * u)
    vd = v * d + 2 * p2 * u * v + p1 * (r2 + 2 * v * v)
    return np.column_stack([f * ud + cx, f * vd + cy])


def _write_libmv_problem(path, intr, seed=3, big_endian=False, extra_markers=()):
    rng = np.random.default_rng(seed)
    X, Rc, tc = _scene(rng, 4, 6)
    # float32 in the file: round the scene first so that the markers are exact.
    X, Rc, tc = (a.astype(np.float32).astype(np.float64) for a in (X, Rc, tc))
    intr = np.asarray(intr, dtype=np.float32).astype(np.float64)
    frames = [7, 3, 10, 5]  # image numbers out of order, with gaps
    tracks = [4, 0, 9, 2, 8, 1]
    markers = []
    for c, image in enumerate(frames):
        xy = _libmv_project(intr, Rc[c], tc[c], X)
        for j, track in enumerate(tracks):
            markers.append((image, track, *xy[j]))
    markers += list(extra_markers)
    write_libmv(path, intr, [(frames[c], Rc[c], tc[c]) for c in range(4)],
                [(tracks[j], X[j]) for j in range(6)], markers, big_endian)  # fmt: skip
    return frames, tracks, X, Rc, tc


@pytest.mark.parametrize(
    ("intr", "model"),
    [
        ((800, 320, 240, -0.1, 0.02, 0, 0, 0), "RADIAL"),
        ((800, 320, 240, -0.1, 0.02, 0, 0.001, -0.002), "OPENCV"),
        ((800, 320, 240, -0.1, 0.02, 0.003, 0.001, -0.002), "FULL_OPENCV"),
    ],
)
@pytest.mark.parametrize("big_endian", [False, True])
def test_libmv_synthetic_exact(tmp_path, intr, model, big_endian):
    path = tmp_path / "problem.bin"
    frames, tracks, X, Rc, tc = _write_libmv_problem(path, intr, big_endian=big_endian)
    rec, info = libmv_model(path)
    assert info["camera_models"] == [model] and (info["width"], info["height"]) == (640, 480)
    assert info["images"] == 4 and info["points3D"] == 6 and info["observations"] == 24
    # Image ids in increasing image number, named after it; points in increasing track number.
    names = [rec.images[i].name for i in sorted(rec.images)]
    assert names == ["frame00003.png", "frame00005.png", "frame00007.png", "frame00010.png"]
    c = frames.index(3)
    assert np.allclose(rec.images[1].cam_from_world().matrix(), np.column_stack([Rc[c], tc[c]]),
                       atol=1e-6)  # fmt: skip
    assert np.allclose(rec.points3D[1].xyz, X[tracks.index(0)])
    # The rotations are not symmetric, so a row/column-major mix-up would show here.
    assert max_error(rec) < 1e-3  # float32 markers


def test_libmv_dropped_markers_and_size(tmp_path):
    path = tmp_path / "problem.bin"
    extra = [(99, 0, 1.0, 2.0), (3, 77, 3.0, 4.0)]  # no camera 99 / no track 77
    _write_libmv_problem(path, (800, 320, 240, 0, 0, 0, 0, 0), extra_markers=extra)
    rec, info = libmv_model(path, image_size=(1000, 500))
    assert info["markers_dropped"] == 2 and info["observations"] == 24
    assert (rec.cameras[1].width, rec.cameras[1].height) == (1000, 500)


def test_libmv_bad_input(tmp_path):
    with pytest.raises(LibmvError, match="file not found"):
        libmv_model(tmp_path / "missing.bin")
    path = tmp_path / "problem.bin"
    _write_libmv_problem(path, (800, 320, 240, 0, 0, 0, 0, 0))
    data = path.read_bytes()
    bad = tmp_path / "bad.bin"
    bad.write_bytes(data[:200])
    with pytest.raises(LibmvError, match=r"bad.bin: truncated at byte offset \d+: 4 cameras"):
        libmv_model(bad)
    bad.write_bytes(data + b"\x00")
    with pytest.raises(LibmvError, match=r"byte offset \d+: 1 unexpected bytes"):
        libmv_model(bad)
    bad.write_bytes(b"x" + data[1:])
    with pytest.raises(LibmvError, match="byte offset 0: unknown byte-order flag"):
        libmv_model(bad)
    bad.write_bytes(data[:1] + b"N" + data[2:])
    with pytest.raises(LibmvError, match="byte offset 1: the markers are in normalised"):
        libmv_model(bad)
    nan = bytearray(data)
    nan[2:6] = struct.pack("<f", float("nan"))
    bad.write_bytes(bytes(nan))
    with pytest.raises(LibmvError, match="byte offset 2: the intrinsics 0 has a non-finite"):
        libmv_model(bad)
    bad.write_bytes(b"v")
    with pytest.raises(LibmvError, match="no header"):
        libmv_model(bad)


# -------------------------------------------------------------------------------------- OpenSfM


def _osfm_project(cam: dict, R, t, X):
    """OpenSfM's camera models (its geometry/camera_*functions.h), normalised image coordinates."""
    P = X @ R.T + t
    x, y, z = P.T
    pt = cam["projection_type"]
    g = lambda k: cam.get(k, 0.0)  # noqa: E731
    if pt in ("fisheye", "fisheye_opencv", "fisheye62"):
        r = np.hypot(x, y)
        th = np.arctan2(r, z)
        u, v = th / r * x, th / r * y
    else:
        u, v = x / z, y / z
    r2 = u * u + v * v
    if pt in ("perspective", "fisheye"):
        d = 1 + g("k1") * r2 + g("k2") * r2**2
        return cam["focal"] * np.column_stack([u * d, v * d])
    if pt == "fisheye_opencv":
        d = 1 + r2 * (g("k1") + r2 * (g("k2") + r2 * (g("k3") + r2 * g("k4"))))
        ud, vd = u * d, v * d
    elif pt == "fisheye62":
        d = 1 + sum(g(f"k{i}") * r2**i for i in range(1, 7))
        ud, vd = u * d, v * d
    else:  # brown, radial, simple_radial
        d = 1 + g("k1") * r2 + g("k2") * r2**2 + g("k3") * r2**3
        ud = u * d + 2 * g("p1") * u * v + g("p2") * (r2 + 2 * u * u)
        vd = v * d + 2 * g("p2") * u * v + g("p1") * (r2 + 2 * v * v)
    return np.column_stack([cam["focal_x"] * ud + g("c_x"), cam["focal_y"] * vd + g("c_y")])


OSFM_CAMERAS = {
    "persp": {"projection_type": "perspective", "width": 640, "height": 480, "focal": 0.9,
              "k1": -0.1, "k2": 0.02},
    "brown": {"projection_type": "brown", "width": 480, "height": 640, "focal_x": 0.85,
              "focal_y": 0.86, "c_x": 0.01, "c_y": -0.02, "k1": -0.1, "k2": 0.01, "k3": 0.001,
              "p1": 0.001, "p2": -0.002},
    "fish": {"projection_type": "fisheye", "width": 800, "height": 800, "focal": 0.4,
             "k1": 0.02, "k2": -0.01},
    "kb": {"projection_type": "fisheye_opencv", "width": 1000, "height": 800, "focal_x": 0.5,
           "focal_y": 0.51, "c_x": 0.003, "c_y": 0.002, "k1": 0.01, "k2": -0.02, "k3": 0.003,
           "k4": -0.001},
    "radial": {"projection_type": "radial", "width": 600, "height": 400, "focal_x": 0.8,
               "focal_y": 0.8, "c_x": 0.0, "c_y": 0.01, "k1": -0.05, "k2": 0.01},
    "sr": {"projection_type": "simple_radial", "width": 600, "height": 400, "focal_x": 0.8,
           "focal_y": 0.82, "c_x": 0.0, "c_y": 0.01, "k1": -0.05},
    "f62": {"projection_type": "fisheye62", "width": 900, "height": 700, "focal_x": 0.45,
            "focal_y": 0.45, "c_x": 0.0, "c_y": 0.0, "k1": 0.01, "k2": -0.004, "k3": 0.001,
            "k4": 0.0, "k5": 0.0, "k6": 0.0, "p1": 0.0, "p2": 0.0},
}  # fmt: skip
OSFM_MODELS = {"persp": "RADIAL", "brown": "FULL_OPENCV", "fish": "RADIAL_FISHEYE",
               "kb": "OPENCV_FISHEYE", "radial": "RADIAL", "sr": "OPENCV",
               "f62": "RAD_TAN_THIN_PRISM_FISHEYE"}  # fmt: skip


def _write_opensfm(tmp_path: Path, seed: int = 4, cameras=None, with_tracks: bool = True):
    rng = np.random.default_rng(seed)
    cameras = OSFM_CAMERAS if cameras is None else cameras
    X, Rc, tc = _scene(rng, len(cameras), 8)
    # Points well inside every view (the fisheye models are exact anywhere in front).
    shots, rows = {}, []
    names = [f"{k:02d}.jpg" for k in range(len(cameras))][::-1]  # JSON order != name order
    for k, (key, cam) in enumerate(cameras.items()):
        name = names[k]
        shots[name] = {"rotation": list(_log_rotation(Rc[k])), "translation": list(tc[k]),
                       "camera": key}  # fmt: skip
        xy = _osfm_project(cam, Rc[k], tc[k], X)
        for j in range(len(X)):
            rows.append(
                f"{name}\t{j}\t{j}\t{float(xy[j, 0])!r}\t{float(xy[j, 1])!r}\t0.01\t1\t2\t3\t-1\t-1"
            )
        rows.append(f"{name}\tunreconstructed\t99\t0.01\t0.02\t0.01\t1\t2\t3\t-1\t-1")
    rows.append("other.jpg\t0\t5\t0.1\t0.1\t0.01\t1\t2\t3\t-1\t-1")
    points = {str(j): {"coordinates": list(X[j]), "color": [10, 20, 30]} for j in range(len(X))}
    recon = [{"cameras": cameras, "shots": shots, "points": points}]
    path = tmp_path / "reconstruction.json"
    path.write_text(json.dumps(recon))
    if with_tracks:
        (tmp_path / "tracks.csv").write_text("OPENSFM_TRACKS_VERSION_v2\n" + "\n".join(rows) + "\n")
    return path, X, Rc, tc, names


def test_opensfm_every_projection_type_exact(tmp_path):
    path, X, Rc, tc, names = _write_opensfm(tmp_path)
    assert tracks_path_for(path) == tmp_path / "tracks.csv"
    rec, info = opensfm_model(path, tracks_path_for(path))
    n = len(OSFM_CAMERAS)
    assert info["images"] == n and info["points3D"] == len(X)
    assert info["observations"] == n * len(X)
    assert info["track_rows_without_3D_point"] == n and info["track_rows_of_other_images"] == 1
    for k, key in enumerate(OSFM_CAMERAS):
        cam = rec.cameras[k + 1]
        assert cam.model.name == OSFM_MODELS[key], key
    # Images in name order; the camera of each shot kept.
    assert [rec.images[i].name for i in sorted(rec.images)] == sorted(names)
    assert rec.points3D[1].color.tolist() == [10, 20, 30]
    obs = reprojection_errors(rec)
    for k, key in enumerate(OSFM_CAMERAS):
        image_id = sorted(names).index(names[k]) + 1
        e = obs.errors[obs.image_ids == image_id]
        assert len(e) == len(X) and np.max(e) < 1e-7, (key, np.max(e))
    # Hand-computed pixel: normalised (x, y) -> (x s + W/2, y s + H/2), s = max(W, H).
    first = rec.images[sorted(names).index(names[0]) + 1]
    xy = _osfm_project(OSFM_CAMERAS["persp"], Rc[0], tc[0], X[:1])[0]
    assert np.allclose(first.points2D[0].xy, [xy[0] * 640 + 320, xy[1] * 640 + 240])
    # brown: f_x s, W/2 + c_x s, k3 in FULL_OPENCV's r^6 slot.
    b = rec.cameras[2].params
    assert np.allclose(b, [0.85 * 640, 0.86 * 640, 240 + 6.4, 320 - 12.8, -0.1, 0.01, 0.001,
                           -0.002, 0.001, 0, 0, 0])  # fmt: skip


def test_opensfm_without_tracks(tmp_path):
    path, X, *_ = _write_opensfm(tmp_path, with_tracks=False)
    assert tracks_path_for(path) is None
    rec, info = opensfm_model(path, None)
    assert info["observations"] == 0 and info["points3D"] == len(X)
    assert "no tracks file" in info["warnings"][0]
    assert all(len(im.points2D) == 0 for im in rec.images.values())
    # Such a model still writes and reads back.
    write_verified(rec, tmp_path / "model")
    assert read_model(tmp_path / "model").reconstruction.num_points3D() == len(X)


def test_opensfm_refuses_inexact_cameras(tmp_path):
    base = {"width": 100, "height": 100}
    for cam, msg in [
        ({"projection_type": "spherical"}, "no COLMAP camera model"),
        ({"projection_type": "dual", "focal": 1, "transition": 0.5}, "no COLMAP camera model"),
        ({"projection_type": "weird"}, "unknown projection type"),
        ({**OSFM_CAMERAS["f62"], "p1": 0.001}, "non-zero p1 has no exact COLMAP"),
        ({"projection_type": "perspective"}, "missing 'focal'"),
        ({"projection_type": "perspective", "focal": "x"}, "must be a finite number"),
    ]:
        with pytest.raises(OpenSfMError, match=msg):
            opensfm_camera(1, {**base, **cam})
    with pytest.raises(OpenSfMError, match="width and height"):
        opensfm_camera(1, {"projection_type": "perspective", "focal": 1})
    # simple_radial / radial with equal focals: the one-focal COLMAP models.
    spec, _ = opensfm_camera(1, {**OSFM_CAMERAS["sr"], "focal_y": 0.8})
    assert spec.model == "SIMPLE_RADIAL"


def test_opensfm_bad_input(tmp_path):
    with pytest.raises(OpenSfMError, match="file not found"):
        opensfm_model(tmp_path / "reconstruction.json")
    path, *_ = _write_opensfm(tmp_path, cameras={"persp": OSFM_CAMERAS["persp"]})
    text = path.read_text()
    bad = tmp_path / "bad.json"
    bad.write_text(text[: len(text) // 2])
    with pytest.raises(OpenSfMError, match=r"bad.json, line 1: invalid JSON"):
        opensfm_model(bad)
    bad.write_text(json.dumps([{"cameras": {}, "shots": {}}]))
    with pytest.raises(OpenSfMError, match="has no 'cameras'"):
        opensfm_model(bad)
    with pytest.raises(OpenSfMError, match="no index 3"):
        opensfm_model(path, index=3)
    tracks = tmp_path / "tracks.csv"
    lines = tracks.read_text().splitlines()
    lines[2] = lines[2].replace("\t", " ")
    tracks.write_text("\n".join(lines) + "\n")
    with pytest.raises(OpenSfMError, match=r"tracks.csv, line 3: expected tab-separated"):
        opensfm_model(path, tracks)
    tracks.write_text("OPENSFM_TRACKS_VERSION_v9\n")
    with pytest.raises(OpenSfMError, match="line 1: unknown tracks version"):
        opensfm_model(path, tracks)


# ---------------------------------------------------------------------------------- the scripts


def test_scripts_convert_refuse_overwrite_and_fail_in_one_line(tmp_path, capsys):
    bal = load_script("bal_to_colmap")
    path, *_ = _write_bal(tmp_path / "problem.txt")
    out = tmp_path / "out" / "model"
    assert bal.main([str(path), str(out), "--info", str(tmp_path / "info.json")]) == 0
    assert "wrote" in capsys.readouterr().out
    rec = read_model(out).reconstruction
    assert rec.num_points3D() == 12 and json.loads((tmp_path / "info.json").read_text())
    assert bal.main([str(path), str(out)]) == 1
    assert "exists; not overwriting" in capsys.readouterr().err
    leftovers = [p.name for p in out.parent.iterdir()]
    assert leftovers == ["model"]  # nothing half-written beside it
    garbled = tmp_path / "garbled.txt"
    garbled.write_text("3 12 2\n0 0 1 1\n0 1 x 1\n")
    assert bal.main([str(garbled), str(tmp_path / "g")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "line 3" in err
    assert not (tmp_path / "g").exists()

    out_txt = tmp_path / "txt"
    assert bal.main([str(path), str(out_txt), "--format", "txt"]) == 0
    assert (out_txt / "points3D.txt").is_file()

    for name, args in [
        ("bundler_to_colmap", [str(tmp_path / "none.out")]),
        ("libmv_to_colmap", [str(tmp_path / "none.bin")]),
        ("opensfm_to_colmap", [str(tmp_path / "none.json")]),
    ]:
        mod = load_script(name)
        assert mod.main([*args, str(tmp_path / f"o-{name}")]) == 1
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1 and "file not found" in err


def test_scripts_each_converter(tmp_path, capsys):
    bpath, *_ = _write_bundler(tmp_path)
    assert load_script("bundler_to_colmap").main([str(bpath), str(tmp_path / "b")]) == 0
    lpath = tmp_path / "p.bin"
    _write_libmv_problem(lpath, (800, 320, 240, -0.1, 0.02, 0, 0, 0))
    assert load_script("libmv_to_colmap").main([str(lpath), str(tmp_path / "l")]) == 0
    opath, *_ = _write_opensfm(tmp_path, cameras={"persp": OSFM_CAMERAS["persp"]})
    osfm = load_script("opensfm_to_colmap")
    assert osfm.main([str(opath), str(tmp_path / "o")]) == 0
    assert read_model(tmp_path / "o").reconstruction.num_points3D() == 8
    assert osfm.main([str(opath), str(tmp_path / "o2"), "--no-tracks"]) == 0
    assert "warning: no tracks file" in capsys.readouterr().err
    for d in ("b", "l", "o", "o2"):
        assert read_model(tmp_path / d).reconstruction.num_reg_images() > 0


def test_convert_all_continues_past_failures(tmp_path):
    root = tmp_path / "root"
    (root / "bal" / "good").mkdir(parents=True)
    (root / "bal" / "broken").mkdir(parents=True)
    _write_bal(root / "bal" / "good" / "problem-3-12-pre.txt")
    (root / "bal" / "broken" / "problem-1-1-pre.txt").write_text("1 1 1\n0 0 1\n")
    (root / "libmv-x").mkdir()
    _write_libmv_problem(root / "libmv-x" / "problem_01.bin", (800, 320, 240, 0, 0, 0, 0, 0))
    out = tmp_path / "out"
    env = {**os.environ, "PYTHON": sys.executable}
    r = subprocess.run(["bash", str(SCRIPTS / "convert_all.sh"), str(root), str(out)],
                       capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    assert r.returncode != 0
    assert "converted 2 of 3 model(s), 1 failed" in r.stdout
    assert f"failed: {out}/bal/broken" in r.stdout
    assert "Traceback" not in r.stderr and "truncated" in r.stderr
    assert read_model(out / "bal" / "good").reconstruction.num_points3D() == 12
    assert read_model(out / "libmv-x" / "problem_01").reconstruction.num_reg_images() == 4
    assert not (out / "bal" / "broken").exists()


# ---------------------------------------------------------------------------------------- fetch


def test_fetch_verifies_checksums_locally(tmp_path):
    src = tmp_path / "src.bin"
    src.write_bytes(b"radsfm test payload\n")
    digest = sha256_file(src)
    verify_file(src, digest)
    with pytest.raises(FetchError, match="checksum mismatch"):
        verify_file(src, "0" * 64)
    good = {"demo": (Asset(src.as_uri(), "demo/a.bin", 20, digest),)}
    root = tmp_path / "root"
    done = fetch(None, root, datasets=good)
    assert done == {"downloaded": ["demo/a.bin"], "present": []}
    assert (root / "demo" / "a.bin").read_bytes() == src.read_bytes()
    assert fetch(["demo"], root, datasets=good) == {"downloaded": [], "present": ["demo/a.bin"]}
    bad = {"demo": (Asset(src.as_uri(), "demo/b.bin", 20, "f" * 64),)}
    with pytest.raises(FetchError, match="checksum mismatch"):
        fetch(None, root, datasets=bad)
    assert sorted(p.name for p in (root / "demo").iterdir()) == ["a.bin"]  # no partial file
    (root / "demo" / "a.bin").write_bytes(b"changed")
    with pytest.raises(FetchError, match="remove it to download it again"):
        fetch(None, root, datasets=good)
    with pytest.raises(FetchError, match="unknown dataset"):
        fetch(["nope"], root, datasets=good)


def test_fetch_offline_is_a_one_line_error(tmp_path, capsys):
    # Port 9 (discard) on the loopback: refused at once, or times out after 0.5 s.
    unreachable = {"demo": (Asset("http://127.0.0.1:9/file.bin", "demo/f.bin", 1, "0" * 64),)}
    with pytest.raises(FetchError, match=r"cannot download http://127\.0\.0\.1:9/file\.bin: .*"
                                         r"no network\?") as e:  # fmt: skip
        fetch(None, tmp_path, timeout=0.5, datasets=unreachable)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "demo" / "f.bin").exists()
    script = load_script("fetch_datasets")
    assert script.main(["--list"]) == 0
    assert "bal: 2 files" in capsys.readouterr().out
    assert script.main([str(tmp_path), "nope"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: unknown dataset nope") and err.count("\n") == 1

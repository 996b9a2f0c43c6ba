"""Our conversions of the real datasets in ../shared/data against the data providers' own
COLMAP versions (each dataset's ``colmap_converted/``, made independently with pycolmap 4.2.1 as
described in its SOURCE.md).

For every model: the same cameras (model, size, parameters), the same poses (rotation angle and
translation differences), the same 3D points, the same observations (every (point, image, pixel)
triple, so the counts per point and per image too), and reprojection errors equal to the
reference's and to the figures SOURCE.md reports. The references are text models: pixels there are
rounded to the printed digits (4 decimals for OpenSfM), hence the tolerances. Nothing is copied into
the repository: the BAL reference archive is unpacked under pytest's tmp_path. Skipped with a reason
when the data are absent.
"""

from __future__ import annotations

import hashlib
import lzma
import tarfile
from pathlib import Path

import numpy as np
import pycolmap
import pytest

from radsfm.datasets.bal import bal_model
from radsfm.datasets.bundler import bundler_model
from radsfm.datasets.common import reprojection_errors
from radsfm.datasets.fetch import DATASETS, sha256_file
from radsfm.datasets.libmv import libmv_model
from radsfm.datasets.opensfm import opensfm_model, tracks_path_for
from radsfm.io.colmap import read_model
from radsfm.report.stats import error_stats

from .conftest import SHARED_DATA

BAL = SHARED_DATA / "bal"
BUNDLER = SHARED_DATA / "bundler-balbianello"
LIBMV = SHARED_DATA / "libmv-tears-of-steel"
OPENSFM = SHARED_DATA / "opensfm-berlin"


def need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"shared dataset not found at {path}")
    return path


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    # ||Ra - Rb||_F = 2 sqrt(2) sin(angle / 2): accurate for tiny angles (arccos of the trace
    # is not: its error is ~1e-6 deg).
    d = np.linalg.norm(Ra - Rb) / (2 * np.sqrt(2))
    return float(np.degrees(2 * np.arcsin(min(1.0, d))))


def compare(ours: pycolmap.Reconstruction, ref: pycolmap.Reconstruction, xy_tol: float):
    """Asserts the two models are the same reconstruction; returns the comparison figures."""
    assert ours.num_cameras() == ref.num_cameras()
    assert ours.num_reg_images() == ref.num_reg_images()
    assert ours.num_points3D() == ref.num_points3D()
    by_name = {im.name: im for im in ref.images.values()}
    assert sorted(im.name for im in ours.images.values()) == sorted(by_name)
    rot, trans, param = 0.0, 0.0, 0.0
    for im in ours.images.values():
        r = by_name[im.name]
        assert im.image_id == r.image_id
        c, rc = ours.cameras[im.camera_id], ref.cameras[r.camera_id]
        assert (c.model.name, c.width, c.height) == (rc.model.name, rc.width, rc.height)
        param = max(param, float(np.max(np.abs(np.asarray(c.params) - rc.params))))
        a, b = im.cam_from_world().matrix(), r.cam_from_world().matrix()
        rot = max(rot, rotation_angle_deg(a[:, :3], b[:, :3]))
        trans = max(trans, float(np.max(np.abs(a[:, 3] - b[:, 3]))))
        assert len(im.points2D) == len(r.points2D), im.name
        assert im.num_points3D == r.num_points3D, im.name
    xyz = max(
        float(np.max(np.abs(p.xyz - ref.points3D[pid].xyz))) for pid, p in ours.points3D.items()
    )
    for pid, p in ours.points3D.items():
        assert p.track.length() == ref.points3D[pid].track.length(), pid
    oo, ro = reprojection_errors(ours), reprojection_errors(ref)
    assert len(oo.point3D_ids) == len(ro.point3D_ids)

    def keyed(obs, rec):
        names = np.array([rec.images[int(i)].name for i in obs.image_ids])
        order = np.lexsort((obs.xy[:, 1], obs.xy[:, 0], names, obs.point3D_ids))
        return obs.point3D_ids[order], names[order], obs.xy[order], obs.errors[order]

    kp, kn, kxy, ke = keyed(oo, ours)
    rp, rn, rxy, re = keyed(ro, ref)
    assert np.array_equal(kp, rp) and np.array_equal(kn, rn)
    xy_diff = float(np.max(np.abs(kxy - rxy)))
    assert xy_diff < xy_tol
    both = np.isfinite(ke) & np.isfinite(re)
    assert np.array_equal(np.isfinite(ke), np.isfinite(re))  # same observations behind cameras
    ours_stats, ref_stats = error_stats(oo.errors), error_stats(ro.errors)

    # pycolmap's own errors (Reconstruction.update_point_3d_errors: per point, the mean over its
    # track) as a second, independent check, weighted by track length to be per observation.
    def pycolmap_mean(rec: pycolmap.Reconstruction) -> float:
        rec.update_point_3d_errors()
        pts = [p for p in rec.points3D.values() if p.track.length()]
        n = sum(p.track.length() for p in pts)
        return float(sum(p.error * p.track.length() for p in pts) / n)

    py_ours, py_ref = pycolmap_mean(ours), pycolmap_mean(ref)
    if ours_stats["non_finite"] == 0:  # pycolmap counts those with a huge error
        assert abs(py_ours - ours_stats["mean"]) < 1e-9
        assert abs(py_ours - py_ref) < max(10 * xy_tol, 1e-9)
    return {
        "max_rotation_diff_deg": rot,
        "max_translation_diff": trans,
        "max_camera_param_diff": param,
        "max_point_diff": xyz,
        "max_observation_diff_px": xy_diff,
        "max_error_diff_px": float(np.max(np.abs(ke[both] - re[both]))) if both.any() else 0.0,
        "ours": ours_stats,
        "reference": ref_stats,
        "pycolmap_mean_ours": py_ours,
        "pycolmap_mean_reference": py_ref,
    }


@pytest.fixture(scope="module")
def bal_reference(tmp_path_factory) -> Path:
    archive = need(BAL / "colmap_converted" / "bal_pre_as_colmap_RADIAL.tar.xz")
    out = tmp_path_factory.mktemp("bal_reference")
    with tarfile.open(archive) as tar:
        try:
            tar.extractall(out, filter="data")
        except TypeError:  # Python < 3.11.4: no extraction filters
            tar.extractall(out)  # noqa: S202 (the data provider's own archive)
    return out


@pytest.mark.parametrize(
    ("problem", "ref_dir", "size", "stats"),
    [
        # SOURCE.md: mean 4.21, median 1.48, p90 11.9, max 53.1; 31 of 31,843 behind the camera.
        ("ladybug/problem-49-7776-pre.txt.xz", "ladybug-49", (824, 1198),
         (4.21, 1.48, 11.9, 31)),
        # SOURCE.md: mean 8.07, median 2.98, p90 20.2, max 103; none behind.
        ("trafalgar/problem-21-11315-pre.txt.xz", "trafalgar-21", (3482, 2272),
         (8.07, 2.98, 20.2, 0)),
    ],
)  # fmt: skip
def test_bal_matches_reference(bal_reference, problem, ref_dir, size, stats):
    rec, info = bal_model(need(BAL / problem))
    assert (info["width"], info["height"]) == size
    ref = read_model(bal_reference / ref_dir).reconstruction
    # The reference's pixels carry float32 rounding (e.g. 533.45001 for 599 - 65.55): <= 5e-7 px.
    fig = compare(rec, ref, xy_tol=1e-6)
    assert fig["max_rotation_diff_deg"] < 1e-6 and fig["max_translation_diff"] < 1e-9
    assert fig["max_camera_param_diff"] < 1e-9 and fig["max_point_diff"] < 1e-9
    assert fig["max_error_diff_px"] < 1e-6
    mean, median, p90, behind = stats
    e = fig["ours"]
    assert abs(e["mean"] - mean) < 0.01 and abs(e["median"] - median) < 0.01
    assert abs(e["p90"] - p90) < 0.1 and e["non_finite"] == behind
    assert abs(e["mean"] - fig["reference"]["mean"]) < 1e-6


def test_bundler_matches_reference():
    rec, info = bundler_model(need(BUNDLER / "Balbianello.out"), image_dir=BUNDLER / "images")
    assert info["image_sizes_from_files"] == 5
    assert all((c.width, c.height) == (640, 427) for c in rec.cameras.values())
    fig = compare(rec, read_model(need(BUNDLER / "colmap_converted")).reconstruction, 1e-9)
    assert fig["max_rotation_diff_deg"] < 1e-6 and fig["max_translation_diff"] < 1e-9
    assert fig["max_camera_param_diff"] < 1e-9 and fig["max_point_diff"] < 1e-9
    # SOURCE.md: mean 0.211 px, median 0.129, p90 0.415, max 6.94, none behind.
    e = fig["ours"]
    assert abs(e["mean"] - 0.211) < 1e-3 and abs(e["median"] - 0.129) < 1e-3
    assert abs(e["max"] - 6.94) < 0.01 and e["non_finite"] == 0
    assert abs(e["mean"] - fig["reference"]["mean"]) < 1e-8


@pytest.mark.parametrize(
    ("n", "mean", "median"), [(1, 1.014, 0.809), (2, 0.564, 0.399), (3, 0.214, 0.126)]
)
def test_libmv_matches_reference(n, mean, median):
    rec, info = libmv_model(need(LIBMV / f"problem_0{n}.bin"))
    assert info["markers_dropped"] == 0
    ref = read_model(need(LIBMV / "colmap_converted" / f"problem_0{n}")).reconstruction
    fig = compare(rec, ref, xy_tol=1e-5)  # float32 markers printed with ~9 digits
    # float32 rotations are orthonormal to ~6e-8; the quaternion conversion may differ by that.
    assert fig["max_rotation_diff_deg"] < 1e-5 and fig["max_translation_diff"] < 1e-6
    assert fig["max_camera_param_diff"] < 1e-6 and fig["max_point_diff"] < 1e-5
    assert fig["max_error_diff_px"] < 1e-3
    e = fig["ours"]
    assert abs(e["mean"] - mean) < 1e-3 and abs(e["median"] - median) < 1e-3
    assert abs(e["mean"] - fig["reference"]["mean"]) < 1e-5


def test_opensfm_matches_reference():
    recon = need(OPENSFM / "reconstruction_example.json")
    tracks = tracks_path_for(recon)
    assert tracks == OPENSFM / "tracks_example.csv"
    rec, info = opensfm_model(recon, tracks)
    # SOURCE.md: 137 of the 3,219 rows belong to tracks that are not in the reconstruction.
    assert info["track_rows_without_3D_point"] == 137
    assert sum(len(im.points2D) for im in rec.images.values()) == 3219
    fig = compare(rec, read_model(need(OPENSFM / "colmap_converted")).reconstruction, 1e-4)
    assert fig["max_rotation_diff_deg"] < 1e-6 and fig["max_translation_diff"] < 1e-9
    assert fig["max_camera_param_diff"] < 1e-9 and fig["max_point_diff"] < 1e-9
    # SOURCE.md: 3,082 observations with a 3D point, mean 1.32 px, median 0.80, p90 2.62.
    e = fig["ours"]
    assert e["count"] + e["non_finite"] == 3082
    assert abs(e["mean"] - 1.32) < 5e-3 and abs(e["median"] - 0.80) < 5e-3
    assert abs(e["p90"] - 2.62) < 5e-3
    assert abs(e["mean"] - fig["reference"]["mean"]) < 1e-4


def test_fetch_checksums_match_the_shared_copies():
    """The SHA-256 in radsfm.datasets.fetch are those of the originals, which the shared copies
    hold byte for byte (BAL: xz-compressed)."""
    need(SHARED_DATA)
    checked = 0
    for assets in DATASETS.values():
        for a in assets:
            p = SHARED_DATA / a.path
            if p.is_file():
                assert p.stat().st_size == a.size and sha256_file(p) == a.sha256, a.path
            elif p.with_name(p.name + ".xz").is_file():
                raw = lzma.decompress(p.with_name(p.name + ".xz").read_bytes())
                assert len(raw) == a.size and hashlib.sha256(raw).hexdigest() == a.sha256
            else:
                continue
            checked += 1
    assert checked == sum(len(v) for v in DATASETS.values())

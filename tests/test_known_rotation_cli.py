"""``radsfm known-rotation``: LP positions from known rotations, upgrade and BA, end to end."""

from __future__ import annotations

import json

import numpy as np
import pycolmap
import pytest
from click.testing import CliRunner

from radsfm.cli import cli
from radsfm.geometry import umeyama
from radsfm.synthetic import SyntheticOptions, make_synthetic_model


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    syn = make_synthetic_model(
        SyntheticOptions(
            num_images=8,
            num_points=150,
            width=1600,
            height=1200,
            focal=900.0,
            camera_model="RADIAL",
            noise_px=1.0,
            seed=3,
        )  # fmt: skip
    )
    rec = syn.reconstruction
    truth_R = {i: im.cam_from_world().rotation.quat.copy() for i, im in rec.images.items()}
    truth_X = {p: syn.points3D_true[p].copy() for p in rec.points3D}
    rng = np.random.default_rng(0)
    for fr in rec.frames.values():  # garbage translations and points in the input
        fr.rig_from_world = pycolmap.Rigid3d(fr.rig_from_world.rotation, rng.normal(size=3) * 5)
    for p in rec.points3D.values():
        p.xyz = rng.normal(size=3) * 5
    path = tmp_path_factory.mktemp("kr") / "input"
    path.mkdir()
    rec.write_binary(str(path))
    return path, truth_R, truth_X


def _run(*args):
    return CliRunner().invoke(cli, ["known-rotation", *map(str, args)])


def _check_points(out, truth_X, tol):
    rec = pycolmap.Reconstruction(str(out))
    ids = sorted(rec.points3D)
    assert len(ids) > 100
    est = np.array([rec.points3D[i].xyz for i in ids])
    ref = np.array([truth_X[i] for i in ids])
    s, Q, d = umeyama(est, ref)
    rms = np.sqrt(np.mean(np.sum((s * est @ Q.T + d - ref) ** 2, 1)))
    assert rms < tol * np.std(ref, axis=0).mean(), rms
    return rec


def test_no_upgrade(scene, tmp_path):
    inp, truth_R, truth_X = scene
    out = tmp_path / "out"
    r = _run(inp, out, "--no-upgrade", "-q")
    assert r.exit_code == 0, r.output
    rec = _check_points(out, truth_X, 0.15)  # L-infinity optimum: minimax, not ML
    for i, im in rec.images.items():
        assert np.array_equal(im.cam_from_world().rotation.quat, truth_R[i])
        assert im.cam_from_world().translation[2] == 0.0
    rep = json.loads((out / "report.json").read_text())
    st = rep["stats"]
    assert st["linf_radial_error_px"] <= 4.0
    assert st["bisection"][0]["steps"] and "lp_time_s" in st["bisection"][0]["steps"][0]
    assert (out / "points.ply").exists() and (out / "plots" / "bisection.png").exists()


def test_upgrade_and_ba(scene, tmp_path):
    inp, truth_R, truth_X = scene
    out = tmp_path / "out"
    r = _run(inp, out, "--max-error", 5, "--seed", 1, "--distortion", "D(2,0)")
    assert r.exit_code == 0, r.output
    rec = _check_points(out, truth_X, 0.04)
    for i, im in rec.images.items():
        q = im.cam_from_world().rotation.quat
        ang = 2 * np.degrees(np.arccos(min(1.0, abs(float(np.dot(q, truth_R[i]))))))
        assert ang < 1e-6
        assert im.camera.model_name == "RADIAL"
        assert abs(im.camera.mean_focal_length() - 900.0) < 30
    rep = json.loads((out / "report.json").read_text())["stats"]
    assert rep["upgraded_cameras"] == 8
    assert rep["reprojection_error_after_ba_px"]["mean"] < 2.0
    assert rec.compute_mean_reprojection_error() < 2.0
    assert (out / "plots" / "residuals.png").exists()


def test_errors(scene, tmp_path):
    inp, _, _ = scene
    r = _run(tmp_path / "missing", tmp_path / "o")
    assert r.exit_code != 0 and "Error" in r.output
    (tmp_path / "exists").mkdir()
    r = _run(inp, tmp_path / "exists")
    assert r.exit_code != 0 and "--overwrite" in r.output
    r = _run(inp, tmp_path / "o2", "--max-error", -1)
    assert r.exit_code != 0 and "max_error" in r.output
    assert not (tmp_path / "o2").exists()
    r = _run(inp, tmp_path / "o3", "--distortion", "X(9,9)")
    assert r.exit_code != 0 and "distortion" in r.output


def test_no_registered_images(tmp_path):
    rec = pycolmap.Reconstruction()
    rec.add_camera(pycolmap.Camera.create_from_model_name(1, "RADIAL", 500.0, 640, 480))
    (tmp_path / "empty").mkdir()
    rec.write_binary(str(tmp_path / "empty"))
    r = _run(tmp_path / "empty", tmp_path / "o")
    assert r.exit_code != 0
    assert "registered" in r.output or "empty" in r.output or "no " in r.output
    assert "Traceback" not in r.output

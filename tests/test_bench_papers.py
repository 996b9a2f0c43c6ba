"""`radsfm bench papers`: the figure computations against independent ones on synthetic data, the
data-absent path, and one --quick smoke run on the real chessboard sets."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pycolmap
import pytest

from radsfm.bench.papers import common, paper000, paper001
from radsfm.bench.papers.common import BoardView
from radsfm.bench.papers.report import SECTIONS, Section, run_papers
from radsfm.synthetic.two_view import default_camera, make_two_view

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _rot(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = np.radians(deg)
    return np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K


def _camera(model, params, w=800, h=600):
    cam = pycolmap.Camera.create_from_model_name(1, model, 400.0, w, h)
    cam.params = np.asarray(params, float)
    return cam


def _board_view(cam, pose, X, name="v", X_shown=None):
    """Exact pixels of X_shown (default X) through cam with pose; the view claims X."""
    Xs = X if X_shown is None else X_shown
    x = np.asarray(cam.img_from_cam(Xs @ pose[:, :3].T + pose[:, 3]), float)
    return BoardView(name, x, X, pose)


def _board(cols=8, rows=6):
    ij = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(float)
    return np.column_stack([ij, np.zeros(len(ij))])


def _pose(R, C):
    return np.hstack([R, (-R @ np.asarray(C, float))[:, None]])


# --- paper 000 ------------------------------------------------------------------------------------


def test_compare_stats_hand_made():
    e_it, e_itd = np.array([1.0, 2.0, 3.0, 4.0]), np.array([2.0, 1.0, 1.0, 4.0])
    r_it, r_itd = np.array([1.0, 1.0, 2.0, 2.0]), np.array([0.5, 1.0, 1.5, 2.0])
    st = paper000.compare_stats(e_it, e_itd, r_it, r_itd)
    assert st["mean_3d_it"] == 2.5 and st["mean_3d_itd"] == 2.0
    assert st["median_3d_it"] == 2.5 and st["median_3d_itd"] == 1.5
    assert st["itd_better_3d_pct"] == 50.0  # points 2 and 3
    assert st["itd_better_reproj_pct"] == 100.0  # ties count as not worse
    m = paper000.most_distorted(np.array([5.0, 1.0, 9.0, 3.0]), 0.5)
    assert m.tolist() == [True, False, True, False]
    assert paper000.most_distorted(np.arange(10.0), 0.05).tolist() == [False] * 9 + [True]


def test_relative_pose_maps_camera_a_to_b():
    rng = np.random.default_rng(1)
    Pa = _pose(_rot([0.2, 1, 0.1], 20), [1.0, -2.0, -8.0])
    Pb = _pose(_rot([1, 0.3, 0], -15), [-3.0, 1.0, -9.0])
    X = rng.normal(size=(5, 3))
    R, t = paper000.relative_pose(Pa, Pb)
    Xa, Xb = X @ Pa[:, :3].T + Pa[:, 3], X @ Pb[:, :3].T + Pb[:, 3]
    np.testing.assert_allclose(Xa @ R.T + t, Xb, atol=1e-12)


def test_3d_error_hand_made_case():
    """Exact pixels give zero 3D and reprojection errors; pixels of the board shifted by a known
    vector v give |v| * square_mm for every point (the truth is the board the views claim)."""
    cam = _camera("PINHOLE", [400, 400, 400, 300])
    X = _board()
    Pa = _pose(_rot([0, 1, 0], 10), [3.5, 2.5, -9.0])
    Pb = _pose(_rot([0, 1, 0], -10), [6.5, 2.5, -9.0])
    views = [_board_view(cam, Pa, X, "a"), _board_view(cam, Pb, X, "b")]
    runs = paper000.run_pairs(cam, cam, views, views, [(0, 1)], (0.0,), 1, 0, 10.0, True)
    r = runs[0.0]
    assert r["e3d_it"].size == len(X) and int(r["dropped"]) == 0
    assert np.max(r["e3d_it"]) < 1e-8 and np.max(r["e3d_itd"]) < 1e-8
    assert np.max(r["reproj_itd"]) < 1e-8
    v = np.array([0.03, -0.04, 0.0])  # |v| = 0.05 squares = 0.5 mm
    shifted = [
        _board_view(cam, Pa, X, "a", X + v),
        _board_view(cam, Pb, X, "b", X + v),
    ]
    r = paper000.run_pairs(cam, cam, shifted, shifted, [(0, 1)], (0.0,), 1, 0, 10.0, True)[0.0]
    np.testing.assert_allclose(r["e3d_itd"], 0.5, atol=1e-7)
    np.testing.assert_allclose(r["e3d_it"], 0.5, atol=1e-7)
    # the distance from the principal point: max of the two views
    d = np.maximum(
        np.linalg.norm(shifted[0].x - [400, 300], axis=1),
        np.linalg.norm(shifted[1].x - [400, 300], axis=1),
    )
    np.testing.assert_allclose(r["dist"], d)


@pytest.mark.parametrize("model", ["SIMPLE_DIVISION", "OPENCV_FISHEYE", "OPENCV"])
def test_itd_reprojection_not_worse_than_it(model):
    """ITD is the optimum of the distorted two-view cost, IT's point a feasible one: the
    reprojection error (pycolmap projection, the camera both were given) of ITD <= IT."""
    data = make_two_view(400, default_camera(model), noise_px=2.0, distortion_error=0.05, seed=7)
    tri = paper000.triangulate_pair(data.camera, data.camera, data.R, data.t, data.px1, data.px2)
    ok = tri["ok"]
    assert ok.mean() > 0.95
    r_it = paper000.reprojection_rms(
        data.camera, data.camera, data.R, data.t, tri["it"], data.px1, data.px2
    )
    r_itd = paper000.reprojection_rms(
        data.camera, data.camera, data.R, data.t, tri["itd"], data.px1, data.px2
    )
    fin = ok & np.isfinite(r_it) & np.isfinite(r_itd)
    assert np.mean(r_itd[fin] <= r_it[fin] + 1e-7) > 0.999
    assert np.mean(r_itd[fin]) < np.mean(r_it[fin])  # strictly better on average
    # and the reprojection RMS is that of the two views' pixel errors (independent formula)
    X = tri["itd"][fin][:5]
    p1 = np.asarray(data.camera.img_from_cam(X))
    p2 = np.asarray(data.camera.img_from_cam(X @ data.R.T + data.t))
    e = np.sqrt(
        (np.sum((p1 - data.px1[fin][:5]) ** 2, 1) + np.sum((p2 - data.px2[fin][:5]) ** 2, 1)) / 2
    )
    np.testing.assert_allclose(r_itd[fin][:5], e, rtol=1e-10)


def test_division_fit_recovers_a_division_camera():
    truth = _camera("DIVISION", [400, 402, 401, 299, -0.25])
    X = _board(10, 8) - [4.5, 3.5, 0]
    views = [
        _board_view(truth, _pose(_rot([1, 0.4, 0], a), [0, 0, -4.0]), X, str(a))
        for a in (-30, 0, 30)
    ]
    cam, info = paper000.fit_division(truth, views, grid=30)
    np.testing.assert_allclose(np.asarray(cam.params), truth.params, rtol=1e-5, atol=1e-6)
    assert info["fit_rms_px"] < 1e-4 and info["corner_rms_px"] < 1e-4


# --- paper 001 ------------------------------------------------------------------------------------


def test_image_grid_inliers_true_model_100_and_perturbed_drops():
    """Sec. 5.3 measure: an exactly representable reference (RADIAL = D(2,0) with mu = k1, k2;
    SIMPLE_DIVISION = U(0,1) with lambda = k) gives ~0 px everywhere; a perturbed one does not."""
    ref = _camera("RADIAL", [400, 400, 300, -0.2, 0.03])
    grid = paper001.image_grid(ref, 450.0, 30)
    assert len(grid) > 300
    e = paper001.image_grid_errors(ref, grid, 400.0, [-0.2, 0.03], [], "D20")
    assert np.max(e) < 1e-6
    e_bad = paper001.image_grid_errors(ref, grid, 400.0, [-0.3, 0.03], [], "D20")
    assert 0 < np.mean(e_bad < 2.0) < 0.9
    div = _camera("SIMPLE_DIVISION", [400, 400, 300, -0.3])
    grid = paper001.image_grid(div, 450.0, 30)
    e = paper001.image_grid_errors(div, grid, 400.0, [], [-0.3], "U01")
    assert np.max(e) < 1e-6
    e_bad = paper001.image_grid_errors(div, grid, 400.0, [], [-0.2], "U01")
    assert np.mean(e_bad < 2.0) < 0.9


def test_board_grid_inliers_true_estimate_100_and_perturbed_drops():
    ref = _camera("RADIAL", [400, 400, 300, -0.2, 0.03])
    pose = _pose(_rot([1, 0.2, 0], 25), [3.5, 2.5, -6.0])
    grid_X = paper001.board_grid((8, 6), 40)
    assert grid_X.shape == (1600, 3)
    assert grid_X[:, 0].min() == -1.0 and grid_X[:, 0].max() == 8.0
    board_ref = paper001.board_reference(ref, pose, grid_X)
    R, t = pose[:, :3], pose[:, 3]
    e = paper001.board_grid_errors(ref, board_ref, R, t, 400.0, [-0.2, 0.03], [], "D20")
    assert e.size > 1000 and np.max(e) < 1e-6
    e_f = paper001.board_grid_errors(ref, board_ref, R, t, 440.0, [-0.2, 0.03], [], "D20")
    assert np.mean(e_f < 2.0) < 0.5


def test_gt_pose_protocol_exact_on_noise_free_corners():
    """Table 4 protocol on corners rendered by a D(2,0) camera: every minimal sample recovers t3,
    f and the distortion, so position / focal errors vanish and every corner is an inlier."""
    ref = _camera("RADIAL", [400, 400, 300, -0.2, 0.03])
    X = _board()
    view = _board_view(ref, _pose(_rot([1, 0.3, 0], 30), [3.5, 2.5, -7.0]), X)
    grid_X = paper001.board_grid((8, 6), 20)
    grid_px = paper001.image_grid(ref, 400.0, 20)
    grids = {
        ("board", view.name): paper001.board_reference(ref, view.pose, grid_X),
        "image": grid_px,
        "image_rays": paper001.image_reference(ref, grid_px),
    }
    rng = np.random.default_rng(0)
    inst = paper001.gt_pose_instances(ref, view, "D20", 10, rng, 400.0, 25.0, grids)
    s = paper001.summarize(inst)
    assert s["failure_pct"] == 0.0
    assert s["position_mm"] < 1e-5 and s["focal_pct"] < 1e-5
    assert s["inliers_pct"] == 100.0 and s["board_inliers_tight_pct"] == 100.0
    assert s["image_inliers_tight_pct"] == 100.0


# --- the report -----------------------------------------------------------------------------------


def test_registry_and_data_absent(tmp_path, monkeypatch):
    keys = [s.key for s in SECTIONS]
    assert keys[:2] == ["paper000", "paper001"]
    assert all(isinstance(s, Section) and callable(s.run) for s in SECTIONS)
    monkeypatch.setattr(common, "DEFAULT_DATA_ROOT", tmp_path / "no-data")
    rep = run_papers(tmp_path / "out", quick=True)
    md = (tmp_path / "out" / "report.md").read_text()
    for sec in rep.sections:
        assert not sec.tables and sec.skipped
        assert all(("is absent" in s) or ("OpenCV" in s) for s in sec.skipped)
    assert "Skipped" in md
    assert json.loads((tmp_path / "out" / "report.json").read_text())["quick"] is True


def test_cli_papers_data_absent(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from radsfm.cli import cli

    # the command resolves its data folder itself (--data, $RADSFM_SHARED_DATA, ../shared/data):
    # the absent folder is given on the command line (patching the library's default is not
    # enough: the command found ../shared/data and ran every section on the real data)
    monkeypatch.delenv("RADSFM_SHARED_DATA", raising=False)
    absent = tmp_path / "no-data"
    out = tmp_path / "rep"
    args = ["bench", "papers", "--quick", "--data", str(absent), "--out", str(out)]
    res = CliRunner().invoke(cli, args)
    # nothing could run: a clear message naming the folder looked in, a non-zero exit, no
    # traceback, and the report still written with every section's reason
    assert res.exit_code == 1, res.output
    assert "no section could run" in res.output and "--data DIR" in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    md = (out / "report.md").read_text()
    assert "Skipped" in md and "is absent" in md
    assert json.loads((out / "report.json").read_text())["quick"] is True


def _finite_numbers(o):
    if isinstance(o, dict):
        for v in o.values():
            yield from _finite_numbers(v)
    elif isinstance(o, list):
        for v in o:
            yield from _finite_numbers(v)
    elif isinstance(o, float):
        yield o


def test_quick_report_on_real_data(tmp_path):
    if not (SHARED_DATA / "ros-fisheye-chessboard").is_dir():
        pytest.skip(f"real chessboard data not found under {SHARED_DATA}")
    if common.opencv_missing():
        pytest.skip("OpenCV (cv2) is not installed")
    rep = run_papers(tmp_path, quick=True, data_root=SHARED_DATA, only=["paper000", "paper001"])
    md = (tmp_path / "report.md").read_text()
    by_key = {s.key: s for s in rep.sections}
    assert not by_key["paper000"].skipped and not by_key["paper001"].skipped
    assert len(by_key["paper000"].tables) == 6  # 3 pair sets x (calibration, DIVISION)
    assert len(by_key["paper001"].tables) == 4  # 2 photo sets x (Table 4, Table 5)
    for token in ("paper Table 3", "paper Table 2", "Failure (%)", "Dist. inliers", "U(0,1)"):
        assert token in md
    for sec in rep.sections:
        for p in sec.plots:
            assert (tmp_path / p).is_file()
    p0 = by_key["paper000"].figures
    for set_key, r in p0.items():
        for variant, summ in r["variants"].items():
            for subset in ("all", "top5"):
                for level, st in summ[subset].items():
                    vals = [st[k] for k in paper000.STAT_NAMES]
                    assert all(math.isfinite(v) for v in vals), (set_key, variant, level)
                    # ITD is the distorted-image optimum: never a worse reprojection error
                    assert st["itd_better_reproj_pct"] >= 99.0
    p1 = by_key["paper001"].figures
    assert set(p1) == {"ros_fisheye_mono", "opencv_left"}
    for r in p1.values():
        for protocol in ("gt_pose", "estimated_pose"):
            for code in paper001.MODELS:
                st = r[protocol][code]
                assert 0 <= st["failure_pct"] <= 100
                if st["failure_pct"] < 100:
                    assert math.isfinite(st["position_mm"]) and math.isfinite(st["focal_pct"])
    assert all(
        math.isfinite(v)
        for v in _finite_numbers(json.loads((tmp_path / "report.json").read_text()))
    )

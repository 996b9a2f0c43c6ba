"""``radsfm refine``: a broken fisheye model repaired, checked against the synthetic truth and
against COLMAP's own way (bundle adjustment of the handed-out model) on the same input."""

from __future__ import annotations

import json

import numpy as np
import pycolmap
import pytest
from click.testing import CliRunner

from radsfm.bench.refine import evaluate, noise_floor
from radsfm.cli import cli
from radsfm.config import Config, RefineConfig
from radsfm.io.colmap import Model
from radsfm.refine import refine
from radsfm.refine.bundle import bundle_adjust
from radsfm.refine.lens_report import distortion_curve, observation_radius
from radsfm.synthetic.room import RoomOptions, make_room_scene


@pytest.fixture(scope="module")
def broken_room():
    """10 images of a ~150 deg OPENCV_FISHEYE walk, handed out as SIMPLE_RADIAL at 1.4 f with
    rotations 8 deg, centres 1 m and points 1 m off."""
    return make_room_scene(RoomOptions(num_images=10, num_points=450, seed=3))


def test_refine_auto_repairs_what_colmaps_way_cannot(broken_room):
    scene = broken_room
    res = refine(
        Model.from_reconstruction(scene.reconstruction), Config(refine=RefineConfig(plots=False))
    )
    ours = evaluate(res.reconstruction, scene, 0.0)
    assert ours["camera_models"] == ["OPENCV_FISHEYE"]  # chosen from the data
    assert ours["median_rotation_error_deg"] < 0.1
    assert ours["median_center_error_m"] < 0.01 and ours["median_point_error_m"] < 0.02
    assert ours["median_grid_error_px"] < 0.5
    # every true observation kept: those an early step detached come back (refine.tracks)
    assert ours["observations_kept"] == ours["observations_truth"]
    # the noise floor: the same adjustment from the truth, converged (the ML estimate's errors);
    # the repaired model must be there (measured: within 0.3% on each figure)
    floor = noise_floor(scene, 0)
    assert floor["observations_kept"] == floor["observations_truth"]
    for k in ("rotation_error_deg", "center_error_m", "point_error_m", "grid_error_px"):
        assert ours[f"median_{k}"] <= 1.2 * floor[f"median_{k}"], (k, ours, floor)
    # COLMAP's way on the same input, with the camera model as handed out
    colmap = pycolmap.Reconstruction(scene.reconstruction)
    bundle_adjust(colmap, 4.0, 1.5, 100)
    theirs = evaluate(colmap, scene, 0.0)
    assert theirs["median_grid_error_px"] > 10 * ours["median_grid_error_px"]
    # the report: every step with its state, the input and the output, the model selection
    stats = res.stats
    assert stats["input"]["cameras"][0]["model"] == "SIMPLE_RADIAL"
    assert stats["output"]["cameras"][0]["model"] == "OPENCV_FISHEYE"
    sel = stats["selection"]
    assert not sel["probe"]["points_trusted"]  # points 1 m off: not localised from
    assert sel["chosen"] == {"1": "OPENCV_FISHEYE"}
    assert [s["step"] for s in stats["steps"]][:4] == ["ba", "localize", "retriangulate", "ba"]
    # the rounds end when a round no longer pays: its adjustment (or the whole round) moved the
    # cost by less than min_improvement, which the last round's records show
    last = [s for s in stats["steps"] if s["round"] == stats["steps"][-1]["round"]]
    assert "lowered the cost by less than min_improvement" in stats["rounds_ended"]
    if "adjustment" in stats["rounds_ended"]:
        assert last[-1]["step"] == "ba" and last[-1]["cost"] >= 0.99 * last[-2]["cost"]
    assert stats["output"]["cost"] <= stats["input"]["cost_same_sigma"]
    # the input model is untouched
    assert scene.reconstruction.cameras[1].model_name == "SIMPLE_RADIAL"


def test_refine_with_exact_points_localises_first_and_keeps_points_when_asked():
    """Exact points, poses and intrinsics off (a calibration target): the probe trusts the points,
    localize starts; with fix_points the points are never moved."""
    scene = make_room_scene(RoomOptions(num_images=8, num_points=400, point_noise=0.0, seed=5))
    cfg = Config(refine=RefineConfig(plots=False, fix_points=True, rounds=1))
    res = refine(Model.from_reconstruction(scene.reconstruction), cfg)
    assert res.stats["selection"]["probe"]["points_trusted"]
    assert res.stats["steps"][0]["step"] == "localize"
    # how well localize's joint fit determines the camera (given the points), per camera
    std = res.stats["steps"][0]["projection_std_px"]["1"]
    assert 0 < std["median"] <= std["p90"] <= std["max"] < 1.0
    assert "retriangulate" not in [s["step"] for s in res.stats["steps"]]
    out = res.reconstruction
    for pid, p in out.points3D.items():
        np.testing.assert_array_equal(p.xyz, scene.reconstruction.points3D[pid].xyz)
    ev = evaluate(out, scene, 0.0)
    assert ev["median_rotation_error_deg"] < 0.1 and ev["median_grid_error_px"] < 0.5


def test_refine_config_checks():
    for bad in (
        {"steps": ["localise"]},
        {"steps": []},
        {"camera_model": "FOO"},
        {"model_candidates": ["NOPE"]},
        {"rounds": 0},
        {"max_error": 0.0},
    ):
        with pytest.raises(Exception, match="refine"):
            RefineConfig(**bad).check()


def test_cli_refine(tmp_path, broken_room, tree_hashes):
    d = tmp_path / "in"
    d.mkdir()
    broken_room.reconstruction.write_binary(str(d))
    before = tree_hashes(d)
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["refine", str(d), str(out), "--rounds", "1", "-q"])
    assert r.exit_code == 0, r.output
    assert tree_hashes(d) == before
    report = json.loads((out / "report.json").read_text())
    assert report["command"] == "refine" and report["config"]["refine"]["rounds"] == 1
    assert (out / "plots" / "residuals.png").is_file()
    assert (out / "plots" / "error_vs_radius.png").is_file()
    got = pycolmap.Reconstruction(str(out))
    cid = int(next(iter(got.images.values())).camera_id)
    assert got.cameras[cid].model_name == "OPENCV_FISHEYE"
    assert (out / "plots" / f"lens_camera{cid}.png").is_file()
    # The report's lens curve is the written camera's, and it is the true lens within 1 px
    # over the angles observed (the input's, at 1.4 f and another model, is far off).
    (curve,) = report["stats"]["lens_curves"]
    truth = broken_room.true_camera
    theta = np.asarray(curve["theta_deg"])
    inside = theta <= curve["theta_max_observed_deg"]
    r_true = distortion_curve(truth, theta)
    assert np.nanmax(np.abs(np.asarray(curve["r_d_px"], float)[inside] - r_true[inside])) < 1.0
    r_in = np.array([np.nan if v is None else v for v in curve["r_d_in_px"]])
    assert np.nanmax(np.abs(r_in[inside] - r_true[inside])) > 50.0
    assert curve["theta_max_observed_deg"] > 60.0  # a ~150 deg lens
    # error against radius: every input observation in one bin, the output better at the rim
    rows = report["stats"]["error_vs_radius"]
    assert sum(r["observations"] for r in rows) == report["stats"]["input"]["observations_input"]
    rim = [r for r in rows if r["kept"] and r["radius_from"] >= 0.5]
    assert rim and all(r["median_after_px"] < 0.1 * r["median_before_px"] for r in rim)
    for args, words in (
        (["--steps", "ba,nope"], "refine.steps"),
        (["--camera-model", "FOO"], "refine.camera_model"),
    ):
        r = CliRunner().invoke(cli, ["refine", str(d), str(tmp_path / "o2"), *args])
        assert r.exit_code != 0 and words in r.output, r.output
        assert not (tmp_path / "o2").exists()


def test_refine_never_writes_a_model_worse_than_its_input(monkeypatch):
    """Every step made harmful (the adjustment scatters the points): the best candidate is worse
    than the input on the input's observations, so the input is returned unchanged and said."""
    import radsfm.refine.pipeline as rp

    scene = make_room_scene(RoomOptions(num_images=6, num_points=300, rotation_noise_deg=0.0,
                                        center_noise=0.0, point_noise=0.0, focal_factor=1.0,
                                        handed_model="OPENCV_FISHEYE", seed=2))  # fmt: skip
    rec_in = scene.reconstruction
    rec_in.cameras[1] = scene.true_camera  # the input is the truth (0.5 px noise only)

    def scatter(rec, *a, **k):
        rng = np.random.default_rng(0)
        for p in rec.points3D.values():
            p.xyz = p.xyz + rng.normal(scale=0.5, size=3)
        return {"scattered": True}

    monkeypatch.setattr(rp, "bundle_adjust", scatter)
    cfg = Config(refine=RefineConfig(plots=False, rounds=1, steps=["ba"]))
    res = refine(Model.from_reconstruction(rec_in), cfg)
    assert res.stats["kept_input"] and any("better than the input" in w for w in
                                           res.stats["warnings"])  # fmt: skip
    for pid, p in res.reconstruction.points3D.items():
        np.testing.assert_array_equal(p.xyz, rec_in.points3D[pid].xyz)
    np.testing.assert_array_equal(res.errors_after, res.errors_before)


def test_an_adjustment_that_folds_the_camera_inside_its_field_is_undone(monkeypatch):
    """The adjustment is made to return a camera whose radius turns back at ~39 deg (k3 of
    FULL_OPENCV's numerator negative), inside the ~70 deg the room's observations reach. Its
    projections there are wrong although every parameter is finite: the step must be undone
    with the reason recorded, and the written camera must not fold."""
    import radsfm.refine.pipeline as rp
    from radsfm.cameras import fold_angle

    scene = make_room_scene(RoomOptions(num_images=6, num_points=300, rotation_noise_deg=0.0,
                                        center_noise=0.0, point_noise=0.0, focal_factor=1.0,
                                        handed_model="OPENCV_FISHEYE", seed=2))  # fmt: skip
    rec_in = scene.reconstruction
    rec_in.cameras[1] = scene.true_camera

    def fold(rec, *a, **k):
        f = float(rec.cameras[1].focal_length_x)
        cam = pycolmap.Camera.create_from_model_name(1, "FULL_OPENCV", f, rec.cameras[1].width,
                                                     rec.cameras[1].height)  # fmt: skip
        p = np.asarray(cam.params, dtype=np.float64).copy()
        p[8] = -0.5  # k3: r (1 - 0.5 r^6) peaks at r = 0.81 (39 deg)
        cam.params = p
        rec.cameras[1] = cam
        return {"folded": True}

    monkeypatch.setattr(rp, "bundle_adjust", fold)
    cfg = Config(refine=RefineConfig(plots=False, rounds=1, steps=["ba"]))
    res = refine(Model.from_reconstruction(rec_in), cfg)
    ba = [s for s in res.stats["steps"] if s["step"] == "ba"]
    # the first adjustment is put back at once (ba.undone), a round's is undone by its cost
    assert "stops growing" in ba[0]["ba"]["undone"]
    assert all("stops growing" in s["invalid_camera"] and s["undone"] for s in ba[1:])
    assert len(ba) == 2
    cam = res.reconstruction.cameras[1]
    assert cam.model_name == "OPENCV_FISHEYE" and fold_angle(cam, np.radians(85.0)) is None


@pytest.mark.parametrize(("jitter_m", "tolerance", "kept"),
                         [(1e-7, 1e-4, True), (1e-7, 0.0, False), (0.05, 1e-4, False)])  # fmt: skip
def test_an_adjustment_within_the_cost_tolerance_is_kept_and_preferred(
    monkeypatch, jitter_m, tolerance, kept
):
    """Round 1's adjustment is replaced by a jitter of the points: 1e-7 m raises the cost by a
    hair above the converged first adjustment, 5 cm by far more. Within ba_cost_tolerance the
    adjustment is kept and written (it stands for the joint estimate, whose Cauchy objective and
    the selection's truncated cost rank such states differently); beyond it, or with the
    tolerance 0, it is undone and round 0's adjustment is written."""
    import radsfm.refine.pipeline as rp

    scene = make_room_scene(RoomOptions(num_images=6, num_points=300, seed=4))
    real = rp.bundle_adjust
    calls: list[int] = []

    def ba(rec, *a, **k):
        calls.append(1)
        if len(calls) == 1:
            return real(rec, *a, **k)
        rng = np.random.default_rng(0)
        for p in rec.points3D.values():
            p.xyz = p.xyz + rng.normal(scale=jitter_m, size=3)
        return {"jittered_m": jitter_m}

    monkeypatch.setattr(rp, "bundle_adjust", ba)
    cfg = Config(refine=RefineConfig(plots=False, rounds=1, steps=["ba"], camera_model=
                                     "OPENCV_FISHEYE", ba_cost_tolerance=tolerance))  # fmt: skip
    res = refine(Model.from_reconstruction(scene.reconstruction), cfg)
    first, second = [s for s in res.stats["steps"] if s["step"] == "ba"]
    assert second["cost"] > first["cost"]  # the premise: the jitter raised the cost
    assert second.get("undone", False) is not kept
    assert res.stats["best_round"] == ("1: ba" if kept else "0: ba")


def test_a_lower_cost_is_not_enough_to_replace_the_input():
    """Found on opensfm-berlin: the localize step's model had a lower robust cost than the input
    (15765 vs 15773) but a higher median error (0.831 vs 0.796 px), and was written. A model
    replaces the input only if its mean and median errors, inliers kept and images registered
    are no worse."""
    from radsfm.refine.model_state import worse_than_input

    def state(errors, images=3):
        e = np.asarray(errors, float)
        return {
            "reprojection_error_px": {
                "count": int(np.isfinite(e).sum()),
                "median": float(np.median(e[np.isfinite(e)])),
                "mean": float(np.mean(e[np.isfinite(e)])),
            },
            "images_registered": images,
        }

    e_in = np.array([0.5, 0.8, 1.0, 1.2, 9.0])  # one outlier above max_error 4
    ok = np.array([0.4, 0.7, 0.9, 1.1, np.inf])  # better everywhere, the outlier dropped
    assert worse_than_input(state(ok), state(e_in), ok, e_in, 4.0, 0.99) == []
    higher_median = np.array([0.5, 0.9, 1.1, 1.2, 3.0])
    why = worse_than_input(state(higher_median), state(e_in), higher_median, e_in, 4.0, 0.99)
    assert len(why) == 1 and why[0].startswith("median")
    lost = np.array([0.4, 0.7, 0.9, np.inf, np.inf])  # an inlier of the input dropped
    why = worse_than_input(state(lost), state(e_in), lost, e_in, 4.0, 0.99)
    assert any("kept 3 of the input's 4" in w for w in why)
    assert worse_than_input(state(lost), state(e_in), lost, e_in, 4.0, 0.75) == []
    assert worse_than_input(state(ok, 2), state(e_in), ok, e_in, 4.0, 0.99)[0].startswith("2 ima")


REAL_MODELS = ("bundler-balbianello/colmap_converted", "opensfm-berlin/colmap_converted")


@pytest.mark.parametrize("name", REAL_MODELS)
def test_refine_never_leaves_a_real_model_worse(tmp_path, shared_data, name):
    """The issue's target on the real models: mean and median error, observations within
    max_error and images registered no worse than the input's, and the report's figures are
    those of the written model."""
    from radsfm.refine.bundle import observation_errors, observation_keys

    src = shared_data / name
    if not src.exists():
        pytest.skip(f"{src} not present")
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["refine", str(src), str(out), "-q", "--threads", "2"])
    assert r.exit_code == 0, r.output
    stats = json.loads((out / "report.json").read_text())["stats"]
    rec_in, rec_out = pycolmap.Reconstruction(str(src)), pycolmap.Reconstruction(str(out))
    keys = observation_keys(rec_in)
    e_in, e_out = observation_errors(rec_in, keys), observation_errors(rec_out, keys)
    k = np.isfinite(e_out)
    assert np.median(e_out[k]) <= np.median(e_in) and np.mean(e_out[k]) <= np.mean(e_in)
    assert np.sum(k & (e_in <= 4.0)) >= 0.99 * np.sum(e_in <= 4.0)
    assert rec_out.num_reg_images() >= rec_in.num_reg_images()
    assert stats["output"]["observations_kept"] == int(k.sum())
    assert stats["output"]["reprojection_error_px"]["median"] == pytest.approx(np.median(e_out[k]))


def test_distortion_curve_and_radius_against_closed_forms():
    """r_d(theta) of models with a closed form: pinhole f tan(theta), equidistant fisheye
    (OPENCV_FISHEYE with zero k) f theta; the observation radius against a direct computation."""
    theta = np.linspace(0.0, 80.0, 17)
    pin = pycolmap.Camera.create_from_model_name(1, "SIMPLE_PINHOLE", 500.0, 1000, 800)
    np.testing.assert_allclose(
        distortion_curve(pin, theta), 500 * np.tan(np.radians(theta)), rtol=1e-9
    )
    eq = pycolmap.Camera.create_from_model_name(2, "OPENCV_FISHEYE", 300.0, 1000, 800)
    np.testing.assert_allclose(distortion_curve(eq, theta), 300 * np.radians(theta), rtol=1e-9)
    fold = pycolmap.Camera.create_from_model_name(3, "SIMPLE_RADIAL", 500.0, 1000, 800)
    fold.params = [500.0, 500.0, 400.0, -0.2]  # r (1 - 0.2 r^2) turns back at r = 1.29
    r = distortion_curve(fold, theta)
    assert np.all(np.isfinite(r[theta < 50])) and np.all(np.isnan(r[theta > 55]))
    from .conftest import _small_reconstruction

    rec = _small_reconstruction()
    from radsfm.refine.bundle import observation_keys

    keys = observation_keys(rec)
    got = observation_radius(rec, keys[::37])
    for k, g in zip(keys[::37], got, strict=True):
        im = rec.images[int(k >> 32)]
        cam = im.camera
        xy = im.points2D[int(k & 0xFFFFFFFF)].xy
        want = np.hypot(xy[0] - cam.principal_point_x, xy[1] - cam.principal_point_y)
        assert g == pytest.approx(want / (0.5 * np.hypot(cam.width, cam.height)), rel=1e-12)


def test_known_rotation_start_when_only_the_rotations_are_right():
    """--known-rotation: the rotations exact, centres and points ~10 m off in a 10 x 8 x 3 m
    room, the focal length 1.4x: the start from known-rotation (paper 002's LP, then the
    upgrade) puts the focal length within 2% before any adjustment, and refine ends at the
    noise floor (measured at 14 images: 0.023 deg / 1.1 mm / 4.6 mm, 0.33 px on the grid)."""
    scene = make_room_scene(RoomOptions(num_images=14, num_points=630, rotation_noise_deg=0.0,
                                        center_noise=10.0, point_noise=10.0, seed=3))  # fmt: skip
    cfg = Config(refine=RefineConfig(plots=False, known_rotation=True))
    res = refine(Model.from_reconstruction(scene.reconstruction), cfg)
    start = res.stats["known_rotation_start"]
    assert start["images_solved"] == 14 and start["images_left_out"] == 0
    (cam,) = start["cameras"]
    f_true = scene.true_camera.mean_focal_length()
    assert abs(cam["f_in"] / f_true - 1.4) < 1e-6 and abs(cam["f_start"] / f_true - 1) < 0.02
    ev = evaluate(res.reconstruction, scene, 0.0)
    assert len(ev["camera_models"]) == 1 and ev["median_grid_error_px"] < 0.5, ev
    assert ev["median_rotation_error_deg"] < 0.05, ev
    assert ev["median_center_error_m"] < 0.005 and ev["median_point_error_m"] < 0.01, ev
    assert ev["observations_kept"] >= 0.98 * ev["observations_truth"], ev


def test_refine_on_worker_processes_gives_the_same_model(tmp_path, broken_room):
    """--engine local --workers 2: the localize and retriangulate steps run their tasks in two
    worker processes (one executor for the whole run); the model is the one of a single
    process (the engines are deterministic per task)."""
    d = tmp_path / "in"
    d.mkdir()
    broken_room.reconstruction.write_binary(str(d))
    outs = {}
    for name, extra in (("one", []), ("workers", ["--engine", "local", "--workers", "2"])):
        out = tmp_path / name
        args = ["refine", str(d), str(out), "--rounds", "1", "-q", "--threads", "1", *extra]
        r = CliRunner().invoke(cli, args)
        assert r.exit_code == 0, r.output
        outs[name] = pycolmap.Reconstruction(str(out))
    report = json.loads((tmp_path / "workers" / "report.json").read_text())
    assert report["config"]["localize"]["workers"] == 2
    assert report["stats"]["engine"]["workers"] == 2
    a, b = outs["one"], outs["workers"]
    assert sorted(a.points3D) == sorted(b.points3D)
    for pid in a.points3D:
        np.testing.assert_allclose(a.points3D[pid].xyz, b.points3D[pid].xyz, rtol=0, atol=1e-9)
    for iid in a.images:
        np.testing.assert_allclose(
            a.images[iid].cam_from_world().matrix(), b.images[iid].cam_from_world().matrix(),
            rtol=0, atol=1e-9,
        )  # fmt: skip


def test_bench_chessboard_rows_say_why_they_are_skipped(tmp_path):
    from radsfm.bench.refine import chessboard

    out = chessboard(tmp_path, 1)
    assert out == {"skipped": f"{tmp_path / 'ros-fisheye-chessboard' / 'mono'} is absent"}


def test_the_second_adjustment_runs_only_when_the_first_left_something_to_do():
    """COLMAP's adjust-filter-adjust: after a converged first adjustment with nothing filtered,
    the second would start at its own optimum; it runs when the filter changed the problem."""
    from radsfm.bench.refine import true_reconstruction

    scene = make_room_scene(RoomOptions(num_images=6, num_points=200, seed=5))
    out = bundle_adjust(true_reconstruction(scene), 4.0, 1.5, 100)
    assert out["first"]["termination"] == "CONVERGENCE"
    assert out["observations_filtered"] == 0 and "skipped" in out["second"]
    # one observation moved 40 px: the filter removes it, and the second adjustment runs
    rec = true_reconstruction(scene)
    pid = min(p for p, pt in rec.points3D.items() if pt.track.length() >= 3)
    el = rec.points3D[pid].track.elements[0]
    p2d = rec.images[el.image_id].points2D[el.point2D_idx]
    p2d.xy = p2d.xy + np.array([40.0, 0.0])
    out = bundle_adjust(rec, 4.0, 1.5, 100)
    assert out["observations_filtered"] >= 1
    assert "skipped" not in out["second"] and out["second"]["iterations"] >= 1

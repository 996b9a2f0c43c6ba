"""``localize.cameras: shared``: one camera per input camera, estimated from all its images.

Ground truth: synthetic models (true camera and poses known) and, independently, COLMAP's way on
the same model (a Ceres bundle adjustment of the poses and the shared intrinsics started from the
TRUE poses, ``radsfm.bench.localize_shared.colmap_way``); the joint LM itself against the exact
optimum of noise-free data."""

from __future__ import annotations

import copy
import json

import numpy as np
import pycolmap
import pytest
from click.testing import CliRunner

from radsfm.bench.localize_shared import _image_grid, colmap_way, grid_error_px, handed_out_model
from radsfm.cli import cli
from radsfm.config import LocalizeConfig
from radsfm.geometry import rotation_angle_deg, rotation_from_vector
from radsfm.io.colmap import Model
from radsfm.localize import localize
from radsfm.localize.joint_refinement import View, projection_std_px, refine_shared
from radsfm.localize.shared import (
    ImageInput,
    RadialEstimate,
    localize_shared,
    model_distance_px,
)
from radsfm.localize.shared_fit import fit_shared, relocalize_fixed
from radsfm.synthetic import SyntheticOptions, make_synthetic_model


@pytest.fixture(scope="module")
def radial_scene():
    """12 images of one RADIAL camera, 5% random observations, focal handed out 30% long."""
    return handed_out_model("RADIAL", seed=1, num_images=12)


def _focal(cam) -> float:
    return float(np.mean([cam.params[i] for i in cam.focal_length_idxs()]))


def test_shared_camera_is_one_camera_as_accurate_as_colmap_ba_from_the_truth(radial_scene):
    rec, truth, truth_R = radial_scene
    res = localize(Model.from_reconstruction(rec), LocalizeConfig(seed=0, plots=False))
    out = res.reconstruction
    assert res.stats["images_localized"] == 12
    # one camera, the input's id, replaced in place (the input model is untouched)
    assert sorted(out.cameras) == [1] and all(im.camera_id == 1 for im in out.images.values())
    assert rec.cameras[1].model_name == "RADIAL" and abs(_focal(rec.cameras[1]) / 1300 - 1.3) < 1e-9
    cam = out.cameras[1]
    assert cam.model_name == "RADIAL"  # D(2,0) voted by all images together, exact conversion
    assert set(res.stats["distortion_chosen"]) == {"D(2,0)"}
    grid = _image_grid(truth.width, truth.height)
    ours = grid_error_px(cam, truth, grid)
    ba, _ = colmap_way(rec, 0)
    theirs = grid_error_px(ba.cameras[1], truth, grid)
    assert ours <= 1.2 * theirs + 0.005, (ours, theirs)
    assert abs(_focal(cam) / _focal(truth) - 1) < 1e-3
    for iid, im in out.images.items():
        assert rotation_angle_deg(im.cam_from_world().rotation.matrix(), truth_R[iid]) < 0.02
    # the report: the shared estimate with its uncertainty, each image's own estimate beside it
    (srec,) = res.stats["shared_cameras"]
    assert srec["camera_id_out"] == 1 and srec["in_place"]
    f_std = srec["uncertainty"]["f"]["std"]
    assert 0 < f_std < 2.0 and abs(srec["f"] - _focal(truth)) < 5 * f_std + 0.5
    for r in res.stats["images"]:
        assert r["shared"] in ("own estimate", "re-localised with the shared intrinsics")
        assert r["own_estimate"]["f"] > 0 and r["f"] == pytest.approx(srec["f"])


def test_per_image_gives_every_image_its_own_camera(radial_scene):
    rec, _, _ = radial_scene
    res = localize(
        Model.from_reconstruction(rec), LocalizeConfig(cameras="per-image", seed=0, plots=False)
    )
    used = {int(im.camera_id) for im in res.reconstruction.images.values()}
    assert len(used) == 12 and 1 not in used
    assert "shared_cameras" not in res.stats


def test_a_wrong_own_estimate_is_relocalised_with_the_shared_intrinsics(radial_scene):
    """Image 3's own estimate is made 40% off in f: it must not be the consensus, and its pose
    comes from the shared camera (P3P with the intrinsics fixed) instead of its own."""
    rec, truth, truth_R = radial_scene
    cfg = LocalizeConfig(seed=0, plots=False, distortion="D(2,0)", cameras="per-image")
    res = localize(Model.from_reconstruction(rec), cfg)
    inputs = []
    for iid, r in sorted(res.images.items()):
        runs = copy.deepcopy(r.runs)
        if iid == 3:
            runs["D20"]["f"] *= 1.4
            runs["D20"]["R"] = rotation_from_vector(np.array([0.2, 0.0, 0.0])) @ np.asarray(
                runs["D20"]["R"]
            )
        inputs.append(ImageInput(iid, r.points2D, r.points3D, runs, r.record, r.seed))
    shared = localize_shared(rec.cameras[1], inputs, ["D20"], cfg)
    assert shared.how[3] == "re-localised with the shared intrinsics"
    assert all(shared.how[i] == "own estimate" for i in shared.how if i != 3)
    assert shared.record["start_image_id"] != 3
    R3 = shared.poses[3][0]
    assert rotation_angle_deg(R3, truth_R[3]) < 0.02
    assert abs(_focal(shared.camera) / _focal(truth) - 1) < 1e-3


def test_model_distance_is_zero_for_the_same_model_and_grows_with_f():
    rho = np.linspace(0, 1500, 50)
    a = RadialEstimate(1300.0, (-0.25, 0.07), ())
    assert model_distance_px(a, a, "D20", rho) < 1e-9
    b = RadialEstimate(1300.0 * 1.01, (-0.25, 0.07), ())
    d = model_distance_px(a, b, "D20", rho)
    assert 1.0 < d < 15.0  # 1% of f: a few px over the radii


def test_images_subset_gets_a_new_shared_camera_and_keeps_the_input_one(radial_scene):
    rec, _, _ = radial_scene
    res = localize(Model.from_reconstruction(rec), LocalizeConfig(seed=0, plots=False), [2, 5, 7])
    out = res.reconstruction
    assert res.stats["images_localized"] == 3
    new = {int(out.images[i].camera_id) for i in (2, 5, 7)}
    assert len(new) == 1 and 1 not in new  # one new camera for the three
    assert out.cameras[1].params.tolist() == rec.cameras[1].params.tolist()  # input camera kept
    assert all(out.images[i].camera_id == 1 for i in out.images if i not in (2, 5, 7))
    (srec,) = res.stats["shared_cameras"]
    assert not srec["in_place"] and srec["camera_id_out"] in new


def test_joint_lm_reaches_the_exact_optimum_on_noise_free_data():
    """Noise-free matches of 6 views of one OPENCV_FISHEYE camera: from poses 2 deg / 5 cm off
    and the intrinsics 10% off, the LM must return the truth (the analytic Schur structure,
    rotation Jacobian sign and parameter block are all exercised)."""
    rng = np.random.default_rng(4)
    truth = pycolmap.Camera.create_from_model_name(1, "OPENCV_FISHEYE", 600.0, 1200, 1000)
    truth.params = [600.0, 602.0, 600.0, 500.0, 0.1, 0.02, -0.004, 0.001]
    views, start = [], []
    for _ in range(6):
        R = rotation_from_vector(rng.normal(scale=0.3, size=3))
        t = rng.normal(scale=0.3, size=3)
        Xc = np.column_stack([rng.uniform(-1, 1, (300, 2)), np.ones(300)]) * rng.uniform(
            2, 8, (300, 1)
        )
        X = (Xc - t) @ R  # R^T (Xc - t)
        x = np.asarray(truth.img_from_cam(Xc))
        views.append(View(R, t, x, X))
        dR = rotation_from_vector(np.radians(2.0) * rng.normal(size=3) / np.sqrt(3))
        start.append(View(dR @ R, t + rng.normal(scale=0.05, size=3), x, X))
    cam0 = copy.copy(truth)
    cam0.params = np.asarray(truth.params) * np.array([1.1, 1.1, 1, 1, 0.9, 1.1, 0.9, 1.1])
    ref = refine_shared(cam0, start, loss_scale=4.0)
    assert ref.converged and ref.cost_final < 1e-12
    np.testing.assert_allclose(ref.camera.params, truth.params, rtol=1e-6, atol=1e-8)
    for v, w in zip(ref.views, views, strict=True):
        np.testing.assert_allclose(v.R, w.R, atol=1e-9)
        np.testing.assert_allclose(v.t, w.t, atol=1e-8)
    # the principal point was not touched
    assert list(ref.camera.params[2:4]) == [600.0, 500.0]


def _view_geometry(truth, rng, n_views: int, n_points: int, half_width: float):
    """Noise-free views of ``truth``: (R, t, X, x) with points at depth 2-8 whose normalised
    coordinates are uniform in [-half_width, half_width]^2."""
    geo = []
    for _ in range(n_views):
        R = rotation_from_vector(rng.normal(scale=0.3, size=3))
        t = rng.normal(scale=0.3, size=3)
        uv = rng.uniform(-half_width, half_width, (n_points, 2))
        Xc = np.column_stack([uv, np.ones(n_points)]) * rng.uniform(2, 8, (n_points, 1))
        geo.append((R, t, (Xc - t) @ R, np.asarray(truth.img_from_cam(Xc))))
    return geo


def test_joint_lm_uncertainty_matches_the_scatter_over_noise_draws():
    """The reported std of f (poses marginalised) against the spread of f over 30 noisy draws."""
    rng = np.random.default_rng(7)
    truth = pycolmap.Camera.create_from_model_name(1, "SIMPLE_RADIAL", 800.0, 1000, 1000)
    truth.params = [800.0, 500.0, 500.0, -0.05]
    geo = _view_geometry(truth, rng, 4, 80, 0.5)
    fs, stds = [], []
    for _ in range(30):
        vs = [View(R, t, x + rng.normal(scale=0.5, size=x.shape), X) for R, t, X, x in geo]
        ref = refine_shared(truth, vs, loss_scale=50.0)
        fs.append(ref.camera.params[0])
        stds.append(ref.param_std[0])
    spread, reported = float(np.std(fs)), float(np.median(stds))
    assert 0.6 < reported / spread < 1.6, (reported, spread)


def test_cli_default_keeps_the_cameras_and_reports_the_shared_estimate(tmp_path, radial_scene):
    rec, _, _ = radial_scene
    d = tmp_path / "in"
    d.mkdir()
    rec.write_binary(str(d))
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["localize", str(d), str(out), "--set", "plots=false"])
    assert r.exit_code == 0, r.output
    got = pycolmap.Reconstruction(str(out))
    assert sorted(got.cameras) == [1] and got.cameras[1].model_name == "RADIAL"
    report = json.loads((out / "report.json").read_text())
    assert report["config"]["localize"]["cameras"] == "shared"
    assert report["stats"]["shared_cameras"][0]["images_localized"] == 12
    out2 = tmp_path / "out2"
    r = CliRunner().invoke(
        cli, ["localize", str(d), str(out2), "--cameras", "per-image", "--set", "plots=false"]
    )
    assert r.exit_code == 0, r.output
    assert len(pycolmap.Reconstruction(str(out2)).cameras) == 13  # input camera + 12 new
    r = CliRunner().invoke(cli, ["localize", str(d), str(tmp_path / "o3"), "--cameras", "both"])
    assert r.exit_code != 0 and "both" in r.output


def test_shared_records_keep_the_own_estimate_apart(radial_scene):
    """An image's top-level record describes what was written (the shared camera and pose); what
    described its own estimate (its pose change, conversion fit, f) sits under own_estimate."""
    rec, truth, truth_R = radial_scene
    res = localize(Model.from_reconstruction(rec), LocalizeConfig(seed=0, plots=False), [2, 3])
    for r in res.stats["images"]:
        own = r["own_estimate"]
        assert "rotation_change_deg" in own and "rotation_change_deg" not in r
        assert not any(k.startswith("fit_") for k in r)
        R = np.asarray(r["cam_from_world"]["R"])
        written = res.reconstruction.images[r["image_id"]].cam_from_world().rotation.matrix()
        np.testing.assert_allclose(R, written, atol=1e-12)
        assert rotation_angle_deg(R, truth_R[r["image_id"]]) < 0.05


def test_camera_model_input_keeps_each_cameras_own_model(radial_scene):
    """localize.camera_model: input writes every camera in its input model (refine's later
    rounds use it so that the COLMAP model no longer changes from round to round): here a
    RADIAL lens handed out as OPENCV is written as OPENCV, and fits the lens as well."""
    from radsfm.refine.bundle import convert_camera

    rec, truth, _ = radial_scene
    rec = pycolmap.Reconstruction(rec)
    rec.cameras[1] = convert_camera(rec.cameras[1], "OPENCV")
    grid = _image_grid(truth.width, truth.height)
    for mode in ("shared", "per-image"):
        cfg = LocalizeConfig(seed=0, plots=False, cameras=mode, camera_model="input")
        res = localize(Model.from_reconstruction(rec), cfg)
        assert res.stats["images_localized"] == 12
        cams = {res.reconstruction.images[i].camera_id for i in res.reconstruction.images}
        assert {res.reconstruction.cameras[c].model_name for c in cams} == {"OPENCV"}
        worst = max(grid_error_px(res.reconstruction.cameras[c], truth, grid) for c in cams)
        assert worst < (0.2 if mode == "shared" else 3.0), (mode, worst)
    assert LocalizeConfig(camera_model="INPUT").check() is None


def _noisy_views(truth, rng, n_views=8, n_points=200, noise=0.5):
    views = []
    for _ in range(n_views):
        R = rotation_from_vector(rng.normal(scale=0.3, size=3))
        t = rng.normal(scale=0.3, size=3)
        Xc = np.column_stack([rng.uniform(-0.6, 0.6, (n_points, 2)), np.ones(n_points)])
        Xc *= rng.uniform(2, 8, (n_points, 1))
        x = np.asarray(truth.img_from_cam(Xc)) + rng.normal(scale=noise, size=(n_points, 2))
        views.append(View(R, t, x, (Xc - t) @ R))
    return views


@pytest.mark.parametrize("offset_px", [0.0, 6.0])
def test_principal_point_is_refined_only_where_the_data_determine_its_move(offset_px):
    """The start's principal point is the image centre; the true one is there (offset 0) or
    6 px away. Refined, a pure-noise move is put back (Wald test against 2 ln N: the input's
    value exactly, as COLMAP would keep it); a real offset is recovered."""
    rng = np.random.default_rng(11)
    truth = pycolmap.Camera.create_from_model_name(1, "SIMPLE_RADIAL", 700.0, 1200, 1000)
    truth.params = [700.0, 600.0 + offset_px, 500.0 - 0.5 * offset_px, -0.04]
    views = _noisy_views(truth, rng)
    start = copy.copy(truth)
    start.params = [700.0, 600.0, 500.0, -0.04]
    ref = refine_shared(start, views, loss_scale=4.0, refine_principal_point=True)
    pp = np.asarray(ref.camera.params[1:3])
    if offset_px == 0.0:
        assert ref.principal_point.startswith("kept")
        assert list(pp) == [600.0, 500.0]
        assert len(ref.param_indices) == 2  # f and k: the fit redone with it fixed
    else:
        assert ref.principal_point.startswith("refined")
        assert np.linalg.norm(pp - np.asarray(truth.params[1:3])) < 1.0
    free = refine_shared(start, views, loss_scale=4.0)
    assert free.principal_point == "fixed"


def test_an_image_the_start_camera_cannot_pose_gets_a_second_chance(radial_scene):
    """Images 3 and 8 have wrong own estimates (f 40% off) and the start camera handed to the
    joint fit is 15% off in f, so P3P with it finds too few inliers for them (fewer than
    min_inliers = 600 of their ~2,300 matches; a chessboard image at a fisheye's border, 48
    corners, met this with the default 12). The joint rounds
    on the other ten images recover the camera; with it both images are posed and join one
    more joint round (before, an image never posed in the first pass stayed out)."""
    rec, truth, truth_R = radial_scene
    cfg = LocalizeConfig(seed=0, plots=False, distortion="D(2,0)", cameras="per-image")
    res = localize(Model.from_reconstruction(rec), cfg)
    cfg = LocalizeConfig(seed=0, plots=False, distortion="D(2,0)", min_inliers=600)
    usable, estimates = [], {}
    for iid, r in sorted(res.images.items()):
        runs = copy.deepcopy(r.runs)
        if iid in (3, 8):
            runs["D20"]["f"] *= 1.4
        usable.append(ImageInput(iid, r.points2D, r.points3D, runs, r.record, r.seed))
        run = runs["D20"]
        estimates[iid] = RadialEstimate(float(run["f"]), tuple(run["mu"]), tuple(run["lambda"]))
    bad = copy.copy(truth)
    p = np.asarray(truth.params, dtype=np.float64).copy()
    p[0] *= 1.15
    bad.params = p
    for i in (3, 8):  # the premise: the start camera cannot pose them
        first = relocalize_fixed(bad, usable[i - 1].x, usable[i - 1].X, cfg, usable[i - 1].seed)
        assert first is None or first[2].sum() < cfg.min_inliers
    rho = np.linspace(0.0, 0.5 * np.hypot(truth.width, truth.height), 50)
    est0 = estimates[1]
    distances = {i: model_distance_px(est0, e, "D20", rho) for i, e in estimates.items()}
    fit = fit_shared(bad, usable, "D20", distances, cfg, False)
    assert fit is not None
    assert sorted(fit.poses) == list(range(1, 13))
    assert fit.how[3] == fit.how[8] == "re-localised with the shared intrinsics"
    assert fit.rounds[-1]["images_added"] == 2 and fit.rounds[-1]["images"] == 12
    assert abs(_focal(fit.camera) / _focal(truth) - 1) < 1e-3
    for i in (3, 8):
        assert rotation_angle_deg(fit.poses[i][0], truth_R[i]) < 0.05


def test_a_principal_point_moved_in_the_first_round_is_kept_when_later_rounds_confirm_it():
    """The input's principal point is 15 px off the truth. The first joint round moves it
    (a Wald statistic far above 2 ln N); later rounds move it within the noise and keep it.
    The written camera must have the moved point (a final check that asked for the std of a
    point the last round did not refine reset it to the input's)."""
    syn = make_synthetic_model(
        SyntheticOptions(
            num_images=12,
            num_points=300,
            camera_model="RADIAL",
            noise_px=1.0,
            outlier_ratio=0.02,
            seed=3,
        )  # fmt: skip
    )
    rec, truth = syn.reconstruction, syn.true_cameras[1]
    cam = rec.cameras[1]
    p = np.asarray(cam.params, dtype=np.float64).copy()
    p[1:3] += [15.0, -9.0]
    cam.params = p
    cfg = LocalizeConfig(seed=0, plots=False, refine_principal_point=True)
    res = localize(Model.from_reconstruction(rec), cfg)
    out = res.reconstruction.cameras[1]
    pp_true = np.array([truth.principal_point_x, truth.principal_point_y])
    pp = np.array([out.principal_point_x, out.principal_point_y])
    assert np.linalg.norm(pp - pp_true) < 1.5, (pp, pp_true)
    (srec,) = res.stats["shared_cameras"]
    rounds = [r["principal_point"] for r in srec["rounds"]]
    assert rounds[0].startswith("refined") and rounds[-1].startswith("kept"), rounds
    assert "principal_point" not in srec["start"]  # not reset to the input's


def test_projection_std_matches_the_grid_scatter_over_noise_draws():
    """projection_std_px (the std of a fixed ray's projection from the intrinsics' covariance)
    against the RMS, over 30 noisy draws, of the refined camera's projection of the same rays
    minus the truth's."""
    rng = np.random.default_rng(5)
    truth = pycolmap.Camera.create_from_model_name(1, "OPENCV_FISHEYE", 500.0, 1000, 800)
    truth.params = [500.0, 502.0, 500.0, 400.0, 0.05, -0.01, 0.002, 0.0]
    geo = _view_geometry(truth, rng, 5, 120, 0.8)
    rays = np.column_stack([rng.uniform(-0.6, 0.6, (300, 2)), np.ones(300)])
    px_true = np.asarray(truth.img_from_cam(rays))
    dev, stds = [], []
    for _ in range(30):
        vs = [View(R, t, x + rng.normal(scale=0.5, size=x.shape), X) for R, t, X, x in geo]
        ref = refine_shared(truth, vs, loss_scale=50.0)
        d = np.asarray(ref.camera.img_from_cam(rays)) - px_true
        dev.append(np.sum(d * d, axis=1))
        stds.append(projection_std_px(ref)["median"])
    spread = float(np.median(np.sqrt(np.mean(dev, axis=0))))
    reported = float(np.median(stds))
    assert 0.6 < reported / spread < 1.6, (reported, spread)


def test_a_refit_that_folds_inside_its_inliers_field_is_recognised():
    """folds_in_field: points up to ~60 deg from the axis; a FULL_OPENCV camera whose radius
    turns back at ~39 deg (numerator k3 < 0) folds inside that field, the same camera seen
    only within 30 deg does not, nor does a regular fisheye camera."""
    from radsfm.localize.model_choice import folds_in_field
    from radsfm.localize.shared_fit import SharedFit

    rng = np.random.default_rng(2)
    theta = rng.uniform(0.0, np.radians(60.0), 400)
    phi = rng.uniform(0.0, 2 * np.pi, 400)
    X = np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    X *= rng.uniform(2.0, 6.0, (400, 1))
    folded = pycolmap.Camera.create_from_model_name(1, "FULL_OPENCV", 300.0, 1000, 800)
    p = np.asarray(folded.params, dtype=np.float64).copy()
    p[8] = -0.5
    folded.params = p
    fish = pycolmap.Camera.create_from_model_name(1, "OPENCV_FISHEYE", 300.0, 1000, 800)

    def fit(cam, X_):
        im = ImageInput(1, np.zeros((len(X_), 2)), X_, {}, {}, 0)
        poses = {1: (np.eye(3), np.zeros(3))}
        return SharedFit(cam, poses, {1: np.ones(len(X_), bool)}, {}, [], None), [im]

    why = folds_in_field(*fit(folded, X))
    assert why is not None and "stops growing at 39" in why
    assert folds_in_field(*fit(folded, X[theta < np.radians(30.0)])) is None
    assert folds_in_field(*fit(fish, X)) is None


def test_the_one_standard_error_rule_prefers_the_simpler_model_within_the_noise():
    """choose_by_held_out on given held-out errors of 40 images: FULL_OPENCV (10 refined
    parameters) lower in total by less than the standard error of the paired differences ->
    OPENCV_FISHEYE (6); lower by a consistent margin on every image -> FULL_OPENCV; the lowest
    is always reported."""
    from radsfm.localize.model_choice import HeldOut, choose_by_held_out
    from radsfm.localize.shared_fit import SharedFit

    def fit(model):
        cam = pycolmap.Camera.create_from_model_name(1, model, 300.0, 1000, 800)
        return SharedFit(cam, {}, {}, {}, [], None)

    fits = {"FULL_OPENCV": fit("FULL_OPENCV"), "OPENCV_FISHEYE": fit("OPENCV_FISHEYE")}
    rng = np.random.default_rng(0)
    base = rng.uniform(5.0, 30.0, 40)
    ids = list(range(1, 41))

    def held(delta):
        rich = dict(zip(ids, base - delta, strict=True))
        simple = dict(zip(ids, base, strict=True))
        return HeldOut(
            {"FULL_OPENCV": sum(rich.values()), "OPENCV_FISHEYE": sum(simple.values())},
            {"FULL_OPENCV": rich, "OPENCV_FISHEYE": simple},
        )

    z = rng.normal(0.0, 2.0, 40)
    noisy = z - z.mean() + 0.05  # a total gain of 2 px^2 buried in per-image noise of 2 px^2
    m, rec = choose_by_held_out(fits, held(noisy))
    assert rec["lowest"] == "FULL_OPENCV" and m == "OPENCV_FISHEYE"
    se = rec["standard_errors_px2"]["OPENCV_FISHEYE"]
    assert se == pytest.approx(np.sqrt(40) * np.std(noisy, ddof=1)) and noisy.sum() < se
    consistent = 0.5 + rng.normal(0.0, 0.05, 40)  # every image better by ~0.5 px^2
    m, rec = choose_by_held_out(fits, held(consistent))
    assert m == rec["lowest"] == "FULL_OPENCV"

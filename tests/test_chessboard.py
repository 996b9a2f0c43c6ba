"""Real chessboard photo sets -> COLMAP models (radsfm.datasets.chessboard), and `localize` on them.

Data: ../shared/data/ros-fisheye-chessboard (24 mono views of an 8x6 board through a ~110 degree
fisheye, OpenCV fisheye reference calibration in mono/ost.yaml) and
../shared/data/opencv-stereo-chessboard (13 + 13 views of a 9x6 board through a regular lens).
Skipped with a reason when a data folder or OpenCV is absent. Nothing is copied into the repository:
every model is written under pytest's tmp_path.

What the localisation tests assert, and why these thresholds (see the report of the issue-3 session
for the numbers behind them):

* Registration, every view: localised, >= 46 of the 48 corners inliers, median reprojection error
  of the written camera < 1 px (corner noise is ~0.5 px RMS). This is the issue's target (24/24;
  COLMAP's P4Pf registers none).
* Accuracy is asserted only where ONE planar view determines it. A single view of a plane with
  unknown focal length AND unknown distortion is degenerate when the plane is close to
  fronto-parallel (paper 001, Sec. 4.3: f, t3 and the distortion trade off; the perspective
  gradient that remains is then explained by a wrong tilt, so the rotation error grows with the
  focal error). On this set half of the views are like that: the Cramer-Rao bound of f from one view
  (reference KB camera, pose + f + 2 distortion params free, 0.35 px per-axis noise) is 20-120 %
  for left-0000/0001 (tilt 3 deg) and > 5 % for 13 of the 24 views, and even the TRUE lens model
  (OPENCV_FISHEYE fitted by least squares to a single view, started at the reference) ends 11 deg /
  f x60000 off on left-0000, 7 deg / +258 % on left-0001, 1.7 deg / +23 % on left-0017. No
  per-image method can meet 1 deg / 3 % on those views, so the per-view accuracy test uses the
  views that are tilted >= 30 deg and close (board centre <= 12 squares away): left-0003, 0004,
  0005, 0007, 0008, whose f bound is 0.5-0.6 %. There: rotation < 1 deg, focal error < 5 %
  (3 % is out of reach on left-0003 even for the true lens model fitted to that view alone: +4.1 to
  +5.0 %, i.e. a bias of the corners, not noise), 8 % for D(2,0), whose k1 k2 polynomial does not
  describe this lens (SOURCE.md: 1.54 px RMS for a joint k1 k2 calibration vs 0.50 for KB4).
* Over all 24 views: the median focal length is within 3 % of the reference (5 % for D(2,0)).
* Degeneracy detection (localize's degenerate / warnings / focal_rel_std): the face-on views
  left-0000 and left-0001 are flagged (estimated plane-normal-to-axis angle 10-13 deg, below
  fronto_parallel_deg 15, f std 9-19 % or undetermined), the five views above are not (f std
  0.4-1.3 %); with on_degenerate: reject the flagged views keep their input pose and camera.
* The regular lens (opencv-stereo-chessboard) is well conditioned in every view (tilt 15-41 deg,
  board filling the image): 13/13 per side with rotation < 1 deg and focal error < 3 % per view.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pycolmap
import pytest
import yaml

from radsfm.config import LocalizeConfig
from radsfm.datasets.chessboard import (
    OPENCV_MISSING,
    ChessboardError,
    board_points,
    chessboard_model,
    detect_chessboard,
    list_images,
    write_and_verify,
)
from radsfm.io.colmap import read_model
from radsfm.localize import localize

from .conftest import SHARED_DATA

REPO = Path(__file__).resolve().parents[1]
FISHEYE = SHARED_DATA / "ros-fisheye-chessboard"
STEREO = SHARED_DATA / "opencv-stereo-chessboard"

# (id, config, focal tolerance on the well-conditioned views, tolerance of the median focal).
FISHEYE_CONFIGS = [
    ("default", LocalizeConfig(cameras="per-image"), 0.05, 0.03),
    ("D(2,0)", LocalizeConfig(cameras="per-image", distortion="D(2,0)"), 0.08, 0.05),
    ("D(3,0)", LocalizeConfig(cameras="per-image", distortion="D(3,0)"), 0.05, 0.03),
    ("U(0,1)", LocalizeConfig(cameras="per-image", distortion="U(0,1)"), 0.05, 0.03),
    ("U(0,2)", LocalizeConfig(cameras="per-image", distortion="U(0,2)"), 0.05, 0.03),
    ("U(0,3)", LocalizeConfig(cameras="per-image", distortion="U(0,3)"), 0.05, 0.03),
]
STEREO_CONFIGS = [(name, cfg) for name, cfg, _, _ in FISHEYE_CONFIGS]
# Nearly face-on views (tilt ~3 deg: f, depth and distortion trade off) and the views tilted
# >= 30 deg at <= 12 squares (single-view f bound 0.5-0.6 %).
FACE_ON = ["left-0000.png", "left-0001.png"]
STRONGLY_TILTED = [
    "left-0003.png",
    "left-0004.png",
    "left-0005.png",
    "left-0007.png",
    "left-0008.png",
]


def _cv2():
    return pytest.importorskip("cv2", reason="OpenCV (opencv-python-headless) is not installed")


def _data(folder: Path) -> Path:
    if not folder.is_dir():
        pytest.skip(f"chessboard data not found at {folder}")
    return folder


def rotation_error_deg(R: np.ndarray, R_ref: np.ndarray) -> float:
    c = np.clip((np.trace(R @ R_ref.T) - 1) / 2, -1.0, 1.0)
    return float(np.degrees(np.arccos(c)))


def reprojection_errors(rec: pycolmap.Reconstruction) -> np.ndarray:
    """Every observation's error through the model's own camera and pose (px)."""
    errs = []
    for im in rec.images.values():
        cam = rec.cameras[im.camera_id]
        P = im.cam_from_world().matrix()
        obs = [(p.xy, rec.points3D[p.point3D_id].xyz) for p in im.points2D if p.has_point3D()]
        x = np.array([o[0] for o in obs])
        X = np.array([o[1] for o in obs])
        uv = np.asarray(cam.img_from_cam(np.ascontiguousarray(X @ P[:, :3].T + P[:, 3])))
        errs.append(np.linalg.norm(uv - x, axis=1))
    return np.concatenate(errs)


def check_localized(result, rec_ref, f_ref, min_inliers, max_median_px):
    """Per-view table (name -> rotation error, relative focal error) after the registration
    assertions shared by both data sets."""
    stats = result.stats
    failed = {r["name"]: r["reason"] for r in stats["images"] if not r["localized"]}
    assert not failed, f"not localised: {failed}"
    assert stats["images_localized"] == stats["images_selected"] == rec_ref.num_reg_images()
    ref = {im.name: im.cam_from_world().matrix() for im in rec_ref.images.values()}
    table = {}
    for r in stats["images"]:
        assert r["inliers"] >= min_inliers, (r["name"], r["inliers"], r["matches"])
        med = r["reprojection_error_after_px"]["median"]
        assert med < max_median_px, (r["name"], med)
        R = np.asarray(r["cam_from_world"]["R"])
        table[r["name"]] = (rotation_error_deg(R, ref[r["name"]][:, :3]), r["f"] / f_ref - 1)
    return table


def _fmt(table, names=None):
    names = sorted(table) if names is None else names
    return "; ".join(f"{n}: {table[n][0]:.2f} deg, f {100 * table[n][1]:+.1f} %" for n in names)


# --- library: no data needed ------------------------------------------------------------------


def test_board_points_follow_opencv_order():
    P = board_points((8, 6), 0.5)
    assert P.shape == (48, 3)
    assert np.all(P[:, 2] == 0)
    np.testing.assert_allclose(P[:3], [[0, 0, 0], [0.5, 0, 0], [1.0, 0, 0]])
    np.testing.assert_allclose(P[8], [0, 0.5, 0])  # second row starts after 8 corners
    with pytest.raises(ChessboardError, match="square_size"):
        board_points((8, 6), 0.0)
    with pytest.raises(ChessboardError, match="pattern"):
        board_points((1, 6))


def test_missing_opencv_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "cv2", None)  # import cv2 -> ImportError
    with pytest.raises(ChessboardError) as e:
        detect_chessboard([tmp_path / "a.png"])
    assert str(e.value) == OPENCV_MISSING
    assert "pip install opencv-python-headless" in OPENCV_MISSING


def test_bad_inputs(tmp_path):
    with pytest.raises(ChessboardError, match="does not exist"):
        list_images(tmp_path / "nope")
    with pytest.raises(ChessboardError, match="no image"):
        list_images(tmp_path)
    with pytest.raises(ChessboardError, match="calibration must be"):
        chessboard_model(tmp_path, calibration="pinhole")
    with pytest.raises(ChessboardError, match="OPENCV_FISHEYE"):
        chessboard_model(tmp_path, calibration="fisheye", camera_model="RADIAL")


# --- the fisheye set --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fisheye_ref():
    """(fx, fy, cx, cy) of mono/ost.yaml in OpenCV's pixel convention, and k1..k4."""
    d = yaml.safe_load((_data(FISHEYE) / "mono" / "ost.yaml").read_text())
    K = np.array(d["camera_matrix"]["data"]).reshape(3, 3)
    return np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]]), np.array(
        d["distortion_coefficients"]["data"]
    )


@pytest.fixture(scope="module")
def fisheye_model(tmp_path_factory):
    """The converted model, written and read back (radsfm.io.colmap.read_model), and its info."""
    _cv2()
    mono = _data(FISHEYE) / "mono"
    rec, info = chessboard_model(mono, (8, 6))
    path = tmp_path_factory.mktemp("fisheye") / "model"
    write_and_verify(rec, path)
    return read_model(path), info


def test_detect_fisheye_board_in_24_of_24():
    cv2 = _cv2()
    paths = list_images(_data(FISHEYE) / "mono")
    assert len(paths) == 24
    det = detect_chessboard(paths, (8, 6))
    missing = [n for n, c in det.items() if c is None]
    assert not missing, f"board not found in {missing}"
    for c in det.values():
        assert c.shape == (48, 2)
        assert np.all((c > 0) & (c < [800, 503]))
    # COLMAP convention: OpenCV's refined corners + 0.5.
    gray = cv2.imread(str(paths[0]), cv2.IMREAD_GRAYSCALE)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, raw = cv2.findChessboardCorners(gray, (8, 6), flags)
    assert ok
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    raw = cv2.cornerSubPix(gray, raw, (5, 5), (-1, -1), crit).reshape(-1, 2)
    np.testing.assert_allclose(det[paths[0].name] - raw, 0.5, atol=1e-9)


def test_fisheye_model_reads_back(fisheye_model, fisheye_ref):
    model, info = fisheye_model
    rec = model.reconstruction
    assert info["images_with_board"] == 24 and not info["images_without_board"]
    assert rec.num_cameras() == 1 and rec.num_reg_images() == 24 and rec.num_points3D() == 48
    cam = next(iter(rec.cameras.values()))
    assert cam.model_name == "OPENCV_FISHEYE" and (cam.width, cam.height) == (800, 503)
    for im in rec.images.values():
        assert im.has_pose and len(im.points2D) == 48
        assert all(p.has_point3D() for p in im.points2D)
    board = np.array([p.xyz for p in rec.points3D.values()])
    assert np.all(board[:, 2] == 0)
    assert all(p.track.length() == 24 for p in rec.points3D.values())
    # Reprojection error of the model read back, through pycolmap's OPENCV_FISHEYE camera: the
    # OpenCV calibration's RMS (SOURCE.md: 0.496 px), i.e. OpenCV fisheye == COLMAP
    # OPENCV_FISHEYE and the +0.5 convention applied to corners and principal point alike.
    e = reprojection_errors(rec)
    rms = float(np.sqrt(np.mean(e**2)))
    assert rms < 0.6, rms
    assert abs(rms - info["opencv_rms_px"]) < 1e-3, (rms, info["opencv_rms_px"])
    assert abs(rms - 0.496) < 0.05
    # Intrinsics vs the ROS calibrator's ost.yaml (another tool, same images).
    K_ref, k_ref = fisheye_ref
    fx, fy, cx, cy = cam.params[:4]
    np.testing.assert_allclose([fx, fy], K_ref[:2], rtol=0.005)
    np.testing.assert_allclose([cx, cy], K_ref[2:] + 0.5, atol=1.0)
    np.testing.assert_allclose(cam.params[4:], k_ref, atol=0.005)


@pytest.mark.parametrize(
    "cfg, f_tol_good, f_tol_median",
    [pytest.param(c, a, b, id=n) for n, c, a, b in FISHEYE_CONFIGS],
)
def test_localize_fisheye_24_of_24(fisheye_model, fisheye_ref, cfg, f_tol_good, f_tol_median):
    model, _ = fisheye_model
    rec = model.reconstruction
    K_ref, _ = fisheye_ref
    f_ref = float(np.mean(K_ref[:2]))  # 289.72 px
    result = localize(model, cfg)
    table = check_localized(result, rec, f_ref, min_inliers=46, max_median_px=1.0)
    assert len(table) == 24

    # The views one planar view determines (tilted >= 30 deg, board <= 12 squares away).
    good = []
    for im in rec.images.values():
        P = im.cam_from_world().matrix()
        tilt = np.degrees(np.arccos(abs(P[2, 2])))  # board normal vs optical axis
        if tilt >= 30 and np.linalg.norm(P[:, 3]) <= 12:
            good.append(im.name)
    good.sort()
    assert len(good) >= 5, good
    bad = [n for n in good if not (table[n][0] < 1.0 and abs(table[n][1]) < f_tol_good)]
    assert not bad, f"well-conditioned views off: {_fmt(table, bad)} (all: {_fmt(table)})"

    f_median = float(np.median([1 + v[1] for v in table.values()]) * f_ref)
    assert abs(f_median / f_ref - 1) < f_tol_median, (f_median, _fmt(table))

    # Degenerate views (paper 001 Sec. 4.3): the face-on ones are flagged (kept by default, with
    # a warning), the strongly tilted ones are not.
    by_name = {r["name"]: r for r in result.stats["images"]}
    flags = {n: (r["plane_normal_to_axis_deg"], r["focal_rel_std"]) for n, r in by_name.items()}
    for n in FACE_ON:
        assert by_name[n]["degenerate"] and by_name[n]["warnings"], (n, flags[n])
        assert by_name[n]["planar_scene"]
    for n in STRONGLY_TILTED:
        assert not by_name[n]["degenerate"], (n, by_name[n]["warnings"])
        assert by_name[n]["focal_rel_std"] < 0.02, (n, flags[n])
    assert result.stats["images_degenerate"] == sum(r["degenerate"] for r in by_name.values())


def test_localize_fisheye_reject_degenerate(fisheye_model):
    """on_degenerate: reject leaves the face-on views with their input pose and camera."""
    model, _ = fisheye_model
    rec = model.reconstruction
    result = localize(model, LocalizeConfig(cameras="per-image", on_degenerate="reject"))
    by_name = {r["name"]: r for r in result.stats["images"]}
    out = result.reconstruction
    ids = {im.name: i for i, im in rec.images.items()}
    for n in FACE_ON:
        r = by_name[n]
        assert not r["localized"] and r["reason"].startswith("degenerate: "), r["reason"]
        i = ids[n]
        assert out.images[i].camera_id == rec.images[i].camera_id
        assert np.array_equal(
            out.images[i].cam_from_world().matrix(), rec.images[i].cam_from_world().matrix()
        )
    for n in STRONGLY_TILTED:
        assert by_name[n]["localized"], by_name[n]["reason"]
        assert out.images[ids[n]].camera_id != rec.images[ids[n]].camera_id
    rejected = sum(not r["localized"] for r in by_name.values())
    assert result.stats["images_failed_by_reason"] == {"degenerate": rejected}


def test_chessboard_to_colmap_script(tmp_path, capsys):
    _cv2()
    mono = _data(FISHEYE) / "mono"
    spec = importlib.util.spec_from_file_location(
        "chessboard_to_colmap", REPO / "data-scripts" / "chessboard_to_colmap.py"
    )
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "model"
    assert script.main([str(mono), str(out), "--pattern", "8x6", "--square-size", "0.039"]) == 0
    assert "24/24 images" in capsys.readouterr().out
    rec = read_model(out).reconstruction
    assert rec.num_reg_images() == 24 and rec.num_points3D() == 48
    assert np.isclose(max(p.xyz[0] for p in rec.points3D.values()), 7 * 0.039)
    # Refuses to overwrite; one-line errors.
    before = sorted(p.name for p in out.iterdir())
    assert script.main([str(mono), str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "exists" in err and "\n" not in err
    assert sorted(p.name for p in out.iterdir()) == before
    assert script.main([str(tmp_path / "nope"), str(tmp_path / "m2")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err
    assert not (tmp_path / "m2").exists()


# --- the regular-lens stereo set --------------------------------------------------------------


@pytest.fixture(scope="module", params=["left", "right"])
def stereo_model(request, tmp_path_factory):
    _cv2()
    rec, info = chessboard_model(
        _data(STEREO),
        (9, 6),
        0.025,
        calibration="opencv",
        camera_model="OPENCV",
        glob=f"{request.param}*.jpg",
    )
    path = tmp_path_factory.mktemp(f"stereo_{request.param}") / "model"
    write_and_verify(rec, path)
    return read_model(path), info


def test_stereo_model(stereo_model):
    model, info = stereo_model
    rec = model.reconstruction
    assert info["images_with_board"] == 13 and rec.num_points3D() == 54
    cam = next(iter(rec.cameras.values()))
    assert cam.model_name == "OPENCV"
    rms = float(np.sqrt(np.mean(reprojection_errors(rec) ** 2)))
    assert rms < 0.5, rms  # SOURCE.md: 0.41 / 0.46 px (k1 k2 p1 p2 k3, larger sub-pixel window)
    assert 525 < cam.params[0] < 545 and -0.32 < cam.params[4] < -0.25  # f ~536, k1 ~ -0.28


@pytest.mark.parametrize("cfg", [pytest.param(c, id=n) for n, c in STEREO_CONFIGS])
def test_localize_stereo_13_of_13(stereo_model, cfg):
    model, _ = stereo_model
    rec = model.reconstruction
    cam = next(iter(rec.cameras.values()))
    f_ref = float(np.sqrt(cam.params[0] * cam.params[1]))
    result = localize(model, cfg)
    table = check_localized(result, rec, f_ref, min_inliers=52, max_median_px=1.0)
    assert len(table) == 13
    bad = [n for n, (rot, df) in table.items() if not (rot < 1.0 and abs(df) < 0.03)]
    assert not bad, _fmt(table, bad)


def _rotation_errors(out, ref) -> list[float]:
    """Per image of ``out``, its rotation error (deg) against ``ref``'s (OpenCV's calibration)."""
    return [
        rotation_error_deg(im.cam_from_world().rotation.matrix(),
                           ref.images[i].cam_from_world().rotation.matrix())
        for i, im in out.images.items()
    ]  # fmt: skip


def _coverage_grid(rec) -> np.ndarray:
    """40 x 30 pixels over the bounding box of every detected corner (the calibration's
    coverage: the dense-grid error is taken there)."""
    corners = np.vstack([np.array([p.xy for p in im.points2D]) for im in rec.images.values()])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 40), np.linspace(lo[1], hi[1], 30))
    return np.column_stack([gx.ravel(), gy.ravel()])


def test_localize_fisheye_shared_camera_matches_the_joint_calibration(fisheye_model):
    """Issue 13's target: the 24 views together determine what face-on views alone cannot. With
    the default ``cameras: shared`` the one camera written must agree with the joint OpenCV
    calibration of the same corners: 24/24, median rotation error <= 0.5 deg, f within 2%, dense
    grid (over the corners' coverage) <= 2 px; per-image stays as it was (worse)."""
    from radsfm.bench.localize_shared import grid_error_px

    model, _ = fisheye_model
    rec = model.reconstruction
    truth = rec.cameras[1]
    f_ref = float(np.mean(truth.params[:2]))
    grid = _coverage_grid(rec)
    res = localize(model, LocalizeConfig(plots=False))
    out = res.reconstruction
    assert res.stats["images_localized"] == 24
    assert {int(im.camera_id) for im in out.images.values()} == {1}
    cam = out.cameras[1]
    rot = _rotation_errors(out, rec)
    assert np.median(rot) <= 0.5, rot
    f = float(np.mean([cam.params[i] for i in cam.focal_length_idxs()]))
    assert abs(f / f_ref - 1) <= 0.02, (f, f_ref)
    assert grid_error_px(cam, truth, grid) <= 2.0
    per_image = localize(model, LocalizeConfig(cameras="per-image", plots=False))
    worst = max(
        grid_error_px(per_image.reconstruction.cameras[int(im.camera_id)], truth, grid)
        for im in per_image.reconstruction.images.values()
    )
    assert worst > grid_error_px(cam, truth, grid)


def test_refine_recovers_the_opencv_calibration_from_a_guessed_pinhole(fisheye_model):
    """Issue 15's chessboard target. From the corners with ONE SIMPLE_PINHOLE camera at a guessed
    focal length (``calibration="none"``) and nothing chosen by the user (``camera_model:
    auto``), ``radsfm refine`` with the board's points fixed must recover OpenCV's fisheye
    calibration of the same corners: every view on the one camera, f within 1%, dense grid over
    the corners' coverage <= 1 px, median rotation within 0.3 deg. The model is chosen by the
    held-out error over views (``localize.model_choice``): in-sample, FULL_OPENCV won by a hair
    and imaged the border view worse."""
    from radsfm.bench.localize_shared import grid_error_px
    from radsfm.config import Config, RefineConfig
    from radsfm.io.colmap import Model
    from radsfm.refine import refine

    model, _ = fisheye_model
    ref = model.reconstruction
    truth = ref.cameras[1]
    guess, _ = chessboard_model(_data(FISHEYE) / "mono", (8, 6), calibration="none")
    assert guess.cameras[1].model_name == "SIMPLE_PINHOLE"
    cfg = Config(refine=RefineConfig(plots=False, fix_points=True, seed=0))
    res = refine(Model.from_reconstruction(guess), cfg)
    out = res.reconstruction
    assert {int(im.camera_id) for im in out.images.values() if im.has_pose} == {1}
    assert out.num_reg_images() == 24
    cam = out.cameras[1]
    f = float(np.mean([cam.params[i] for i in cam.focal_length_idxs()]))
    f_ref = float(np.mean(truth.params[:2]))
    assert abs(f / f_ref - 1) <= 0.01, (f, f_ref)
    grid = _coverage_grid(ref)
    assert grid_error_px(cam, truth, grid) <= 1.0, cam
    rot = _rotation_errors(out, ref)
    assert np.median(rot) <= 0.3, rot

"""Tests of radsfm.synthetic and of the COLMAP re-triangulation baseline."""

from __future__ import annotations

import dataclasses

import numpy as np
import pycolmap
import pytest

from radsfm.baselines import colmap_retriangulate
from radsfm.synthetic import (
    DEFAULT_DISTORTION,
    SyntheticModel,
    SyntheticOptions,
    make_synthetic_model,
)

W = H = 3000


def _observations(model: SyntheticModel):
    """Per image: (image, observed xy, true xyz of the observed points, point ids, idxs)."""
    rec = model.reconstruction
    out = []
    for _image_id, image in rec.images.items():
        idxs = [k for k, p in enumerate(image.points2D) if p.has_point3D()]
        xy = np.array([image.points2D[k].xy for k in idxs])
        pids = [image.points2D[k].point3D_id for k in idxs]
        xyz = np.array([model.points3D_true[p] for p in pids])
        out.append((image, xy, xyz, pids, idxs))
    return out


def _reproject_true(model: SyntheticModel, image, xyz: np.ndarray) -> np.ndarray:
    pose = image.cam_from_world()
    cam_pts = xyz @ pose.rotation.matrix().T + pose.translation
    return model.true_cameras[image.camera_id].img_from_cam(np.ascontiguousarray(cam_pts))


@pytest.fixture(scope="module")
def noisy_model() -> SyntheticModel:
    return make_synthetic_model(SyntheticOptions(num_points=2000, noise_px=1.0, seed=1))


@pytest.fixture(scope="module")
def exact_model() -> SyntheticModel:
    return make_synthetic_model(SyntheticOptions(num_points=1000, noise_px=0.0, seed=2))


def test_residuals_have_noise_level(noisy_model):
    res = []
    for image, xy, xyz, _, _ in _observations(noisy_model):
        res.append(xy - _reproject_true(noisy_model, image, xyz))
    res = np.concatenate(res)
    assert res.shape[0] > 10_000
    # ~17k observations: the std estimate is good to ~0.5%; the few
    # observations dropped because noise pushed them out of the image do not
    # bias it measurably.
    assert abs(res.std(axis=0) - 1.0).max() < 0.03
    assert abs(res.mean(axis=0)).max() < 0.03
    assert np.abs(res).max() < 7.0  # Gaussian, no outliers


def test_noise_free_reprojection_is_exact(exact_model):
    for image, xy, xyz, _, _ in _observations(exact_model):
        assert np.abs(xy - _reproject_true(exact_model, image, xyz)).max() < 1e-6


@pytest.mark.parametrize("camera_model", sorted(DEFAULT_DISTORTION))
def test_all_camera_models(camera_model):
    model = make_synthetic_model(
        SyntheticOptions(camera_model=camera_model, num_points=300, num_images=4, noise_px=0.0)
    )
    rec = model.reconstruction
    assert rec.num_points3D() > 200
    assert rec.cameras[1].model_name == camera_model
    for image, xy, xyz, _, _ in _observations(model):
        assert np.abs(xy - _reproject_true(model, image, xyz)).max() < 1e-6


def test_points_reach_the_border(noisy_model):
    margin = 0.1 * W
    ref = noisy_model.reconstruction.images[1]
    xy = np.array([p.xy for p in ref.points2D])
    near_edge = np.minimum.reduce([xy[:, 0], xy[:, 1], W - xy[:, 0], H - xy[:, 1]]) < margin
    # Uniform pixels in the reference image: 1 - 0.8^2 = 36% in the outer 10%
    # band (a bit less: a point must also be seen by a second image).
    assert near_edge.mean() > 0.25
    in_corner = (np.minimum(xy[:, 0], W - xy[:, 0]) < margin) & (
        np.minimum(xy[:, 1], H - xy[:, 1]) < margin
    )
    assert in_corner.sum() > 10
    # The other images see the border too.
    for _image, xy, _, _, _ in _observations(noisy_model)[1:]:
        d = np.minimum.reduce([xy[:, 0], xy[:, 1], W - xy[:, 0], H - xy[:, 1]])
        assert (d < margin).mean() > 0.05


def test_tracks_and_ground_truth_consistency(noisy_model):
    rec = noisy_model.reconstruction
    assert rec.num_points3D() == len(noisy_model.points3D_true)
    assert set(rec.point3D_ids()) == set(noisy_model.points3D_true)
    for point3D_id, point3D in rec.points3D.items():
        elements = point3D.track.elements
        assert len(elements) >= 2
        assert len({e.image_id for e in elements}) == len(elements)
        for e in elements:
            assert rec.images[e.image_id].points2D[e.point2D_idx].point3D_id == point3D_id
        # point_init_noise = 0: the written xyz is the truth
        np.testing.assert_array_equal(point3D.xyz, noisy_model.points3D_true[point3D_id])
    # every image and frame is registered, with exact poses
    assert rec.num_reg_images() == rec.num_images() == 10
    assert rec.num_frames() == 10 and rec.num_rigs() == 1 and rec.num_cameras() == 1
    for image_id, image in rec.images.items():
        np.testing.assert_array_equal(
            image.cam_from_world().matrix(), noisy_model.cams_from_world[image_id].matrix()
        )
    np.testing.assert_allclose(rec.images[1].cam_from_world().matrix(), np.eye(3, 4))


def test_written_camera_distortion_error():
    opts = SyntheticOptions(num_points=300, num_images=3, distortion_error=0.05)
    model = make_synthetic_model(opts)
    true = model.true_cameras[1]
    written = model.reconstruction.cameras[1]
    assert true.params[3] == pytest.approx(-0.3)
    assert written.params[3] / true.params[3] in (pytest.approx(1.05), pytest.approx(0.95))
    np.testing.assert_array_equal(written.params[:3], true.params[:3])

    opts = dataclasses.replace(opts, camera_model="OPENCV_FISHEYE", distortion_error=0.1)
    model = make_synthetic_model(opts)
    ratio = np.array(model.reconstruction.cameras[1].params[4:]) / np.array(
        model.true_cameras[1].params[4:]
    )
    np.testing.assert_allclose(np.abs(ratio - 1.0), 0.1, atol=1e-12)


def test_outliers_and_point_noise():
    opts = SyntheticOptions(num_points=1000, noise_px=0.5, outlier_ratio=0.1, point_init_noise=0.05)
    model = make_synthetic_model(opts)
    rec = model.reconstruction
    num_obs = rec.compute_num_observations()
    assert len(model.outlier_observations) == round(0.1 * num_obs)
    out_res, in_res = [], []
    for image, xy, xyz, _, idxs in _observations(model):
        err = np.linalg.norm(xy - _reproject_true(model, image, xyz), axis=1)
        is_out = np.array([(image.image_id, k) in model.outlier_observations for k in idxs])
        out_res.append(err[is_out])
        in_res.append(err[~is_out])
    out_res, in_res = np.concatenate(out_res), np.concatenate(in_res)
    assert in_res.max() < 0.5 * 7
    assert np.median(out_res) > 100  # uniform random pixels
    d = np.array([p.xyz - model.points3D_true[i] for i, p in rec.points3D.items()])
    assert abs(d.std() - 0.05) < 0.005


def test_per_image_cameras():
    opts = SyntheticOptions(num_points=300, num_images=5, shared_camera=False)
    model = make_synthetic_model(opts)
    rec = model.reconstruction
    assert rec.num_cameras() == rec.num_rigs() == 5
    assert set(model.true_cameras) == set(rec.cameras)
    for image_id, image in rec.images.items():
        assert image.camera_id == image_id


def test_seeded():
    a = make_synthetic_model(SyntheticOptions(num_points=300, num_images=4, seed=7))
    b = make_synthetic_model(SyntheticOptions(num_points=300, num_images=4, seed=7))
    c = make_synthetic_model(SyntheticOptions(num_points=300, num_images=4, seed=8))
    xa = np.array([p.xy for p in a.reconstruction.images[2].points2D])
    xb = np.array([p.xy for p in b.reconstruction.images[2].points2D])
    np.testing.assert_array_equal(xa, xb)
    assert a.reconstruction.num_points3D() == b.reconstruction.num_points3D()
    assert not np.array_equal(a.points3D_true[1], c.points3D_true[1])


@pytest.mark.parametrize("fmt", ["binary", "text"])
def test_write_read_round_trip(noisy_model, tmp_path, fmt):
    rec = noisy_model.reconstruction
    getattr(rec, f"write_{fmt}")(tmp_path)
    back = pycolmap.Reconstruction(tmp_path)
    assert back.num_cameras() == rec.num_cameras()
    assert back.num_rigs() == rec.num_rigs()
    assert back.num_frames() == rec.num_frames()
    assert back.num_reg_images() == rec.num_reg_images()
    assert back.num_points3D() == rec.num_points3D()
    assert back.compute_num_observations() == rec.compute_num_observations()
    assert back.compute_mean_reprojection_error() == pytest.approx(
        rec.compute_mean_reprojection_error(), rel=1e-6
    )
    np.testing.assert_allclose(back.cameras[1].params, rec.cameras[1].params)
    for image_id, image in rec.images.items():
        np.testing.assert_allclose(
            back.images[image_id].cam_from_world().matrix(),
            image.cam_from_world().matrix(),
            atol=1e-9,
        )


# --- COLMAP re-triangulation baseline ------------------------------------------


def _predicted_covariances(model: SyntheticModel, sigma: float) -> dict[int, np.ndarray]:
    """First-order (Cramer-Rao) covariance of each point from its observations.

    With exact poses and intrinsics and Gaussian pixel noise ``sigma``, the ML
    estimate of a point (what a converged point-only BA returns) has, to first
    order, covariance ``sigma^2 (J^T J)^-1`` with J the stacked 2x3 Jacobians of
    the projections through the TRUE camera (finite differences here).
    """
    info = {pid: np.zeros((3, 3)) for pid in model.points3D_true}
    for image, _, xyz, pids, _ in _observations(model):
        pose = image.cam_from_world()
        R, t = pose.rotation.matrix(), pose.translation
        cam = model.true_cameras[image.camera_id]
        h = 1e-6 * np.linalg.norm(xyz, axis=1, keepdims=True)
        J = np.empty((xyz.shape[0], 2, 3))
        for k in range(3):
            d = np.zeros(3)
            d[k] = 1.0
            up = cam.img_from_cam(np.ascontiguousarray((xyz + h * d) @ R.T + t))
            dn = cam.img_from_cam(np.ascontiguousarray((xyz - h * d) @ R.T + t))
            J[:, :, k] = (up - dn) / (2 * h)
        JtJ = np.einsum("nik,nil->nkl", J, J)
        for pid, m in zip(pids, JtJ, strict=False):
            info[pid] += m
    return {pid: sigma**2 * np.linalg.inv(m) for pid, m in info.items()}


def test_colmap_retriangulate_reaches_noise_level():
    sigma = 1.0
    model = make_synthetic_model(
        SyntheticOptions(
            num_points=1500, num_images=8, noise_px=sigma, distortion_error=0.0, seed=3
        )
    )
    rec = model.reconstruction
    poses_before = {i: img.cam_from_world().matrix().copy() for i, img in rec.images.items()}
    params_before = {i: np.array(c.params) for i, c in rec.cameras.items()}
    num_points_before = rec.num_points3D()

    new, stats = colmap_retriangulate(rec, max_error_px=4.0, min_tri_angle_deg=1.5, refine=True)

    # the input is untouched, the BA moved neither poses nor intrinsics (COLMAP
    # re-normalises the quaternions of constant poses too: 1e-16 changes)
    assert rec.num_points3D() == num_points_before
    for image_id, image in new.images.items():
        np.testing.assert_allclose(
            image.cam_from_world().matrix(), poses_before[image_id], rtol=0, atol=1e-12
        )
    for camera_id, camera in new.cameras.items():
        np.testing.assert_array_equal(np.array(camera.params), params_before[camera_id])

    assert stats["points_in"] == num_points_before
    assert stats["points_out"] == new.num_points3D()
    assert stats["num_failed_tracks"] == len(stats["failed_tracks"])
    assert stats["ba_summary"]["usable"]
    for key in ("time_estimate_triangulation", "time_bundle_adjustment", "time_total"):
        assert stats[key] >= 0
    # With the correct camera and 1 px noise, almost every track survives
    # (failures: tracks whose triangulation angle is below 1.5 deg).
    assert new.num_points3D() > 0.95 * num_points_before
    assert 0.9 < new.compute_mean_reprojection_error() < 1.4  # ~ sigma * sqrt(pi/2)

    # 3D error against the truth, normalised by the predicted (Cramer-Rao)
    # standard deviation sqrt(trace(Sigma)). For an efficient estimator,
    # |e|^2 / trace(Sigma) is distributed between chi2_1 (elongated covariance,
    # median 0.455) and chi2_3 / 3 (isotropic, median 0.79), so the median of
    # |e| / sqrt(trace(Sigma)) lies in [0.67, 0.89] (measured: 0.67..0.73 over
    # seeds, the covariances are elongated in depth); we allow [0.55, 0.95].
    cov = _predicted_covariances(model, sigma)
    ratios, errors, dists = [], [], []
    for pid, point3D in new.points3D.items():
        e = point3D.xyz - model.points3D_true[pid]
        ratios.append(np.linalg.norm(e) / np.sqrt(np.trace(cov[pid])))
        errors.append(np.linalg.norm(e))
        dists.append(np.linalg.norm(model.points3D_true[pid]))
    ratios = np.array(ratios)
    assert 0.55 < np.median(ratios) < 0.95
    assert np.percentile(ratios, 99) < 5.0
    # and in plain numbers: 1 px at f = 1300 is ~0.8 mrad, the scene is 2..20
    # units deep with triangulation angles of ~5..40 deg -> relative errors of
    # the order of 0.1..1 %.
    assert np.median(np.array(errors) / np.array(dists)) < 0.005


def test_colmap_retriangulate_without_refine_and_wrong_distortion():
    model = make_synthetic_model(
        SyntheticOptions(num_points=500, num_images=6, noise_px=1.0, distortion_error=0.05, seed=4)
    )
    new_ba, stats_ba = colmap_retriangulate(model.reconstruction, refine=True)
    new_no, stats_no = colmap_retriangulate(model.reconstruction, refine=False)
    assert stats_no["ba_summary"] is None
    assert stats_no["time_bundle_adjustment"] < 0.01
    # A 5% error on k costs observations at the border (> 4 px there).
    assert stats_ba["observations_out"] < 0.97 * stats_ba["observations_in"]
    assert new_no.num_points3D() > 0
    # The angular-residual mode (IncrementalTriangulator::Create, 2 deg) keeps
    # the wrongly-undistorted border observations in RANSAC; the post-BA 4 px
    # filter then removes them.
    new_ang, stats_ang = colmap_retriangulate(model.reconstruction, residual="angular")
    key = "num_ransac_outlier_observations"
    assert stats_ang[key] < stats_ba[key]
    assert stats_ang["num_filtered_observations"] > stats_ba["num_filtered_observations"]
    assert new_ang.num_points3D() > 0

"""Known-rotation SfM after the bundle adjustment: an unregistered image resected on the adjusted
points (``resect``), and the final readmission of the observations within max_error
(``finish.filter_and_readmit``), against the ground truth and an independent projection."""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest

from radsfm.config import KnownRotationConfig
from radsfm.io.colmap import Model, detach_observations, extract_arrays
from radsfm.known_rotation import problem_from_model
from radsfm.known_rotation.finish import filter_and_readmit
from radsfm.known_rotation.resect import radial_translation, resect_images
from radsfm.known_rotation.writing import unregister
from radsfm.synthetic import SyntheticOptions, make_synthetic_model

CONFIG = KnownRotationConfig(max_error=4.0, plots=False)


@pytest.fixture(scope="module")
def scene():
    """12 images, one RADIAL camera each (true cameras written: no distortion error), 300
    points, 0.5 px noise."""
    opts = SyntheticOptions(num_images=12, num_points=300, width=1600, height=1200, focal=900.0,
                            camera_model="RADIAL", noise_px=0.5, distortion_error=0.0,
                            shared_camera=False, seed=3)  # fmt: skip
    return make_synthetic_model(opts)


def _image_error(rec, image_id, xyz_by_point, xy):
    """Pixel error of observations (point ids, pixels) in one image by pycolmap's projection."""
    im = rec.images[image_id]
    out = []
    for pid, x in zip(xyz_by_point, xy, strict=True):
        Xc = im.cam_from_world() * rec.points3D[pid].xyz if rec.exists_point3D(pid) else None
        p = im.camera.img_from_cam(Xc) if Xc is not None and Xc[2] > 0 else None
        out.append(np.inf if p is None else float(np.linalg.norm(np.asarray(p) - x)))
    return np.array(out)


def test_radial_translation_recovers_t12_with_outliers():
    rng = np.random.default_rng(0)
    a = rng.normal(size=3)
    a /= np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    R = np.eye(3) + np.sin(0.3) * K + (1 - np.cos(0.3)) * K @ K
    t = np.array([0.4, -0.2, 6.0])
    X = rng.uniform(-2, 2, (200, 3))
    Y = X @ R.T + t
    x = 800.0 * Y[:, :2] / Y[:, 2:3] * (1 - 0.1 * (Y[:, :2] ** 2).sum(1, keepdims=True) / 36)
    x += rng.normal(size=x.shape) * 0.5
    bad = rng.random(200) < 0.2
    x[bad] = rng.uniform(-700, 700, (int(bad.sum()), 2))
    t12, inl = radial_translation(R, X, x, 4.0, seed=0)
    # t12 is the radial pose up to the scale of the points: here the points are the truth.
    assert np.allclose(t12, t[:2], atol=0.02)
    # Every good observation is an inlier; a random pixel only when it lands near its line.
    assert inl[~bad].mean() > 0.97
    v = X[bad] @ R[:2].T + t12
    cross = np.abs(x[bad, 0] * v[:, 1] - x[bad, 1] * v[:, 0]) / np.linalg.norm(v, axis=1)
    assert np.array_equal(inl[bad], (cross <= 4.0) & (np.einsum("na,na->n", x[bad], v) > 0))


def _inputs(scene):
    """The scene's model, its arrays and its known-rotation problem (what resect_images takes)."""
    model = Model.from_reconstruction(scene.reconstruction)
    views, tracks = extract_arrays(model)
    return scene.reconstruction, views, tracks, problem_from_model(model)


def test_unregistered_image_is_resected_on_the_points(scene):
    rec0, views, tracks, problem = _inputs(scene)
    iid = int(views.image_ids[5])
    rec = pycolmap.Reconstruction(rec0)
    for pid, X in scene.points3D_true.items():  # the adjusted points: here the truth
        rec.points3D[pid].xyz = X
    drop = tracks.obs_image_ids == iid
    keep = detach_observations(rec, tracks, np.ones(tracks.num_tracks, bool),
                               np.ones(len(drop), bool), drop)  # fmt: skip
    assert keep.all()
    unregister(rec, {iid})
    assert not rec.images[iid].has_pose
    why = "upgrade_ill_posed (no valid solution)"
    records = [{"image_id": int(i), "solved": True, "upgraded": False, "registered": False,
                "reason": why} for i in views.image_ids]  # fmt: skip
    done = resect_images(rec, rec0, views.image_ids, tracks.point3D_ids, problem, [iid],
                         records, CONFIG)  # fmt: skip
    assert done == [iid]
    im, truth = rec.images[iid], rec0.images[iid]
    assert im.has_pose
    # The input rotation, bit for bit; the centre and the focal length of the truth.
    assert np.array_equal(im.cam_from_world().rotation.quat, truth.cam_from_world().rotation.quat)
    spread = np.std(np.array(list(scene.points3D_true.values())), axis=0).mean()
    assert np.linalg.norm(im.projection_center() - truth.projection_center()) < 0.01 * spread
    f_true = scene.true_cameras[truth.camera_id].mean_focal_length()
    assert abs(im.camera.mean_focal_length() - f_true) < 0.01 * f_true
    rec_i = records[5]
    assert rec_i["registered"] and rec_i["upgraded"] and rec_i["reason"] is None
    assert rec_i["resected_on_adjusted_points"]


def test_resection_refuses_an_image_without_enough_points(scene):
    rec0, views, tracks, problem = _inputs(scene)
    iid = int(views.image_ids[2])
    rec = pycolmap.Reconstruction(rec0)
    # Every point this image sees is deleted: nothing to resect it on.
    owner = np.repeat(np.arange(tracks.num_tracks), tracks.track_lengths)
    seen = np.unique(tracks.point3D_ids[owner[tracks.obs_image_ids == iid]])
    for pid in seen:
        rec.delete_point3D(int(pid))
    unregister(rec, {iid})
    records = [{"image_id": int(i), "registered": False} for i in views.image_ids]
    assert resect_images(rec, rec0, views.image_ids, tracks.point3D_ids, problem, [iid], records,
                         CONFIG) == []  # fmt: skip
    assert not rec.images[iid].has_pose
    assert "too few" in records[2]["resection"]


def test_readmitted_observations_are_exactly_those_within_max_error(scene):
    rec0 = pycolmap.Reconstruction(scene.reconstruction)
    _, tracks0 = extract_arrays(Model.from_reconstruction(rec0))
    rng = np.random.default_rng(1)
    M = len(tracks0.obs_image_ids)
    # A third of the observations moved by 1-10 px: some stay within max_error, some not.
    moved = rng.random(M) < 0.3
    shift = rng.normal(size=(M, 2))
    shift *= (rng.uniform(1, 10, M) / np.linalg.norm(shift, axis=1))[:, None]
    for o in np.flatnonzero(moved):
        im = rec0.images[int(tracks0.obs_image_ids[o])]
        p2d = im.points2D[int(tracks0.obs_point2D_idxs[o])]
        p2d.xy = np.asarray(p2d.xy) + shift[o]
    model = Model.from_reconstruction(rec0)
    views, tracks = extract_arrays(model)
    problem = problem_from_model(model)
    owner = np.repeat(np.arange(tracks.num_tracks), tracks.track_lengths)
    # An independent per-observation error (pycolmap's projection of the unchanged model).
    err = np.full(M, np.nan)
    for iid in views.image_ids:
        m = np.flatnonzero(tracks.obs_image_ids == iid)
        pids = [int(tracks.point3D_ids[owner[o]]) for o in m]
        err[m] = _image_error(rec0, int(iid), pids, problem.obs_xy[m])
    # Detach 15% of the observations (their points keep >= 2).
    drop = rng.random(M) < 0.15
    drop &= np.bincount(owner[~drop], minlength=tracks.num_tracks)[owner] >= 2
    rec = pycolmap.Reconstruction(rec0)
    keep_point = detach_observations(rec, tracks, np.ones(tracks.num_tracks, bool),
                                     np.ones(M, bool), drop)  # fmt: skip
    assert keep_point.all()
    keep_obs = ~drop
    stats: dict = {"points": {}}
    _, kept, _, errors = filter_and_readmit(
        rec, tracks, views.image_ids, problem, keep_point, keep_obs, keep_obs.copy(), CONFIG,
        stats, [],
    )  # fmt: skip
    within = err <= CONFIG.max_error
    # Attached ones above max_error are filtered, detached ones within it readmitted: exactly,
    # on the points that keep >= 2 attached observations within it (the others are deleted by
    # the filter and may come back re-triangulated, at another position).
    stays = np.bincount(owner[~drop & within], minlength=tracks.num_tracks)[owner] >= 2
    assert stays.mean() > 0.9
    assert np.array_equal(kept[stays], within[stays])
    readmitted = kept & drop
    assert 0 < readmitted.sum() < drop.sum()
    assert stats["observations_filtered_after_ba"] == int((~drop & ~within).sum()) > 0
    # Readmitted to the points kept; the deleted ones' observations come back with them.
    counts = stats["points"]["final_readmission"]
    assert counts["observations_readmitted"] == int((readmitted & stays).sum())
    assert counts["points_added"] == len(np.unique(owner[kept & ~stays]))
    assert np.allclose(errors[kept & stays], err[kept & stays], atol=1e-6)
    assert np.nanmax(errors[kept]) <= CONFIG.max_error
    assert sum(p.track.length() for p in rec.points3D.values()) == int(kept.sum())

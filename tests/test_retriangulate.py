"""The multi-view track triangulator and `retriangulate` on synthetic models with ground truth,
against COLMAP's way (estimate_triangulation + point-only Ceres BA) on the same input."""

from pathlib import Path

import numpy as np
import pycolmap
import pytest

from radsfm.baselines.colmap_triangulation import colmap_retriangulate
from radsfm.config import RetriangulateConfig
from radsfm.io.colmap import Model, extract_arrays, read_model
from radsfm.retriangulate import retriangulate
from radsfm.synthetic import SyntheticOptions, make_synthetic_model
from tests.helpers import correct, intersect_rays

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _errors(rec, gt, ids):
    return np.array([np.linalg.norm(rec.points3D[p].xyz - gt[p]) for p in ids])


def _common(*recs):
    ids = set(recs[0].points3D.keys())
    for r in recs[1:]:
        ids &= set(r.points3D.keys())
    return sorted(ids)


@pytest.mark.parametrize(
    "camera_model,distortion_error",
    [
        ("SIMPLE_DIVISION", 0.05),
        ("SIMPLE_DIVISION", 0.0),
        ("OPENCV", 0.05),
        ("OPENCV_FISHEYE", 0.05),
    ],
)
def test_3d_error_no_worse_than_colmap(camera_model, distortion_error):
    """GoPro-like protocol of paper 000 Sec. 3 (3000 x 3000, f = 1300, strong distortion, depths
    2-20, 1 px noise, 5% error on the distortion)."""
    s = make_synthetic_model(
        SyntheticOptions(
            num_images=8,
            num_points=1500,
            camera_model=camera_model,
            noise_px=1.0,
            distortion_error=distortion_error,
            point_init_noise=0.2,
            seed=3,
        )
    )
    ours = retriangulate(Model.from_reconstruction(s.reconstruction), RetriangulateConfig())
    colmap, _ = colmap_retriangulate(s.reconstruction, max_error_px=4.0, min_tri_angle_deg=1.5)
    ids = _common(ours.reconstruction, colmap)
    assert len(ids) > 0.9 * min(ours.reconstruction.num_points3D(), colmap.num_points3D())
    e_ours = _errors(ours.reconstruction, s.points3D_true, ids)
    e_colmap = _errors(colmap, s.points3D_true, ids)
    assert np.median(e_ours) <= 1.02 * np.median(e_colmap)
    assert np.mean(e_ours) <= 1.05 * np.mean(e_colmap)
    # And we keep about as many points.
    assert ours.reconstruction.num_points3D() >= 0.97 * colmap.num_points3D()
    # The input poses and cameras are untouched.
    for i, im in s.reconstruction.images.items():
        np.testing.assert_array_equal(
            ours.reconstruction.images[i].cam_from_world().matrix(), im.cam_from_world().matrix()
        )
    st = ours.stats
    assert st["itd"]["calls"] > 0 and st["itd"]["not_converged"] <= 0.001 * st["itd"]["calls"]


def test_outliers_are_detached():
    s = make_synthetic_model(
        SyntheticOptions(
            num_images=8,
            num_points=1000,
            noise_px=0.5,
            distortion_error=0.0,
            outlier_ratio=0.1,
            seed=5,
        )
    )
    res = retriangulate(Model.from_reconstruction(s.reconstruction), RetriangulateConfig())
    tr = res.tracks
    pairs = set(zip(tr.obs_image_ids.tolist(), tr.obs_point2D_idxs.tolist(), strict=True))
    is_outlier = np.array([p in s.outlier_observations for p in pairs_list(tr)])
    assert is_outlier.sum() > 0.05 * len(is_outlier)
    owner = np.repeat(np.arange(tr.num_tracks), tr.track_lengths)
    kept_track = res.status[owner] == 0
    detached = ~res.keep_obs & kept_track
    # Outliers on kept tracks are detached (recall) and few inliers are (precision).
    recall = np.sum(detached & is_outlier) / np.sum(is_outlier & kept_track)
    precision = np.sum(detached & is_outlier) / max(np.sum(detached), 1)
    assert recall > 0.97 and precision > 0.95, (recall, precision)
    assert res.stats["observations_detached"] == int(detached.sum())
    # Removing them from the model: no kept observation is an outlier of more than max_error.
    assert np.nanmax(res.errors_after[res.keep_obs]) < 4.0
    assert len(pairs) == len(tr.obs_image_ids)


def pairs_list(tr):
    return list(zip(tr.obs_image_ids.tolist(), tr.obs_point2D_idxs.tolist(), strict=True))


def test_threads_and_seed_give_identical_results():
    s = make_synthetic_model(
        SyntheticOptions(num_images=12, num_points=600, seed=2, outlier_ratio=0.05)
    )
    model = Model.from_reconstruction(s.reconstruction)
    # max_pairs small so that long tracks are sampled (seeded per track).
    a = retriangulate(model, RetriangulateConfig(threads=1, max_pairs=5, seed=7))
    b = retriangulate(model, RetriangulateConfig(threads=2, max_pairs=5, seed=7))
    np.testing.assert_array_equal(a.xyz, b.xyz)
    np.testing.assert_array_equal(a.keep_obs, b.keep_obs)


def test_no_refine_two_view_tracks_are_exactly_itd():
    """With two images every track has two views: --no-refine returns ITD's two-view optimum."""
    s = make_synthetic_model(
        SyntheticOptions(num_images=2, num_points=400, noise_px=1.0, distortion_error=0.05, seed=4)
    )
    model = Model.from_reconstruction(s.reconstruction)
    res = retriangulate(model, RetriangulateConfig(refine=False, max_error=50.0, min_tri_angle=0.0))
    views, tr = extract_arrays(model)
    assert np.all(tr.track_lengths == 2)
    i0, i1 = tr.obs_image_index[0::2], tr.obs_image_index[1::2]
    assert np.all(i0 != i1)
    ok = res.status == 0
    assert ok.mean() > 0.99
    # Recompute ITD independently of the track code for pairs in the order (image 0, image 1).
    cam = s.reconstruction.cameras[1]
    R0, t0, R1, t1 = views.R[0], views.t[0], views.R[1], views.t[1]
    Rr = R1 @ R0.T
    tr_ = t1 - Rr @ t0
    skew = np.array([[0, -tr_[2], tr_[1]], [tr_[2], 0, -tr_[0]], [-tr_[1], tr_[0], 0]])
    E = (skew @ Rr).T
    first = np.where(i0 == 0, 0, 1)
    xy = tr.obs_xy.reshape(-1, 2, 2)
    a = xy[np.arange(len(xy)), first]
    b = xy[np.arange(len(xy)), 1 - first]
    r = correct(cam, cam, E, a, b)
    X_cam0 = intersect_rays(Rr, tr_, r["ray1"], r["ray2"])
    X = (X_cam0 - t0) @ R0  # world = R0^T (X_cam0 - t0)
    np.testing.assert_allclose(res.xyz[ok], X[ok], rtol=1e-9, atol=1e-9)


def test_degenerate_geometry_is_counted_not_lost():
    """Zero baseline (two images at one centre), and tracks whose points are behind the cameras."""
    s = make_synthetic_model(SyntheticOptions(num_images=3, num_points=200, seed=6))
    rec = s.reconstruction
    ids = sorted(rec.images.keys())
    # Put image 2 at image 1's centre with the same orientation: pairs (1, 2) have zero angle.
    pose = rec.images[ids[0]].cam_from_world()
    rec.frames[rec.images[ids[1]].frame_id].rig_from_world = pose
    res = retriangulate(Model.from_reconstruction(rec), RetriangulateConfig(min_tri_angle=1.0))
    st = res.stats
    assert st["hypotheses_rejected_angle"] > 0
    assert st["tracks_in"] == st["points_out"] + st["tracks_failed"]
    assert sum(st["tracks_failed_by_reason"].values()) == st["tracks_failed"]
    # Points observed only in the two coincident images cannot be triangulated.
    tr = res.tracks
    img_sets = [
        set(tr.obs_image_ids[tr.offsets[k] : tr.offsets[k + 1]].tolist())
        for k in range(tr.num_tracks)
    ]
    only_coincident = np.array([s_ <= {ids[0], ids[1]} for s_ in img_sets])
    if only_coincident.any():
        assert np.all(res.status[only_coincident] != 0)


@pytest.mark.skipif(
    not (SHARED / "hloc-sacre-coeur" / "colmap_sfm").is_dir(),
    reason="../shared/data/hloc-sacre-coeur is not available",
)
def test_real_model_sacre_coeur():
    model = read_model(SHARED / "hloc-sacre-coeur" / "colmap_sfm")
    res = retriangulate(model, RetriangulateConfig())
    st = res.stats
    before = st["reprojection_error_before_kept_px"]
    after = st["reprojection_error_after_px"]
    # COLMAP's own model is bundle adjusted: with poses and cameras fixed, re-triangulating each
    # point at its distorted-image optimum cannot increase its error.
    assert st["points_out"] >= 0.95 * st["tracks_in"]
    assert after["mean"] <= before["mean"] * 1.001
    assert after["median"] <= before["median"] * 1.001
    # Points barely move (the input points are already optimal up to COLMAP's BA tolerance).
    kept = res.status == 0
    moved = np.linalg.norm(res.xyz[kept] - res.tracks.xyz[kept], axis=1)
    scale = np.median(np.linalg.norm(res.tracks.xyz[kept] - res.tracks.xyz[kept].mean(0), axis=1))
    assert np.median(moved) < 1e-3 * scale
    out = pycolmap.Reconstruction(res.reconstruction)
    assert out.num_points3D() == st["points_out"]


@pytest.mark.skipif(
    not (SHARED / "libmv-tears-of-steel" / "colmap_converted" / "problem_01").is_dir(),
    reason="../shared/data/libmv-tears-of-steel is not available",
)
def test_real_video_model_long_tracks():
    """Tears of Steel (libmv): ~200 observations per track from a slowly moving camera, so pairs
    are sampled and many are below the angle threshold. Tracks that fail must really be below it
    with the input's own point; kept points must not reproject worse than the input."""
    model = read_model(SHARED / "libmv-tears-of-steel" / "colmap_converted" / "problem_01")
    res = retriangulate(model, RetriangulateConfig(min_tri_angle=1.5))
    st = res.stats
    assert st["points_out"] >= 0.8 * st["tracks_in"]
    b, a = st["reprojection_error_before_kept_px"], st["reprojection_error_after_px"]
    assert a["mean"] <= b["mean"] * 1.001
    rec = model.reconstruction
    for k in np.flatnonzero(res.status != 0):
        assert res.status[k] == 4  # small angle
        p = rec.points3D[int(res.tracks.point3D_ids[k])]
        C = np.array([rec.images[e.image_id].projection_center() for e in p.track.elements])
        v = p.xyz - C
        v /= np.linalg.norm(v, axis=1)[:, None]
        assert np.degrees(np.arccos(np.clip(v @ v.T, -1, 1).min())) < 1.5


@pytest.mark.parametrize("num_images", [6, 14])
def test_outlier_free_tracks_stop_at_the_first_pair_that_explains_them(num_images):
    """Adaptive stop for every track (LO-RANSAC, N = 0 for an inlier ratio of 1): on a model with
    no outliers and its true distortion, almost every track takes one pair hypothesis, short
    tracks (all pairs) and long ones (sampled, where min_pairs no longer applies once a refined
    point has every observation as inlier) alike, and each point is the optimum COLMAP's way
    reaches on the same observations."""
    from radsfm.io.colmap import Model

    synth = make_synthetic_model(
        SyntheticOptions(num_images=num_images, num_points=400, noise_px=0.5, outlier_ratio=0.0,
                         distortion_error=0.0, seed=4)
    )  # fmt: skip
    res = retriangulate(Model.from_reconstruction(synth.reconstruction),
                        RetriangulateConfig(plots=False, ply=False))  # fmt: skip
    tracks = res.stats["tracks_in"]
    assert res.stats["points_out"] >= 0.95 * tracks
    assert res.stats["hypotheses"] <= 1.1 * tracks
    gt = synth.points3D_true
    err = [np.linalg.norm(p.xyz - gt[i]) for i, p in res.reconstruction.points3D.items()]
    colmap, _ = colmap_retriangulate(pycolmap.Reconstruction(synth.reconstruction))
    ref = [np.linalg.norm(p.xyz - gt[i]) for i, p in colmap.points3D.items()]
    assert np.median(err) <= 1.05 * np.median(ref)
    ours = res.reconstruction
    same = [
        i for i in _common(ours, colmap)
        if ours.points3D[i].track.length() == colmap.points3D[i].track.length()
        == synth.reconstruction.points3D[i].track.length()
    ]  # fmt: skip
    assert len(same) >= 0.95 * tracks
    gap = [np.linalg.norm(ours.points3D[i].xyz - colmap.points3D[i].xyz) for i in same]
    assert np.max(gap) < 1e-6 * max(np.linalg.norm(gt[i]) for i in same)


def _model_content(path: Path) -> tuple[dict, dict, dict]:
    rec = pycolmap.Reconstruction(str(path))
    points = {
        pid: (
            tuple(np.round(p.xyz, 12)),
            tuple(p.color),
            round(p.error, 9),
            sorted((el.image_id, el.point2D_idx) for el in p.track.elements),
        )
        for pid, p in rec.points3D.items()
    }
    images = {
        iid: (
            im.name,
            im.camera_id,
            tuple(np.round(im.cam_from_world().matrix().ravel(), 12)),
            [(tuple(p.xy), p.point3D_id if p.has_point3D() else -1) for p in im.points2D],
        )
        for iid, im in rec.images.items()
    }
    cams = {cid: (c.model_name, tuple(c.params)) for cid, c in rec.cameras.items()}
    return points, images, cams


def test_bulk_binary_output_is_the_model_pycolmap_writes(tmp_path):
    """The CLI writes a binary model from the arrays (io.bulk_write: cameras / rigs / frames
    copied, images.bin relinked, points3D.bin assembled) instead of building a pycolmap model;
    read back, it holds exactly what pycolmap writes from the same result: points, colours,
    errors, tracks, every point2D's link, poses and cameras. Outliers and failed tracks make
    detached observations and deleted points."""
    from radsfm.retriangulate import main, write_outputs

    synth = make_synthetic_model(
        SyntheticOptions(num_images=6, num_points=400, outlier_ratio=0.05, seed=4)
    )
    rec = synth.reconstruction
    ids = sorted(rec.points3D)
    for pid in ids[:5]:  # failed tracks: every observation far off
        for el in rec.points3D[pid].track.elements:
            rec.images[el.image_id].points2D[el.point2D_idx].xy += 300.0
    src = tmp_path / "in"
    src.mkdir()
    rec.write_binary(str(src))
    cfg = RetriangulateConfig(plots=False, ply=False)
    result, _ = main(src, tmp_path / "bulk", cfg)
    assert result._reconstruction is None  # the CLI path built no pycolmap model
    assert result.stats["observations_detached"] > 0 and result.stats["tracks_failed"] > 0
    (tmp_path / "ref").mkdir()
    write_outputs(tmp_path / "ref", result, "txt", cfg)  # builds it, writes through pycolmap
    ref = pycolmap.Reconstruction(str(tmp_path / "ref"))
    (tmp_path / "ref_bin").mkdir()
    ref.write_binary(str(tmp_path / "ref_bin"))
    got, want = _model_content(tmp_path / "bulk"), _model_content(tmp_path / "ref_bin")
    assert got[0].keys() == want[0].keys() and len(got[0]) == result.stats["points_out"]
    for pid in want[0]:
        g, w = got[0][pid], want[0][pid]
        assert g[0] == w[0] and g[1] == w[1] and g[3] == w[3], pid
        assert g[2] == pytest.approx(w[2], rel=1e-9, abs=1e-9), pid  # mean error: same sum
    assert got[1] == want[1] and got[2] == want[2]
    for name in ("cameras.bin", "rigs.bin", "frames.bin"):
        assert (tmp_path / "bulk" / name).read_bytes() == (src / name).read_bytes()


def _refit(cams, poses, xy, X, iterations=15):
    """Gauss-Newton on the distorted reprojection error with numerical derivatives (pycolmap's
    projection): an independent refinement of one point on the given observations."""

    def residuals(P):
        return np.concatenate(
            [
                c.img_from_cam((R @ P + t)[None], False)[0] - x
                for c, (R, t), x in zip(cams, poses, xy, strict=True)
            ]
        )

    X = np.array(X, float)
    for _ in range(iterations):
        r = residuals(X)
        h = 1e-6 * max(1.0, np.linalg.norm(X))
        J = np.stack([(residuals(X + h * np.eye(3)[k]) - r) / h for k in range(3)], axis=1)
        X = X - np.linalg.lstsq(J, r, rcond=None)[0]
    return X, np.linalg.norm(residuals(X).reshape(-1, 2), axis=1)


def test_a_single_near_miss_never_makes_a_better_consistent_set():
    """Bistable inlier sets: on a clean model (1 px noise, true distortion) the final inlier set of
    a point is not one observation short of a larger consistent set that is also the better robust
    fit. For every point with exactly one detached observation just above max_error
    (< 2 max_error), refitting independently on its inliers plus that observation either leaves
    some error of that set at or above max_error, or does not lower the truncated (MSAC) cost
    sum min(e^2, max_error^2) over the whole track."""
    synth = make_synthetic_model(
        SyntheticOptions(num_images=10, num_points=3000, noise_px=1.0, outlier_ratio=0.0,
                         distortion_error=0.0, point_init_noise=0.05, seed=0)
    )  # fmt: skip
    rec = synth.reconstruction
    res = retriangulate(Model.from_reconstruction(rec), RetriangulateConfig(plots=False, ply=False))
    thr = RetriangulateConfig().max_error
    tr, views = res.tracks, res.views
    cams = [rec.cameras[int(views.camera_ids[c])] for c in views.image_camera]
    checked = consistent = 0
    for k in np.flatnonzero(res.status == 0):
        o = np.arange(tr.offsets[k], tr.offsets[k + 1])
        img = tr.obs_image_index[o]
        poses = [(views.R[i], views.t[i]) for i in img]
        xy = tr.obs_xy[o]
        c = [cams[i] for i in img]
        _, e = _refit(c, poses, xy, res.xyz[k], iterations=0)  # errors at the point found
        near = ~res.keep_obs[o] & (e >= thr) & (e < 2 * thr)
        if near.sum() != 1:
            continue
        use = res.keep_obs[o] | near
        sel = np.flatnonzero(use)
        X2, e2 = _refit([c[j] for j in sel], [poses[j] for j in sel], xy[use], res.xyz[k])
        checked += 1
        if e2.max() >= thr - 1e-6:
            continue
        consistent += 1
        _, e_all = _refit(c, poses, xy, X2, iterations=0)
        msac = np.minimum(e**2, thr**2).sum()
        msac2 = np.minimum(e_all**2, thr**2).sum()
        assert msac2 >= msac * (1 - 1e-6), (int(tr.point3D_ids[k]), msac, msac2)
    assert checked >= 3  # the case occurs on this model (radsfm kept the smaller set before)
    assert consistent >= 1  # and a consistent larger set that is the worse robust fit too

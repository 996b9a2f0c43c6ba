"""The track triangulator's inner loops: the per-view projector (camera model resolved once, exact
Jacobians) against the camera module, and the counters of the work done per track."""

from __future__ import annotations

import numpy as np
import pytest

from radsfm import _core
from radsfm import cameras as rc
from radsfm.config import RetriangulateConfig
from radsfm.retriangulate import core_options
from tests.test_cameras import ALL_MODELS, cameras_for, ground_truth


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def _views(cams, R, t):
    params = np.zeros((len(cams), 16))
    for k, c in enumerate(cams):
        params[k, : len(c.params)] = c.params
    return _core.ViewSet(
        np.array([rc.model_id_of(c) for c in cams], np.int32),
        np.array([c.width for c in cams], np.int32),
        np.array([c.height for c in cams], np.int32),
        params,
        np.arange(len(cams), dtype=np.int32),
        np.ascontiguousarray(R),
        np.ascontiguousarray(t),
    )


@pytest.mark.parametrize("name", ALL_MODELS)
def test_view_projector_matches_the_camera_module(name):
    """ViewSet.project (the inner loops' projector) gives img_from_cam's pixels and its exact
    Jacobian chained with the rotation, for every model (division: hand-derived on the point)."""
    rng = np.random.default_rng(ALL_MODELS.index(name))
    for cam in cameras_for(name):
        uv = ground_truth(cam, rng)[:300]
        z = rng.uniform(0.5, 20.0, len(uv))
        p_cam = np.c_[uv, np.ones(len(uv))] * z[:, None]
        R, t = _rotation(rng), rng.normal(size=3)
        X = (p_cam - t) @ R  # world points with R X + t = p_cam
        views = _views([cam], R[None], t[None])
        px, J, valid = views.project(0, np.ascontiguousarray(X))
        ref_px, ref_J, ref_valid = rc.img_from_cam_jacobian(cam, p_cam)
        ok = ref_valid.astype(bool)
        assert ok.mean() > 0.9
        assert np.array_equal(valid.astype(bool), ok)
        assert np.abs(px[ok] - ref_px[ok]).max() <= 1e-9 * np.abs(ref_px[ok]).max()
        JR = ref_J[ok] @ R
        rel = np.linalg.norm((J[ok] - JR).reshape(ok.sum(), -1), axis=1) / np.linalg.norm(
            JR.reshape(ok.sum(), -1), axis=1
        )
        assert rel.max() <= 1e-9, rel.max()
        assert np.isnan(px[~ok]).all()


def test_behind_the_camera_is_invalid():
    cam = cameras_for("SIMPLE_DIVISION")[0]
    views = _views([cam], np.eye(3)[None], np.zeros((1, 3)))
    px, J, valid = views.project(0, np.array([[0.0, 0.0, -1.0], [0.1, 0.0, 2.0]]))
    assert valid.tolist() == [0, 1]
    assert np.isnan(px[0]).all() and np.isfinite(J[1]).all()


def test_counters_of_the_work_per_track():
    """Outlier-free long tracks: the stopping rule asks for min_pairs hypotheses, each solved once
    (no group solved past the stop); one local optimisation per inlier set; counters consistent."""
    from radsfm.synthetic import SyntheticOptions, make_synthetic_model

    synth = make_synthetic_model(
        SyntheticOptions(num_images=12, num_points=300, noise_px=0.5, outlier_ratio=0.0, seed=3)
    )
    from radsfm.io.colmap import Model, extract_arrays

    v, tr = extract_arrays(Model(synth.reconstruction))
    opt = core_options(RetriangulateConfig())
    out = v.core().triangulate_tracks(
        tr.offsets, tr.obs_image_index, tr.obs_xy, 0, tr.num_tracks, opt
    )
    T = tr.num_tracks
    assert (out["status"] == 0).mean() > 0.95
    assert out["itd_calls"] <= out["hypotheses"] + 3 * T  # a group overshoots by < kGroup
    assert out["scored"] <= out["hypotheses"]
    assert T <= out["lo_runs"] <= out["scored"]
    assert out["final_refinements"] <= T
    assert out["lm_runs"] >= out["lo_runs"] + out["final_refinements"]
    assert out["lm_evaluations"] >= out["lm_runs"]


@pytest.mark.parametrize("solver", ["halley", "newton"])
def test_itd_lanes_do_not_depend_on_the_group_size(solver):
    """The lock-step ITD lanes (groups of 4, 2 and 1) give every pair the same bits whatever the
    group it is solved in: the track triangulator sizes its groups by the stopping rule."""
    from radsfm.synthetic.two_view import default_camera, make_two_view
    from radsfm.two_view import correct

    data = make_two_view(23, default_camera("SIMPLE_DIVISION"), noise_px=2.0, seed=5)
    full = correct(data.camera, data.camera, data.E12, data.px1, data.px2, lambda_solver=solver)
    for i in range(len(data.px1)):
        one = correct(
            data.camera,
            data.camera,
            data.E12,
            data.px1[i : i + 1],
            data.px2[i : i + 1],
            lambda_solver=solver,
        )
        for key in ("ray1", "ray2", "cost", "iterations", "status"):
            assert np.array_equal(one[key][0], full[key][i]), (i, key)

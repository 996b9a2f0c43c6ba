"""Pieces of ``radsfm bench known-rotation`` (paper 002 Table 1) against independent checks."""

from __future__ import annotations

import numpy as np

from radsfm.bench.known_rotation import evaluate, problem_from_geometry
from radsfm.config import KnownRotationConfig
from radsfm.pointclouds import similarity_registration
from radsfm.synthetic.known_rotation import make_scene


def test_similarity_registration_recovers_a_known_similarity_with_outliers():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(300, 3))
    th = 0.7
    Q = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1.0]])
    est = 3.0 * X @ Q.T + [1.0, -2.0, 0.5]  # est = s Q X + d, so ref = est mapped back
    est[:30] += rng.normal(size=(30, 3)) * 10
    r = similarity_registration(est, X)
    assert r.num_inliers == 270
    assert r.rms_inliers < 1e-9
    assert abs(np.linalg.det(r.transformation[:3, :3]) ** (1 / 3) - 1 / 3) < 1e-9
    d = np.linalg.norm(
        est[:30] @ r.transformation[:3, :3].T + r.transformation[:3, 3] - X[:30], axis=1
    )
    assert np.isclose(r.rms_all, np.sqrt(np.sum(d**2) / 300))


def test_radial_beats_pinhole_under_injected_distortion():
    problem, truth = make_scene(10, 150, seed=5)
    opts = KnownRotationConfig(max_error=4.0, tolerance=1e-2, max_outlier_rounds=0)
    rad = evaluate(problem, truth["X"], "radial", opts, 0)
    pin = evaluate(problem, truth["X"], "pinhole", opts, 0)
    assert rad["linf_px"] < 2.5  # 0.5 px noise
    assert pin["linf_px"] > 3 * rad["linf_px"]
    assert rad["rms_inliers"] < pin["rms_inliers"]


def test_problem_from_geometry_reprojects_the_model():
    from radsfm.synthetic import SyntheticOptions, make_synthetic_model

    rec = make_synthetic_model(SyntheticOptions(num_images=4, num_points=60, seed=2)).reconstruction
    problem, X = problem_from_geometry(rec, seed=0, noise=0.0)
    # An independent check of the injected pixels: radial residual of the truth is zero (the
    # distortion (18) is radial), and the cheirality sign holds.
    from radsfm.known_rotation import radial_residuals

    t = np.array([rec.images[int(i)].cam_from_world().translation for i in problem.image_ids])
    r = radial_residuals(problem.R, t, X, problem.obs_cam, problem.obs_point, problem.centred())
    assert problem.num_observations > 50
    assert np.max(r) < 1e-8


def test_scaling_rows_use_the_structured_solver_and_time_highs_on_the_same_lp():
    from radsfm.bench.known_rotation import scaling

    rows = scaling(quick=True, seed=0)
    assert [(r["scene"], r["cameras"]) for r in rows] == [
        ("cloud", 10),
        ("cloud", 20),
        ("ring", 60),
    ]
    for r in rows:
        assert r["lp_method"] == "structured"
        assert r["observations"] > 0 and r["lps"] >= 2
        assert r["radial_ba_iterations"] >= 1 and r["radial_ba_s"] > 0
        assert r["one_lp_structured_s"] > 0 and r["one_lp_highs_s"] > 0
        assert np.isclose(r["highs_ratio"], r["one_lp_highs_s"] / r["one_lp_structured_s"])
    # the cloud scenes are below the size where the core tries the sparse Schur complement
    assert [r["schur"] for r in rows[:2]] == ["dense", "dense"]

"""Preemptive verification and bounded LO in `_core.localize_radial` (robust/lo_ransac.h,
robust/estimators/absolute_pose_radial.cc; issue 13): the test never costs the true model on clean
data, results are seed-determined and thread-independent, accuracy against the ground truth at
7000 matches with 30% outliers (D(3,3), D(2,0)), and only a small fraction of the hypotheses is
scored on all the matches. No timing assertions."""

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np
import pytest

from radsfm import _core
from radsfm.bench import localize as bench
from radsfm.geometry import rotation_angle_deg

SCALE = 0.5 * math.hypot(bench.WIDTH, bench.HEIGHT)


def scene(code: str, matches: int, seed: int, outliers: float = 0.3, noise: float = 1.0):
    sizes = replace(bench.FULL, matches=matches, outlier_ratio=outliers, noise_px=noise)
    return bench.make_scene(np.random.default_rng((seed, matches)), code, sizes)


def run(sc, seed: int = 0, **options):
    o = _core.RansacOptions()
    o.seed = seed
    for k, v in options.items():
        setattr(o, k, v)
    return _core.localize_radial(sc.x, sc.X, sc.pp, SCALE, sc.code, options=o)


def errors(sc, r) -> tuple[float, float, float, float]:
    rot = rotation_angle_deg(r["R"], sc.R)
    foc = abs(r["f"] - sc.f) / sc.f
    grid = bench.grid_error_ours(sc, float(r["f"]), r["mu"], r["lambda"])
    recall = bench._recall(r["inliers"], sc.inlier)
    return rot, foc, grid, recall


def test_options_bound_and_checked():
    o = _core.RansacOptions()
    assert o.preemptive_points > 0 and o.lo_max_points > 0 and o.lo_max_runs >= 1
    for name in ("preemptive_points", "lo_max_points", "lo_max_runs"):
        bad = _core.RansacOptions()
        setattr(bad, name, -1)
        with pytest.raises(ValueError, match=name):
            bad.check()


@pytest.mark.parametrize("code", ["D20", "U01", "D33"])
def test_clean_data_true_model_never_preempted(code):
    """Noise- and outlier-free: every match is an inlier of the returned model, which is the
    truth; with the preemptive test and without it."""
    sc = scene(code, 1500, seed=1, outliers=0.0, noise=0.0)
    for points in (100, 0):
        r = run(sc, seed=2, preemptive_points=points)
        assert r["success"], r["message"]
        assert r["num_inliers"] == len(sc.x)
        rot, foc, grid, _ = errors(sc, r)
        assert rot < 1e-5 and foc < 1e-6 and grid < 1e-3, (code, points, rot, foc, grid)
        if points == 0:
            assert r["hypotheses_preempted"] == 0 and r["poses_rejected"] == 0


KEYS = ("f", "mu", "lambda", "num_inliers", "iterations", "lo_runs", "models_evaluated",
        "hypotheses_scored_full", "hypotheses_preempted", "poses", "best_score")  # fmt: skip


def test_same_seed_same_result_and_thread_safe():
    sc = scene("D33", 7000, seed=3)
    ref = run(sc, seed=11)
    with ThreadPoolExecutor(max_workers=2) as pool:
        again = list(pool.map(lambda _: run(sc, seed=11), range(2)))
    for r in again:
        for k in KEYS:
            assert r[k] == ref[k], k
        np.testing.assert_array_equal(r["R"], ref["R"])
        np.testing.assert_array_equal(r["inliers"], ref["inliers"])
    other = run(sc, seed=12)
    assert other["success"] and other["iterations"] > 0


@pytest.mark.parametrize(
    "code, rot_deg, focal_rel, grid_px",
    [("D20", 0.01, 1e-3, 0.1), ("D33", 0.02, 3e-3, 0.3)],
)
def test_accuracy_7000_matches_30_percent_outliers(code, rot_deg, focal_rel, grid_px):
    for seed in (4, 5):
        sc = scene(code, 7000, seed=seed)
        r = run(sc, seed=seed)
        assert r["success"], r["message"]
        rot, foc, grid, recall = errors(sc, r)
        assert rot < rot_deg and foc < focal_rel and grid < grid_px, (code, seed, rot, foc, grid)
        assert recall > 0.995, (code, seed, recall)
        # hardly any outlier accepted: the 12 px threshold around 1 px noise
        assert r["num_inliers"] < 1.01 * sc.inlier.sum()


@pytest.mark.parametrize("code", ["D20", "D33"])
def test_few_hypotheses_scored_on_all_matches(code):
    sc = scene(code, 7000, seed=6)
    r = run(sc, seed=6)
    assert r["success"]
    assert r["models_evaluated"] == r["hypotheses_scored_full"] + r["hypotheses_preempted"]
    # most 1D radial poses never reach the upgrade, and of the cameras few are fully scored
    assert r["poses_rejected"] > 0.5 * r["poses"]
    assert 1 <= r["hypotheses_scored_full"] < 0.2 * r["poses"]
    assert r["hypotheses_scored_full"] < 0.2 * r["iterations"]
    # without the preemptive test every generated camera is scored on all the matches
    off = run(sc, seed=6, preemptive_points=0)
    assert off["hypotheses_preempted"] == 0
    assert (
        off["hypotheses_scored_full"] == off["models_evaluated"] > 3 * r["hypotheses_scored_full"]
    )
    rot_on, foc_on, grid_on, _ = errors(sc, r)
    rot_off, foc_off, grid_off, _ = errors(sc, off)
    assert grid_on < 1.5 * grid_off + 0.02 and rot_on < 1.5 * rot_off + 0.002


def test_lo_bounded():
    sc = scene("D33", 3000, seed=7)
    r = run(sc, seed=7, lo_max_runs=1)
    assert r["success"]
    assert r["lo_runs"] <= _core.RansacOptions().lo_max_rounds  # one LO run of a few rounds
    none = run(sc, seed=7, lo_max_runs=0)
    assert none["success"] and none["lo_runs"] == 0 and none["lo_skipped"] >= 1
    rot, foc, grid, recall = errors(sc, none)  # the final refinement on all inliers remains
    assert rot < 0.05 and foc < 5e-3 and grid < 0.5 and recall > 0.99

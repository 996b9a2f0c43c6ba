"""Generic LO-RANSAC (radsfm/csrc/robust/lo_ransac.h) through the test-only 2D line-fit binding
`_testing.ransac_line_fit`: recovery with 50% outliers, the adaptive stopping rule
k = ceil(log(1 - confidence) / log(1 - w^s)) clamped to [min, max], determinism, LO switches and
option checks."""

import math

import numpy as np
import pytest

from radsfm import _core, _testing

THR = 0.05


def line_data(rng, n, inlier_ratio, noise=0.0, a=0.3, b=1.2):
    """Points on y = a x + b (plus noise), outliers uniform in the box but > 5 THR off the line."""
    ni = int(round(n * inlier_ratio))
    xs = rng.uniform(-5, 5, ni)
    inl = np.column_stack([xs, a * xs + b]) + rng.normal(size=(ni, 2)) * noise
    out = []
    while len(out) < n - ni:
        p = rng.uniform(-5, 5, 2) * np.array([1.0, 2.0]) + np.array([0.0, b])
        if abs(a * p[0] - p[1] + b) / math.hypot(a, 1) > 5 * THR:
            out.append(p)
    pts = np.vstack([inl, np.array(out).reshape(-1, 2)])
    perm = rng.permutation(n)
    mask = np.zeros(n, bool)
    mask[:ni] = True
    return pts[perm], mask[perm], (a, b)


def line_to_ab(line):
    la, lb, lc = line  # la x + lb y + lc = 0  ->  y = -(la x + lc) / lb
    return -la / lb, -lc / lb


def expected_iterations(w, s, conf, kmin, kmax):
    if w >= 1:
        k = 0
    else:
        k = math.ceil(math.log(1 - conf) / math.log(1 - w**s))
    return min(kmax, max(kmin, k))


def test_required_iterations_formula():
    for w in (0.1, 0.3, 0.5, 0.7, 0.9, 0.99):
        for s in (2, 5, 7):
            for conf in (0.99, 0.9999):
                got = _core.ransac_required_iterations(w, s, conf, 0, 10**9)
                assert got == expected_iterations(w, s, conf, 0, 10**9), (w, s, conf)
    # clamping and edge cases
    assert _core.ransac_required_iterations(0.5, 5, 0.9999, 100, 10000) == 291
    assert _core.ransac_required_iterations(0.9, 5, 0.9999, 100, 10000) == 100
    assert _core.ransac_required_iterations(0.01, 5, 0.9999, 100, 10000) == 10000
    assert _core.ransac_required_iterations(0.0, 5, 0.9999, 100, 10000) == 10000
    assert _core.ransac_required_iterations(1.0, 5, 0.9999, 100, 10000) == 100


def test_line_fit_50_percent_outliers():
    rng = np.random.default_rng(0)
    pts, mask, (a, b) = line_data(rng, 400, 0.5, noise=0.01)
    r = _testing.ransac_line_fit(pts, THR, seed=1)
    assert r["success"]
    ea, eb = line_to_ab(r["line"])
    assert abs(ea - a) < 5e-3 and abs(eb - b) < 5e-3
    assert np.hypot(*r["line"][:2]) == pytest.approx(1.0)
    # all outliers are > 5 THR away: the inlier set is recovered (noise 0.01 << THR)
    assert (r["inliers"] & mask).sum() >= 0.98 * mask.sum()
    assert not (r["inliers"] & ~mask).any()
    assert r["num_inliers"] == r["inliers"].sum()
    assert r["inlier_ratio"] == pytest.approx(r["num_inliers"] / len(pts))
    assert r["lo_runs"] >= 1 and r["models_evaluated"] >= r["iterations"] - 1


@pytest.mark.parametrize("w", [0.3, 0.5, 0.7])
def test_iteration_count_follows_adaptive_formula(w):
    """Noise-free inliers: the best model has exactly the true inliers, so the loop stops after
    k(w) iterations unless the first all-inlier sample came later (then k_found + 1)."""
    conf = 0.99
    exact = 0
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        pts, mask, _ = line_data(rng, 200, w)
        r = _testing.ransac_line_fit(pts, THR, seed=seed, min_iterations=0, confidence=conf)
        k = expected_iterations(mask.mean(), 2, conf, 0, 10000)
        assert r["num_inliers"] == mask.sum()
        assert r["iterations"] >= k
        exact += r["iterations"] == k
    assert exact >= 8  # P(first all-inlier sample after k) <= 1 - conf per run
    # min_iterations clamps from below, max_iterations from above
    rng = np.random.default_rng(7)
    pts, mask, _ = line_data(rng, 200, 0.7)
    assert _testing.ransac_line_fit(pts, THR, seed=0, min_iterations=500)["iterations"] == 500
    r = _testing.ransac_line_fit(pts, THR, seed=0, min_iterations=0, max_iterations=3)
    assert r["iterations"] <= 3


def test_same_seed_same_result():
    rng = np.random.default_rng(3)
    pts, _, _ = line_data(rng, 300, 0.4, noise=0.01)
    r1 = _testing.ransac_line_fit(pts, THR, seed=42, lo=False, final_refinement=False)
    r2 = _testing.ransac_line_fit(pts, THR, seed=42, lo=False, final_refinement=False)
    for key in ("iterations", "num_inliers", "models_evaluated", "best_score"):
        assert r1[key] == r2[key]
    np.testing.assert_array_equal(r1["line"], r2["line"])
    np.testing.assert_array_equal(r1["inliers"], r2["inliers"])
    # without LO, different seeds draw different minimal samples: different (unrefined) lines
    lines = {
        tuple(_testing.ransac_line_fit(pts, THR, seed=s, lo=False, final_refinement=False)["line"])
        for s in range(5)
    }
    assert len(lines) > 1


def test_lo_switches_and_improvement():
    rng = np.random.default_rng(5)
    pts, mask, (a, b) = line_data(rng, 300, 0.5, noise=0.015)
    plain = _testing.ransac_line_fit(pts, THR, seed=0, lo=False, final_refinement=False)
    assert plain["lo_runs"] == 0 and plain["refinements"] == 0
    final = _testing.ransac_line_fit(pts, THR, seed=0, lo=False, final_refinement=True)
    assert final["lo_runs"] == 0 and final["refinements"] >= 1
    full = _testing.ransac_line_fit(pts, THR, seed=0)
    assert full["lo_runs"] >= 1
    # LO / refinement only accept strictly better MSAC scores
    assert final["best_score"] <= plain["best_score"]
    assert full["best_score"] <= plain["best_score"]


def test_degenerate_and_invalid_options():
    # fewer points than the sample size: nothing found
    r = _testing.ransac_line_fit(np.zeros((1, 2)), THR)
    assert not r["success"] and r["num_inliers"] == 0
    # all points identical: every sample is degenerate, no model
    r = _testing.ransac_line_fit(np.ones((20, 2)), THR, max_iterations=50)
    assert not r["success"]
    pts = np.random.default_rng(0).normal(size=(20, 2))
    with pytest.raises(ValueError):
        _testing.ransac_line_fit(pts, THR, confidence=1.0)
    with pytest.raises(ValueError):
        _testing.ransac_line_fit(pts, -1.0)
    with pytest.raises(ValueError):
        _testing.ransac_line_fit(pts, THR, min_iterations=10, max_iterations=5)

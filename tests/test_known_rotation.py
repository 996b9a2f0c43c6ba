"""Known-rotation L-infinity SfM for 1D radial cameras (radsfm.known_rotation, paper 002 Sec. 4.4).

Synthetic scenes follow the paper's protocol: random rotations, distortion (18) with
(k1, k2, k3) = s (-1.5, 0.75, 0.5), s ~ U[0, 1] per image on normalised coordinates, 0.5 px noise.
"""

from __future__ import annotations

import highspy
import numpy as np
import pytest

from radsfm.config import KnownRotationConfig
from radsfm.geometry import umeyama
from radsfm.known_rotation import (
    KnownRotationError,
    KnownRotationProblem,
    feasibility_lp,
    problem_from_model,
    radial_residuals,
    solve_known_rotation,
)
from radsfm.synthetic.known_rotation import K_DIRECTION, distort_project, make_scene


def independent_feasible(problem: KnownRotationProblem, eps: float, obs=None) -> bool:
    """The sublevel set {max r <= eps} as a plain LP feasibility problem, built row by row from
    (16) with raw (unnormalised) centred pixels, free variables, dual simplex: an independent
    check of the module's LP (different scaling, no slack, no box, no dual)."""
    obs = np.arange(problem.num_observations) if obs is None else obs
    cams = np.unique(problem.obs_cam[obs])
    pts = np.unique(problem.obs_point[obs])
    ci = {int(c): k for k, c in enumerate(cams)}
    pj = {int(p): k for k, p in enumerate(pts)}
    ncol = 2 * len(cams) + 3 * len(pts)
    x_all = problem.centred()
    counts = np.bincount(problem.obs_point[obs])
    gauge = pj[int(np.argmax(counts))]
    rows_lo, rows_up, starts, idx, val = [], [], [0], [], []
    for o in obs:
        i, j = ci[int(problem.obs_cam[o])], pj[int(problem.obs_point[o])]
        x = x_all[o]
        xperp = np.array([x[1], -x[0]])
        Ri = problem.R[problem.obs_cam[o]][:2]
        cols = [2 * i, 2 * i + 1] + [2 * len(cams) + 3 * j + k for k in range(3)]

        def coeffs(g, Ri=Ri):
            return list(g) + list(g @ Ri)

        nx2 = x @ x
        constraints = [(coeffs(x), 1.0, highspy.kHighsInf)]  # v^T x >= 1
        if eps * eps < nx2:
            c = np.sqrt(eps * eps / (nx2 - eps * eps))
            for sgn in (1.0, -1.0):  # sgn v^T xperp - c v^T x <= 0
                constraints.append((coeffs(sgn * xperp - c * x), -highspy.kHighsInf, 0.0))
        for co, lo, up in constraints:
            idx += cols
            val += co
            starts.append(len(idx))
            rows_lo.append(lo)
            rows_up.append(up)
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("solver", "simplex")
    lower = np.full(ncol, -highspy.kHighsInf)
    upper = np.full(ncol, highspy.kHighsInf)
    g = 2 * len(cams) + 3 * gauge
    lower[g : g + 3] = upper[g : g + 3] = 0.0
    h.addCols(
        ncol,
        np.zeros(ncol),
        lower,
        upper,
        0,
        np.array([], np.int32),
        np.array([], np.int32),
        np.array([]),
    )
    h.addRows(
        len(rows_lo),
        np.array(rows_lo),
        np.array(rows_up),
        len(idx),
        np.array(starts[:-1], np.int32),
        np.array(idx, np.int32),
        np.array(val),
    )
    h.run()
    status = h.getModelStatus()
    if status == highspy.HighsModelStatus.kUnknown:
        # close to eps* the simplex can stop undecided on this unscaled LP: ask again without
        # presolve, then by the interior point method with crossover
        for opt, val in (("presolve", "off"), ("solver", "ipm")):
            h.setOptionValue(opt, val)
            h.setOptionValue("run_crossover", "on")
            h.clearSolver()
            h.run()
            status = h.getModelStatus()
            if status != highspy.HighsModelStatus.kUnknown:
                break
    assert status in (highspy.HighsModelStatus.kOptimal, highspy.HighsModelStatus.kInfeasible)
    return status == highspy.HighsModelStatus.kOptimal


@pytest.fixture(scope="module")
def clean():
    problem, truth = make_scene(15, 200, seed=1)
    result = solve_known_rotation(problem, KnownRotationConfig())
    return problem, truth, result


def test_lp_optimum_is_certified(clean):
    problem, _, result = clean
    tol = KnownRotationConfig().tolerance
    assert len(result.components) == 1 and result.num_lps < 25
    comp = result.components[0]
    assert comp.eps - comp.eps_lower <= tol
    # the returned solution's own max residual (recomputed here) is the reported optimum
    r = radial_residuals(
        problem.R, result.t, result.X, problem.obs_cam, problem.obs_point, problem.centred()
    )
    used = result.obs_used
    assert used.sum() == problem.num_observations  # nothing dropped, no outliers
    assert np.max(r[used]) <= result.eps + 1e-9
    assert 0.3 < result.eps < 3.0  # 0.5 px noise
    # independent check: no feasible point a tolerance below the certified lower bound,
    # feasible 2 tolerances above the optimum
    assert not independent_feasible(problem, comp.eps_lower - tol)
    assert independent_feasible(problem, result.eps + 2 * tol)
    # bisection record
    steps = comp.steps
    assert all(s.lp_time > 0 for s in steps)
    assert any(s.feasible for s in steps) and any(not s.feasible for s in steps)


def test_positions_and_points_match_truth_up_to_similarity(clean):
    problem, truth, result = clean
    s, Q, d = umeyama(truth["X"], result.X)
    # rotations are known: the gauge is a scale and a translation only
    assert np.allclose(Q, np.eye(3), atol=5e-3)
    X_aligned = s * truth["X"] @ Q.T + d
    spread = np.sqrt(((truth["X"] - truth["X"].mean(0)) ** 2).sum(1).mean())
    err = np.linalg.norm(result.X - X_aligned, axis=1) / (s * spread)
    assert np.median(err) < 0.01 and np.max(err) < 0.1
    # the observed translation components: t_est = s t_true[:2] - R[:2] d
    t_pred = s * truth["t"][:, :2] - np.einsum("iab,b->ia", truth["R"][:, :2], d)
    cam_scale = s * np.linalg.norm(truth["t"], axis=1).mean()
    assert np.max(np.linalg.norm(result.t - t_pred, axis=1)) / cam_scale < 0.02


def test_outliers_are_removed_and_rest_recovered():
    problem, truth = make_scene(15, 200, seed=2, outlier_frac=0.02)
    opts = KnownRotationConfig(max_error=4.0)
    result = solve_known_rotation(problem, opts)
    out = truth["outlier"]
    assert result.eps <= opts.max_error
    removed = np.zeros(problem.num_observations, bool)
    removed[result.outliers] = True
    # every removed observation is reported as (camera, point)
    assert np.array_equal(result.removed_pairs[:, 0], problem.obs_cam[result.outliers])
    assert np.array_equal(result.removed_pairs[:, 1], problem.obs_point[result.outliers])
    # outliers the L-infinity fit cannot explain are gone: those left fit within max_error
    left = out & result.obs_used
    assert np.all(result.residuals[left] <= opts.max_error + 1e-9)
    assert removed[out].mean() > 0.85
    assert removed[~out].mean() < 0.05
    ok = result.point_solved
    s, Q, d = umeyama(truth["X"][ok], result.X[ok])
    X_aligned = s * truth["X"][ok] @ Q.T + d
    spread = np.sqrt(((truth["X"] - truth["X"].mean(0)) ** 2).sum(1).mean())
    err = np.linalg.norm(result.X[ok] - X_aligned, axis=1) / (s * spread)
    assert ok.mean() > 0.95
    assert np.median(err) < 0.02


def test_pinhole_baseline_is_much_worse(clean):
    problem, _, result = clean
    pin = solve_known_rotation(problem, KnownRotationConfig(max_outlier_rounds=0), model="pinhole")
    assert pin.t.shape[1] == 3
    assert pin.eps > 10 * result.eps


def test_underdetermined_points_dropped_and_components_split():
    p1, _ = make_scene(6, 40, seed=3, keep=1.0)
    p2, _ = make_scene(5, 30, seed=4, keep=1.0)
    # two disjoint scenes, plus one point of scene 1 that only 2 cameras see
    extra_cam = np.array([0, 1])
    extra_xy = p1.obs_xy[:2]
    R = np.concatenate([p1.R, p2.R])
    pp = np.concatenate([p1.principal_point, p2.principal_point])
    cam = np.concatenate([p1.obs_cam, p2.obs_cam + 6, extra_cam])
    pt = np.concatenate([p1.obs_point, p2.obs_point + 40, [70, 70]])
    xy = np.concatenate([p1.obs_xy, p2.obs_xy, extra_xy])
    problem = KnownRotationProblem(R, pp, cam, pt, xy, 71)
    result = solve_known_rotation(problem, KnownRotationConfig(tolerance=1e-2))
    assert len(result.components) == 2
    assert sorted(len(c.cameras) for c in result.components) == [5, 6]
    assert result.num_points_dropped >= 1 and not result.point_solved[70]
    assert result.dropped_obs[-2:].all()
    assert result.eps < 3.0


def test_bad_input():
    p0, _ = make_scene(6, 40, seed=3, keep=1.0)
    with pytest.raises(ValueError, match="lp_method"):
        solve_known_rotation(p0, KnownRotationConfig(lp_method="barrier"))
    with pytest.raises(ValueError):
        KnownRotationProblem(np.eye(3)[None], np.zeros((1, 2)), [0], [1], [[1.0, 2.0]], 1)
    p = KnownRotationProblem(
        np.eye(3)[None].repeat(2, 0), np.zeros((2, 2)), [0, 1], [0, 0], [[1.0, 2.0], [2.0, 1.0]], 1
    )
    with pytest.raises(KnownRotationError, match="3 or more cameras"):
        solve_known_rotation(p)


def test_real_geometry_with_injected_distortion(sacre_coeur):
    from radsfm.io.colmap import extract_arrays, read_model

    model = read_model(sacre_coeur)
    problem = problem_from_model(model)
    views, tracks = extract_arrays(model)
    rng = np.random.default_rng(7)
    k = rng.uniform(0, 1, problem.num_cameras)[:, None] * K_DIRECTION
    # re-render every observation with the model's own geometry, distortion (18) and noise
    xy = np.empty_like(problem.obs_xy)
    for i in range(problem.num_cameras):
        o = problem.obs_cam == i
        X = tracks.xyz[problem.obs_point[o]]
        # normalise with the image's focal so that r^2 < 0.36 covers most of the image
        px, _, z = distort_project(
            views.R[i], views.t[i], X, problem.focal[i], problem.principal_point[i], k[i] * 0.5
        )
        assert np.all(z > 0)
        xy[o] = px
    xy += rng.normal(size=xy.shape) * 0.5
    problem.obs_xy = xy
    result = solve_known_rotation(problem, KnownRotationConfig(tolerance=1e-2))
    assert result.eps < 3.0
    assert result.point_solved.mean() > 0.5
    ok = result.point_solved
    s, Q, d = umeyama(tracks.xyz[ok], result.X[ok])
    assert np.allclose(Q, np.eye(3), atol=2e-2)
    # pinhole L-infinity (distortion ignored, the model's focal lengths): one LP shows that
    # it cannot reach 3x the radial optimum
    keep = result.obs_used
    sub = KnownRotationProblem(
        problem.R,
        problem.principal_point,
        problem.obs_cam[keep],
        problem.obs_point[keep],
        problem.obs_xy[keep],
        problem.num_points,
        focal=problem.focal,
    )
    slack, status, _ = feasibility_lp(sub, 3 * result.eps, model="pinhole")
    assert slack > 0, status

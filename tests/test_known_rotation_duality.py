"""Outlier removal by duality in known-rotation (``known_rotation.outliers: duality``): the L1 LP
of the structured interior point method against HiGHS on an independently assembled L1 LP, the
outliers it finds on a synthetic scene against the injected ones, the witness mode, and the
``--outliers`` option."""

from __future__ import annotations

import json

import highspy
import numpy as np
import pycolmap
import pytest
from click.testing import CliRunner

from radsfm.cli import cli
from radsfm.config import ConfigError, KnownRotationConfig, load_config
from radsfm.known_rotation import radial_residuals, solve_known_rotation
from radsfm.synthetic import SyntheticOptions, make_synthetic_model
from radsfm.synthetic.known_rotation import make_scene

from .helpers import known_rotation_lp


def independent_l1(problem, eps, b, gauge, box):
    """The L1 LP written row by row from (16) (one slack column per observation, every row of
    the observation relaxed by it, cone rows scaled to unit norm in v, cheirality
    xh^T v >= b_o - s_o), solved by HiGHS's dual simplex: (optimum, slacks)."""
    m = problem.num_observations
    ni, nj = problem.num_cameras, problem.num_points
    ncol = 2 * ni + 3 * nj + m
    x_all = problem.centred()
    lo, up, starts, idx, val = [], [], [0], [], []
    for o in range(m):
        i, j = int(problem.obs_cam[o]), int(problem.obs_point[o])
        x = x_all[o]
        nx = float(np.hypot(*x))
        xh = x / nx
        xp = np.array([xh[1], -xh[0]])
        Ri = problem.R[i][:2]
        cols = [2 * i, 2 * i + 1, *(2 * ni + 3 * j + k for k in range(3)), 2 * ni + 3 * nj + o]
        rows = [(xh, 1.0, b[o], highspy.kHighsInf)]  # xh^T v + s_o >= b_o
        c = eps / np.sqrt(nx * nx - eps * eps) if eps < nx else None
        if c is not None and c <= 1e4:
            for sgn in (1.0, -1.0):
                g = sgn * xp - c * xh
                g = g / np.linalg.norm(g)
                rows.append((g, -1.0, -highspy.kHighsInf, 0.0))  # g^T v - s_o <= 0
        for g, sc, lo_r, up_r in rows:
            idx += cols
            val += [*g, *(g @ Ri), sc]
            starts.append(len(idx))
            lo.append(lo_r)
            up.append(up_r)
    col_lo = np.full(ncol, -box)
    col_up = np.full(ncol, box)
    g0 = 2 * ni + 3 * gauge
    col_lo[g0 : g0 + 3] = col_up[g0 : g0 + 3] = 0.0
    col_lo[2 * ni + 3 * nj :] = 0.0
    col_up[2 * ni + 3 * nj :] = highspy.kHighsInf
    cost = np.zeros(ncol)
    cost[2 * ni + 3 * nj :] = 1.0
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = ncol, len(lo)
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = cost, col_lo, col_up
    lp.row_lower_, lp.row_upper_ = np.array(lo), np.array(up)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = ncol, len(lo)
    lp.a_matrix_.start_ = np.array(starts, np.int32)
    lp.a_matrix_.index_ = np.array(idx, np.int32)
    lp.a_matrix_.value_ = np.array(val, float)
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("solver", "simplex")
    h.passModel(lp)
    h.run()
    assert h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    sol = np.asarray(h.getSolution().col_value)
    return h.getInfo().objective_function_value, sol[2 * ni + 3 * nj :]


def test_l1_optimum_matches_independent_highs():
    """The structured IPM's L1 optimum equals HiGHS's on the same LP assembled independently,
    and its own solution needs exactly the slacks it reports; with no outliers and a level
    above the optimum the L1 optimum is 0."""
    problem, truth = make_scene(10, 100, seed=5, outlier_frac=0.04)
    lp = known_rotation_lp(problem)
    assert lp.method == "structured"
    for eps in (2.0, 4.0):
        sol = lp.solve_l1(eps)
        assert "structured" in sol.status
        ref, ref_slack = independent_l1(problem, eps, lp.cheir_rhs, lp.gauge_point, lp.options.box)
        assert ref > 1.0  # the injected outliers make the level infeasible
        assert sol.objective == pytest.approx(ref, rel=1e-6, abs=1e-7)
        # The HiGHS path of solve_l1 (the fallback; lp_method ipm) on the same LP.
        assert known_rotation_lp(problem, "ipm").solve_l1(eps).objective == pytest.approx(
            ref, rel=1e-5
        )
        # The slacks the returned (t, X) needs, recomputed here: the same sum.
        x = problem.centred()
        xh = x / np.linalg.norm(x, axis=1)[:, None]
        xp = np.stack([xh[:, 1], -xh[:, 0]], 1)
        v = np.einsum("mab,mb->ma", problem.R[problem.obs_cam, :2], sol.X[problem.obs_point])
        v += sol.t[problem.obs_cam]
        nx = np.linalg.norm(x, axis=1)
        c = eps / np.sqrt(np.maximum(nx**2 - eps**2, 1e-300))
        need = lp.cheir_rhs - np.einsum("ma,ma->m", xh, v)
        for sgn in (1.0, -1.0):
            g = sgn * xp - c[:, None] * xh
            row = np.einsum("ma,ma->m", g / np.linalg.norm(g, axis=1)[:, None], v)
            need = np.maximum(need, np.where(c <= 1e4, row, -np.inf))
        assert np.sum(np.maximum(need, 0.0)) == pytest.approx(ref, rel=1e-5, abs=1e-6)
        assert np.all(sol.slack >= np.maximum(need, 0.0) - 1e-6)
        # HiGHS's vertex and the IPM's central solution can differ on a non-unique optimum;
        # the injected outliers far from their line carry slack in both.
        far = truth["outlier"] & (ref_slack > 1e-3)
        assert far.sum() >= 2 and np.all(sol.slack[far] > 1e-6)
    clean, _ = make_scene(10, 100, seed=5)
    assert known_rotation_lp(clean).solve_l1(6.0).objective < 1e-6


@pytest.fixture(scope="module")
def outlier_scene():
    problem, truth = make_scene(20, 400, seed=1, outlier_frac=0.02)
    # Injected observations that happen to lie within max_error of their true radial line are
    # not outliers of the truth: recall is measured on the others.
    r = radial_residuals(
        truth["R"], truth["t"][:, :2], truth["X"], problem.obs_cam, problem.obs_point,
        problem.centred(),
    )  # fmt: skip
    bad = truth["outlier"] & ~(r <= 4.0)
    assert r[~truth["outlier"]].max() < 4.0 and bad.sum() > 80
    return problem, truth, bad


def test_duality_finds_injected_outliers(outlier_scene):
    problem, truth, bad = outlier_scene
    res = solve_known_rotation(problem, KnownRotationConfig(max_error=4.0, tolerance=1e-2))
    assert res.outlier_method == "duality"
    removed = np.zeros(problem.num_observations, bool)
    removed[res.outliers] = True
    good = ~truth["outlier"]
    recall = removed[bad].mean()
    good_removed = removed[good].mean()
    assert recall >= 0.95, recall
    assert good_removed < 0.01, good_removed
    assert res.eps <= 4.0
    used = res.obs_used
    assert np.all(res.residuals[used] <= 4.0 + 1e-6)
    assert not np.any(used & removed)
    # A handful of L1 rounds, not one LP per few outliers.
    rounds = [r for r in res.outlier_rounds if r["method"] == "duality"]
    assert 1 <= len(rounds) <= 5 and rounds[0]["removed"] >= 0.9 * bad.sum()
    # The solution's points are the truth's up to a similarity (L-infinity, radial: loose).
    solved = res.point_solved
    assert solved.mean() > 0.9
    assert res.summary()["outliers_removed"] == len(res.outliers)


def test_witness_mode_still_works():
    """The witness rule on a scene with a few outliers: it removes them (a few per LP) and ends
    within max_error."""
    problem, truth = make_scene(10, 120, seed=2, outlier_frac=0.01)
    cfg = KnownRotationConfig(max_error=4.0, tolerance=1e-2, outliers="witness")
    res = solve_known_rotation(problem, cfg)
    assert res.outlier_method == "witness"
    assert all(r["method"] == "witness" for r in res.outlier_rounds)
    assert res.eps <= 4.0
    removed = np.zeros(problem.num_observations, bool)
    removed[res.outliers] = True
    r = radial_residuals(
        truth["R"], truth["t"][:, :2], truth["X"], problem.obs_cam, problem.obs_point,
        problem.centred(),
    )  # fmt: skip
    bad = truth["outlier"] & ~(r <= 4.0)
    assert bad.sum() >= 8
    # Most are removed; an outlier the minimax geometry can fit within max_error may stay
    # (then it fits: its residual is <= max_error like every used observation's).
    assert removed[bad].mean() >= 0.75
    assert np.all(res.residuals[res.obs_used] <= 4.0 + 1e-6)
    assert len(res.outlier_rounds) >= 3  # a few observations per LP
    # The same scene by duality: every injected outlier gone, in two rounds.
    dual = solve_known_rotation(problem, KnownRotationConfig(max_error=4.0, tolerance=1e-2))
    gone = np.zeros(problem.num_observations, bool)
    gone[dual.outliers] = True
    assert gone[bad].all() and dual.eps <= 4.0
    assert len(dual.outlier_rounds) <= 3 < len(res.outlier_rounds)


def test_config_outliers_option():
    assert KnownRotationConfig().outliers == "duality"
    cfg = load_config(None, ["outliers=witness"], section="known_rotation")
    assert cfg.known_rotation.outliers == "witness"
    with pytest.raises(ConfigError, match="outliers"):
        load_config(None, ["outliers=ransac"], section="known_rotation")
    with pytest.raises(ConfigError, match="duality_rounds"):
        KnownRotationConfig(duality_rounds=-1).check()


@pytest.fixture(scope="module")
def outlier_model(tmp_path_factory):
    """A synthetic COLMAP model with 2% of its observations moved to random pixels."""
    syn = make_synthetic_model(
        SyntheticOptions(
            num_images=8,
            num_points=200,
            width=1600,
            height=1200,
            focal=900.0,
            camera_model="RADIAL",
            noise_px=0.5,
            seed=4,
        )  # fmt: skip
    )
    rec = syn.reconstruction
    rng = np.random.default_rng(1)
    moved = set()
    for iid, im in rec.images.items():
        for k, p2 in enumerate(im.points2D):
            if p2.has_point3D() and rng.uniform() < 0.02:
                p2.xy = rng.uniform([0, 0], [1600, 1200])
                moved.add((iid, k))
    path = tmp_path_factory.mktemp("krd") / "input"
    path.mkdir()
    rec.write_binary(str(path))
    return path, moved


@pytest.mark.parametrize("method", ["duality", "witness"])
def test_cli_outliers(outlier_model, tmp_path, method):
    """``--outliers``: the method in report.json, the removed observations counted per image
    and detached in the written model."""
    inp, moved = outlier_model
    out = tmp_path / "out"
    r = CliRunner().invoke(
        cli, ["known-rotation", str(inp), str(out), "--outliers", method, "--no-upgrade"]
    )
    assert r.exit_code == 0, r.output
    assert f"({method}," in r.output
    st = json.loads((out / "report.json").read_text())["stats"]
    assert st["outlier_method"] == method
    assert st["linf_radial_error_px"] <= 4.0
    per_image = st["outliers_removed_per_image"]
    assert sum(per_image.values()) == st["outliers_removed"] > 0
    rec = pycolmap.Reconstruction(str(out))
    kept = {
        (iid, k)
        for iid, im in rec.images.items()
        for k, p2 in enumerate(im.points2D)
        if p2.has_point3D()
    }
    found = moved - kept
    assert len(found) >= 0.8 * len(moved)  # a few moved ones land near their radial line
    r = CliRunner().invoke(
        cli, ["known-rotation", str(inp), str(tmp_path / "o2"), "--outliers", "x"]
    )
    assert r.exit_code != 0 and "--outliers" in r.output


def test_focal_rel_std_flags_undetermined_focal():
    """The upgrade's focal std from the normal equations: small with points spread in depth,
    large when they are at nearly one depth (only f / t3 is observed), against the truth of
    a simulated camera."""
    from radsfm.known_rotation.upgrade import focal_rel_std
    from radsfm.rational import project

    rng = np.random.default_rng(0)
    R, pp = np.eye(3), np.array([800.0, 600.0])
    t = np.array([0.1, -0.2, 5.0])
    sol = {"code": "D10", "t": t, "f": 800.0, "mu": [0.0], "lambda": []}
    for depth_lo, depth_hi, expect_small in ((0.0, 6.0, True), (995.0, 995.2, False)):
        z = rng.uniform(depth_lo, depth_hi, 300)
        lateral = rng.uniform(-0.4, 0.4, (300, 2)) * (z + t[2])[:, None]
        X = np.column_stack([lateral - t[:2], z])
        uv, valid = project(X, R, t, 800.0, [0.0], [], "D10", pp)
        assert valid.all()
        xy = uv + rng.normal(size=uv.shape) * 0.5
        rel = focal_rel_std(sol, xy, X, R, pp)
        assert (rel < 0.01) if expect_small else (rel > 0.1), rel


def test_readmitted_observations_fit_and_the_optimum_holds_for_the_final_set():
    """Readmission after the duality rounds (at the first feasible solution, points left with
    no LP observation triangulated against its cameras, then at the optimum with the bisection
    resumed): every readmitted observation is fitted within max_error by the final solution,
    and the bracket of the final L-infinity is that of the final set (independent LPs)."""
    problem, truth = make_scene(10, 120, seed=2, outlier_frac=0.04)
    r = radial_residuals(truth["R"], truth["t"][:, :2], truth["X"], problem.obs_cam,
                         problem.obs_point, problem.centred())  # fmt: skip
    bad = truth["outlier"] & ~(r <= 4.0)
    cfg = KnownRotationConfig(max_error=4.0, tolerance=1e-2)
    res = solve_known_rotation(problem, cfg)
    back = res.readmitted
    assert len(back) > 0
    assert np.all(res.obs_used[back]) and not np.isin(back, res.outliers).any()
    assert np.all(res.residuals[back] <= 4.0 + 1e-6)
    assert sum(r.get("readmitted", 0) for r in res.outlier_rounds) == len(back)
    # A readmitted observation is not an injected outlier of the truth (within max_error of
    # the final solution, far from its true line: none here).
    assert not bad[back].any()
    # The final eps bracket holds for the final set: feasible at eps, infeasible at its lower
    # bound (an independent row-by-row LP).
    from .test_known_rotation import independent_feasible

    used = np.flatnonzero(res.obs_used)
    comp = res.components[0]
    assert len(res.components) == 1 and comp.eps - comp.eps_lower <= cfg.tolerance + 1e-9
    assert independent_feasible(problem, comp.eps * (1 + 1e-6), used)
    assert not independent_feasible(problem, comp.eps_lower * (1 - 1e-6), used)


def test_dropped_points_are_triangulated_against_fixed_cameras():
    """``outliers.triangulate_dropped`` with the true cameras: points from their radial views,
    a gross outlier among a point's views left out (unless the point can move to fit it within
    max_error), every returned observation fitted within max_error by the returned point."""
    from radsfm.known_rotation.outliers import triangulate_dropped
    from radsfm.known_rotation.problem import KnownRotationProblem

    problem, truth = make_scene(12, 60, seed=4, noise=0.0)
    xy = problem.obs_xy.copy()
    views = np.bincount(problem.obs_point, minlength=problem.num_points)
    order = np.argsort(problem.obs_point, kind="stable")
    first = np.searchsorted(problem.obs_point[order], np.arange(problem.num_points))
    # One gross outlier on every other point with >= 5 views: its first observation moved.
    hit = np.flatnonzero(views >= 5)[::2]
    moved = order[first[hit]]
    xy[moved] += 200.0
    p2 = KnownRotationProblem(problem.R, problem.principal_point, problem.obs_cam,
                              problem.obs_point, xy, problem.num_points)  # fmt: skip
    cand = np.arange(problem.num_observations)
    t12 = truth["t"][:, :2]
    back, X = triangulate_dropped(p2, 4.0, 3, cand, np.arange(problem.num_cameras), t12)
    got = np.array(sorted(X))
    assert np.all(views[got] >= 3) and len(got) >= 0.8 * np.sum(views >= 3)
    # Points without an outlier: their true positions (no noise), every view returned.
    clean = got[~np.isin(got, hit)]
    assert len(clean) > 0
    assert np.allclose(np.array([X[j] for j in clean]), truth["X"][clean], atol=1e-6)
    assert np.isin(cand[np.isin(problem.obs_point, clean)], back).all()
    # Most outliers left out; what is returned is fitted within max_error by its point.
    assert np.isin(moved, back).mean() < 0.2
    Xa = np.zeros((problem.num_points, 3))
    Xa[got] = np.array([X[j] for j in got])
    r = radial_residuals(problem.R, t12, Xa, p2.obs_cam[back], p2.obs_point[back],
                         p2.centred()[back])  # fmt: skip
    assert np.all(r <= 4.0) and np.all(np.isin(p2.obs_point[back], got))
    assert np.all(np.bincount(p2.obs_point[back], minlength=problem.num_points)[got] >= 3)


def test_l1_lp_with_a_small_optimum_is_decided_on_a_real_model(shared_data):
    """BAL Ladybug as shipped: a few gross outliers among points most of which the radial views
    do not determine (held by the box). The L1 optimum is small (~1.3 at a scale of ~17), the
    IPM's gap falls slowly and stalls at ~3e-5 above its own tolerance; such an iterate is taken
    (lp.L1_MAX_GAP) rather than falling back to the witness rule. Its positive slacks stand
    apart from the rest, and without them the LP at max_error is feasible."""
    from radsfm.datasets.bal import bal_model
    from radsfm.io.colmap import Model
    from radsfm.known_rotation.bisection import _component_lp
    from radsfm.known_rotation.outliers import positive_slacks
    from radsfm.known_rotation.problem import problem_from_model, prune_views

    path = shared_data / "bal" / "ladybug" / "problem-49-7776-pre.txt.xz"
    if not path.exists():
        pytest.skip(f"{path} is absent")
    rec, _ = bal_model(path)
    problem = problem_from_model(Model.from_reconstruction(rec))
    options = KnownRotationConfig(max_error=4.0)
    obs = prune_views(np.arange(problem.num_observations), problem.obs_cam, problem.obs_point,
                      options.min_views)  # fmt: skip
    lp = _component_lp(problem, options, "radial", obs, problem.centred())
    sol = lp.solve_l1(options.max_error)  # raised KnownRotationError (undecided) before
    bad, scale = positive_slacks(lp, sol, options.duality_tol)
    assert 1 <= len(bad) <= 20
    # The slacks are positive or zero, not smeared over the inliers as in an early iterate: a
    # few above 1e-6 x scale, every other one 1e4 times below the smallest of those.
    pos = sol.slack > 1e-6 * scale
    assert set(bad) <= set(np.flatnonzero(pos)) and pos.sum() <= 20
    assert sol.slack[pos].min() > 1e4 * sol.slack[~pos].max()
    assert sol.objective == pytest.approx(sol.slack[pos].sum(), rel=1e-3)
    rest = np.setdiff1d(np.arange(len(obs)), bad)
    keep = prune_views(obs[rest], problem.obs_cam, problem.obs_point, options.min_views)
    lp2 = _component_lp(problem, options, "radial", keep, problem.centred())
    t, X, s, status, _ = lp2.solve(options.max_error)
    assert t is not None and s <= 0, status
    assert np.max(lp2.residuals(t, X)) <= options.max_error * (1 + 1e-6)

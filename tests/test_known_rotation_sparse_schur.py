"""The Schur complements of the structured IPM: on the cameras, dense or sparse
(``lp/sparse_camera_schur.h``), and on the points (cameras eliminated first): the same LPs solved
by each, against HiGHS, and the automatic choice (many cameras stay with the structured solver; a
video-like scene of many cameras and few points eliminates the cameras)."""

from __future__ import annotations

import numpy as np
import pytest

from radsfm import _core
from radsfm.synthetic.known_rotation import make_ring_scene, make_scene

from .helpers import known_rotation_lp

DENSE, SPARSE, POINT = 1, 2, 3


def _ipm(lp, eps, schur, **kwargs):
    options = _core.IpmOptions()
    options.schur = schur
    return lp._run_ipm(eps, options=options, **kwargs)


@pytest.mark.parametrize(
    ("model", "levels"), [("radial", [0.3, 1.0, 3.0, 10.0]), ("pinhole", [4.0, 60.0])]
)
def test_sparse_and_dense_schur_solve_the_same_lp(model, levels):
    """Levels on both sides of eps*: the same optimum s* by both factorisations and by HiGHS's
    interior point method, and the same residuals of the solutions (to IPM tolerance)."""
    problem, _ = make_ring_scene(30, 40, track=5.0, seed=11)
    lp = known_rotation_lp(problem, "ipm", model)
    signs = set()
    for eps in levels:
        _, _, s_ref, _, _ = lp.solve(eps)
        dense, sparse, point = _ipm(lp, eps, DENSE), _ipm(lp, eps, SPARSE), _ipm(lp, eps, POINT)
        assert not dense["sparse_schur"] and sparse["sparse_schur"] and point["point_schur"]
        assert not dense["point_schur"] and not sparse["point_schur"]
        for r in (dense, sparse, point):
            assert r["converged"], (eps, r)
            assert abs(r["s"] - s_ref) <= 1e-6 * (1 + abs(s_ref)), (eps, r["s"], s_ref)
        res_d = lp.residuals(dense["t"], dense["X"])
        for other in (sparse, point):
            res_o = lp.residuals(other["t"], other["X"])
            # The same L-infinity error; where the level is feasible the same (central)
            # solution. (At an infeasible level the optimal face need not be a point: the
            # solvers may stop at different points of it.)
            assert abs(res_d.max() - res_o.max()) <= 1e-6 * (1 + res_d.max()), eps
            if s_ref < 0:
                assert np.max(np.abs(res_d - res_o)) <= 1e-6 * (1 + eps), eps
        signs.add(np.sign(s_ref))
    assert signs == {-1.0, 1.0}


def test_sparse_and_dense_schur_same_l1_lp():
    """The L1 LP of outlier removal (per-observation slacks) by both factorisations: the same
    optimum and the same slacks, on a scene with outliers (non-zero optimum)."""
    problem, _ = make_ring_scene(30, 40, track=5.0, seed=12)
    rng = np.random.default_rng(12)
    bad = rng.choice(problem.num_observations, problem.num_observations // 50, replace=False)
    problem.obs_xy[bad] = rng.uniform([0, 0], [1600, 1200], (len(bad), 2))
    lp = known_rotation_lp(problem, "structured")
    kw = dict(l1=True, cheir_rhs=np.ascontiguousarray(lp.cheir_rhs, float))
    dense = _ipm(lp, 2.0, DENSE, **kw)
    assert dense["converged"]
    assert dense["s"] > 1e-3  # the outliers need slack
    for other in (_ipm(lp, 2.0, SPARSE, **kw), _ipm(lp, 2.0, POINT, **kw)):
        assert other["converged"]
        assert abs(dense["s"] - other["s"]) <= 1e-6 * (1 + dense["s"])
        assert np.max(np.abs(dense["slack_obs"] - other["slack_obs"])) <= 1e-5 * (1 + dense["s"])


def test_auto_schur_follows_the_camera_graph():
    """Auto: sparse on a scene with locality (cameras share points with their neighbours only),
    dense on a small scene where every camera sees the same cloud."""
    local, _ = make_ring_scene(150, 20, track=5.0, seed=13)
    r = known_rotation_lp(local, "structured")._run_ipm(50.0)
    assert r["converged"] and r["sparse_schur"]
    cloud, _ = make_scene(12, 150, seed=3)
    r = known_rotation_lp(cloud, "structured")._run_ipm(3.0)
    assert r["converged"] and not r["sparse_schur"] and not r["point_schur"]
    # Video-like: 150 cameras (301 camera unknowns) tracking 40 points (121 point unknowns).
    video, _ = make_scene(150, 40, seed=4)
    r = known_rotation_lp(video, "structured")._run_ipm(3.0)
    assert r["converged"] and r["point_schur"]


def test_many_cameras_stay_with_the_structured_solver():
    """2,500 cameras (5,001 camera unknowns, above the old dense limit of 4,001) are no longer
    handed to HiGHS: 'auto' is the structured IPM, which solves the LP with the sparse Schur
    complement and finds it feasible at a loose level (the true geometry fits it)."""
    problem, _ = make_ring_scene(2500, 6, track=4.0, seed=14)
    lp = known_rotation_lp(problem, "auto")
    assert lp.method == "structured"
    r = lp._run_ipm(20.0)
    assert r["converged"] and r["sparse_schur"]
    assert r["s"] < 0

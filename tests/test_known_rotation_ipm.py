"""The structured interior point method of the known-rotation LP (C++ core,
``lp/known_rotation_ipm.h``) against HiGHS on the same LPs, and its use by the bisection."""

from __future__ import annotations

import numpy as np
import pytest

from radsfm import _core
from radsfm.config import KnownRotationConfig
from radsfm.known_rotation import (
    radial_residuals,
    solve_known_rotation,
)
from radsfm.synthetic.known_rotation import make_scene

from .helpers import known_rotation_lp


def _structured(lp, eps, early_stop=False, cam=None):
    c, void = lp.cone_constants(eps)
    Rd = np.ascontiguousarray(lp.R[:, : lp.d, :][lp.obs_cam])
    cam = np.ascontiguousarray(lp.obs_cam, np.int64) if cam is None else cam
    return _core.known_rotation_lp_ipm(
        Rd,
        cam,
        np.ascontiguousarray(lp.obs_point, np.int64),
        np.ascontiguousarray(lp.A),
        np.ascontiguousarray(lp.B),
        np.ascontiguousarray(lp.H),
        c,
        void,
        lp.ni,
        lp.nj,
        lp.gauge_point,
        lp.options.box,
        early_stop=early_stop,
    )


@pytest.mark.parametrize("model", ["radial", "pinhole"])
def test_optimal_slack_matches_highs(model):
    """Same optimum s* as HiGHS's interior point method on the dual, at levels on both sides
    of eps* and at the void-row regime (eps above some |x|)."""
    problem, _ = make_scene(12, 150, seed=3)
    highs = known_rotation_lp(problem, "ipm", model)
    assert highs.method == "ipm"
    levels = [0.3, 0.8, 1.2, 2.5, 6.0] if model == "radial" else [1.0, 3.0, 10.0, 40.0]
    signs = set()
    for eps in levels:
        _, _, s_ref, _, _ = highs.solve(eps)
        r = _structured(highs, eps)
        assert r["converged"], (eps, r)
        assert abs(r["s"] - s_ref) <= 1e-6 * (1 + abs(s_ref)), (eps, r["s"], s_ref)
        signs.add(np.sign(s_ref))
        # the solution is primal feasible: its residuals respect eps where s* <= 0
        if s_ref < 0 and model == "radial":
            res = radial_residuals(
                problem.R, r["t"], r["X"], problem.obs_cam, problem.obs_point, problem.centred()
            )
            assert np.max(res) <= eps * (1 + 1e-7)
        # the gauge point stays at the origin
        assert np.all(r["X"][highs.gauge_point] == 0)
    assert signs == {-1.0, 1.0}  # both feasible and infeasible levels were tested


def test_infeasibility_certificate_is_a_valid_lower_bound():
    """With early stopping the solver stops at a weak-duality bound > 0; that bound never
    exceeds the true s* (HiGHS) and the decision agrees."""
    problem, _ = make_scene(15, 200, seed=4)
    highs = known_rotation_lp(problem, "ipm")
    for eps in (0.4, 0.6, 0.8):
        _, _, s_ref, _, _ = highs.solve(eps)
        assert s_ref > 0
        r = _structured(highs, eps, early_stop=True)
        assert r["stop_reason"] == 2
        assert 0 < r["lower_bound"] <= s_ref * (1 + 1e-6) + 1e-12
        full = _structured(highs, eps)
        assert full["iterations"] >= r["iterations"]


def test_bisection_same_optimum_as_highs():
    """The whole bisection with the structured solver ends at the same certified optimum as
    with HiGHS (brackets overlap within the tolerance) and solves every LP itself."""
    problem, truth = make_scene(15, 250, seed=5)
    tol = 1e-3
    a = solve_known_rotation(problem, KnownRotationConfig(lp_method="structured", tolerance=tol))
    b = solve_known_rotation(problem, KnownRotationConfig(lp_method="ipm", tolerance=tol))
    ca, cb = a.components[0], b.components[0]
    assert ca.lp_method == "structured" and cb.lp_method == "ipm"
    assert all("structured IPM" in st.status for st in ca.steps)
    assert ca.eps_lower <= cb.eps + 1e-9 and cb.eps_lower <= ca.eps + 1e-9
    assert abs(a.eps - b.eps) <= 2 * tol


def test_bad_arrays_raise():
    problem, _ = make_scene(6, 60, seed=7)
    lp = known_rotation_lp(problem, "structured")
    cam = np.ascontiguousarray(lp.obs_cam, np.int64).copy()
    cam[0] = 99
    with pytest.raises(ValueError, match="out of range"):
        _structured(lp, 1.0, cam=cam)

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
        cheir_rhs=np.ascontiguousarray(lp.feas_rhs),  # the LP's cheirality right-hand sides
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


def test_the_point_nearest_the_principal_point_does_not_set_the_lp_scale():
    """Cheirality rows h^T v >= b_o with b_o = |x_o| / median |x| (radial): the scale the truth
    needs to satisfy them is set by the points' depths, not by the observation closest to the
    principal point. In a box twice the truth's need, a level above the truth's L-infinity error
    is feasible; with b_o = 1 (the former rows) the same box is too small for the truth (it needs
    a scale over 4x larger) and the solver refuses the level."""
    from radsfm.known_rotation.lp import _KnownRotationLP

    problem, truth = make_scene(12, 150, seed=3)
    x = problem.centred()
    R, m = problem.R, len(x)

    def lp_with_box(box):
        return _KnownRotationLP(
            R, problem.obs_cam, problem.obs_point, x, problem.num_points,
            KnownRotationConfig(lp_method="structured", box=box), "radial",
        )  # fmt: skip

    probe = lp_with_box(1e3)
    g = probe.gauge_point  # the truth in the LP's gauge: that point at the origin
    X = truth["X"] - truth["X"][g]
    t = truth["t"][:, :2] + R[:, :2, :] @ truth["X"][g]
    v = np.einsum("mab,mb->ma", R[problem.obs_cam, :2, :], X[problem.obs_point])
    v += t[problem.obs_cam]
    depth_along_x = np.sum(v * x, axis=1) / np.linalg.norm(x, axis=1)  # h^T v of the truth
    assert np.all(depth_along_x > 0)
    extent = max(np.abs(X).max(), np.abs(t).max())
    scale_new = np.max(probe.feas_rhs / depth_along_x)
    scale_old = np.max(1.0 / depth_along_x)
    box = 2.0 * scale_new * extent
    assert scale_old * extent > 4.0 * box  # the former rows: the truth does not fit in the box
    lp = lp_with_box(box)
    eps = 1.1 * float(radial_residuals(R, t, X, problem.obs_cam, problem.obs_point, x).max())
    t_s, X_s, s, _, _ = lp.solve(eps)
    assert s < 0 and lp.residuals(t_s, X_s).max() <= eps
    old = lp._run_ipm(eps, cheir_rhs=np.ones(m))
    assert old["s"] > 0 or old["stop_reason"] == 2

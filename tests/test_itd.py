"""ITD (paper 000) reaches the two-view optimum of the distorted reprojection error.

The reference optimum is independent of the code under test: a vectorised Levenberg-Marquardt over
the 3D point with pycolmap's projection and finite differences (radsfm.synthetic.reference), started
from the ground truth and from a linear triangulation, never from ITD's answer.
"""

import zlib

import numpy as np
import pycolmap
import pytest

from radsfm import _core
from radsfm.synthetic.reference import refine_two_view, two_view_cost
from radsfm.synthetic.two_view import default_camera, make_two_view
from radsfm.two_view import triangulate_linear
from tests.helpers import intersect_rays, run_itd

ALL_MODELS = [
    "SIMPLE_PINHOLE",
    "PINHOLE",
    "SIMPLE_RADIAL",
    "RADIAL",
    "OPENCV",
    "FULL_OPENCV",
    "SIMPLE_DIVISION",
    "DIVISION",
    "OPENCV_FISHEYE",
    "SIMPLE_RADIAL_FISHEYE",
    "RADIAL_FISHEYE",
    "FISHEYE",
    "SIMPLE_FISHEYE",
    "FOV",
    "THIN_PRISM_FISHEYE",
    "RAD_TAN_THIN_PRISM_FISHEYE",
]


def _dlt_points(data):
    """Linear triangulation from the measured (noisy) points: an independent LM start."""
    return triangulate_linear(
        data.camera, data.camera, data.R, data.t, data.px1, data.px2, fallback=data.X
    )


def _check_optimal(data, res, min_fraction=0.999, rel=1e-6, min_front=0.98):
    X = intersect_rays(data.R, data.t, res["ray1"], res["ray2"])
    cam = data.camera
    c_itd = two_view_cost(cam, data.R, data.t, X, data.px1, data.px2)
    # ITD's cost equals the reprojection cost of its own point (corrected points are projections).
    front = np.isfinite(c_itd) & (res["status"] != 2)
    np.testing.assert_allclose(res["cost"][front], c_itd[front], rtol=1e-6, atol=1e-9)
    refs = [
        refine_two_view(cam, data.R, data.t, X0, data.px1, data.px2)
        for X0 in (data.X.copy(), _dlt_points(data))
    ]
    c_ref = np.min([two_view_cost(cam, data.R, data.t, Xr, data.px1, data.px2) for Xr in refs], 0)
    # ITD's optimum of Problem 1 may lie behind the cameras at large noise (no cheirality in
    # Problem 1); those points are rejected by the track triangulator and excluded here.
    ok = front & np.isfinite(c_ref)
    assert ok.mean() > min_front
    excess = (c_itd[ok] - c_ref[ok]) / np.maximum(c_ref[ok], 1e-12)
    assert np.mean(excess <= rel) >= min_fraction, np.sort(excess)[-10:]
    # Stationarity: LM started from ITD's point does not improve it.
    X_polished = refine_two_view(cam, data.R, data.t, X[ok].copy(), data.px1[ok], data.px2[ok])
    c_pol = two_view_cost(cam, data.R, data.t, X_polished, data.px1[ok], data.px2[ok])
    assert np.all(c_itd[ok] - c_pol <= 1e-6 * np.maximum(c_pol, 1e-9) + 1e-9)
    return X, ok


@pytest.mark.parametrize("noise", [0.5, 1.0, 5.0, 20.0])
@pytest.mark.parametrize("solver", ["halley", "newton", "quartic"])
def test_itd_division_reaches_optimum(noise, solver):
    data = make_two_view(
        1500,
        default_camera("SIMPLE_DIVISION"),
        noise_px=noise,
        distortion_error=0.05,
        seed=int(noise * 10),
    )
    res = run_itd(data, solver)
    assert np.mean(res["status"] == 0) > 0.995
    _check_optimal(data, res)


def test_itd_points_near_the_border_reach_optimum():
    data = make_two_view(3000, default_camera("SIMPLE_DIVISION"), noise_px=1.0, seed=3)
    r = np.linalg.norm(data.px1 - 1500.0, axis=1) / (1500 * np.sqrt(2))
    border = r > np.quantile(r, 0.8)
    assert border.sum() > 500 and r[border].min() > 0.6
    for f in ("px1", "px2", "px1_true", "px2_true", "X"):
        setattr(data, f, getattr(data, f)[border])
    _check_optimal(data, run_itd(data, "newton"), min_fraction=0.999)


def test_itd_quartic_and_newton_agree():
    data = make_two_view(2000, default_camera("SIMPLE_DIVISION"), noise_px=2.0, seed=11)
    q = run_itd(data, "quartic")
    for solver in ("halley", "newton"):
        a = run_itd(data, solver)
        ok = (a["status"] == 0) & (q["status"] == 0)
        assert ok.mean() > 0.995
        d = np.max(np.abs(a["x1"] - q["x1"]), 1) + np.max(np.abs(a["x2"] - q["x2"]), 1)
        assert np.mean(d[ok] < 1e-7) > 0.999


def test_itd_converges_in_at_most_five_iterations_on_typical_data():
    data = make_two_view(3000, default_camera("SIMPLE_DIVISION"), noise_px=1.0, seed=5)
    res = run_itd(data, "newton")
    it = res["iterations"][res["status"] == 0]
    assert np.mean(it <= 5) >= 0.999
    assert it.mean() <= 4.0
    assert np.mean(res["status"] == 1) < 1e-3  # not converged within maxiter


def test_itd_satisfies_epipolar_constraint_and_noise_free_is_exact():
    data = make_two_view(
        500, default_camera("SIMPLE_DIVISION"), noise_px=0.0, distortion_error=0.0, seed=2
    )
    res = run_itd(data, "newton")
    assert np.all(res["status"] == 0)
    np.testing.assert_allclose(res["x1"], data.px1, atol=1e-6)
    np.testing.assert_allclose(res["x2"], data.px2, atol=1e-6)
    X = intersect_rays(data.R, data.t, res["ray1"], res["ray2"])
    np.testing.assert_allclose(X, data.X, rtol=1e-6, atol=1e-6)
    noisy = make_two_view(500, default_camera("SIMPLE_DIVISION"), noise_px=3.0, seed=2)
    res = run_itd(noisy, "quartic")
    # The corrected points, undistorted by pycolmap, satisfy uv1h^T E uv2h = 0.
    uv1 = noisy.camera.cam_from_img(res["x1"])
    uv2 = noisy.camera.cam_from_img(res["x2"])
    h1 = np.column_stack([uv1, np.ones(len(uv1))])
    h2 = np.column_stack([uv2, np.ones(len(uv2))])
    resid = np.einsum("ni,ij,nj->n", h1, noisy.E12, h2)
    scale = np.linalg.norm(h1, axis=1) * np.linalg.norm(h2, axis=1) * np.linalg.norm(noisy.E12)
    assert np.max(np.abs(resid) / scale) < 1e-10


@pytest.mark.parametrize("model", ALL_MODELS)
@pytest.mark.parametrize("noise", [1.0, 20.0])
def test_generic_itd_reaches_optimum_for_every_model(model, noise):
    data = make_two_view(
        300,
        default_camera(model),
        noise_px=noise,
        distortion_error=0.05,
        seed=zlib.crc32(model.encode()) % 1000,
    )
    res = run_itd(data, "newton", force_generic=True)
    assert np.mean(res["status"] == 0) > 0.98
    # At 20 px a few optima of Problem 1 lie behind the cameras (far points, short baselines).
    _check_optimal(
        data,
        res,
        min_fraction=0.995 if noise > 10 else 0.999,
        min_front=0.95 if noise > 10 else 0.98,
    )


@pytest.mark.parametrize("model", ["SIMPLE_DIVISION", "DIVISION", "PINHOLE"])
def test_generic_itd_equals_division_solver(model):
    cam = default_camera(model)
    if model == "DIVISION":  # anisotropic focal lengths exercise a != b in (7)
        p = np.array(cam.params)
        p[1] *= 1.1
        cam.params = p
    data = make_two_view(1000, cam, noise_px=2.0, distortion_error=0.0, seed=4)
    a = run_itd(data, "newton", force_generic=False)
    b = run_itd(data, "newton", force_generic=True)
    ok = (a["status"] == 0) & (b["status"] == 0)
    assert ok.mean() > 0.99
    # Both stop on eps1 = 1e-10 (relative cost change): the corrected points agree to ~1e-6 px.
    assert np.max(np.abs(a["x1"][ok] - b["x1"][ok])) < 1e-5
    assert np.max(np.abs(a["x2"][ok] - b["x2"][ok])) < 1e-5


def test_itd_beats_lindstrom_in_the_distorted_image():
    """IT (Lindstrom on undistorted points) is optimal in the wrong space: ITD's distorted cost is
    never higher and is lower on average (paper 000, Tables 2-5: 'ITD < IT' in 100% of cases)."""
    data = make_two_view(2000, default_camera("SIMPLE_DIVISION"), noise_px=1.0, seed=8)
    itd = run_itd(data, "newton")
    it = run_itd(data, method="lindstrom")
    ok = (itd["status"] == 0) & (it["status"] == 0)
    X_itd = intersect_rays(data.R, data.t, itd["ray1"], itd["ray2"])
    X_it = intersect_rays(data.R, data.t, it["ray1"], it["ray2"])
    c_itd = two_view_cost(data.camera, data.R, data.t, X_itd, data.px1, data.px2)
    c_it = two_view_cost(data.camera, data.R, data.t, X_it, data.px1, data.px2)
    ok &= np.isfinite(c_itd) & np.isfinite(c_it)
    assert np.all(c_itd[ok] <= c_it[ok] * (1 + 1e-9) + 1e-12)
    assert np.mean(c_itd[ok]) < np.mean(c_it[ok])


def test_itd_zero_baseline_fails_cleanly():
    cam = default_camera("SIMPLE_DIVISION")
    data = make_two_view(50, cam, noise_px=1.0, seed=1)
    data.E12 = np.zeros((3, 3))
    res = run_itd(data, "newton")
    assert np.all(res["status"] == 2)
    res = run_itd(data, "newton", force_generic=True)
    assert np.all(res["status"] == 2)


def test_lindstrom_niter2_is_optimal_for_pinhole():
    cam = pycolmap.Camera.create_from_model_name(1, "SIMPLE_PINHOLE", 1300.0, 3000, 3000)
    data = make_two_view(1000, cam, noise_px=2.0, distortion_error=0.0, seed=9)
    res = run_itd(data, method="lindstrom")
    assert np.all(res["status"] == 0)
    _check_optimal(data, res)
    # The raw niter2 on pixel coordinates of a pinhole camera gives the same corrected points.
    K = np.array([[1300.0, 0, 1500], [0, 1300.0, 1500], [0, 0, 1]])
    F = np.linalg.inv(K).T @ data.E12 @ np.linalg.inv(K)
    c1, c2, ok = _core.lindstrom_niter2(F, data.px1, data.px2)
    assert ok.all()
    np.testing.assert_allclose(c1, res["x1"], atol=1e-6)
    np.testing.assert_allclose(c2, res["x2"], atol=1e-6)


def test_linear_triangulation_exact_and_degenerate():
    rng = np.random.default_rng(0)
    X = np.array([0.3, -0.2, 5.0])
    Rs, ts, rays = [], [], []
    for k in range(4):
        angle = 0.1 * k
        R = np.array(
            [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
        )
        t = rng.normal(size=3)
        Xc = R @ X + t
        Rs.append(R), ts.append(t), rays.append(Xc / Xc[2])
    Rs, ts, rays = np.array(Rs), np.array(ts), np.array(rays)
    for fn in (_core.triangulate_dlt, _core.triangulate_midpoint):
        np.testing.assert_allclose(fn(Rs, ts, rays), X, atol=1e-9)
        assert fn(Rs[:1], ts[:1], rays[:1]) is None  # one view
        # Zero baseline: two views from the same centre along the same ray.
        same_t = np.stack([ts[0], ts[0]])
        assert fn(np.stack([Rs[0], Rs[0]]), same_t, np.stack([rays[0], rays[0]])) is None


@pytest.mark.parametrize("model", ["SIMPLE_DIVISION", "DIVISION", "SIMPLE_PINHOLE", "OPENCV"])
def test_batched_itd_equals_one_by_one(model):
    """The lock-step-lane batch gives the per-call results (to round-off), statuses included."""
    data = make_two_view(777, default_camera(model), noise_px=3.0, seed=12)
    a = run_itd(data, batch=True)
    b = run_itd(data, batch=False)
    np.testing.assert_array_equal(a["status"], b["status"])
    np.testing.assert_array_equal(a["iterations"], b["iterations"])
    ok = a["status"] != 2
    np.testing.assert_allclose(a["x1"][ok], b["x1"][ok], atol=1e-8)
    np.testing.assert_allclose(a["x2"][ok], b["x2"][ok], atol=1e-8)
    np.testing.assert_allclose(a["ray1"][ok], b["ray1"][ok], atol=1e-12)

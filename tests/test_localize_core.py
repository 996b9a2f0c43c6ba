"""Per-image localisation with unknown focal length and rational radial distortion (paper 001,
Larsson et al. ICCV 2019): `_core.localize_radial` (LO-RANSAC over 1D radial P5P + upgrade, LM
refinement) and the rational-model helpers `_core.project_radial`, `distort_radius`,
`undistort_radius`.

Synthetic scenes in pixels (1600x1200 image, principal point off-centre, scale = half-diagonal,
f = 1300 px): random pose, 300 points at depth 4..10 seen inside the image through a rational
distortion of the tested model, 1 px Gaussian noise, 30% / 50% of the points replaced by
uniform outliers in the image."""

import numpy as np
import pytest

from radsfm import _core
from radsfm.synthetic.radial import random_rotation as rand_rot
from radsfm.synthetic.radial import rational_h as h

W, H = 1600, 1200
PP = np.array([W / 2 - 7.0, H / 2 + 5.0])
SCALE = np.hypot(W, H) / 2
F = 1300.0

# model -> (mu, lambda): moderate barrel distortion (~5-10% at the corner)
TRUE = {
    "D10": ([-0.12], []),
    "D20": ([-0.15, 0.03], []),
    "D30": ([-0.15, 0.03, -0.005], []),
    "U01": ([], [-0.12]),
    "U10": ([0.1], []),
    "U02": ([], [-0.12, 0.01]),
    "U03": ([], [-0.12, 0.01, -0.002]),
}
MODELS = list(TRUE)


def in_image(x):
    return (x[:, 0] >= 0) & (x[:, 0] < W) & (x[:, 1] >= 0) & (x[:, 1] < H)


def add_noise_and_outliers(rng, x, outlier_ratio, noise):
    n = len(x)
    x = x + rng.normal(size=x.shape) * noise
    nout = int(round(outlier_ratio * n))
    idx = rng.permutation(n)[:nout]
    x[idx] = rng.uniform([0, 0], [W, H], size=(nout, 2))
    inl = np.ones(n, bool)
    inl[idx] = False
    return x, inl


def scene(rng, model, n=300, outlier_ratio=0.3, noise=1.0):
    mu, lam = TRUE[model]
    R, t = rand_rot(rng), rng.normal(size=3)
    Xs, xs = [], []
    while sum(len(a) for a in Xs) < n:
        p = rng.uniform(-0.9, 0.9, size=(4 * n, 2)) * np.array([W / 2, H / 2]) / F
        z = rng.uniform(4, 10, size=4 * n)
        Xw = (np.column_stack([p * z[:, None], z]) - t) @ R  # R^T (Xc - t)
        x, ok = _core.project_radial(Xw, R, t, F, mu, lam, model, PP)
        ok &= in_image(x)
        Xs.append(Xw[ok])
        xs.append(x[ok])
    X, x = np.vstack(Xs)[:n], np.vstack(xs)[:n]
    x, inl = add_noise_and_outliers(rng, x, outlier_ratio, noise)
    return dict(X=X, x=x, R=R, t=t, mu=mu, lam=lam, inl=inl, planar=False)


def planar_scene(rng, model, n=300, outlier_ratio=0.3, noise=1.0):
    """Chessboard-like grid on the world plane Z = 0, seen with a 40 degree tilt."""
    mu, lam = TRUE[model]
    g = np.arange(-10, 11) * 0.3
    G = np.array([(a, b, 0.0) for a in g for b in g])
    c, s = np.cos(np.radians(40)), np.sin(np.radians(40))
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    a = rng.uniform(0, 2 * np.pi)
    Rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    R = Rx @ Rz
    t = np.array([rng.normal() * 0.2, rng.normal() * 0.2, 5.0])
    x, ok = _core.project_radial(G, R, t, F, mu, lam, model, PP)
    ok &= in_image(x)
    sel = rng.permutation(int(ok.sum()))[:n]
    X, x = G[ok][sel], x[ok][sel]
    x, inl = add_noise_and_outliers(rng, x, outlier_ratio, noise)
    return dict(X=X, x=x, R=R, t=t, mu=mu, lam=lam, inl=inl, planar=True)


def rot_err_deg(Ra, Rb):
    c = (np.trace(Ra @ Rb.T) - 1) / 2
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def projection_grid_error(s, r, model):
    """RMS and max pixel distance between the true and estimated cameras' projections of a grid
    of 3D points covering the image (non-planar: depths 4, 7, 10; planar: the board plane)."""
    if s["planar"]:
        g = np.linspace(-3, 3, 25)
        Xw = np.array([(a, b, 0.0) for a in g for b in g])
    else:
        u = np.linspace(-0.75, 0.75, 15)
        P = np.array([(a, b) for a in u for b in u]) * np.array([W / 2, H / 2]) / F
        Xc = np.vstack([np.column_stack([P * z, np.full(len(P), z)]) for z in (4.0, 7.0, 10.0)])
        Xw = (Xc - s["t"]) @ s["R"]
    xt, okt = _core.project_radial(Xw, s["R"], s["t"], F, s["mu"], s["lam"], model, PP)
    xe, oke = _core.project_radial(Xw, r["R"], r["t"], r["f"], r["mu"], r["lambda"], model, PP)
    # compare inside the image, up to the largest radius covered by the true inliers (beyond it
    # the distortion polynomial is extrapolated: planar boards rarely reach the image corners)
    rmax = np.linalg.norm(s["x"][s["inl"]] - PP, axis=1).max()
    ok = okt & in_image(xt) & (np.linalg.norm(xt - PP, axis=1) <= rmax)
    assert ok.sum() > 100 and oke[ok].all()
    d = np.linalg.norm(xt - xe, axis=1)[ok]
    return np.sqrt(np.mean(d**2)), d.max()


def check_solution(s, r, model):
    assert r["success"], r["message"]
    assert r["model"] == model
    assert len(r["mu"]) == len(s["mu"]) and len(r["lambda"]) == len(s["lam"])
    assert rot_err_deg(r["R"], s["R"]) < 0.5
    assert abs(r["f"] - F) / F < 0.01
    inl = r["inliers"]
    assert inl.dtype == bool and inl.shape == (len(s["x"]),)
    assert (inl & s["inl"]).sum() > 0.95 * s["inl"].sum()  # recall of the true inliers
    assert r["num_inliers"] == inl.sum()
    # outliers uniform in the image can fall within the 12 px threshold, but rarely
    assert (inl & ~s["inl"]).sum() <= 0.05 * (~s["inl"]).sum() + 2
    assert 0.8 < r["mean_error_px"] < 1.6  # 1 px Gaussian noise in 2D: mean ~1.25 px
    rms, mx = projection_grid_error(s, r, model)
    assert rms < 1.0 and mx < 2.5, (rms, mx)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("outlier_ratio", [0.3, 0.5])
def test_localize_synthetic(model, outlier_ratio):
    for seed in range(3):
        rng = np.random.default_rng(1000 * seed + int(outlier_ratio * 10) + MODELS.index(model))
        s = scene(rng, model, outlier_ratio=outlier_ratio)
        r = _core.localize_radial(s["x"], s["X"], PP, SCALE, model, seed=seed)
        check_solution(s, r, model)
        assert r["iterations"] >= 100 and r["lo_runs"] >= 1
        # the translation is in world units, cam_from_world
        assert np.linalg.norm(r["t"] - s["t"]) < 0.02 * (1 + np.linalg.norm(s["t"]))


@pytest.mark.parametrize("model", MODELS)
def test_localize_planar(model):
    for seed in range(2):
        rng = np.random.default_rng(77 + seed + 10 * MODELS.index(model))
        s = planar_scene(rng, model, outlier_ratio=0.3)
        r = _core.localize_radial(s["x"], s["X"], PP, SCALE, model, seed=seed)
        check_solution(s, r, model)


def test_lo_and_refinement_improve_accuracy():
    rng = np.random.default_rng(11)
    s = scene(rng, "D20", outlier_ratio=0.3)
    plain = _core.localize_radial(s["x"], s["X"], PP, SCALE, "D20", lo=False, refine=False)
    full = _core.localize_radial(s["x"], s["X"], PP, SCALE, "D20")
    assert plain["success"] and full["success"]
    assert plain["lo_runs"] == 0 and full["lo_runs"] >= 1
    assert full["mean_error_px"] <= plain["mean_error_px"]
    assert full["num_inliers"] >= plain["num_inliers"]
    assert full["best_score"] <= plain["best_score"]


def test_too_few_matches_and_bad_input():
    rng = np.random.default_rng(2)
    s = scene(rng, "U01", n=300, outlier_ratio=0.0)
    r = _core.localize_radial(s["x"][:4], s["X"][:4], PP, SCALE, "U01")
    assert not r["success"]
    assert "fewer than 5 matches" in r["message"]
    assert r["inliers"].shape == (4,) and not r["inliers"].any()
    r = _core.localize_radial(s["x"][:0], s["X"][:0], PP, SCALE, "D20")
    assert not r["success"] and r["message"]
    r = _core.localize_radial(s["x"], s["X"], PP, SCALE, "D99")
    assert not r["success"] and "unknown model" in r["message"]
    # pure noise: whatever is found, it has few inliers or is reported as failure
    noise = rng.uniform([0, 0], [W, H], size=(200, 2))
    r = _core.localize_radial(noise, s["X"][:200], PP, SCALE, "D20", max_iterations=300)
    assert not r["success"] or r["num_inliers"] < 60
    with pytest.raises(ValueError):
        _core.localize_radial(s["x"], s["X"][:, :2].copy(), PP, SCALE, "D20")
    with pytest.raises(ValueError):
        _core.localize_radial(s["x"], s["X"], PP, SCALE, "D20", confidence=2.0)


def test_determinism():
    rng = np.random.default_rng(4)
    s = scene(rng, "D20", outlier_ratio=0.5)
    r1 = _core.localize_radial(s["x"], s["X"], PP, SCALE, "D20", seed=9)
    r2 = _core.localize_radial(s["x"], s["X"], PP, SCALE, "D20", seed=9)
    for k in ("R", "t", "inliers"):
        np.testing.assert_array_equal(r1[k], r2[k])
    for k in ("f", "mu", "lambda", "iterations", "lo_runs", "num_inliers", "mean_error_px"):
        assert r1[k] == r2[k]


@pytest.mark.parametrize("model", MODELS)
def test_project_radial_matches_model(model):
    """project_radial against the closed forms: D: x = f h(|p|) p; U: h(|x|/f) x/f = p."""
    rng = np.random.default_rng(5)
    mu, lam = TRUE[model]
    R, t = rand_rot(rng), rng.normal(size=3)
    p = rng.uniform(-0.7, 0.7, size=(100, 2))
    z = rng.uniform(2, 6, size=100)
    Xw = (np.column_stack([p * z[:, None], z]) - t) @ R
    x, ok = _core.project_radial(Xw, R, t, F, mu, lam, model, PP)
    assert ok.all()
    xc = x - PP
    if model[0] == "D":
        np.testing.assert_allclose(
            xc, F * h(np.linalg.norm(p, axis=1), mu, lam)[:, None] * p, atol=1e-9
        )
    else:
        rr = np.linalg.norm(xc, axis=1) / F
        np.testing.assert_allclose(h(rr, mu, lam)[:, None] * xc / F, p, atol=1e-12)
    # behind the camera: invalid, NaN
    x, ok = _core.project_radial(
        np.array([[0.0, 0, -1]]), np.eye(3), np.zeros(3), F, mu, lam, model, PP
    )
    assert not ok[0] and np.isnan(x).all()
    with pytest.raises(ValueError):
        _core.project_radial(Xw, R, t, F, mu + [0.1], lam, model, PP)


@pytest.mark.parametrize(
    "kind,mu,lam",
    [("D", [-0.2, 0.05], []), ("U", [], [-0.15]), ("U", [0.1], []), ("D", [-0.1], [0.05])],
)
def test_radius_maps_roundtrip(kind, mu, lam):
    r = np.linspace(0, 0.9, 50)
    d, ok = _core.distort_radius(r, mu, lam, kind)
    assert ok.all()
    u, ok2 = _core.undistort_radius(d, mu, lam, kind)
    assert ok2.all()
    np.testing.assert_allclose(u, r, atol=1e-12)
    g = r * h(r, mu, lam)  # the closed-form map: D distorts (|p| -> |x|/f), U undistorts
    forward = d if kind == "D" else _core.undistort_radius(r, mu, lam, kind)[0]
    np.testing.assert_allclose(forward, g, atol=1e-14)


def test_radius_inverse_beyond_fold():
    """g(r) = r (1 - 0.5 r^2) has its maximum 0.544 at r = 0.816: no inverse beyond it."""
    d, ok = _core.undistort_radius(np.array([0.3, 0.54, 0.6]), [-0.5], [], "D")
    assert ok.tolist() == [True, True, False]
    assert np.isnan(d[2])
    assert d[1] < 0.8165
    # a D point beyond the fold is not projectable
    _, ok = _core.project_radial(
        np.array([[0.9, 0, 1.0]]), np.eye(3), np.zeros(3), F, [-0.5], [], "D10", PP
    )
    assert not ok[0]


def test_division_model_inverse_near_the_pole():
    """U(0,1), lambda < 0: |p| = s / (1 + lambda s^2) -> infinity as s -> 1/sqrt(-lambda), so every
    pinhole radius has a distorted radius below the pole (Newton must not start beyond it)."""
    lam = -0.3
    s = np.linspace(0.01, 0.999 / np.sqrt(-lam), 60)
    rp = s / (1 + lam * s**2)
    d, ok = _core.distort_radius(rp, [], [lam], "U")
    assert ok.all()
    np.testing.assert_allclose(d, s, rtol=1e-9)
    rays = np.column_stack([rp, np.zeros_like(rp), np.ones_like(rp)])
    uv, valid = _core.project_radial(rays, np.eye(3), np.zeros(3), F, [], [lam], "U01", PP)
    assert valid.all()
    np.testing.assert_allclose(uv[:, 0] - PP[0], F * s, rtol=1e-9)


# D(3,3) (OpenCV rational model, upgrade via the polynomial eigenvalue problem; sample of 8 points)
TRUE_D33 = ([-0.15, 0.03, -0.005], [0.05, 0.01, 0.002])


def test_localize_d33_with_outliers(monkeypatch):
    monkeypatch.setitem(TRUE, "D33", TRUE_D33)
    for seed in range(2):
        rng = np.random.default_rng(4242 + seed)
        s = scene(rng, "D33", outlier_ratio=0.3)
        r = _core.localize_radial(s["x"], s["X"], PP, SCALE, "D33", seed=seed)
        assert r["success"], r["message"]
        assert r["model"] == "D33" and len(r["mu"]) == 3 and len(r["lambda"]) == 3
        assert rot_err_deg(r["R"], s["R"]) < 0.5
        assert abs(r["f"] - F) / F < 0.01
        inl = r["inliers"]
        assert (inl & s["inl"]).sum() > 0.95 * s["inl"].sum()
        assert (inl & ~s["inl"]).sum() <= 0.05 * (~s["inl"]).sum() + 2
        assert 0.8 < r["mean_error_px"] < 1.6
        rms, mx = projection_grid_error(s, r, "D33")
        assert rms < 1.0 and mx < 2.5, (rms, mx)
        assert np.linalg.norm(r["t"] - s["t"]) < 0.02 * (1 + np.linalg.norm(s["t"]))

"""Radial-distortion absolute pose solvers (Larsson et al. ICCV 2019): 1D radial P5P, upgrade
solvers U(0,1), U(1,0), D(1,0), D(2,0), and the Sturm root finder.

Synthetic noise-free instances in normalised image units (principal point at 0, image half-diagonal
~1): random rotation, camera-frame points at depth 2..8 and random translation; each solver must
return a solution matching the ground truth for >= 99% of the instances."""

import zlib

import numpy as np
import pytest

from radsfm import _core
from radsfm.synthetic.radial import radial_instance, radial_instance_wide
from radsfm.synthetic.radial import rational_h as h

# name -> (model, mu template, lambda template, minimal sample size)
UPGRADES = {
    "u01": ("U", [], [-0.15], 3),
    "u10": ("U", [0.1], [], 3),
    "d10": ("D", [-0.2], [], 3),
    "d20": ("D", [-0.2, 0.05], [], 4),
    "d30": ("D", [-0.2, 0.05, -0.01], [], 5),
    "u02": ("U", [], [-0.15, 0.02], 4),
    "u03": ("U", [], [-0.15, 0.02, -0.005], 5),
}


def instance(rng, n, model, mu, lam, planar=False):
    """x (n,2) centred image points, X (n,3) world points, R, t (cam_from_world), f."""
    return radial_instance(rng, n, model, mu, lam, planar)


def pose_err(sol, R, t):
    k = len(sol["t"])
    return np.linalg.norm(sol["R"] - R) + np.linalg.norm(sol["t"] - t[:k]) / np.linalg.norm(t[:k])


def cam_err(sol, R, t, f, mu, lam):
    e = [pose_err(sol, R, t), abs(sol["f"] - f) / f]
    e += list(np.abs(np.asarray(sol["mu"]) - mu)) + list(np.abs(np.asarray(sol["lambda"]) - lam))
    return max(e)


def check_cheirality(sol, X, model):
    Xc = X @ sol["R"].T + sol["t"]
    assert np.all(Xc[:, 2] > 0) and sol["f"] > 0 and sol["model"] == model


# ----------------------------------------------------------------------------------------------
# Sturm sequences


def _np_real_roots(c, tol=1e-7):
    r = np.roots(c)
    return np.sort(r[np.abs(r.imag) < tol * np.maximum(1, np.abs(r))].real)


def test_sturm_known_real_roots():
    rng = np.random.default_rng(0)
    for _ in range(300):
        deg = int(rng.integers(1, 16))
        roots = np.sort(rng.uniform(-5, 5, size=deg))
        if deg > 1 and np.min(np.diff(roots)) < 1e-2:
            continue
        c = rng.uniform(0.5, 2) * np.poly(roots)
        got = _core.sturm_real_roots(c)
        assert len(got) == deg
        np.testing.assert_allclose(got, roots, atol=1e-8 * max(1, np.abs(roots).max()))


def test_sturm_random_polynomials_vs_numpy():
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(500):
        deg = int(rng.integers(2, 21))
        c = rng.normal(size=deg + 1)
        want = _np_real_roots(c)
        allr = np.roots(c)
        # skip ill-separated instances (near-double roots, nearly real complex pairs)
        if len(allr) > 1:
            dist = np.abs(allr[:, None] - allr[None, :]) + np.eye(len(allr)) * 1e9
            if dist.min() < 1e-3 or np.any((np.abs(allr.imag) > 1e-7) & (np.abs(allr.imag) < 1e-3)):
                continue
        got = _core.sturm_real_roots(c)
        assert len(got) == len(want), (c, got, want)
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-9)
        # interval restriction (lo, hi]
        lo, hi = -0.5, 1.5
        got_i = _core.sturm_real_roots(c, lo, hi)
        np.testing.assert_allclose(got_i, want[(want > lo) & (want <= hi)], rtol=1e-7, atol=1e-9)
        checked += 1
    assert checked > 300


def test_sturm_edge_cases():
    assert len(_core.sturm_real_roots(np.array([0.0, 0.0, 0.0]))) == 0
    assert len(_core.sturm_real_roots(np.array([3.0]))) == 0
    assert len(_core.sturm_real_roots(np.array([1.0, 0.0, 1.0]))) == 0  # x^2 + 1
    np.testing.assert_allclose(_core.sturm_real_roots(np.array([2.0, -4.0])), [2.0])
    # double root reported once; negligible leading coefficient dropped
    np.testing.assert_allclose(
        _core.sturm_real_roots(np.poly([1.0, 1.0, -2.0])), [-2.0, 1.0], atol=1e-7
    )
    np.testing.assert_allclose(
        _core.sturm_real_roots(np.r_[1e-20, np.poly([0.5, 3.0])]), [0.5, 3.0]
    )


# ----------------------------------------------------------------------------------------------
# P5P 1D radial


@pytest.mark.parametrize("planar", [False, True])
def test_p5p_radial_1d_recovers_pose(planar):
    rng = np.random.default_rng(10 + planar)
    trials, good, nsols = 1000, 0, []
    for _ in range(trials):
        x, X, R, t, _ = instance(rng, 5, "D", [-0.2, 0.05], [], planar=planar)
        sols = _core.p5p_radial_1d(x, X)
        nsols.append(len(sols))
        assert len(sols) <= (2 if planar else 4)
        for s in sols:  # every solution satisfies the radial constraints with positive scale
            q = X @ s["R"][:2].T + s["t"]
            assert np.all(np.sum(q * x, axis=1) > 0)
            np.testing.assert_allclose(s["R"] @ s["R"].T, np.eye(3), atol=1e-9)
            assert np.linalg.det(s["R"]) > 0
        if sols and min(pose_err(s, R, t) for s in sols) < 1e-6:
            good += 1
    assert good >= 0.99 * trials
    assert 1 <= np.mean(nsols) <= (2 if planar else 4)


def test_p5p_radial_1d_nonminimal():
    rng = np.random.default_rng(12)
    good = 0
    for _ in range(200):
        x, X, R, t, _ = instance(rng, 20, "D", [-0.2, 0.05], [])
        sols = _core.p5p_radial_1d_nonminimal(x, X)
        if sols and pose_err(sols[0], R, t) < 1e-6:  # best-cost candidate first
            good += 1
    assert good >= 198
    # noisy: close to the ground truth, and refinement does not make it worse than no refinement
    errs = []
    for _ in range(50):
        x, X, R, t, _ = instance(rng, 50, "D", [-0.2, 0.05], [])
        xn = x + rng.normal(scale=1e-4, size=x.shape)
        sols = _core.p5p_radial_1d_nonminimal(xn, X)
        assert sols
        errs.append(pose_err(sols[0], R, t))
    assert np.median(errs) < 1e-2


def test_p5p_radial_1d_degenerate():
    rng = np.random.default_rng(13)
    for _ in range(50):
        x, X, R, t, _ = instance(rng, 5, "D", [-0.2, 0.05], [])
        # collinear 3D points
        Xl = X[0] + np.outer(rng.uniform(-1, 1, 5), rng.normal(size=3))
        Xc = Xl @ R.T + t
        xl = Xc[:, :2] / Xc[:, 2:]
        assert _core.p5p_radial_1d(xl, Xl) == []
        # all image points at the principal point
        assert _core.p5p_radial_1d(np.zeros((5, 2)), X) == []
        # repeated correspondence (rank 4)
        x2, X2 = x.copy(), X.copy()
        x2[4], X2[4] = x2[3], X2[3]
        assert _core.p5p_radial_1d(x2, X2) == []
        assert _core.p5p_radial_1d(x[:4], X[:4]) == []


# ----------------------------------------------------------------------------------------------
# Upgrade solvers (t3, f, distortion) from the ground-truth 1D radial pose


def _random_params(rng, mu, lam):
    return [v * rng.uniform(0.5, 1.5) for v in mu], [v * rng.uniform(0.5, 1.5) for v in lam]


@pytest.mark.parametrize("name", list(UPGRADES))
@pytest.mark.parametrize("nonminimal", [False, True])
def test_upgrade_recovers_camera(name, nonminimal):
    model, mu0, lam0, m = UPGRADES[name]
    rng = np.random.default_rng(zlib.crc32(f"{name}-{nonminimal}".encode()))
    trials, good = 600, 0
    for _ in range(trials):
        mu, lam = _random_params(rng, mu0, lam0)
        n = 15 if nonminimal else m
        x, X, R, t, f = instance(rng, n, model, mu, lam)
        sols = _core.radial_upgrade(name, x, X, R, t[:2])
        for s in sols:
            check_cheirality(s, X, model)
            assert len(s["mu"]) == len(mu) and len(s["lambda"]) == len(lam)
        if sols and min(cam_err(s, R, t, f, mu, lam) for s in sols) < 1e-6:
            good += 1
    assert good >= 0.99 * trials


@pytest.mark.parametrize("name", list(UPGRADES))
def test_upgrade_reprojects_exactly(name):
    """The matching solution reprojects the points with the recovered model (independent check of
    the parameter conventions documented in radial_types.h)."""
    model, mu0, lam0, m = UPGRADES[name]
    rng = np.random.default_rng(5)
    for _ in range(50):
        mu, lam = _random_params(rng, mu0, lam0)
        x, X, R, t, f = instance(rng, m + 3, model, mu, lam)
        sols = _core.radial_upgrade(name, x, X, R, t[:2])
        best = min(sols, key=lambda s: cam_err(s, R, t, f, mu, lam))
        Xc = X @ best["R"].T + best["t"]
        p = Xc[:, :2] / Xc[:, 2:]
        if model == "D":
            xp = best["f"] * h(np.linalg.norm(p, axis=1), best["mu"], best["lambda"])[:, None] * p
            np.testing.assert_allclose(xp, x, atol=1e-8)
        else:
            pu = h(np.linalg.norm(x, axis=1) / best["f"], best["mu"], best["lambda"])[:, None]
            np.testing.assert_allclose(pu * x / best["f"], p, atol=1e-8)


@pytest.mark.parametrize("name", [k for k, v in UPGRADES.items() if v[0] == "D"])
def test_upgrade_minimal_d_solutions_all_explain_the_sample(name):
    """Minimal D samples: every returned solution (not only the true one) reprojects its own
    sample, as the Newton certificate of radial_upgrade_impl.h requires (roots whose polished
    reprojection error exceeds 1e-6 of the RMS radius are rejected), while the true one is kept."""
    model, mu0, lam0, m = UPGRADES[name]
    rng = np.random.default_rng(zlib.crc32(f"{name}-explain".encode()))
    found = 0
    for _ in range(300):
        mu, lam = _random_params(rng, mu0, lam0)
        x, X, R, t, f = instance(rng, m, model, mu, lam)
        sols = _core.radial_upgrade(name, x, X, R, t[:2])
        rms = np.sqrt(np.mean(np.sum(x**2, axis=1)))
        for s in sols:
            Xc = X @ s["R"].T + s["t"]
            p = Xc[:, :2] / Xc[:, 2:]
            xp = s["f"] * h(np.linalg.norm(p, axis=1), s["mu"], s["lambda"])[:, None] * p
            assert np.linalg.norm(xp - x, axis=1).max() <= 2e-6 * rms
        found += bool(sols) and min(cam_err(s, R, t, f, mu, lam) for s in sols) < 1e-6
    assert found >= 0.99 * 300


@pytest.mark.parametrize("name", list(UPGRADES))
def test_upgrade_damping_and_noise(name):
    model, mu0, lam0, m = UPGRADES[name]
    rng = np.random.default_rng(6)
    trials, close = 30, 0
    for _ in range(trials):
        mu, lam = _random_params(rng, mu0, lam0)
        x, X, R, t, f = instance(rng, 40, model, mu, lam)
        # tiny damping: still (nearly) exact on noise-free data
        sols = _core.radial_upgrade(name, x, X, R, t[:2], damping=1e-12)
        assert sols and min(cam_err(s, R, t, f, mu, lam) for s in sols) < 1e-3
        # noisy image points (~0.1 px at 1000 px half-diagonal): a solution stays close
        xn = x + rng.normal(scale=1e-4, size=x.shape)
        sols = _core.radial_upgrade(name, xn, X, R, t[:2], damping=1e-6)
        ts = [s["t"][2] for s in sols]
        assert len(ts) == len(set(np.round(ts, 9)))  # no duplicated roots after polishing
        if sols and min(abs(s["f"] - f) / f for s in sols) < 5e-3:
            close += 1
    # D(3,0) via (13) on a compressed noisy system occasionally loses the root (the paper uses the
    # PEP formulation for it): allow 1 miss in 30 there, none for the others.
    assert close >= trials - (1 if name == "d30" else 0)


@pytest.mark.parametrize("name", list(UPGRADES))
def test_upgrade_degenerate(name):
    model, mu0, lam0, m = UPGRADES[name]
    rng = np.random.default_rng(7)
    for _ in range(30):
        mu, lam = _random_params(rng, mu0, lam0)
        x, X, R, t, f = instance(rng, m + 2, model, mu, lam)
        # fronto-parallel plane (Sec. 4.3): all camera-frame depths equal
        Xc = X @ R.T + t
        zc = rng.uniform(3, 6)
        Xc = np.column_stack([Xc[:, :2] / Xc[:, 2:] * zc, np.full(len(Xc), zc)])
        Xf = (Xc - t) @ R
        for n in (m, m + 2):
            assert _core.radial_upgrade(name, x[:n], Xf[:n], R, t[:2]) == []
        # all image points at the principal point / too few points
        assert _core.radial_upgrade(name, np.zeros_like(x), X, R, t[:2]) == []
        assert _core.radial_upgrade(name, x[: m - 1], X[: m - 1], R, t[:2]) == []
        # only m - 1 informative points (one at the principal point)
        x1 = x[:m].copy()
        x1[0] = 0
        assert _core.radial_upgrade(name, x1, X[:m], R, t[:2]) == []
        # image directions orthogonal to the points (the f column of (18) is zero up to
        # rounding): a minimal sample has no camera, not one with f ~ 1e16
        Xc = X @ R.T + np.r_[t[:2], 0]
        xo = np.column_stack([-Xc[:m, 1], Xc[:m, 0]]) * rng.uniform(0.1, 0.3, size=(m, 1))
        assert _core.radial_upgrade(name, xo, X[:m], R, t[:2]) == []


def test_upgrade_cheirality_filter():
    """A pose rotated by 180 degrees about the optical axis flips the radial direction: the
    recovered solutions (if any) must still have all points in front and f > 0."""
    rng = np.random.default_rng(8)
    for name, (model, mu0, lam0, m) in UPGRADES.items():
        for _ in range(50):
            mu, lam = _random_params(rng, mu0, lam0)
            x, X, R, t, f = instance(rng, m, model, mu, lam)
            F = np.diag([-1.0, -1.0, 1.0])
            for s in _core.radial_upgrade(name, x, X, F @ R, -t[:2]):
                check_cheirality(s, X, model)


# ----------------------------------------------------------------------------------------------
# Full minimal pipeline: P5P then upgrade on the same 5 points


@pytest.mark.parametrize("name", list(UPGRADES))
def test_p5p_then_upgrade(name):
    model, mu0, lam0, m = UPGRADES[name]
    rng = np.random.default_rng(20)
    trials, good = 300, 0
    for _ in range(trials):
        mu, lam = _random_params(rng, mu0, lam0)
        x, X, R, t, f = instance(rng, 5, model, mu, lam)
        cams = []
        for p in _core.p5p_radial_1d(x, X):
            cams += _core.radial_upgrade(name, x[:m], X[:m], p["R"], p["t"])
        if cams and min(cam_err(s, R, t, f, mu, lam) for s in cams) < 1e-6:
            good += 1
    assert good >= 0.98 * trials


def test_generic_matches_specialised():
    rng = np.random.default_rng(21)
    for name, (model, mu0, lam0, m) in UPGRADES.items():
        mu, lam = _random_params(rng, mu0, lam0)
        x, X, R, t, f = instance(rng, m, model, mu, lam)
        a = _core.radial_upgrade(name, x, X, R, t[:2])
        b = _core.radial_upgrade_generic(model, len(mu), len(lam), x, X, R, t[:2])
        assert len(a) == len(b)
        for sa, sb in zip(
            sorted(a, key=lambda s: s["f"]), sorted(b, key=lambda s: s["f"]), strict=False
        ):
            assert abs(sa["f"] - sb["f"]) < 1e-8 * sa["f"]


def test_fixed_nonminimal_matches_generic():
    """Non-minimal noisy samples: the fixed-size solvers (Gram compression of the N equations onto
    the structurally nonzero coefficients, radial_upgrade_impl.h) and the runtime-sized generic
    code (SVD compression of all K (n + 1) columns) polish to the same least-squares solution."""
    rng = np.random.default_rng(zlib.crc32(b"fixed-vs-generic-nonminimal"))
    for name, (model, mu0, lam0, _m) in UPGRADES.items():
        if name == "u01":  # linear, no compression (its own closed form)
            continue
        agree = 0
        for _ in range(20):
            mu, lam = _random_params(rng, mu0, lam0)
            x, X, R, t, f = instance(rng, 40, model, mu, lam)
            x = x + rng.normal(scale=1e-3, size=x.shape)
            a = _core.radial_upgrade(name, x, X, R, t[:2])
            b = _core.radial_upgrade_generic(model, len(mu), len(lam), x, X, R, t[:2])
            if not a or not b:
                continue
            sa = min(a, key=lambda s: abs(s["f"] - f))
            sb = min(b, key=lambda s: abs(s["f"] - f))
            assert abs(sa["f"] - f) < 0.05 * f  # both near the truth (noise 1e-3)
            agree += abs(sa["f"] - sb["f"]) < 1e-7 * f and abs(sa["t"][2] - sb["t"][2]) < 1e-7 * (
                1 + abs(sb["t"][2])
            )
        assert agree >= 18, name


# ----------------------------------------------------------------------------------------------
# Polynomial eigenvalue problem (solvers/pep.h) and the D(3,3) upgrade (PEP formulation (14))


def _pep_residual(A, t, v):
    M = sum(t**k * Ak for k, Ak in enumerate(A))
    return np.linalg.norm(M @ v) / max(
        np.linalg.norm(Ak) * max(1.0, abs(t)) ** k for k, Ak in enumerate(A)
    )


@pytest.mark.parametrize("K,deg", [(1, 5), (3, 1), (3, 3), (5, 2), (4, 4), (7, 4), (1, 28)])
def test_pep_random_known_roots(K, deg):
    """Random dense matrix polynomials: the real solutions equal the real eigenvalues of the
    textbook block companion matrix (numpy), and each v is a unit null vector of A(t)."""
    rng = np.random.default_rng(zlib.crc32(f"pep-{K}-{deg}".encode()))
    for _ in range(50):
        A = [rng.normal(size=(K, K)) for _ in range(deg + 1)]
        t, vs, size, path = _core.solve_pep_real(A)
        assert size == K * deg and path == 0
        # reference: block companion of A_n^-1 A(t)
        An_inv = np.linalg.inv(A[-1])
        C = np.zeros((K * deg, K * deg))
        C[: K * (deg - 1), K:] = np.eye(K * (deg - 1))
        for k in range(deg):
            C[K * (deg - 1) :, K * k : K * (k + 1)] = -An_inv @ A[k]
        ev = np.linalg.eigvals(C)
        ref = np.sort(ev[np.abs(ev.imag) < 1e-8 * np.maximum(1, np.abs(ev))].real)
        assert len(t) == len(ref)
        np.testing.assert_allclose(t, ref, rtol=1e-7, atol=1e-7)
        for ti, vi in zip(t, vs, strict=True):
            assert abs(np.linalg.norm(vi) - 1) < 1e-12
            assert _pep_residual(A, ti, vi) < 1e-8


def test_pep_planted_roots_and_singular_leading():
    """Diagonal-in-a-random-basis PEPs with planted real roots, including zero / constant columns
    (singular leading coefficient: deflated) and a singular pencil (degenerate -> nothing)."""
    rng = np.random.default_rng(zlib.crc32(b"pep-planted"))
    for _ in range(50):
        K = 4
        roots = [rng.uniform(-3, 3, size=rng.integers(0, 4)) for _ in range(K)]
        # column j: scalar polynomial prod (t - r) (degree may be 0 -> constant column)
        polys = [np.poly(r)[::-1] if len(r) else np.array([1.0]) for r in roots]
        deg = max(len(p) for p in polys) - 1
        U = rng.normal(size=(K, K))
        A = []
        for k in range(deg + 1):
            D = np.diag([p[k] if k < len(p) else 0.0 for p in polys])
            A.append(U @ D)
        t, vs, size, path = _core.solve_pep_real(A)
        expected = np.sort(np.concatenate(roots))
        assert size == sum(len(p) - 1 for p in polys)
        # distinct planted roots (double roots across columns are fine: both returned)
        np.testing.assert_allclose(t, expected, atol=1e-7)
    # singular pencil: a zero column -> every t solves it -> degenerate, nothing returned
    A = [rng.normal(size=(3, 3)) for _ in range(3)]
    for Ak in A:
        Ak[:, 1] = 0
    assert len(_core.solve_pep_real(A)[0]) == 0
    # leading coefficient of rank 1 (not column-structured): the reversed / QZ path
    A = [rng.normal(size=(3, 3)) for _ in range(3)]
    A[2] = np.outer(rng.normal(size=3), rng.normal(size=3))
    t, vs, size, path = _core.solve_pep_real(A)
    assert path in (1, 2)
    for ti, vi in zip(t, vs, strict=True):
        assert _pep_residual(A, ti, vi) < 1e-8


D33_MU, D33_LAM = [-0.3, 0.08, -0.01], [0.2, 0.05, 0.01]


def d33_err(s, R, t, f, mu, lam, rmax=1.0):
    """Pose, focal and distortion-function error. The 6 coefficients themselves are poorly
    identifiable from 8 points (numerator/denominator trade-off of the rational function, cf. Pade
    approximants), so the distortion is compared as the function h on [0, rmax]."""
    rr = np.linspace(0, rmax, 50)
    return max(
        pose_err(s, R, t),
        abs(s["f"] - f) / f,
        np.abs(h(rr, s["mu"], s["lambda"]) - h(rr, mu, lam)).max(),
    )


@pytest.mark.parametrize("n", [8, 15])
def test_upgrade_d33_recovers_camera(n):
    rng = np.random.default_rng(zlib.crc32(f"d33-{n}".encode()))
    trials, good = 300, 0
    for _ in range(trials):
        mu, lam = _random_params(rng, D33_MU, D33_LAM)
        x, X, R, t, f = radial_instance_wide(rng, n, mu, lam)
        sols = _core.radial_upgrade("d33", x, X, R, t[:2])
        assert len(sols) <= 28  # Table 1
        for s in sols:
            check_cheirality(s, X, "D")
            assert len(s["mu"]) == 3 and len(s["lambda"]) == 3
            if n > 8:  # spurious roots of the compressed system need not reproject
                continue
            # every returned solution explains the minimal sample (exact on noise-free data)
            Xc = X @ s["R"].T + s["t"]
            p = Xc[:, :2] / Xc[:, 2:]
            xp = s["f"] * h(np.linalg.norm(p, axis=1), s["mu"], s["lambda"])[:, None] * p
            assert np.abs(xp - x).max() < 1e-6
        tol = 1e-4 if n == 8 else 1e-8
        if sols and min(d33_err(s, R, t, f, mu, lam) for s in sols) < tol:
            good += 1
    assert good >= 0.99 * trials


def test_upgrade_d33_degenerate():
    rng = np.random.default_rng(zlib.crc32(b"d33-degenerate"))
    m = 8
    for _ in range(30):
        mu, lam = _random_params(rng, D33_MU, D33_LAM)
        x, X, R, t, f = radial_instance_wide(rng, m + 2, mu, lam)
        Xc = X @ R.T + t
        zc = rng.uniform(3, 6)
        Xc = np.column_stack([Xc[:, :2] / Xc[:, 2:] * zc, np.full(len(Xc), zc)])
        Xf = (Xc - t) @ R
        for n in (m, m + 2):  # fronto-parallel plane (Sec. 4.3)
            assert _core.radial_upgrade("d33", x[:n], Xf[:n], R, t[:2]) == []
        assert _core.radial_upgrade("d33", np.zeros_like(x), X, R, t[:2]) == []
        assert _core.radial_upgrade("d33", x[: m - 1], X[: m - 1], R, t[:2]) == []
        x1 = x[:m].copy()
        x1[0] = 0
        assert _core.radial_upgrade("d33", x1, X[:m], R, t[:2]) == []


def test_upgrade_d30_pep_matches_sturm():
    """The PEP route for D(3,0) finds the same solutions as det + Sturm on minimal samples and is
    at least as accurate on non-minimal ones."""
    model, mu0, lam0, m = UPGRADES["d30"]
    rng = np.random.default_rng(zlib.crc32(b"d30-pep"))
    good = {"d30": 0, "d30_pep": 0}
    same = 0
    for _ in range(200):
        mu, lam = _random_params(rng, mu0, lam0)
        x, X, R, t, f = instance(rng, m, model, mu, lam)
        a = _core.radial_upgrade("d30", x, X, R, t[:2])
        b = _core.radial_upgrade("d30_pep", x, X, R, t[:2])
        fa = sorted(s["f"] for s in a)
        fb = sorted(s["f"] for s in b)
        # (ill-conditioned, near-double roots may differ between the two routes)
        if len(fa) == len(fb) and np.allclose(fa, fb, rtol=1e-6):
            same += 1
        x, X, R, t, f = instance(rng, 15, model, mu, lam)
        for name in good:
            sols = _core.radial_upgrade(name, x, X, R, t[:2])
            if sols and min(cam_err(s, R, t, f, mu, lam) for s in sols) < 1e-6:
                good[name] += 1
    assert same >= 0.97 * 200
    assert good["d30_pep"] >= good["d30"] - 1 and good["d30_pep"] >= 198


@pytest.mark.parametrize("balance", [True, False])
@pytest.mark.parametrize("degs", [(6, 5, 3, 1, 4, 2, 7), (2, 2, 1, 3, 3), (1, 4, 1, 4)])
def test_pep_mixed_column_degrees_vs_pencil(degs, balance):
    """Columns of different degrees (the column-degree companion form of pep.cc, balanced or
    not, transposed, and solved by misc/hessenberg_eigenvalues.h): the real solutions equal the
    finite real eigenvalues of the textbook block companion matrix (numpy, independent of
    pep.cc) of the reversed polynomial: with t = sigma + 1/s, Q(s) = s^n P(sigma + 1/s) has the
    invertible leading coefficient P(sigma), and the infinite eigenvalues of P (singular A_n)
    become s = 0."""
    from math import comb

    rng = np.random.default_rng(zlib.crc32(f"pep-mixed-{degs}".encode()))
    K, n = len(degs), max(degs)
    sigma = 0.37
    for _ in range(20):
        A = [rng.normal(size=(K, K)) for _ in range(n + 1)]
        for k in range(n + 1):
            for j, m in enumerate(degs):
                if k > m:
                    A[k][:, j] = 0
        t, vs, size, path = _core.solve_pep_real(A, balance=balance)
        assert size == sum(degs) and path == 0
        # Q(s) = sum_k A_k (sigma s + 1)^k s^(n-k) = sum_j B_j s^j
        B = [np.zeros((K, K)) for _ in range(n + 1)]
        for k in range(n + 1):
            for i in range(k + 1):
                B[i + n - k] += comb(k, i) * sigma**i * A[k]
        Binv = np.linalg.inv(B[n])
        C = np.zeros((n * K, n * K))  # companion of the monic Q: C w = s w
        C[: K * (n - 1), K:] = np.eye(K * (n - 1))
        for j in range(n):
            C[K * (n - 1) :, K * j : K * (j + 1)] = -Binv @ B[j]
        sv = np.linalg.eigvals(C)
        sv = sv[np.argsort(np.abs(sv))]
        n_inf = n * K - sum(degs)  # s = 0: the infinite eigenvalues of P
        assert np.all(np.abs(sv[:n_inf]) < 1e-8 * np.abs(sv).max())
        ev = sigma + 1.0 / sv[n_inf:]
        assert len(ev) == sum(degs)
        ref = np.sort(ev[np.abs(ev.imag) < 1e-8 * np.maximum(1, np.abs(ev))].real)
        assert len(t) == len(ref)
        np.testing.assert_allclose(t, ref, rtol=1e-7, atol=1e-7)
        for ti, vi in zip(t, vs, strict=True):
            assert _pep_residual(A, ti, vi) < 1e-8


# ----------------------------------------------------------------------------------------------
# U(1,0) minimal closed form (upgrade_u10.cc): quadratic (13) in closed form + closed-form recovery


def _u10_reference(x, X, R, t12):
    """Independent U(1,0) minimal solve in numpy: det of A(t3) (eq. (12), rows
    (-beta, s^3 d, s d), d = z + t3, camera-frame units) by Laplace expansion with numpy
    polynomials, numpy roots with all d > 0, then (f, mu') by lstsq; returns [(t3, f, mu)]."""
    Xc = X @ R.T
    Xc[:, :2] += t12
    s = np.linalg.norm(x, axis=1)
    beta = np.sum(x * Xc[:, :2], axis=1) / s
    z = Xc[:, 2]
    d = [np.array([1.0, zi]) for zi in z]  # highest degree first
    det = np.zeros(3)
    for i in range(3):
        j, k = [r for r in range(3) if r != i]
        minor = np.polysub(
            np.polymul(s[j] ** 3 * d[j], s[k] * d[k]), np.polymul(s[k] ** 3 * d[k], s[j] * d[j])
        )
        det = np.polyadd(det, (-1) ** i * -beta[i] * minor)
    out = []
    for r in np.roots(det):
        if abs(r.imag) > 1e-9 * max(1, abs(r)) or not np.all(z + r.real > 0):
            continue
        t3 = r.real
        M = np.column_stack([-beta / (z + t3), s**3])
        th = np.linalg.lstsq(M, -s, rcond=None)[0]
        if th[0] > 0:
            out.append((t3, th[0], th[1] * th[0] ** 2))
    return sorted(out)


def test_u10_closed_form_vs_numpy_and_sturm():
    """Exact and perturbed (inconsistent, so that the quadratic has arbitrary roots, often two
    valid ones) minimal samples: the closed-form path agrees with the independent numpy solve and
    with the generic Sturm route (radial_upgrade.cc)."""
    model, mu0, lam0, m = UPGRADES["u10"]
    rng = np.random.default_rng(zlib.crc32(b"u10-closed-form"))
    two, compared = 0, 0
    for trial in range(400):
        mu, lam = _random_params(rng, mu0, lam0)
        x, X, R, t, f = instance(rng, m, model, mu, lam)
        if trial % 2:
            x = x * (1 + rng.normal(scale=0.2, size=(m, 1)))
        ref = _u10_reference(x, X, R, t[:2])
        a = sorted(
            (s["t"][2], s["f"], s["mu"][0]) for s in _core.radial_upgrade("u10", x, X, R, t[:2])
        )
        b = sorted(
            (s["t"][2], s["f"], s["mu"][0])
            for s in _core.radial_upgrade_generic("U", 1, 0, x, X, R, t[:2])
        )
        # skip near-double roots / roots at the cheirality boundary (ill-posed counts)
        if len(ref) != len(a) or len(b) != len(a):
            Xc = X @ R.T + np.r_[t[:2], 0]
            assert any(
                abs(r1[0] - r2[0]) < 1e-5 * (1 + abs(r1[0]))
                for r1 in ref + a + b
                for r2 in ref + a + b
                if r1 is not r2
            ) or any(np.min(Xc[:, 2]) + r[0] < 1e-5 for r in ref + a + b)
            continue
        compared += 1
        two += len(a) == 2
        for sa, sb, sr in zip(a, b, ref, strict=True):
            for va, vb, vr in zip(sa, sb, sr, strict=True):
                assert abs(va - vr) < 1e-7 * (1 + abs(vr))
                assert abs(va - vb) < 1e-7 * (1 + abs(vb))
    assert compared >= 390 and two >= 20


def test_u10_minimal_damping_and_degenerate_radii():
    """Minimal samples with damping (the fixed-size damped recovery of eq. (19)) agree with the
    generic code; equal image radii (mu' column proportional to the constant one, det (13)
    identically zero) and image directions orthogonal to the points (f column zero) give nothing."""
    model, mu0, lam0, m = UPGRADES["u10"]
    rng = np.random.default_rng(zlib.crc32(b"u10-damping-degenerate"))
    for _ in range(50):
        mu, lam = _random_params(rng, mu0, lam0)
        x, X, R, t, f = instance(rng, m, model, mu, lam)
        a = _core.radial_upgrade("u10", x, X, R, t[:2], damping=1e-3)
        b = _core.radial_upgrade_generic("U", 1, 0, x, X, R, t[:2], damping=1e-3)
        assert len(a) == len(b)
        for sa, sb in zip(
            sorted(a, key=lambda s: s["f"]), sorted(b, key=lambda s: s["f"]), strict=True
        ):
            assert abs(sa["f"] - sb["f"]) < 1e-8 * sb["f"]
            assert abs(sa["mu"][0] - sb["mu"][0]) < 1e-8 * (1 + abs(sb["mu"][0]))
        xe = x / np.linalg.norm(x, axis=1, keepdims=True) * 0.5
        assert _core.radial_upgrade("u10", xe, X, R, t[:2]) == []
        assert _core.radial_upgrade_generic("U", 1, 0, xe, X, R, t[:2]) == []
        Xc = X @ R.T + np.r_[t[:2], 0]
        xo = np.column_stack([-Xc[:, 1], Xc[:, 0]]) * rng.uniform(0.1, 0.3, size=(m, 1))
        assert _core.radial_upgrade("u10", xo, X, R, t[:2]) == []

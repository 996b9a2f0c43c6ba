"""L2 radial bundle adjustment with known rotations (radsfm.radial_ba)."""

from __future__ import annotations

import numpy as np
import pytest

from radsfm.config import KnownRotationConfig
from radsfm.known_rotation import solve_known_rotation
from radsfm.known_rotation.radial_ba import radial_bundle_adjust, radial_residuals_signed
from radsfm.synthetic.known_rotation import make_ring_scene, make_scene


def _gauge_fit(X, X_true):
    """Least-squares X ~ s X_true + d (the gauge of known-rotation SfM: scale and translation);
    returns the residual 3D errors in the truth's units."""
    n = len(X)
    A = np.c_[X_true.reshape(-1, 1), np.kron(np.ones((n, 1)), np.eye(3))]
    sol, *_ = np.linalg.lstsq(A, X.reshape(-1), rcond=None)
    return np.linalg.norm((X - (sol[0] * X_true + sol[1:])) / sol[0], axis=1)


def _well_seen(problem, min_views=4):
    """Observations of points seen by >= min_views cameras (a radial view gives one equation per
    point: 3 views determine a point only just; the LP drops points seen by fewer than 3)."""
    views = np.bincount(problem.obs_point, minlength=problem.num_points)
    return views[problem.obs_point] >= min_views


def _cost(R, t, X, cam, pt, x):
    r, _ = radial_residuals_signed(R, t, X, cam, pt, x)
    return 0.5 * float(r @ r)


@pytest.mark.parametrize("seed", [0, 1])
def test_noise_free_recovers_truth_from_perturbed_start(seed):
    problem, truth = make_scene(10, 120, seed=seed, noise=0.0)
    u = _well_seen(problem)
    cam, pt, x = problem.obs_cam[u], problem.obs_point[u], problem.centred()[u]
    rng = np.random.default_rng(seed)
    t0 = truth["t"][:, :2] + rng.normal(size=(problem.num_cameras, 2)) * 0.02
    X0 = truth["X"] + rng.normal(size=truth["X"].shape) * 0.02
    res = radial_bundle_adjust(problem.R, t0, X0, cam, pt, x)
    assert res.converged
    assert np.max(np.abs(res.residuals)) < 1e-6
    seen = np.unique(pt)
    assert np.max(_gauge_fit(res.X[seen], truth["X"][seen])) < 1e-6


def test_duplicate_observations_of_a_point_in_one_image():
    problem, truth = make_scene(8, 80, seed=3, noise=0.0)
    u = _well_seen(problem)
    x = problem.centred()[u]
    # Every observation twice (the pairs of the Schur complement include same-image pairs).
    cam = np.concatenate([problem.obs_cam[u], problem.obs_cam[u]])
    pt = np.concatenate([problem.obs_point[u], problem.obs_point[u]])
    xx = np.concatenate([x, x])
    rng = np.random.default_rng(3)
    X0 = truth["X"] + rng.normal(size=truth["X"].shape) * 0.01
    res = radial_bundle_adjust(problem.R, truth["t"][:, :2], X0, cam, pt, xx)
    assert np.max(np.abs(res.residuals)) < 1e-6
    seen = np.unique(pt)
    assert np.max(_gauge_fit(res.X[seen], truth["X"][seen])) < 1e-6


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_refines_the_lp_solution_towards_the_truth(seed):
    problem, truth = make_scene(12, 200, seed=seed, noise=0.5)
    x = problem.centred()
    lp = solve_known_rotation(problem, KnownRotationConfig(tolerance=1e-2))
    u = lp.obs_used
    cam, pt, xu = problem.obs_cam[u], problem.obs_point[u], x[u]
    res = radial_bundle_adjust(problem.R, lp.t, lp.X, cam, pt, xu)
    # A local minimum of the sum of squares: no worse than the truth's, lower than the LP's.
    cost_truth = _cost(problem.R, truth["t"][:, :2], truth["X"], cam, pt, xu)
    assert res.final_cost <= cost_truth
    assert res.final_cost < _cost(problem.R, lp.t, lp.X, cam, pt, xu)
    # Stationary: the central-difference gradient of the cost (independent of the Jacobian).
    h = 1e-6
    for k in range(5):
        j = int(pt[k * 7])
        for a in range(3):
            Xp, Xm = res.X.copy(), res.X.copy()
            Xp[j, a] += h
            Xm[j, a] -= h
            g = _cost(problem.R, res.t, Xp, cam, pt, xu) - _cost(problem.R, res.t, Xm, cam, pt, xu)
            assert abs(g / (2 * h)) < 1e-3 * max(1.0, res.final_cost)
    # Closer to the truth in 3D (maximum likelihood vs minimax).
    pts = np.unique(pt)
    e_lp = np.sqrt(np.mean(_gauge_fit(lp.X[pts], truth["X"][pts]) ** 2))
    e_ba = np.sqrt(np.mean(_gauge_fit(res.X[pts], truth["X"][pts]) ** 2))
    assert e_ba < e_lp


def test_start_behind_a_camera_is_rejected():
    problem, truth = make_scene(6, 40, seed=4, noise=0.0)
    x = problem.centred()
    with pytest.raises(ValueError, match="behind"):
        radial_bundle_adjust(
            problem.R, -truth["t"][:, :2], -truth["X"], problem.obs_cam, problem.obs_point, x
        )


@pytest.mark.parametrize("scene", ["cloud", "ring"])
def test_stacked_pairwise_and_sparse_schur_complements_agree(monkeypatch, scene):
    """The camera Schur complement by one stacked product and dense solve, and by the sparse
    system of the core (the path above MAX_STACKED_COUPLING) take the same steps, duplicate
    observations included; the ring's cameras share points with their neighbours only, so its
    sparse pattern has absent blocks."""
    import radsfm.known_rotation.radial_ba as rba

    if scene == "cloud":
        problem, truth = make_scene(8, 80, seed=5, noise=0.5)
    else:
        problem, truth = make_ring_scene(40, 60, seed=5, noise=0.5)
    u = _well_seen(problem)
    cam = np.concatenate([problem.obs_cam[u], problem.obs_cam[u][:20]])
    pt = np.concatenate([problem.obs_point[u], problem.obs_point[u][:20]])
    x = problem.centred()[u]
    x = np.concatenate([x, x[:20]])
    rng = np.random.default_rng(5)
    X0 = truth["X"] + rng.normal(size=truth["X"].shape) * 0.02
    args = (problem.R, truth["t"][:, :2], X0, cam, pt, x)
    stacked = radial_bundle_adjust(*args, max_iterations=5)
    monkeypatch.setattr(rba, "MAX_STACKED_COUPLING", 0)
    sparse = radial_bundle_adjust(*args, max_iterations=5)
    assert stacked.iterations == sparse.iterations
    assert np.allclose(stacked.X, sparse.X, rtol=1e-9, atol=1e-9)
    assert np.allclose(stacked.t, sparse.t, rtol=1e-9, atol=1e-9)
    assert stacked.final_cost < stacked.initial_cost


def test_reduced_camera_system_is_the_dense_schur_complement():
    """_core.ReducedCameraSystem against numpy: S = blockdiag(U) - sum over all pairs (m, n) of
    observations of each point of Y_m W_n^T, with Y_m = W_m V_j^-1 (V_j SPD, so S is symmetric),
    built densely on a chain of cameras with a point seen twice by one camera and an unobserved
    camera, then S^-1 rhs; an indefinite S gives None; indices out of range are refused."""
    from radsfm import _core

    rng = np.random.default_rng(0)
    ni, nj, dc, dp = 6, 5, 2, 3
    obs_cam = np.array([0, 1, 1, 2, 2, 3, 3, 4, 4, 0, 2, 2], np.int64)
    obs_point = np.array([0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4, 4], np.int64)
    m = len(obs_cam)
    W = rng.normal(size=(m, dc, dp))
    A = rng.normal(size=(nj, dp, dp))
    V = A @ A.transpose(0, 2, 1) + np.eye(dp)
    Y = W @ np.linalg.inv(V)[obs_point]
    U = rng.normal(size=(ni, dc, dc))
    U = U @ U.transpose(0, 2, 1) + 20 * np.eye(dc)
    S = np.zeros((dc * ni, dc * ni))
    for i in range(ni):
        S[dc * i : dc * i + dc, dc * i : dc * i + dc] = U[i]
    for a in range(m):
        for b in range(m):
            if obs_point[a] == obs_point[b]:
                i, k = obs_cam[a], obs_cam[b]
                S[dc * i : dc * i + dc, dc * k : dc * k + dc] -= Y[a] @ W[b].T
    assert np.allclose(S, S.T) and np.all(np.linalg.eigvalsh(S) > 0)
    system = _core.ReducedCameraSystem(dc, dp, ni, nj, obs_cam, obs_point)
    # the diagonal, the chain (1,0) (2,1) (3,2) (4,3), point 4 seen by 4, 0, 2: (4,0) (4,2) (2,0)
    assert system.num_blocks == ni + 7
    rhs = rng.normal(size=dc * ni)
    x = system.solve(U, Y, W, rhs)
    assert np.allclose(x, np.linalg.solve(S, rhs), rtol=1e-12, atol=1e-12)
    assert system.solve(-U, Y, W, rhs) is None
    with pytest.raises(ValueError, match="out of range"):
        _core.ReducedCameraSystem(dc, dp, ni, nj, np.full(m, ni, np.int64), obs_point)

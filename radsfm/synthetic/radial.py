"""Seeded instances for the radial-distortion pose solvers (paper 001), shared by the tests and
`radsfm bench localize`. Conventions as in radsfm/csrc/solvers/radial_types.h: cam_from_world,
h(r) = (1 + sum mu_k r^2k) / (1 + sum lambda_k r^2k); D models x = f h(|p|) p, U models
p = h(|x| / f) x / f, with p the pinhole projection and x the centred image point."""

from __future__ import annotations

import numpy as np


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniform random rotation (from a normalised Gaussian quaternion)."""
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rational_h(r, mu, lam):
    """The rational radial model h(r) of paper 001 eq. (4)."""
    num = 1 + sum(m * r ** (2 * (k + 1)) for k, m in enumerate(mu))
    den = 1 + sum(v * r ** (2 * (k + 1)) for k, v in enumerate(lam))
    return num / den


def radial_instance(rng: np.random.Generator, n: int, kind: str, mu, lam, planar: bool = False):
    """Noise-free instance in normalised units: (x (n,2), X (n,3), R, t, f); kind 'D' or 'U'.

    Non-planar: random pose, depths in [2, 8]; D data sample pinhole projections and distort them,
    U data sample image points and undistort them. Planar: a Z = 0 board seen from a generic
    viewpoint (D model)."""
    R = random_rotation(rng)
    f = rng.uniform(0.5, 2.0)
    t = rng.normal(size=3) * 2
    if planar:
        t = np.array([rng.normal(), rng.normal(), rng.uniform(5, 8)])
        X = np.column_stack([rng.uniform(-2, 2, size=(n, 2)), np.zeros(n)])
        Xc = X @ R.T + t
        if np.any(Xc[:, 2] < 0.5):
            return radial_instance(rng, n, kind, mu, lam, planar)
        p = Xc[:, :2] / Xc[:, 2:]
        x = f * rational_h(np.linalg.norm(p, axis=1), mu, lam)[:, None] * p
        return x, X, R, t, f
    z = rng.uniform(2, 8, size=n)
    if kind == "U":
        x = rng.uniform(-0.8, 0.8, size=(n, 2))
        p = rational_h(np.linalg.norm(x, axis=1) / f, mu, lam)[:, None] * x / f
    else:
        p = rng.uniform(-0.6, 0.6, size=(n, 2)) / f
        x = f * rational_h(np.linalg.norm(p, axis=1), mu, lam)[:, None] * p
    Xc = np.column_stack([p * z[:, None], z])
    X = (Xc - t) @ R  # R^T (Xc - t)
    return x, X, R, t, f


def radial_instance_wide(rng: np.random.Generator, n: int, mu, lam, rmax: float = 1.0):
    """Noise-free wide-angle D instance (|p| up to rmax, i.e. 90 deg FOV for rmax = 1; f in
    [0.8, 1.5]): the sampling of the D(3,3) tests, whose 6 coefficients need the wide range to be
    determined. Returns (x (n,2), X (n,3), R, t, f)."""
    R = random_rotation(rng)
    f = rng.uniform(0.8, 1.5)
    t = rng.normal(size=3) * 2
    z = rng.uniform(2, 8, size=n)
    r = np.sqrt(rng.uniform(0.01, 1.0, size=n)) * rmax
    a = rng.uniform(0, 2 * np.pi, size=n)
    p = np.column_stack([r * np.cos(a), r * np.sin(a)])
    x = f * rational_h(r, mu, lam)[:, None] * p
    Xc = np.column_stack([p * z[:, None], z])
    return x, (Xc - t) @ R, R, t, f

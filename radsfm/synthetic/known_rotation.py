"""Synthetic known-rotation scenes with the protocol of paper 002, Table 1 (tests and benchmarks).

Random cameras on a sphere of radius 4-6 looking near the origin, points ~ N(0, 0.8^2 I), polynomial
radial distortion (18) with (k1, k2, k3) = s (-1.5, 0.75, 0.5), s ~ U[0, 1] per image on normalised
coordinates, Gaussian pixel noise and optional uniform outliers.
"""

from __future__ import annotations

import numpy as np

from radsfm.geometry import look_at
from radsfm.known_rotation.problem import KnownRotationProblem

__all__ = ["K_DIRECTION", "distort_project", "look_at", "make_scene"]

K_DIRECTION = np.array([-1.5, 0.75, 0.5])


def distort_project(R, t, X, f, pp, k):
    """Pixels of X in a camera with polynomial radial distortion (18); also r^2 and depth."""
    Y = X @ R.T + t
    u = Y[:, :2] / Y[:, 2:3]
    r2 = (u * u).sum(1)
    fr = 1 + k[0] * r2 + k[1] * r2**2 + k[2] * r2**3
    return f * u * fr[:, None] + pp, r2, Y[:, 2]


def make_scene(
    num_cams=15,
    num_points=200,
    seed=0,
    noise=0.5,
    outlier_frac=0.0,
    f=1000.0,
    w=1600,
    h=1200,
    keep=0.7,
):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(num_points, 3)) * 0.8
    R = np.zeros((num_cams, 3, 3))
    t = np.zeros((num_cams, 3))
    for i in range(num_cams):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        c = d * rng.uniform(4, 6)
        target = rng.normal(size=3) * 0.3
        R[i] = look_at(c, target, up=(0.0, 0.0, 1.0), roll=rng.uniform(0, 2 * np.pi),
                       parallel_tol=0.9)  # fmt: skip
        t[i] = -R[i] @ c
    k = rng.uniform(0, 1, num_cams)[:, None] * K_DIRECTION
    pp = np.array([w / 2, h / 2]) + rng.uniform(-10, 10, (num_cams, 2))
    cams, pts, xy = [], [], []
    for i in range(num_cams):
        px, r2, z = distort_project(R[i], t[i], X, f, pp[i], k[i])
        ok = (z > 0.1) & (r2 < 0.36) & np.all((px > 0) & (px < [w, h]), axis=1)
        ok &= rng.uniform(size=num_points) < keep
        idx = np.flatnonzero(ok)
        cams.append(np.full(len(idx), i))
        pts.append(idx)
        xy.append(px[idx])
    cam, pt, xy = np.concatenate(cams), np.concatenate(pts), np.concatenate(xy)
    xy = xy + rng.normal(size=xy.shape) * noise
    outlier = np.zeros(len(cam), bool)
    if outlier_frac > 0:
        n = int(round(outlier_frac * len(cam)))
        o = rng.choice(len(cam), n, replace=False)
        xy[o] = rng.uniform([0, 0], [w, h], (n, 2))
        outlier[o] = True
    problem = KnownRotationProblem(R, pp, cam, pt, xy, num_points, focal=np.full(num_cams, f))
    return problem, dict(R=R, t=t, X=X, k=k, outlier=outlier)

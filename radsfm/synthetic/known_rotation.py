"""Synthetic known-rotation scenes with the protocol of paper 002, Table 1 (tests and benchmarks).

Random cameras on a sphere of radius 4-6 looking near the origin, points ~ N(0, 0.8^2 I), polynomial
radial distortion (18) with (k1, k2, k3) = s (-1.5, 0.75, 0.5), s ~ U[0, 1] per image on normalised
coordinates, Gaussian pixel noise and optional uniform outliers.

``make_ring_scene``: the same cameras and noise at scale with locality (what large real scenes
have): points on a ring "facade", cameras outside it looking inwards at the facade near them, so
each camera shares points only with its neighbours along the ring and the camera Schur complement
of the LP is sparse (in ``make_scene`` every camera sees the same cloud: it is dense).
"""

from __future__ import annotations

import numpy as np

from radsfm.geometry import look_at
from radsfm.known_rotation.problem import KnownRotationProblem

__all__ = ["K_DIRECTION", "distort_project", "look_at", "make_ring_scene", "make_scene"]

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


def make_ring_scene(num_cams=500, obs_per_cam=200, track=8.0, seed=0, noise=0.5, f=1000.0,
                    w=1600, h=1200, keep=0.7):  # fmt: skip
    """Cameras around a ring facade (see the module docstring): ``num_cams`` cameras ~5 units
    outside a ring of points (depth spread 1, height 3), each aimed at a random facade point
    within 1.5 units of the foot of its position, roll random. The ring's radius gives ~``track``
    cameras per point and the point count ~``obs_per_cam`` observations per camera (both
    approximate: visibility is the image bounds, r^2 < 0.36 and ``keep`` as in ``make_scene``).
    Only the points within the camera's angular window are projected (scales to 10^6 obs)."""
    rng = np.random.default_rng(seed)
    # A point at depth ~5 is in view (|tan| < 0.6 horizontally, w/h framing) over ~6 units of
    # the ring and kept with probability `keep`: about 6 * keep cameras per unit of arc per track.
    arc = num_cams * 6.0 * keep / track
    radius = arc / (2 * np.pi)
    num_points = int(round(num_cams * obs_per_cam / track))
    phi = rng.uniform(0, 2 * np.pi, num_points)
    rad = radius + rng.uniform(-0.5, 0.5, num_points)
    X = np.stack([rad * np.cos(phi), rad * np.sin(phi), rng.uniform(-1.5, 1.5, num_points)], 1)
    order = np.argsort(phi)
    phi, X = phi[order], X[order]
    R = np.zeros((num_cams, 3, 3))
    t = np.zeros((num_cams, 3))
    theta = np.sort(rng.uniform(0, 2 * np.pi, num_cams))
    window = 8.0 / radius  # angular half-width of the candidate points (beyond the view)
    k = rng.uniform(0, 1, num_cams)[:, None] * K_DIRECTION
    pp = np.array([w / 2, h / 2]) + rng.uniform(-10, 10, (num_cams, 2))
    cams, pts, xy = [], [], []
    for i in range(num_cams):
        r_cam = radius + rng.uniform(4.5, 5.5)
        c = np.array([r_cam * np.cos(theta[i]), r_cam * np.sin(theta[i]), rng.uniform(-0.5, 0.5)])
        a = theta[i] + rng.uniform(-1.5, 1.5) / radius
        target = np.array([radius * np.cos(a), radius * np.sin(a), rng.uniform(-1.0, 1.0)])
        R[i] = look_at(c, target, up=(0.0, 0.0, 1.0), roll=rng.uniform(0, 2 * np.pi))
        t[i] = -R[i] @ c
        # Candidates: the points with |phi - theta| < window, across the 0 / 2 pi seam.
        lo, hi = theta[i] - window, theta[i] + window
        idx = np.concatenate([np.arange(np.searchsorted(phi, lo + s), np.searchsorted(phi, hi + s))
                              for s in (-2 * np.pi, 0.0, 2 * np.pi)])  # fmt: skip
        px, r2, z = distort_project(R[i], t[i], X[idx], f, pp[i], k[i])
        ok = (z > 0.1) & (r2 < 0.36) & np.all((px > 0) & (px < [w, h]), axis=1)
        ok &= rng.uniform(size=len(idx)) < keep
        cams.append(np.full(int(ok.sum()), i))
        pts.append(idx[ok])
        xy.append(px[ok])
    cam, pt, xy = np.concatenate(cams), np.concatenate(pts), np.concatenate(xy)
    xy = xy + rng.normal(size=xy.shape) * noise
    problem = KnownRotationProblem(R, pp, cam, pt, xy, num_points, focal=np.full(num_cams, f))
    return problem, dict(R=R, t=t, X=X, k=k, outlier=np.zeros(len(cam), bool))

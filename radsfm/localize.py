"""Localisation of images from their 2D-3D matches: pose, focal length and distortion (paper 001).

``localize(model, config)`` is the library entry point (the CLI only parses, loads, writes and
renders). For every selected registered image, its points2D linked to points3D are its matches; its
current pose, focal length and distortion are ignored and only the principal point is taken from
its camera. The C++ core (``_core.localize_radial``: 1D radial P5P + upgrade solver under
LO-RANSAC, see ``radsfm/csrc/solvers/radial_types.h`` for the conventions) estimates
cam_from_world, f and a rational distortion D(mu, lambda) or undistortion U(mu, lambda) model;
``distortion: auto`` runs several models and picks one by a BIC-like score. Each localised image
gets its own new COLMAP camera (and trivial rig): D(1,0) -> SIMPLE_RADIAL, D(2,0) -> RADIAL,
D(3,0) -> FULL_OPENCV, U(0,1) -> SIMPLE_DIVISION exactly; other models (or another
``camera_model``) are refitted on a dense grid of rays through the inliers' range (closed-form
radial start, then Levenberg-Marquardt with the core's exact Jacobian
``_core.camera_params_jacobian``), and the fit error is reported. Images with too few matches, or
whose localisation fails, keep their input pose and camera; the report says why. Degenerate views
(paper 001 Sec. 4.3: a planar scene seen nearly face-on, f poorly conditioned by the Gauss-Newton
covariance, or f implausible for the image size) get ``degenerate``, ``warnings`` and
``focal_rel_std`` in the report, and are written (``on_degenerate: keep``) or left with their
input pose and camera (``reject``). The input's cameras stay in the model
(pycolmap cannot delete a camera), unused by the localised images.
"""

from __future__ import annotations

import copy
import math
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pycolmap

from radsfm import _core
from radsfm.config import ConfigError, LocalizeConfig
from radsfm.geometry import rotation_angle_deg
from radsfm.io.colmap import Model, ModelError, check_model, extract_arrays
from radsfm.report.stats import error_stats

# Core model name -> (kind, np, nd).
MODELS: dict[str, tuple[str, int, int]] = {
    "D10": ("D", 1, 0),
    "D20": ("D", 2, 0),
    "D30": ("D", 3, 0),
    "D33": ("D", 3, 3),
    "U01": ("U", 0, 1),
    "U10": ("U", 1, 0),
    "U02": ("U", 0, 2),
    "U03": ("U", 0, 3),
}
# What the core implements.
IMPLEMENTED = ("D10", "D20", "D30", "D33", "U01", "U10", "U02", "U03")
# The COLMAP model each rational model maps to exactly (others are refitted).
NATURAL_CAMERA = {
    "D10": "SIMPLE_RADIAL",
    "D20": "RADIAL",
    "D30": "FULL_OPENCV",
    "D33": "FULL_OPENCV",
    "U01": "SIMPLE_DIVISION",
}
# Refit targets of the models without a COLMAP counterpart: the one that fits best is written.
REFIT_TARGETS = ("FULL_OPENCV", "OPENCV_FISHEYE")
# Rayleigh median: the median of |e| for isotropic 2D Gaussian noise of per-axis std sigma.
_RAYLEIGH_MEDIAN = math.sqrt(2.0 * math.log(2.0))
_MIN_SIGMA_PX = 0.05  # floor of the noise estimate of the auto score (noise-free data)


def paper_name(code: str) -> str:
    """'D20' -> 'D(2,0)'."""
    kind, n_p, n_d = MODELS[code]
    return f"{kind}({n_p},{n_d})"


def parse_distortion(value: Any, key: str = "localize.distortion") -> str:
    """'auto', or a model in paper ('D(2,0)') or core ('D20') spelling -> 'auto' / 'D20'.

    Raises ConfigError for unknown names."""
    choices = "auto, " + ", ".join(paper_name(c) for c in IMPLEMENTED)
    if not isinstance(value, str):
        raise ConfigError(f"{key} must be one of {choices}, got {value!r}")
    s = re.sub(r"[\s(),]", "", value).upper()
    if s == "AUTO":
        return "auto"
    if s not in IMPLEMENTED:
        raise ConfigError(f"{key} must be one of {choices}, got {value!r}")
    return s


def check_camera_model(name: Any, key: str = "localize.camera_model") -> str:
    from radsfm.cameras import SUPPORTED_MODELS

    if not isinstance(name, str) or name.upper() not in SUPPORTED_MODELS:
        raise ConfigError(
            f"{key} must be a COLMAP camera model ({', '.join(SUPPORTED_MODELS)}), got {name!r}"
        )
    return name.upper()


# --- rational model helpers -----------------------------------------------------------------------


def project(
    X_cam_or_world: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    f: float,
    mu,
    lam,
    code: str,
    pp: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of points through the rational model (the core's project_radial)."""
    X = np.ascontiguousarray(X_cam_or_world, dtype=np.float64).reshape(-1, 3)
    uv, valid = _core.project_radial(
        X,
        np.ascontiguousarray(R, dtype=np.float64),
        np.ascontiguousarray(t, dtype=np.float64),
        float(f),
        [float(v) for v in mu],
        [float(v) for v in lam],
        code,
        np.ascontiguousarray(pp, dtype=np.float64),
    )
    uv = np.array(uv, dtype=np.float64).reshape(-1, 2)
    valid = np.asarray(valid, dtype=bool).reshape(-1) & np.all(np.isfinite(uv), axis=1)
    uv[~valid] = np.nan
    return uv, valid


def colmap_project(camera: pycolmap.Camera, X_cam: np.ndarray) -> np.ndarray:
    """Pixels of camera-frame points through a COLMAP camera (NaN behind or invalid)."""
    X_cam = np.ascontiguousarray(X_cam, dtype=np.float64).reshape(-1, 3)
    if len(X_cam) == 0:
        return np.zeros((0, 2))
    uv = np.array(camera.img_from_cam(X_cam), dtype=np.float64).reshape(-1, 2)
    uv[X_cam[:, 2] <= 0] = np.nan
    return uv


def _errors(uv: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(uv - x, axis=1)


def exact_camera_params(
    code: str, f: float, mu, lam, pp: np.ndarray, camera_model: str
) -> np.ndarray | None:
    """COLMAP params reproducing the rational model exactly, or None if ``camera_model`` cannot.

    D(n_p, n_d) is OpenCV's radial factor (1 + k1 r^2 + ...) / (1 + k4 r^2 + ...) on the pinhole
    point; U(0,1) is COLMAP's division model p = x_n / (1 + k |x_n|^2) with x_n = (pixel - pp) / f
    (same sign and normalisation as pycolmap's SIMPLE_DIVISION / DIVISION)."""
    kind = MODELS[code][0]
    mu = [float(v) for v in mu]
    lam = [float(v) for v in lam]
    cx, cy = float(pp[0]), float(pp[1])
    if kind == "D":
        m = mu + [0.0] * (3 - len(mu))
        d = lam + [0.0] * (3 - len(lam))
        if camera_model == "SIMPLE_RADIAL" and not any(m[1:]) and not any(d):
            return np.array([f, cx, cy, m[0]])
        if camera_model == "RADIAL" and not m[2] and not any(d):
            return np.array([f, cx, cy, m[0], m[1]])
        if camera_model == "OPENCV" and not m[2] and not any(d):
            return np.array([f, f, cx, cy, m[0], m[1], 0.0, 0.0])
        if camera_model == "FULL_OPENCV":
            return np.array([f, f, cx, cy, m[0], m[1], 0.0, 0.0, m[2], d[0], d[1], d[2]])
        return None
    if code == "U01":
        if camera_model == "SIMPLE_DIVISION":
            return np.array([f, cx, cy, lam[0]])
        if camera_model == "DIVISION":
            return np.array([f, f, cx, cy, lam[0]])
    return None


def ray_grid(inlier_rays: np.ndarray, n: int) -> np.ndarray:
    """(M, 3) rays (p, 1) on an n x n grid over the bounding box of the inliers' pinhole points p,
    restricted to |p| <= max |p| of the inliers (the range the model was estimated on)."""
    p = inlier_rays[:, :2] / inlier_rays[:, 2:3]
    lo, hi = p.min(axis=0), p.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], n), np.linspace(lo[1], hi[1], n))
    g = np.column_stack([gx.ravel(), gy.ravel()])
    r_max = float(np.max(np.linalg.norm(p, axis=1)))
    g = g[np.linalg.norm(g, axis=1) <= r_max * (1 + 1e-12)]
    g = np.vstack([g, p])  # the inliers' own rays too
    return np.column_stack([g, np.ones(len(g))])


def _lstsq(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares of a tall system by modified Gram-Schmidt with re-orthogonalisation on the
    column-scaled matrix (as accurate as Householder QR; columns dependent to 1e-13 get 0).
    Deliberately no LAPACK on the tall matrix: the threaded OpenBLAS lstsq / QR of a 1600 x 7
    system takes milliseconds on a busy machine, these few matrix-vector products microseconds."""
    n = np.linalg.norm(A, axis=0)
    n[n == 0] = 1.0
    Q = A / n
    p = Q.shape[1]
    R = np.zeros((p, p))
    for j in range(p):
        v = Q[:, j].copy()
        for _ in range(2):  # "twice is enough"
            h = Q[:, :j].T @ v
            v -= Q[:, :j] @ h
            R[:j, j] += h
        d = float(np.linalg.norm(v))
        if d < 1e-13:  # dependent column: parameter fixed at 0
            Q[:, j], R[:j, j], R[j, j] = 0.0, 0.0, 1.0
        else:
            Q[:, j], R[j, j] = v / d, d
    return np.linalg.solve(R, Q.T @ b) / n


def _radial_init(
    camera_model: str,
    pp: np.ndarray,
    rays: np.ndarray,
    target: np.ndarray,
    sk_iterations: int = 20,
) -> np.ndarray | None:
    """Closed-form start of the refit for radially symmetric targets (the rational models are):
    linear least squares on the radii, OPENCV_FISHEYE r_d = f theta (1 + k1 theta^2 + ...
    + k4 theta^8) exactly, FULL_OPENCV r_d (1 + k4 r^2 + k5 r^4 + k6 r^6) = f r (1 + k1 r^2 +
    k2 r^4 + k3 r^6) algebraically, then reweighted towards the radial error (p1 = p2 = 0).
    None for other models or a bad system."""
    r = np.linalg.norm(rays[:, :2] / rays[:, 2:3], axis=1)
    rd = np.linalg.norm(target - pp, axis=1)
    if camera_model == "OPENCV_FISHEYE":
        th = np.arctan(r)
        A = np.column_stack([th, th**3, th**5, th**7, th**9])
    elif camera_model == "FULL_OPENCV":
        A = np.column_stack([r, r**3, r**5, r**7, -(r**2) * rd, -(r**4) * rd, -(r**6) * rd])
    else:
        return None
    norms = np.linalg.norm(A, axis=0)
    if len(r) < A.shape[1] or not np.all(norms > 0) or not np.all(np.isfinite(A)):
        return None
    sol = _lstsq(A, rd)
    if camera_model == "FULL_OPENCV":
        # Sanathanan-Koerner: reweighting the algebraic error by 1 / denominator turns it into
        # the radial (= pixel) error at convergence.
        r2 = r**2
        for _ in range(sk_iterations):
            den = 1.0 + sol[4] * r2 + sol[5] * r2**2 + sol[6] * r2**3
            if not np.all(den > 1e-6):
                break
            new = _lstsq(A / den[:, None], rd / den)
            done = np.max(np.abs(new - sol) / np.maximum(np.abs(sol), 1e-12)) < 1e-9
            sol = new
            if done:
                break
    f = float(sol[0])
    if not (f > 0 and np.all(np.isfinite(sol))):
        return None
    cx, cy = float(pp[0]), float(pp[1])
    if camera_model == "OPENCV_FISHEYE":
        return np.array([f, f, cx, cy, *(sol[1:5] / f)])
    k = sol[1:4] / f
    return np.array([f, f, cx, cy, k[0], k[1], 0.0, 0.0, k[2], *sol[4:7]])


def fit_camera(
    camera_model: str,
    width: int,
    height: int,
    pp: np.ndarray,
    f0: float,
    rays: np.ndarray,
    target: np.ndarray,
    init: np.ndarray | None = None,
    max_iterations: int = 100,
    tol_px: float = 1e-6,
    tol_rel: float = 1e-3,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Least squares of a COLMAP model's focal and extra params (principal point fixed) so that
    ``img_from_cam(rays)`` reproduces ``target`` pixels: Levenberg-Marquardt in numpy with the
    core's exact Jacobian d pixel / d params (``_core.camera_params_jacobian``), started at the
    better of ``init`` (default: the model's default params at f0) and the closed-form radial fit
    of ``_radial_init``; it stops when the Gauss-Newton step could lower the RMS by less than
    ``tol_px + tol_rel * RMS``. Returns the params and {iterations, converged, init}."""
    cam = pycolmap.Camera.create_from_model_name(0, camera_model, float(f0), width, height)
    model_id = int(cam.model.value)
    params = np.array(cam.params, dtype=np.float64)
    if init is not None:
        params = np.array(init, dtype=np.float64)
    pp_idx = list(cam.principal_point_idxs())
    params[pp_idx] = pp
    free = np.array(list(cam.focal_length_idxs()) + list(cam.extra_params_idxs()), dtype=int)
    rays = np.ascontiguousarray(rays, dtype=np.float64)
    uv = np.ascontiguousarray(rays[:, :2] / rays[:, 2:3])
    target = np.asarray(target, dtype=np.float64)

    def evaluate(p: np.ndarray, with_jacobian: bool = True):
        px, J, valid = _core.camera_params_jacobian(model_id, width, height, p, uv)
        r = (np.asarray(px) - target).ravel()
        r[~np.repeat(np.asarray(valid, dtype=bool), 2)] = np.nan
        return r, (np.asarray(J)[:, :, free].reshape(-1, len(free)) if with_jacobian else None)

    def cost_of(r: np.ndarray) -> float:
        return float(r @ r) if np.all(np.isfinite(r)) else np.inf

    r, J = evaluate(params)
    start = "default" if init is None else "init"
    ok = np.isfinite(r)
    if not ok.all():  # rows invalid at the start are left out of the fit
        keep = ok.reshape(-1, 2).all(axis=1)
        if keep.sum() < max(len(free), 4):
            return params, {"iterations": 0, "converged": False, "init": start}
        uv, target = np.ascontiguousarray(uv[keep]), target[keep]
        r, J = evaluate(params)
    cost = cost_of(r)
    closed = _radial_init(camera_model, pp, rays, target) if len(target) else None
    if closed is not None and len(closed) == len(params):
        r_c, J_c = evaluate(closed)
        if cost_of(r_c) < cost:
            params, r, J, cost, start = closed, r_c, J_c, cost_of(r_c), "closed_form"
    theta = params[free].copy()
    n_res = max(len(target), 1)
    damping = 1e-4
    it = 0
    converged = False
    rel = np.inf
    for it in range(1, max_iterations + 1):  # noqa: B007
        assert J is not None
        if not np.all(np.isfinite(J)):
            J = np.where(np.isfinite(J), J, 0.0)
        A = J.T @ J
        g = J.T @ r
        diag = np.maximum(np.diag(A), 1e-12 * max(float(np.max(np.diag(A))), 1e-300))
        # Stop when even the undamped Gauss-Newton step of the linearised problem cannot lower
        # the RMS by tol_px + tol_rel * RMS (the fit error is then final to far below a pixel).
        sc = np.sqrt(diag)
        w, V = np.linalg.eigh(A / np.outer(sc, sc))
        keep = w > 1e-14 * max(float(w[-1]), 1e-300)
        gs = V[:, keep].T @ (g / sc)
        lin_min = max(cost - float(gs @ (gs / w[keep])), 0.0)
        rms = math.sqrt(cost / n_res)
        if rms - math.sqrt(lin_min / n_res) < tol_px + tol_rel * rms:
            converged = True
            it -= 1  # no step taken in this iteration
            break
        improved = False
        for _ in range(12):
            try:
                step = np.linalg.solve(A + damping * np.diag(diag), -g)
            except np.linalg.LinAlgError:
                damping *= 10
                continue
            p_new = params.copy()
            p_new[free] = theta + step
            r_new, J_new = evaluate(p_new)
            cost_new = cost_of(r_new)
            if cost_new < cost:
                rel = (cost - cost_new) / max(cost, 1e-300)
                theta, params, r, J, cost = theta + step, p_new, r_new, J_new, cost_new
                damping = max(damping / 10, 1e-12)
                improved = True
                break
            damping *= 10
        if not improved or rel < 1e-14 or cost < 1e-20:
            converged = True
            break
    return params, {"iterations": it, "converged": converged, "init": start}


def camera_for(
    code: str,
    f: float,
    mu,
    lam,
    pp: np.ndarray,
    width: int,
    height: int,
    inlier_rays: np.ndarray,
    camera_model: str = "",
    grid: int = 40,
) -> tuple[pycolmap.Camera, dict[str, Any]]:
    """The COLMAP camera of a rational model: exact where one exists, else refitted on a grid of
    rays through the inliers' range. Returns the camera (id 0) and a JSON-able fit summary."""
    rays = ray_grid(inlier_rays, grid)
    target, valid = project(rays, np.eye(3), np.zeros(3), f, mu, lam, code, pp)
    rays, target = rays[valid], target[valid]
    if camera_model:
        targets = (camera_model,)
    elif code in NATURAL_CAMERA:
        targets = (NATURAL_CAMERA[code],)
    else:
        targets = REFIT_TARGETS
    best: tuple[pycolmap.Camera, dict[str, Any]] | None = None
    for name in targets:
        params = exact_camera_params(code, f, mu, lam, pp, name)
        info: dict[str, Any] = {"camera_model": name}
        if params is not None:
            info["conversion"] = "exact"
        else:
            params, fit = fit_camera(name, width, height, pp, f, rays, target)
            info["conversion"] = "refit"
            info.update({f"fit_{k}": v for k, v in fit.items()})
        cam = pycolmap.Camera.create_from_model_name(0, name, float(f), width, height)
        cam.params = params
        err = _errors(colmap_project(cam, rays), target) if len(rays) else np.zeros(0)
        bad = int(np.sum(~np.isfinite(err)))
        fin = err[np.isfinite(err)]
        info["fit_grid_rays"] = int(len(rays))
        info["fit_error_max_px"] = float(fin.max()) if fin.size and not bad else None
        info["fit_error_rms_px"] = float(np.sqrt(np.mean(fin**2))) if fin.size else None
        info["fit_invalid_rays"] = bad
        score = info["fit_error_rms_px"] if info["fit_error_rms_px"] is not None else np.inf
        score = score if not bad else np.inf
        if best is None or score < best[1].get("_score", np.inf):
            info["_score"] = score
            best = (cam, info)
    assert best is not None
    cam, info = best
    info.pop("_score", None)
    info["camera_params"] = [float(v) for v in cam.params]
    return cam, info


# --- degeneracy (paper 001 Sec. 4.3) ----------------------------------------------------------


def _rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """Rodrigues: axis-angle (3,) -> rotation matrix."""
    theta = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if theta < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(theta) / theta * K + (1 - math.cos(theta)) / theta**2 * (K @ K)


def scene_planarity(X: np.ndarray) -> tuple[float, np.ndarray]:
    """(smallest / largest principal extent of the points, unit normal of their best plane)."""
    X = np.asarray(X, dtype=np.float64).reshape(-1, 3)
    if len(X) < 3:
        return 1.0, np.array([0.0, 0.0, 1.0])
    _, s, Vt = np.linalg.svd(X - X.mean(axis=0), full_matrices=False)
    ratio = float(s[2] / s[0]) if s[0] > 0 else 1.0
    return ratio, Vt[2]


def _numeric_normal_matrix(x, X, R, t, f, mu, lam, code, pp) -> tuple[np.ndarray, np.ndarray]:
    """(J^T J, r) of the reprojection residuals r (pixels) over (rotation-vector update dw with
    R <- exp(dw) R, t, f, mu, lambda) with J by central differences through ``project``; rows of
    unprojectable points dropped. The fallback of ``focal_relative_std`` (and the independent
    reference of its analytic ``_core.radial_normal_equations`` in the tests)."""
    n_mu = len(mu)
    theta0 = np.concatenate([np.zeros(3), t, [f], mu, lam])
    t_scale = max(float(np.linalg.norm(t)), 1e-9)
    steps = np.concatenate(
        [
            np.full(3, 1e-6),
            np.full(3, 1e-6 * t_scale),
            [1e-6 * f],
            np.full(len(mu) + len(lam), 1e-6),
        ]
    )

    def proj(theta: np.ndarray) -> np.ndarray:
        Rj = _rotation_from_vector(theta[:3]) @ R
        uv, _ = project(
            X, Rj, theta[3:6], theta[6], theta[7 : 7 + n_mu], theta[7 + n_mu :], code, pp
        )
        return uv.ravel()

    r0 = proj(theta0) - np.asarray(x, dtype=np.float64).ravel()
    J = np.empty((r0.size, theta0.size))
    for j in range(theta0.size):
        d = np.zeros_like(theta0)
        d[j] = steps[j]
        J[:, j] = (proj(theta0 + d) - proj(theta0 - d)) / (2 * steps[j])
    ok = np.isfinite(r0) & np.all(np.isfinite(J), axis=1)
    return J[ok].T @ J[ok], r0[ok]


def focal_relative_std(
    x: np.ndarray,
    X: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    f: float,
    mu,
    lam,
    code: str,
    pp: np.ndarray,
    min_sigma_px: float = _MIN_SIGMA_PX,
) -> float:
    """Relative standard deviation of f from the Gauss-Newton normal equations of the model at its
    inliers (x (N,2) pixels, X (N,3) points): cov = sigma^2 (J^T J)^-1 over (rotation, t, f, mu,
    lambda), J^T J from the analytic Jacobian of the C++ refinement
    (``_core.radial_normal_equations``; central differences through ``project`` if a point is
    not projectable), sigma the per-axis residual RMS (floored at ``min_sigma_px`` so that
    noise-free data still measures the conditioning). inf when J is rank deficient."""
    mu = [float(v) for v in mu]
    lam = [float(v) for v in lam]
    x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 2)
    X = np.ascontiguousarray(X, dtype=np.float64).reshape(-1, 3)
    R = np.ascontiguousarray(R, dtype=np.float64)
    t = np.ascontiguousarray(t, dtype=np.float64)
    pp = np.asarray(pp, dtype=np.float64)
    H, _, cost, ok = _core.radial_normal_equations(x - pp, X, R, t, f, mu, lam, code)
    n_res = 2 * len(x)
    if not ok:
        H, r0 = _numeric_normal_matrix(x, X, R, t, f, mu, lam, code, pp)
        cost, n_res = float(r0 @ r0), r0.size
    dof = n_res - H.shape[0]
    if dof <= 0:
        return math.inf
    sigma = max(math.sqrt(cost / dof), min_sigma_px)
    norms = np.sqrt(np.diag(H))
    if not np.all(norms > 0):
        return math.inf
    # Column-scaled normal equations (p x p eigendecomposition): with Jn = J / norms,
    # (Jn^T Jn)^-1 = V W^-1 V^T, entry (f, f) rescaled.
    w, V = np.linalg.eigh(H / np.outer(norms, norms))
    if not w[0] > 1e-14 * w[-1]:
        return math.inf
    var_f = float(np.sum(V[6] ** 2 / w)) / norms[6] ** 2 * sigma**2
    return math.sqrt(var_f) / f


def degeneracy_warnings(
    cfg: LocalizeConfig,
    X_inl: np.ndarray,
    R: np.ndarray,
    f: float,
    focal_rel_std: float,
    width: int,
    height: int,
) -> tuple[list[str], dict[str, Any]]:
    """Warnings (empty: well conditioned) and the measures behind them: planarity of the inlier
    points, angle between their plane's normal and the optical axis, f's relative std and f
    against the image size."""
    ratio, normal = scene_planarity(X_inl)
    planar = ratio < cfg.planar_ratio
    axis_cos = abs(float((R @ normal)[2]))  # normal in the camera frame . optical axis (0, 0, 1)
    angle = float(np.degrees(np.arccos(min(axis_cos, 1.0))))
    diag = math.hypot(width, height)
    info: dict[str, Any] = {
        "planarity": ratio,
        "planar_scene": bool(planar),
        "plane_normal_to_axis_deg": angle if planar else None,
        "focal_rel_std": focal_rel_std,
        "focal_over_diagonal": f / diag,
    }
    warnings: list[str] = []
    if planar and angle < cfg.fronto_parallel_deg:
        warnings.append(
            f"near fronto-parallel planar scene ({angle:.1f} deg < fronto_parallel_deg "
            f"{cfg.fronto_parallel_deg:g}): focal length and distortion poorly determined "
            "(paper 001 Sec. 4.3)"
        )
    if not math.isfinite(focal_rel_std):
        warnings.append("focal length undetermined (singular normal equations at the inliers)")
    elif focal_rel_std > cfg.max_focal_rel_std:
        warnings.append(
            f"focal length poorly conditioned (relative std {100 * focal_rel_std:.3g} % > "
            f"max_focal_rel_std {100 * cfg.max_focal_rel_std:g} %)"
        )
    lo, hi = cfg.focal_range
    if not lo <= f / diag <= hi:
        warnings.append(
            f"implausible focal length {f:.4g} px ({f / diag:.3g} x the image diagonal, outside "
            f"focal_range [{lo:g}, {hi:g}])"
        )
    return warnings, info


# --- per image ------------------------------------------------------------------------------------


@dataclass
class ImageLocalization:
    """One image: the JSON-able record, plus arrays for the plots and the new camera / pose."""

    record: dict[str, Any]
    camera: pycolmap.Camera | None = None  # new camera (id assigned when applied)
    cam_from_world: pycolmap.Rigid3d | None = None
    errors_before: np.ndarray = field(default_factory=lambda: np.zeros(0))
    errors_after: np.ndarray = field(default_factory=lambda: np.zeros(0))  # inliers, new camera
    curves: dict[str, Any] = field(default_factory=dict)  # distortion curves for the plot
    points2D: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # the matches
    points3D: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    inliers: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # of the chosen model


@dataclass
class LocalizationResult:
    reconstruction: pycolmap.Reconstruction  # the updated model (a copy; the input is untouched)
    stats: dict[str, Any]  # JSON-able summary (also the core of report.json)
    images: dict[int, ImageLocalization]
    timings: dict[str, float] = field(default_factory=dict)


def _image_seed(seed: int, image_id: int) -> int:
    return int((seed * 1_000_003 + image_id * 7_919) % (2**31 - 1))


def _core_call(x, X, pp, scale, code, cfg: LocalizeConfig, seed: int) -> dict[str, Any]:
    return _core.localize_radial(
        x,
        X,
        pp,
        float(scale),
        code,
        max_error=float(cfg.max_error),
        min_iterations=int(cfg.min_iterations),
        max_iterations=int(cfg.max_iterations),
        confidence=float(cfg.confidence),
        seed=int(seed),
        lo=bool(cfg.lo),
        refine=bool(cfg.refine),
    )


def _auto_scores(
    runs: dict[str, dict[str, Any]], x: np.ndarray, X: np.ndarray, pp, cfg: LocalizeConfig
) -> dict[str, dict[str, Any]]:
    """BIC-like score per successful candidate (lower is better): truncated squared residuals on
    every match over a shared noise estimate, plus auto_penalty * k * ln(n) for k distortion
    parameters."""
    n = len(x)
    T2 = cfg.max_error**2
    residuals: dict[str, np.ndarray] = {}
    medians = []
    for code, out in runs.items():
        if not out.get("success"):
            continue
        uv, _ = project(X, out["R"], out["t"], out["f"], out["mu"], out["lambda"], code, pp)
        e = _errors(uv, x)
        e[~np.isfinite(e)] = np.inf
        residuals[code] = e
        inl = e[e <= cfg.max_error]
        if inl.size:
            medians.append(float(np.median(inl)))
    sigma = max(min(medians) / _RAYLEIGH_MEDIAN, _MIN_SIGMA_PX) if medians else 1.0
    scores: dict[str, dict[str, Any]] = {}
    for code, e in residuals.items():
        _, n_p, n_d = MODELS[code]
        k = n_p + n_d
        fit = float(np.sum(np.minimum(e**2, T2))) / sigma**2
        scores[code] = {
            "score": fit + cfg.auto_penalty * k * math.log(max(n, 2)),
            "inliers": int(np.sum(e <= cfg.max_error)),
            "num_params": k,
            "sigma_px": sigma,
        }
    return scores


def localize_image(
    image_id: int,
    name: str,
    camera: pycolmap.Camera,
    pose_in: np.ndarray,
    x: np.ndarray,
    X: np.ndarray,
    cfg: LocalizeConfig,
) -> ImageLocalization:
    """Localises one image from its matches (pixels x (N,2), points X (N,3)); thread-safe."""
    pp = np.array([camera.principal_point_x, camera.principal_point_y], dtype=np.float64)
    width, height = int(camera.width), int(camera.height)
    scale = 0.5 * math.hypot(width, height)
    rec: dict[str, Any] = {
        "image_id": int(image_id),
        "name": name,
        "camera_id_in": int(camera.camera_id),
        "camera_model_in": camera.model_name,
        "matches": int(len(x)),
        "localized": False,
        "reason": None,
    }
    # Before: the input pose and camera on every match.
    Xc_in = X @ pose_in[:, :3].T + pose_in[:, 3]
    e_before = _errors(colmap_project(camera, Xc_in), x)
    rec["reprojection_error_before_px"] = error_stats(e_before)
    out_img = ImageLocalization(rec, errors_before=e_before, points2D=x, points3D=X)
    if len(x) < cfg.min_matches:
        rec["reason"] = f"too_few_matches ({len(x)} < min_matches {cfg.min_matches})"
        return out_img

    t0 = time.perf_counter()
    code_req = parse_distortion(cfg.distortion)
    codes = (
        list(dict.fromkeys(parse_distortion(c, "localize.candidates") for c in cfg.candidates))
        if code_req == "auto"
        else [code_req]
    )
    seed = _image_seed(cfg.seed, image_id)
    xc = np.ascontiguousarray(x, dtype=np.float64)
    Xc = np.ascontiguousarray(X, dtype=np.float64)
    runs: dict[str, dict[str, Any]] = {}
    for code in codes:
        try:
            runs[code] = dict(_core_call(xc, Xc, pp, scale, code, cfg, seed))
        except (RuntimeError, ValueError) as e:
            runs[code] = {"success": False, "message": f"{type(e).__name__}: {e}"}
    if code_req == "auto":
        scores = _auto_scores(runs, xc, Xc, pp, cfg)
        rec["auto"] = {
            paper_name(c): {
                "success": bool(runs[c].get("success")),
                "num_inliers": int(runs[c].get("num_inliers", 0)),
                "mean_error_px": runs[c].get("mean_error_px"),
                "iterations": int(runs[c].get("iterations", 0)),
                **({} if c not in scores else {"score": scores[c]["score"]}),
                **({} if runs[c].get("success") else {"message": runs[c].get("message")}),
            }
            for c in codes
        }
        chosen = min(scores, key=lambda c: scores[c]["score"]) if scores else None
        if scores:
            rec["auto_sigma_px"] = next(iter(scores.values()))["sigma_px"]
    else:
        chosen = codes[0] if runs[codes[0]].get("success") else None
    t_solve = time.perf_counter() - t0
    rec["ransac_iterations"] = int(sum(int(r.get("iterations", 0)) for r in runs.values()))
    if chosen is None:
        msgs = "; ".join(f"{paper_name(c)}: {runs[c].get('message') or 'failed'}" for c in codes)
        rec["reason"] = f"solver_failed ({msgs})"
        rec["time_s"] = t_solve
        return out_img
    out = runs[chosen]
    inl = np.asarray(out["inliers"], dtype=bool).reshape(-1)
    out_img.inliers = inl
    R = np.asarray(out["R"], dtype=np.float64).reshape(3, 3)
    t = np.asarray(out["t"], dtype=np.float64).reshape(3)
    f = float(out["f"])
    mu = [float(v) for v in out["mu"]]
    lam = [float(v) for v in out["lambda"]]
    rec.update(
        {
            "distortion": paper_name(chosen),
            "distortion_core": chosen,
            "inliers": int(inl.sum()),
            "inlier_ratio": float(inl.mean()) if len(inl) else 0.0,
            "ransac_iterations_chosen": int(out.get("iterations", 0)),
            "lo_runs": int(out.get("lo_runs", 0)),
            "f": f,
            "mu": mu,
            "lambda": lam,
            "solver_mean_error_px": out.get("mean_error_px"),
            "solver_message": out.get("message"),
        }
    )
    if inl.sum() < cfg.min_inliers:
        rec["reason"] = f"too_few_inliers ({int(inl.sum())} < min_inliers {cfg.min_inliers})"
        rec["time_s"] = t_solve
        return out_img
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t)) and f > 0 and math.isfinite(f)):
        rec["reason"] = "solver_failed (non-finite pose or focal length)"
        rec["time_s"] = t_solve
        return out_img
    rec["time_s"] = t_solve

    # Degeneracy (paper 001 Sec. 4.3): planar fronto-parallel scene, f poorly conditioned or
    # implausible for the image size.
    t_deg = time.perf_counter()
    try:
        f_std = focal_relative_std(xc[inl], Xc[inl], R, t, f, mu, lam, chosen, pp)
    except (RuntimeError, ValueError, np.linalg.LinAlgError):
        f_std = math.inf
    warns, deg_info = degeneracy_warnings(cfg, Xc[inl], R, f, f_std, width, height)
    rec.update(deg_info)
    rec["degenerate"] = bool(warns)
    rec["warnings"] = warns
    rec["degeneracy_time_s"] = time.perf_counter() - t_deg

    # The COLMAP camera (exact or refitted) and the errors after.
    t1 = time.perf_counter()
    Xc_new = Xc @ R.T + t
    uv_model, _ = project(Xc, R, t, f, mu, lam, chosen, pp)
    e_model = _errors(uv_model, xc)
    try:
        target = check_camera_model(cfg.camera_model) if cfg.camera_model else ""
        cam, fit = camera_for(
            chosen, f, mu, lam, pp, width, height, Xc_new[inl], target, cfg.fit_grid
        )
    except (RuntimeError, ValueError, np.linalg.LinAlgError) as e:
        rec["reason"] = f"camera_conversion_failed ({type(e).__name__}: {e})"
        return out_img
    rec["fit_time_s"] = time.perf_counter() - t1
    rec.update(fit)
    uv_cam = colmap_project(cam, Xc_new)
    e_after = _errors(uv_cam, xc)
    rec["reprojection_error_before_inliers_px"] = error_stats(e_before[inl])
    rec["reprojection_error_after_px"] = error_stats(e_after[inl])
    rec["reprojection_error_after_all_px"] = error_stats(e_after)
    rec["solver_error_px"] = error_stats(e_model[inl])
    rec["camera_vs_solver_inliers_max_px"] = (
        float(np.nanmax(_errors(uv_cam[inl], uv_model[inl]))) if inl.any() else None
    )
    R0 = pose_in[:, :3]
    rec["rotation_change_deg"] = rotation_angle_deg(R, R0)
    c_in, c_new = -R0.T @ pose_in[:, 3], -R.T @ t
    rec["center_change"] = float(np.linalg.norm(c_new - c_in))
    rec["cam_from_world"] = {"R": R.tolist(), "t": t.tolist()}
    if warns and cfg.on_degenerate == "reject":
        rec["reason"] = "degenerate: " + "; ".join(warns)
    else:
        rec["localized"] = True

    # Distortion curves (radius of the pinhole point -> distorted radius in px).
    r_u_max = float(np.max(np.linalg.norm(Xc_new[inl, :2] / Xc_new[inl, 2:3], axis=1)))
    r_u = np.linspace(0.0, r_u_max, 200)
    rays = np.column_stack([r_u, np.zeros_like(r_u), np.ones_like(r_u)])
    curve_model, _ = project(rays, np.eye(3), np.zeros(3), f, mu, lam, chosen, pp)
    curves = {
        "r_u": r_u,
        f"estimate {paper_name(chosen)}": curve_model[:, 0] - pp[0],
        f"written {fit['camera_model']}": colmap_project(cam, rays)[:, 0] - pp[0],
        f"input {camera.model_name}": colmap_project(camera, rays)[:, 0] - pp[0],
        "inliers_r_u": np.linalg.norm(Xc_new[inl, :2] / Xc_new[inl, 2:3], axis=1),
        "inliers_r_d": np.linalg.norm(xc[inl] - pp, axis=1),
    }
    out_img.curves = curves
    if rec["localized"]:
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(R), t)
        out_img.camera, out_img.cam_from_world = cam, pose
        out_img.errors_after = e_after[inl]
    return out_img


# --- the model ------------------------------------------------------------------------------------


def select_images(model: Model, names: list[str] | tuple[str, ...] | None) -> list[int] | None:
    """Image names -> registered image ids; ModelError naming the unknown ones."""
    if not names:
        return None
    rec = model.reconstruction
    by_name = {im.name: i for i, im in rec.images.items() if im.has_pose}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        example = ", ".join(sorted(by_name)[:3])
        raise ModelError(
            f"unknown image name(s) {', '.join(repr(n) for n in unknown)}: not a registered "
            f"image of the model ({len(by_name)} registered, e.g. {example})"
        )
    return list(dict.fromkeys(by_name[n] for n in names))


def apply_localizations(
    rec: pycolmap.Reconstruction, updates: dict[int, tuple[pycolmap.Camera, pycolmap.Rigid3d]]
) -> dict[int, int]:
    """Gives every image of ``updates`` its own new camera (trivial rig, own frame) and pose.

    pycolmap 4.2.1 finalises frames, so the rigs and frames are rebuilt together
    (``set_rigs_and_frames``): an image alone in its frame keeps the frame id; an image of a
    multi-sensor frame moves to a new frame (the others keep theirs). Returns image -> camera id."""
    if not updates:
        return {}
    cam_type = pycolmap.SensorType.CAMERA
    next_cam = max(rec.cameras.keys(), default=0) + 1
    next_rig = max(rec.rigs.keys(), default=0) + 1
    next_frame = max(rec.frames.keys(), default=0) + 1
    rigs = [copy.copy(r) for r in rec.rigs.values()]
    new_camera: dict[int, int] = {}
    new_rig: dict[int, int] = {}
    for image_id in sorted(updates):
        cam = copy.copy(updates[image_id][0])
        cam.camera_id = next_cam
        rec.add_camera(cam)
        rig = pycolmap.Rig()
        rig.rig_id = next_rig
        rig.add_ref_sensor(pycolmap.sensor_t(cam_type, next_cam))
        rigs.append(rig)
        new_camera[image_id], new_rig[image_id] = next_cam, next_rig
        next_cam += 1
        next_rig += 1

    frames = []
    new_frame: dict[int, int] = {}
    for fid, frame in rec.frames.items():
        data = list(frame.data_ids)
        moved = [d.id for d in data if d.sensor_id.type == cam_type and d.id in updates]
        if not moved:
            c = copy.copy(frame)
            c.reset_rig_ptr()
            frames.append(c)
            continue
        rest = [d for d in data if not (d.sensor_id.type == cam_type and d.id in updates)]
        if rest:
            c = pycolmap.Frame()
            c.frame_id, c.rig_id = fid, frame.rig_id
            for d in rest:
                c.add_data_id(d)
            if frame.has_pose:
                c.rig_from_world = frame.rig_from_world
            frames.append(c)
        for k, image_id in enumerate(sorted(moved)):
            c = pycolmap.Frame()
            if k == 0 and not rest:
                c.frame_id = fid
            else:
                c.frame_id = next_frame
                next_frame += 1
            c.rig_id = new_rig[image_id]
            c.add_data_id(
                pycolmap.data_t(pycolmap.sensor_t(cam_type, new_camera[image_id]), image_id)
            )
            c.rig_from_world = updates[image_id][1]
            new_frame[image_id] = c.frame_id
            frames.append(c)
    for image_id in updates:
        im = rec.images[image_id]
        im.reset_camera_ptr()
        im.camera_id = new_camera[image_id]
        if new_frame[image_id] != im.frame_id:
            im.reset_frame_ptr()
            im.frame_id = new_frame[image_id]
    rec.set_rigs_and_frames(rigs, frames)
    for image_id, cam_id in new_camera.items():
        rec.images[image_id].camera = rec.cameras[cam_id]
    return new_camera


def localize_task(item: tuple[Any, ...], config: LocalizeConfig) -> ImageLocalization:
    """One image: ``item = (image_id, name, camera, pose (3, 4), points2D (N, 2), points3D)``.

    Module-level so that an engine can ship it to worker processes (pickled by reference)."""
    return localize_image(*item, config)


def _thread_map(
    fn: Callable[..., Any], items: list[Any], *, config: LocalizeConfig
) -> Iterator[tuple[int, Any]]:
    """The default ``map_images`` of ``localize``: a thread pool of ``config.threads``."""
    threads = config.threads or (os.cpu_count() or 1)
    with ThreadPoolExecutor(max_workers=max(1, min(threads, len(items) or 1))) as pool:
        yield from enumerate(pool.map(lambda item: fn(item, config=config), items))


def localize(
    model: Model,
    config: LocalizeConfig = LocalizeConfig(),  # noqa: B008
    image_ids: list[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
    map_images: Callable[..., Iterable[tuple[int, Any]]] | None = None,
) -> LocalizationResult:
    """Localises the selected registered images (default all) of ``model`` from their 2D-3D
    matches; returns the new model (a copy) and per-image statistics.

    ``progress(done, total)`` is called as images complete. Raises ModelError on unusable input.

    ``map_images(fn, items, config=config)`` runs the per-image work (``fn`` is the module-level
    ``localize_task``) and yields ``(index into items, result)`` pairs in any order, e.g. an
    engine's ``Executor.map_unordered``; default: a thread pool in this process. Images are seeded
    by (seed, image id), so the result does not depend on where or in which order they run."""
    config.check()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    src = model.reconstruction
    if src.num_points3D() == 0:
        raise ModelError("the model has no 3D points: there are no 2D-3D matches to localise from")
    warnings = check_model(src)
    views, tracks = extract_arrays(model)
    timings["extract_s"] = time.perf_counter() - t0

    reg = {int(i): k for k, i in enumerate(views.image_ids)}
    if image_ids is None:
        selected = [int(i) for i in views.image_ids]
    else:
        missing = [int(i) for i in image_ids if int(i) not in reg]
        if missing:
            raise ModelError(f"image id(s) {missing} are not registered images of the model")
        selected = list(dict.fromkeys(int(i) for i in image_ids))

    # Per-image correspondences: observations sorted by image (numpy, no per-observation loop).
    owner = np.repeat(np.arange(tracks.num_tracks), tracks.track_lengths)
    order = np.argsort(tracks.obs_image_index, kind="stable")
    counts = np.bincount(tracks.obs_image_index, minlength=len(views.image_ids))
    starts = np.concatenate([[0], np.cumsum(counts)])

    t1 = time.perf_counter()
    items = []
    for image_id in selected:
        k = reg[image_id]
        sel = order[starts[k] : starts[k + 1]]
        im = src.images[image_id]
        items.append(
            (
                image_id,
                im.name,
                src.cameras[int(im.camera_id)],
                np.hstack([views.R[k], views.t[k][:, None]]),
                tracks.obs_xy[sel],
                tracks.xyz[owner[sel]],
            )
        )

    results: dict[int, ImageLocalization] = {}
    total = len(selected)
    if progress:
        progress(0, total)
    run = map_images if map_images is not None else _thread_map
    for done, (i, res) in enumerate(run(localize_task, items, config=config), start=1):
        results[selected[i]] = res
        if progress:
            progress(done, total)
    results = {i: results[i] for i in selected}
    timings["localize_s"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    rec = pycolmap.Reconstruction(src)
    updates = {i: (r.camera, r.cam_from_world) for i, r in results.items() if r.record["localized"]}
    new_ids = apply_localizations(rec, updates)
    for i, r in results.items():
        r.record["camera_id_out"] = new_ids.get(i, r.record["camera_id_in"])
    rec.update_point_3d_errors()
    timings["apply_s"] = time.perf_counter() - t2

    records = [results[i].record for i in selected]
    failed: dict[str, int] = {}
    for r in records:
        if not r["localized"]:
            key = str(r["reason"]).split(" ")[0].rstrip(":")
            failed[key] = failed.get(key, 0) + 1
    chosen: dict[str, int] = {}
    for r in records:
        if r["localized"]:
            chosen[r["distortion"]] = chosen.get(r["distortion"], 0) + 1
    loc = [results[i] for i in selected if results[i].record["localized"]]
    stats: dict[str, Any] = {
        "images_registered": int(len(views.image_ids)),
        "images_selected": int(total),
        "images_localized": int(len(loc)),
        "images_failed": int(total - len(loc)),
        "images_failed_by_reason": failed,
        "distortion_chosen": chosen,
        "images_degenerate": int(sum(1 for r in records if r.get("degenerate"))),
        "degenerate_images": [r["name"] for r in records if r.get("degenerate")],
        "reprojection_error_before_px": error_stats(
            np.concatenate([r.errors_before for r in results.values()]) if results else np.zeros(0)
        ),
        "reprojection_error_after_inliers_px": error_stats(
            np.concatenate([r.errors_after for r in loc]) if loc else np.zeros(0)
        ),
        "warnings": warnings,
        "images": records,
    }
    return LocalizationResult(rec, stats, results, timings)


# --- folder in, folder out ------------------------------------------------------------------------


def _plot_name(image_id: int, name: str) -> str:
    stem = os.path.splitext(name)[0]
    return f"image{image_id}_" + re.sub(r"[^A-Za-z0-9._-]+", "_", stem)[:80]


def plotted_images(result: LocalizationResult, max_images: int) -> list[int]:
    """Image ids that get per-image plots: all of them if ``max_images`` <= 0 or there are no
    more; else the images not localised, then those with the largest median error after
    (where a user looks first), in image id order."""
    ids = sorted(result.images)
    if max_images <= 0 or len(ids) <= max_images:
        return ids

    def badness(image_id: int) -> tuple[int, float]:
        r = result.images[image_id]
        e = np.asarray(r.errors_after, dtype=float)
        e = e[np.isfinite(e)]
        return (1 if r.record["localized"] else 0, -float(np.median(e)) if e.size else 0.0)

    return sorted(sorted(ids, key=badness)[:max_images])


def write_outputs(
    out_dir, result: LocalizationResult, model_format: str, config: LocalizeConfig, report
) -> None:
    """Model files + report.json + plots/*.png into ``out_dir``."""
    from pathlib import Path

    from radsfm.io.colmap import write_model
    from radsfm.report.json_report import write_report

    out_dir = Path(out_dir)
    t = time.perf_counter()
    write_model(result.reconstruction, out_dir, model_format)
    result.timings["write_model_s"] = time.perf_counter() - t
    if config.plots:
        from radsfm.report import plots

        t = time.perf_counter()
        (out_dir / "plots").mkdir(exist_ok=True)
        plotted = plotted_images(result, config.plots_max_images)
        report["plots"] = {
            "per_image": len(plotted),
            "images": len(result.images),
            "plots_max_images": config.plots_max_images,
        }
        if result.images:
            imgs = list(result.images.values())
            plots.plot_residual_histogram(
                out_dir / "plots" / "all_images_residuals.png",
                np.concatenate([r.errors_before for r in imgs]),
                np.concatenate([r.errors_after for r in imgs]),
                config.max_error,
                f"all {len(imgs)} images",
            )
        for image_id in plotted:
            r = result.images[image_id]
            base = out_dir / "plots" / _plot_name(image_id, r.record["name"])
            title = r.record["name"]
            if r.curves:
                plots.plot_distortion_curve(
                    base.with_name(base.name + "_distortion.png"), r.curves, title
                )
            plots.plot_residual_histogram(
                base.with_name(base.name + "_residuals.png"),
                r.errors_before,
                r.errors_after,
                config.max_error,
                title + ("" if r.record["localized"] else " (not localised)"),
            )
        result.timings["plots_s"] = time.perf_counter() - t
    report["timings_s"] = dict(result.timings)
    write_report(out_dir / "report.json", report)


def main(
    input_path,
    output_path,
    config: LocalizeConfig = LocalizeConfig(),  # noqa: B008
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    full_config: dict[str, Any] | None = None,
    images: list[str] | tuple[str, ...] | None = None,
    run: Callable[..., LocalizationResult] | None = None,
) -> tuple[LocalizationResult, dict[str, Any]]:
    """Folder in, folder out: reads INPUT, localises the images (by name; default all registered),
    writes OUTPUT atomically, returns the result and the report. Raises ModelError/ConfigError on
    bad input; never touches INPUT. ``run(model, config, image_ids, progress=...)`` replaces
    ``localize`` (``radsfm.engine.localize.localize`` runs it on an engine)."""
    from pathlib import Path

    from radsfm.config import to_dict
    from radsfm.io.colmap import atomic_output_dir, check_output, read_model
    from radsfm.report.json_report import build_report, write_report

    input_path, output_path = Path(input_path), Path(output_path)
    config.check()
    check_output(input_path, output_path, overwrite)
    if config.plots:
        from radsfm.report.plots import preload_in_background

        preloading = preload_in_background()
    t0 = time.perf_counter()
    model = read_model(input_path)
    t_read = time.perf_counter() - t0
    image_ids = select_images(model, images)
    result = (run or localize)(model, config, image_ids, progress=progress)
    result.timings = {"read_model_s": t_read, **result.timings}
    report = build_report(
        "localize",
        full_config if full_config is not None else {"localize": to_dict(config)},
        config.seed,
        result.stats,
        result.timings,
        extra={
            "input": str(input_path),
            "output": str(output_path),
            "input_format": model.format,
            "images_requested": list(images) if images else None,
        },
    )
    with atomic_output_dir(output_path, overwrite) as tmp:
        if config.plots:
            preloading.join()
        write_outputs(tmp, result, model.format, config, report)
        result.timings["total_s"] = time.perf_counter() - t0
        report["timings_s"] = dict(result.timings)
        write_report(tmp / "report.json", report)
    return result, report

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
``camera_model``) are refitted by Levenberg-Marquardt on a dense grid of rays through the inliers'
range, and the fit error is reported. Images with too few matches, or whose localisation fails,
keep their input pose and camera; the report says why. The input's cameras stay in the model
(pycolmap cannot delete a camera), unused by the localised images.
"""

from __future__ import annotations

import copy
import math
import os
import re
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pycolmap

from radsfm import _core
from radsfm.config import ConfigError, LocalizeConfig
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
# What the core implements (D(3,3) has no solver yet).
IMPLEMENTED = ("D10", "D20", "D30", "U01", "U10", "U02", "U03")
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

    Raises ConfigError for unknown names and for D(3,3) (no solver in the core yet)."""
    choices = "auto, " + ", ".join(paper_name(c) for c in IMPLEMENTED)
    if not isinstance(value, str):
        raise ConfigError(f"{key} must be one of {choices}, got {value!r}")
    s = re.sub(r"[\s(),]", "", value).upper()
    if s == "AUTO":
        return "auto"
    if s == "D33":
        raise ConfigError(
            f"{key}: D(3,3) is not implemented yet (the core has no D(3,3) solver); "
            "use D(3,0), U(0,3) or auto"
        )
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
) -> tuple[np.ndarray, dict[str, Any]]:
    """Least squares of a COLMAP model's focal and extra params (principal point fixed) so that
    ``img_from_cam(rays)`` reproduces ``target`` pixels: Levenberg-Marquardt in numpy with central
    difference Jacobians through pycolmap. Returns the params and {iterations, converged}."""
    cam = pycolmap.Camera.create_from_model_name(0, camera_model, float(f0), width, height)
    params = np.array(cam.params, dtype=np.float64)
    if init is not None:
        params = np.array(init, dtype=np.float64)
    params[list(cam.principal_point_idxs())] = pp
    free = np.array(list(cam.focal_length_idxs()) + list(cam.extra_params_idxs()), dtype=int)
    rays = np.ascontiguousarray(rays, dtype=np.float64)

    def residual(theta: np.ndarray) -> np.ndarray:
        p = params.copy()
        p[free] = theta
        cam.params = p
        uv = np.array(cam.img_from_cam(rays), dtype=np.float64)
        return (uv - target).ravel()

    theta = params[free].copy()
    r = residual(theta)
    ok = np.isfinite(r)
    if not ok.all():  # rows invalid at the start are left out of the fit
        keep = ok.reshape(-1, 2).all(axis=1)
        if keep.sum() < max(len(free), 4):
            return params, {"iterations": 0, "converged": False}
        rays, target = rays[keep], target[keep]
        r = residual(theta)
    cost = float(r @ r)
    damping = 1e-4
    it = 0
    converged = False
    for it in range(1, max_iterations + 1):  # noqa: B007
        J = np.empty((r.size, len(free)))
        for j in range(len(free)):
            h = 1e-6 * max(abs(theta[j]), 1.0)
            tp, tm = theta.copy(), theta.copy()
            tp[j] += h
            tm[j] -= h
            J[:, j] = (residual(tp) - residual(tm)) / (2 * h)
        if not np.all(np.isfinite(J)):
            J[~np.isfinite(J)] = 0.0
        A = J.T @ J
        g = J.T @ r
        diag = np.maximum(np.diag(A), 1e-12 * max(float(np.max(np.diag(A))), 1e-300))
        improved = False
        for _ in range(12):
            try:
                step = np.linalg.solve(A + damping * np.diag(diag), -g)
            except np.linalg.LinAlgError:
                damping *= 10
                continue
            r_new = residual(theta + step)
            cost_new = float(r_new @ r_new) if np.all(np.isfinite(r_new)) else np.inf
            if cost_new < cost:
                rel = (cost - cost_new) / max(cost, 1e-300)
                theta, r, cost = theta + step, r_new, cost_new
                damping = max(damping / 10, 1e-12)
                improved = True
                break
            damping *= 10
        if not improved or rel < 1e-14 or cost < 1e-20:
            converged = True
            break
    p = params.copy()
    p[free] = theta
    return p, {"iterations": it, "converged": converged}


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
    cos = np.clip((np.trace(R @ R0.T) - 1) / 2, -1.0, 1.0)
    rec["rotation_change_deg"] = float(np.degrees(np.arccos(cos)))
    c_in, c_new = -R0.T @ pose_in[:, 3], -R.T @ t
    rec["center_change"] = float(np.linalg.norm(c_new - c_in))
    rec["cam_from_world"] = {"R": R.tolist(), "t": t.tolist()}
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
    pose = pycolmap.Rigid3d(pycolmap.Rotation3d(R), t)
    out_img.camera, out_img.cam_from_world = cam, pose
    out_img.errors_after, out_img.curves = e_after[inl], curves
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


def localize(
    model: Model,
    config: LocalizeConfig = LocalizeConfig(),  # noqa: B008
    image_ids: list[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> LocalizationResult:
    """Localises the selected registered images (default all) of ``model`` from their 2D-3D
    matches; returns the new model (a copy) and per-image statistics.

    ``progress(done, total)`` is called as images complete. Raises ModelError on unusable input."""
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

    def job(image_id: int) -> ImageLocalization:
        k = reg[image_id]
        sel = order[starts[k] : starts[k + 1]]
        im = src.images[image_id]
        pose = np.hstack([views.R[k], views.t[k][:, None]])
        return localize_image(
            image_id,
            im.name,
            src.cameras[int(im.camera_id)],
            pose,
            tracks.obs_xy[sel],
            tracks.xyz[owner[sel]],
            config,
        )

    t1 = time.perf_counter()
    results: dict[int, ImageLocalization] = {}
    total = len(selected)
    if progress:
        progress(0, total)
    threads = config.threads or (os.cpu_count() or 1)
    with ThreadPoolExecutor(max_workers=max(1, min(threads, total or 1))) as pool:
        for done, (image_id, res) in enumerate(
            zip(selected, pool.map(job, selected), strict=True), start=1
        ):
            results[image_id] = res
            if progress:
                progress(done, total)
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
            key = str(r["reason"]).split(" ")[0]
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
        for image_id, r in result.images.items():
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
) -> tuple[LocalizationResult, dict[str, Any]]:
    """Folder in, folder out: reads INPUT, localises the images (by name; default all registered),
    writes OUTPUT atomically, returns the result and the report. Raises ModelError/ConfigError on
    bad input; never touches INPUT."""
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
    result = localize(model, config, image_ids, progress=progress)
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

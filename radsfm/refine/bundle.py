"""Bundle adjustment steps of ``radsfm refine``, through pycolmap (COLMAP's Ceres adjuster).

``bundle_adjust`` refines every registered pose, every point and each camera's focal length and
distortion (the principal point stays), with a Cauchy loss at ``max_error``, then COLMAP's
filter (observations above ``max_error`` or of points under ``min_tri_angle``, and behind a
camera) and a second adjustment, as ``colmap bundle_adjuster`` + the mapper's filter do.
``convert_camera`` switches a camera to another model at the same focal length and principal
point with zero distortion; ``robust_score`` compares models on the same observations.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pycolmap

from radsfm.cameras import colmap_project
from radsfm.rational import MIN_SIGMA_PX, RAYLEIGH_MEDIAN


def _options(
    max_error: float, iterations: int, threads: int, fix_points: bool = False
) -> pycolmap.BundleAdjustmentOptions:
    o = pycolmap.BundleAdjustmentOptions()
    o.print_summary = False
    o.refine_focal_length = True
    o.refine_extra_params = True
    o.refine_principal_point = False
    o.refine_points3D = not fix_points
    o.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    o.ceres.loss_function_scale = float(max_error)
    o.ceres.solver_options.max_num_iterations = int(iterations)
    o.ceres.solver_options.num_threads = int(threads) if threads > 0 else -1
    return o


def _adjust_once(rec: pycolmap.Reconstruction, opts) -> dict[str, Any]:
    cfg = pycolmap.BundleAdjustmentConfig()
    for iid in rec.reg_image_ids():
        cfg.add_image(int(iid))
    if rec.num_reg_images() >= 2 and opts.refine_points3D:
        cfg.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
    summary = pycolmap.create_default_bundle_adjuster(opts, cfg, rec).solve()
    return {
        "termination": str(summary.termination_type).split(".")[-1],
        "usable": bool(summary.is_solution_usable()),
        "residuals": int(summary.num_residuals),
    }


def bundle_adjust(
    rec: pycolmap.Reconstruction,
    max_error: float,
    min_tri_angle: float,
    iterations: int = 100,
    threads: int = 0,
    fix_points: bool = False,
) -> dict[str, Any]:
    """Adjust, filter, adjust (module docstring), in place; a JSON-able summary. ``fix_points``:
    the points stay (known 3D points, e.g. a calibration target)."""
    opts = _options(max_error, iterations, threads, fix_points)
    first = _adjust_once(rec, opts)
    filtered = int(pycolmap.ObservationManager(rec).filter_all_points3D(max_error, min_tri_angle))
    second = _adjust_once(rec, opts)
    filtered += int(pycolmap.ObservationManager(rec).filter_all_points3D(max_error, min_tri_angle))
    return {"first": first, "second": second, "observations_filtered": filtered}


def convert_camera(camera: pycolmap.Camera, model_name: str) -> pycolmap.Camera:
    """The camera as ``model_name`` at the same (mean) focal length and principal point, zero
    distortion (id and size kept)."""
    f = float(np.mean([camera.params[i] for i in camera.focal_length_idxs()]))
    new = pycolmap.Camera.create_from_model_name(
        int(camera.camera_id), model_name, f, int(camera.width), int(camera.height)
    )
    p = np.asarray(new.params, dtype=np.float64)
    p[list(new.principal_point_idxs())] = [camera.principal_point_x, camera.principal_point_y]
    new.params = p
    return new


def observation_errors(rec: pycolmap.Reconstruction, obs: list[tuple[int, int]]) -> np.ndarray:
    """Reprojection error (px) of the given (image id, point2D index) observations in ``rec``;
    inf where the image is not registered or the observation has no point any more."""
    e = np.full(len(obs), np.inf)
    by_image: dict[int, list[int]] = {}
    for k, (iid, _) in enumerate(obs):
        by_image.setdefault(iid, []).append(k)
    for iid, ks in by_image.items():
        if iid not in rec.images or not rec.images[iid].has_pose:
            continue
        im = rec.images[iid]
        cam = rec.cameras[int(im.camera_id)]
        P = im.cam_from_world().matrix()
        sel, X, x = [], [], []
        for k in ks:
            p2d = im.points2D[obs[k][1]]
            if p2d.has_point3D() and p2d.point3D_id in rec.points3D:
                sel.append(k)
                X.append(rec.points3D[p2d.point3D_id].xyz)
                x.append(p2d.xy)
        if sel:
            Xc = np.asarray(X) @ P[:, :3].T + P[:, 3]
            d = np.linalg.norm(colmap_project(cam, Xc) - np.asarray(x), axis=1)
            e[sel] = np.where(np.isfinite(d), d, np.inf)
    return e


def robust_score(errors: np.ndarray, max_error: float, num_params: int, sigma: float) -> float:
    """The auto score on a fixed observation set: sum min(e^2, T^2) / sigma^2 + params ln(n)."""
    T2 = max_error**2
    fit = float(np.sum(np.minimum(np.where(np.isfinite(errors), errors, math.inf) ** 2, T2)))
    return fit / sigma**2 + num_params * math.log(max(len(errors), 2))


def noise_sigma(errors: np.ndarray, max_error: float) -> float:
    """Noise estimate from the median error of the observations under ``max_error``."""
    inl = errors[errors <= max_error]
    if not inl.size:
        return 1.0
    return max(float(np.median(inl)) / RAYLEIGH_MEDIAN, MIN_SIGMA_PX)

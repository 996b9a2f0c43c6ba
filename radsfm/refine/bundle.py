"""Bundle adjustment steps of ``radsfm refine``, through pycolmap (COLMAP's Ceres adjuster).

``bundle_adjust`` refines every registered pose, every point and each camera's focal length and
distortion (the principal point stays unless asked), with a Cauchy loss at ``max_error``, then
COLMAP's filter (observations above ``max_error`` or of points under ``min_tri_angle``, and behind a
camera) and a second adjustment, as ``colmap bundle_adjuster`` + the mapper's filter do.
``convert_camera`` switches a camera to another model at the same focal length and principal
point with zero distortion; ``observation_errors`` measures a model on another's observations
(the core's reprojection errors, matched by image and point2D index); models are compared on
the same observations by ``radsfm.rational.truncated_score``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pycolmap

from radsfm.cameras import check_camera, fold_in_field
from radsfm.errors import InvalidCameraError, UnsupportedCameraModelError
from radsfm.io.colmap import Model, extract_arrays


def _options(
    max_error: float,
    iterations: int,
    threads: int,
    fix_points: bool = False,
    principal_point: bool = False,
    tolerance: float | None = None,
) -> pycolmap.BundleAdjustmentOptions:
    o = pycolmap.BundleAdjustmentOptions()
    o.print_summary = False
    o.refine_focal_length = True
    o.refine_extra_params = True
    o.refine_principal_point = bool(principal_point)
    o.refine_points3D = not fix_points
    o.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    o.ceres.loss_function_scale = float(max_error)
    o.ceres.solver_options.max_num_iterations = int(iterations)
    o.ceres.solver_options.num_threads = int(threads) if threads > 0 else -1
    if tolerance is not None:  # Ceres' relative cost, gradient and step tolerances
        o.ceres.solver_options.function_tolerance = float(tolerance)
        o.ceres.solver_options.gradient_tolerance = 1e-4 * float(tolerance)
        o.ceres.solver_options.parameter_tolerance = 1e-2 * float(tolerance)
    return o


def _adjust_once(rec: pycolmap.Reconstruction, opts) -> dict[str, Any]:
    cfg = pycolmap.BundleAdjustmentConfig()
    for iid in rec.reg_image_ids():
        cfg.add_image(int(iid))
    if rec.num_reg_images() >= 2 and opts.refine_points3D:
        cfg.fix_gauge(pycolmap.BundleAdjustmentGauge.TWO_CAMS_FROM_WORLD)
    summary = pycolmap.create_default_bundle_adjuster(opts, cfg, rec).solve()
    out = {
        "termination": str(summary.termination_type).split(".")[-1],
        "usable": bool(summary.is_solution_usable()),
        "residuals": int(summary.num_residuals),
    }
    ceres = getattr(summary, "ceres_summary", None)  # not every summary carries Ceres' own
    if ceres is not None:
        out["iterations"] = int(ceres.num_successful_steps + ceres.num_unsuccessful_steps)
        out["solver_s"] = float(ceres.total_time_in_seconds)
        out["cost"] = [float(ceres.initial_cost), float(ceres.final_cost)]
    return out


def bundle_adjust(
    rec: pycolmap.Reconstruction,
    max_error: float,
    min_tri_angle: float,
    iterations: int = 100,
    threads: int = 0,
    fix_points: bool = False,
    principal_point: bool = False,
    tolerance: float | None = None,
    second: bool = True,
) -> dict[str, Any]:
    """Adjust, filter, adjust (module docstring), in place; a JSON-able summary. ``fix_points``:
    the points stay (known 3D points, e.g. a calibration target); ``principal_point``: it is
    refined too (what a calibration target determines; SfM data rarely do, so COLMAP keeps it);
    ``tolerance``: Ceres' relative function tolerance (its default, 1e-6, if None; the gradient
    and parameter tolerances follow at 1e-4 and 1e-2 of it), e.g. to converge fully.

    The second adjustment runs when the first stopped short (its iteration cap) or the filter
    changed the problem; after a converged first adjustment and an empty filter it would start
    at its own optimum (measured on a 60-image room: 16-18 Ceres iterations, 9 s, the cost
    unchanged in 13 digits), so it is skipped and the summary says so; ``second=False``: never
    (a start that later steps continue)."""
    opts = _options(max_error, iterations, threads, fix_points, principal_point, tolerance)
    first = _adjust_once(rec, opts)
    filtered = int(pycolmap.ObservationManager(rec).filter_all_points3D(max_error, min_tri_angle))
    if not second:
        again: dict[str, Any] = {"skipped": "not asked"}
    elif filtered == 0 and first["termination"] == "CONVERGENCE":
        again = {"skipped": "converged, and the filter removed nothing"}
    else:
        again = _adjust_once(rec, opts)
        filtered += int(
            pycolmap.ObservationManager(rec).filter_all_points3D(max_error, min_tri_angle)
        )
    return {"first": first, "second": again, "observations_filtered": filtered}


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


def _observations(
    rec: pycolmap.Reconstruction, threads: int = 0, arrays=None
) -> tuple[np.ndarray, np.ndarray]:
    """(keys, errors) of every observation of ``rec``: key = image id << 32 | point2D index,
    error the distorted reprojection error (px, inf behind the camera) from the core
    (``extract_arrays`` + ``ViewSet.reprojection_errors``: no per-observation Python)."""
    views, tracks = arrays if arrays is not None else extract_arrays(Model.from_reconstruction(rec))
    errors = views.core().reprojection_errors(
        tracks.offsets,
        tracks.obs_image_index,
        tracks.obs_xy,
        np.ascontiguousarray(tracks.xyz),
        threads,
    )
    keys = (tracks.obs_image_ids.astype(np.int64) << 32) | tracks.obs_point2D_idxs
    return keys, np.asarray(errors, dtype=np.float64)


def observation_keys(rec: pycolmap.Reconstruction) -> np.ndarray:
    """The keys (image id << 32 | point2D index) of every observation of ``rec``, sorted."""
    return np.sort(_observations(rec)[0])


def _points_per_camera(views, tracks) -> dict[int, np.ndarray]:
    """Per camera id, the camera-frame positions of the points its images observe (one row per
    observation)."""
    if not len(tracks.obs_image_index):
        return {}
    v = tracks.obs_image_index
    pt = np.repeat(np.arange(tracks.num_tracks), tracks.track_lengths)
    Xc = np.einsum("nij,nj->ni", views.R[v], tracks.xyz[pt]) + views.t[v]
    cam = views.image_camera[v]
    return {int(cid): Xc[cam == k] for k, cid in enumerate(views.camera_ids)}


def invalid_camera(rec: pycolmap.Reconstruction, arrays=None, fold: bool = True) -> str | None:
    """Why a camera of ``rec`` is unusable, or None when every camera is valid: a parameter an
    adjustment drove out of range (e.g. a negative focal length), or a projection that folds
    inside the field its observations reach (``cameras.fold_angle``: a pole of a rational model,
    a polynomial turning back; an adjustment can put one just beyond the points it fits, with
    the rays between imaged twice; not checked with ``fold=False``). ``arrays``:
    ``extract_arrays`` of ``rec`` if at hand."""
    for cam in rec.cameras.values():
        try:
            check_camera(cam)
        except (InvalidCameraError, UnsupportedCameraModelError) as e:
            return str(e)
    if not fold:
        return None
    views, tracks = arrays if arrays is not None else extract_arrays(Model.from_reconstruction(rec))
    for cid, Xc in _points_per_camera(views, tracks).items():
        cam = rec.cameras[cid]
        why = fold_in_field(cam, Xc)
        if why is not None:
            return f"camera {cid} ({cam.model_name}): {why}"
    return None


def observation_errors(
    rec: pycolmap.Reconstruction,
    keys: np.ndarray,
    fold: bool = True,
    why: list[str] | None = None,
) -> np.ndarray:
    """Reprojection error (px) in ``rec`` of the observations ``keys`` (``observation_keys`` of
    another model, e.g. the input); inf where ``rec`` no longer has the observation, and
    everywhere when a camera of ``rec`` is unusable (``invalid_camera``; ``fold``: a camera
    that folds inside its field counts as unusable; the reason is appended to ``why``)."""
    arrays = extract_arrays(Model.from_reconstruction(rec))
    bad = invalid_camera(rec, arrays, fold)
    if bad is not None:
        if why is not None:
            why.append(bad)
        return np.full(len(keys), np.inf)
    have, e = _observations(rec, arrays=arrays)
    order = np.argsort(have, kind="stable")
    have, e = have[order], e[order]
    pos = np.minimum(np.searchsorted(have, keys), max(len(have) - 1, 0))
    found = (pos < len(have)) & (have[pos] == keys) if len(have) else np.zeros(len(keys), bool)
    out = np.full(len(keys), np.inf)
    out[found] = e[pos[found]]
    return np.where(np.isfinite(out), out, np.inf)

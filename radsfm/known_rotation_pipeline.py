"""``radsfm known-rotation``: globally optimal L-infinity SfM of 1D radial cameras, then full
cameras.

``known_rotation_sfm(model, config)`` is the library entry point (the CLI only parses, loads, writes
and renders):

1. The input's rotations, tracks and principal points (its translations, points and distortion are
   ignored: they may be garbage) go to the L-infinity LP of ``radsfm.known_rotation`` (paper 002):
   per camera t1, t2 and per point X, bisection to ``tolerance`` px, outlier rounds until the radial
   error is <= ``max_error`` px; removed outliers are detached, under-determined points dropped.
2. Unless ``no_upgrade``: per camera the upgrade of paper 001 (``_core.radial_upgrade``) with R,
   t1, t2 known from the LP on that camera's inlier observations gives t3, f and the distortion
   ``distortion`` (or ``auto``: a BIC-like score over the candidates); of the solver's solutions the
   one with the lowest pixel reprojection error wins. Each image gets its own new COLMAP camera
   (``radsfm.localize.camera_for``: D(2,0) -> RADIAL exactly, ...); the principal point is the
   input's. Cameras whose upgrade is ill-posed keep their input camera and t3 = 0, are held
   constant in the bundle adjustment, and the report says why.
3. A full bundle adjustment through pycolmap (Ceres) of points, translations and intrinsics
   (focal length and distortion; principal point fixed) with the rotations held constant
   (``constant_rig_from_world_rotation``): the rotations of the output are the input's exactly.

The LP solution has a global scale (the cheirality bound of the LP sets it); it is kept.

With ``no_upgrade`` the output model holds what a COLMAP model can of a radial solution: every
solved image's pose with the input rotation, t = (t1, t2, 0) (t3 is not observed by a radial
camera; a COLMAP projection of this pose is meaningless, only the radial line through the
principal point is), the input cameras unchanged, and the LP points (outlier observations
detached, under-determined points deleted).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pycolmap

from radsfm import _core
from radsfm.config import ConfigError, KnownRotationConfig
from radsfm.geometry import rotation_angle_deg
from radsfm.io.colmap import (
    Model,
    ModelError,
    apply_points,
    detach_observations,
    extract_arrays,
)
from radsfm.known_rotation import (
    KnownRotationError,
    KnownRotationResult,
    problem_from_model,
    radial_residuals,
    solve_known_rotation,
)
from radsfm.radial_ba import radial_bundle_adjust, radial_points
from radsfm.report.stats import error_stats

# The models tried by distortion: auto (the localize candidates).
AUTO_CANDIDATES = ("D10", "D20", "D30", "U01", "U10", "U02", "U03")
AUTO_PENALTY = 2.0
# Upgraded cameras whose median reprojection error exceeds this times max_error join the bundle
# adjustment only after a first adjustment without them (and a re-solve on its points).
POOR_UPGRADE_FACTOR = 2.0


@dataclass
class KnownRotationSfMResult:
    reconstruction: pycolmap.Reconstruction
    lp: KnownRotationResult
    stats: dict[str, Any]
    timings: dict[str, float]
    cameras: list[dict[str, Any]] = field(default_factory=list)
    # Per observation (of the model's tracks): LP radial residual, and reprojection errors (px)
    # with the upgraded cameras before / after the bundle adjustment (NaN where not used).
    radial_residuals: np.ndarray | None = None
    errors_before_ba: np.ndarray | None = None
    errors_after_ba: np.ndarray | None = None
    point_xyz: np.ndarray | None = None  # (K, 3) of the written points
    point_errors: np.ndarray | None = None  # (K,) mean reprojection error per written point


def _upgrade_camera(
    code_req: str,
    xy: np.ndarray,
    X: np.ndarray,
    R: np.ndarray,
    t12: np.ndarray,
    pp: np.ndarray,
    scale: float,
) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """Best upgrade (pixel error) of one camera; returns (solution or None, info)."""
    from radsfm.localize import MODELS, paper_name, project

    codes = list(AUTO_CANDIDATES) if code_req == "auto" else [code_req]
    xn = np.ascontiguousarray((xy - pp) / scale)
    Xc = np.ascontiguousarray(X, dtype=np.float64)
    Rc = np.ascontiguousarray(R, dtype=np.float64)
    tc = np.ascontiguousarray(t12, dtype=np.float64)
    n = len(xy)
    best: dict[str, Any] | None = None
    tried: dict[str, Any] = {}
    for code in codes:
        try:
            sols = _core.radial_upgrade(code.lower(), xn, Xc, Rc, tc)
        except (RuntimeError, ValueError) as e:
            tried[paper_name(code)] = f"{type(e).__name__}: {e}"
            continue
        best_code = None
        for s in sols:
            f = float(s["f"]) * scale
            t = np.asarray(s["t"], float).reshape(3)
            Rs = np.asarray(s["R"], float).reshape(3, 3)
            if not (f > 0 and math.isfinite(f) and np.all(np.isfinite(t))):
                continue
            if np.max(np.abs(Rs - R)) > 1e-4:  # a flipped radial pose: not the LP's
                continue
            mu = [float(v) for v in s["mu"]]
            lam = [float(v) for v in s["lambda"]]
            uv, valid = project(Xc, R, t, f, mu, lam, code, pp)
            # A few LP points may land behind the camera or past the model's fold: they count as
            # outliers (max_error) rather than disqualifying the solution.
            if valid.mean() < 0.9:
                continue
            e = np.where(valid, np.linalg.norm(np.nan_to_num(uv) - xy, axis=1), np.inf)
            rms = float(np.sqrt(np.mean(e[valid] ** 2)))
            if best_code is None or rms < best_code["rms"]:
                best_code = {"code": code, "t": t, "f": f, "mu": mu, "lambda": lam, "rms": rms,
                             "errors": e}  # fmt: skip
        if best_code is None:
            tried[paper_name(code)] = f"no valid solution ({len(sols)} returned)"
            continue
        _, n_p, n_d = MODELS[code]
        best_code["score"] = n * math.log(max(best_code["rms"] ** 2, 1e-12)) + AUTO_PENALTY * (
            n_p + n_d
        ) * math.log(max(n, 2))
        tried[paper_name(code)] = {"rms_px": best_code["rms"], "score": best_code["score"]}
        key = "score" if code_req == "auto" else "rms"
        if best is None or best_code[key] < best[key]:
            best = best_code
    return best, {"candidates": tried}


def _pinhole_upgrade(
    xy: np.ndarray,
    X: np.ndarray,
    R: np.ndarray,
    t12: np.ndarray,
    pp: np.ndarray,
    f_input: float,
) -> dict[str, Any] | None:
    """Fallback upgrade without distortion where the rational upgrade returns no valid solution
    (e.g. nearly distortion-free narrow-angle photos of a distant scene, where its distortion
    terms are ill-posed). With R, t1, t2 known the pinhole projection ``x_a (R_3 X + t3) =
    f (R_a X + t_a)`` (a = 1, 2; x centred) is linear in (t3, f): least squares over every
    observation. When the scene's depth range is small against its distance only f / t3 is
    observed and that fit can come out with f < 0; then the input camera's focal length is used
    and t3 alone is fitted. The bundle adjustment refines f and the distortion from there."""
    x = xy - pp
    Y = X @ R.T
    lateral = Y[:, :2] + t12
    A = np.concatenate([np.stack([x[:, 0], -lateral[:, 0]], 1),
                        np.stack([x[:, 1], -lateral[:, 1]], 1)])  # fmt: skip
    b = -np.concatenate([x[:, 0] * Y[:, 2], x[:, 1] * Y[:, 2]])
    candidates = []
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    candidates.append(("pinhole_free_focal", float(sol[0]), float(sol[1])))
    if f_input > 0 and math.isfinite(f_input):
        a0 = A[:, 0]
        t3 = float(a0 @ (b - A[:, 1] * f_input) / max(a0 @ a0, 1e-300))
        candidates.append(("pinhole_input_focal", t3, float(f_input)))
    for kind, t3, f in candidates:
        depth = Y[:, 2] + t3
        if not (f > 0 and math.isfinite(f) and math.isfinite(t3) and np.mean(depth > 0) >= 0.9):
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = f * lateral / depth[:, None] + pp
        e = np.where(depth > 0, np.linalg.norm(uv - xy, axis=1), np.inf)
        rms = float(np.sqrt(np.mean(e[depth > 0] ** 2)))
        return {"code": "D10", "t": np.array([*t12, t3]), "f": f, "mu": [0.0], "lambda": [],
                "rms": rms, "errors": e, "fallback": kind}  # fmt: skip
    return None


def _resolve_pinhole(rec: pycolmap.Reconstruction, image_id: int) -> bool:
    """Translation and focal length of one image from its observations of the (adjusted) points,
    rotation and principal point fixed, distortion reset to zero: ``x_a (R_3 X + t3) =
    f R_a X + g_a`` with g_a = f t_a is linear in (t3, f, g1, g2). Returns False (nothing
    changed) if the fit is invalid (f <= 0, points behind)."""
    im = rec.images[image_id]
    cam = im.camera
    pp = np.array([cam.principal_point_x, cam.principal_point_y])
    pts = [(p.xy, rec.points3D[p.point3D_id].xyz) for p in im.points2D if p.has_point3D()]
    if len(pts) < 8:
        return False
    x = np.array([a for a, _ in pts]) - pp
    Y = np.array([b for _, b in pts]) @ im.cam_from_world().rotation.matrix().T
    n = len(x)
    A = np.zeros((2 * n, 4))
    b = np.zeros(2 * n)
    for a in range(2):
        A[a::2, 0] = x[:, a]
        A[a::2, 1] = -Y[:, a]
        A[a::2, 2 + a] = -1.0
        b[a::2] = -x[:, a] * Y[:, 2]
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    t3, f, g1, g2 = (float(v) for v in sol)
    if not (f > 0 and math.isfinite(f)) or np.mean(Y[:, 2] + t3 > 0) < 0.9:
        return False
    params = np.array(cam.params, float)
    params[list(cam.focal_length_idxs())] = f
    params[list(cam.extra_params_idxs())] = 0.0
    cam.params = params
    rec.cameras[cam.camera_id] = cam
    frame = rec.frames[im.frame_id]
    frame.rig_from_world = pycolmap.Rigid3d(
        im.cam_from_world().rotation, np.array([g1 / f, g2 / f, t3])
    )
    return True


def _observation_errors(
    rec: pycolmap.Reconstruction,
    image_ids: np.ndarray,
    obs_cam: np.ndarray,
    obs_point: np.ndarray,
    xy: np.ndarray,
    X: np.ndarray,
    use: np.ndarray,
) -> np.ndarray:
    """Pixel reprojection error per observation through the model's cameras (NaN where unused)."""
    from radsfm.localize import colmap_project

    err = np.full(len(xy), np.nan)
    for k, iid in enumerate(image_ids):
        m = use & (obs_cam == k)
        if not m.any():
            continue
        im = rec.images[int(iid)]
        P = im.cam_from_world().matrix()
        Xc = X[obs_point[m]] @ P[:, :3].T + P[:, 3]
        err[m] = np.linalg.norm(colmap_project(im.camera, Xc) - xy[m], axis=1)
    return err


def _set_poses(rec: pycolmap.Reconstruction, poses: dict[int, pycolmap.Rigid3d]) -> None:
    """Poses of images alone in their frame with a trivial rig (the input cameras kept)."""
    from radsfm.localize import apply_localizations

    direct, moved = {}, {}
    for iid, pose in poses.items():
        im = rec.images[iid]
        frame = rec.frames[im.frame_id]
        rig = rec.rigs[frame.rig_id]
        if len(list(frame.data_ids)) == 1 and rig.num_sensors() == 1:
            direct[iid] = pose
        else:  # a multi-sensor frame: the image gets its own frame (and a copy of its camera)
            moved[iid] = (pycolmap.Camera(im.camera), pose)
    for iid, pose in direct.items():
        rec.frames[rec.images[iid].frame_id].rig_from_world = pose
    if moved:
        apply_localizations(rec, moved)


def known_rotation_sfm(
    model: Model,
    config: KnownRotationConfig = KnownRotationConfig(),  # noqa: B008
    progress: Callable[[int, int], None] | None = None,
) -> KnownRotationSfMResult:
    """Positions and points from the input's rotations (L-infinity LP), then full cameras and BA.

    With ``radial_ba`` (and the upgrade and BA on) the upgrade and bundle adjustment run from two
    starts, the L2 radial adjustment of the LP solution and the LP solution itself, and the one
    whose bundle adjustment ends at the lower (robust) cost is kept: the full adjustment has
    local minima (focal length against t3 on narrow-angle or shallow scenes), and neither start is
    better on every scene (measured: the radial BA start is far better on hloc-sacre-coeur, the
    LP start slightly better on a synthetic 8-image scene). The LP is solved once.

    Raises ModelError for unusable input (no registered images, nothing determined, LP/HiGHS
    failures) and ConfigError for bad options."""
    import dataclasses

    first = _known_rotation_sfm(model, config, progress)
    if not (config.radial_ba and config.ba and not config.no_upgrade and "ba" in first.stats):
        return first
    t0 = time.perf_counter()
    second = _known_rotation_sfm(
        model, dataclasses.replace(config, radial_ba=False), None, lp=first.lp
    )
    t_second = time.perf_counter() - t0
    costs = {
        "radial_ba": first.stats["ba"]["final_cost"],
        "lp": second.stats.get("ba", {}).get("final_cost", math.inf),
    }
    best = first if costs["radial_ba"] <= costs["lp"] else second
    best.stats["ba_start"] = {"final_cost": costs, "chosen": min(costs, key=costs.get)}
    best.timings["second_start_s"] = t_second
    return best


def _known_rotation_sfm(
    model: Model,
    config: KnownRotationConfig,
    progress: Callable[[int, int], None] | None = None,
    lp: KnownRotationResult | None = None,
) -> KnownRotationSfMResult:
    """Positions and points from the input's rotations (L-infinity LP), then full cameras and BA.

    Raises ModelError for unusable input (no registered images, nothing determined, LP/HiGHS
    failures) and ConfigError for bad options."""
    from radsfm.localize import camera_for, check_camera_model, paper_name, parse_distortion

    config.check()
    options = config.options()
    timings: dict[str, float] = {}
    warnings: list[str] = []
    rec_in = model.reconstruction
    if not any(im.has_pose for im in rec_in.images.values()):
        raise ModelError(
            "the input has no registered images: known-rotation needs the rotations of its poses"
        )
    if rec_in.num_points3D() == 0:
        raise ModelError("the input has no 3D points: known-rotation needs its tracks")
    t0 = time.perf_counter()
    views, tracks = extract_arrays(model)
    problem = problem_from_model(model)
    timings["extract_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    if lp is None:
        try:
            lp = solve_known_rotation(problem, options)
        except KnownRotationError as e:
            raise ModelError(f"known-rotation LP failed: {e}") from None
        timings["lp_total_s"] = time.perf_counter() - t0
        timings["lp_solve_s"] = lp.lp_time
    if not lp.camera_solved.any():
        raise ModelError("known-rotation LP: no camera could be solved (view graph too weak)")
    if len(lp.components) > 1:
        warnings.append(
            f"the view graph has {len(lp.components)} connected components: their relative "
            "position and scale are not determined (each has its own gauge)"
        )
    if lp.num_cameras_dropped:
        warnings.append(
            f"{lp.num_cameras_dropped} camera(s) are not determined (too few observations of "
            f"points seen by >= {options.min_views} views): poses left unregistered-like (input)"
        )
    if lp.eps > options.max_error:
        warnings.append(
            f"L-infinity radial error {lp.eps:.3g} px > max_error {options.max_error:g} px "
            "(outlier rounds exhausted)"
        )

    rec = pycolmap.Reconstruction(rec_in)
    n_cams = problem.num_cameras
    M = problem.num_observations
    obs_cam, xy = problem.obs_cam, problem.obs_xy
    use = lp.obs_used.copy()
    X = np.where(lp.point_solved[:, None], lp.X, 0.0)
    t12_all = np.where(lp.camera_solved[:, None], lp.t, 0.0)
    radial_ba_stats: dict[str, Any] = {"run": False}
    radial_res = lp.residuals
    if config.radial_ba and use.any():
        # Minimax is not maximum likelihood: L2 radial BA of the LP solution (same unknowns,
        # rotations fixed) before the upgrade, which reads t3 and f off these points.
        # A radial view gives one equation per point: a point seen by 3 views is exactly
        # determined, fits any perturbation of the cameras and drifts along its ill-conditioned
        # direction. The adjustment runs on the points seen by >= 4 views; the others are then
        # re-solved on their radial lines with the adjusted cameras (``radial_points``).
        t0 = time.perf_counter()
        n_views = np.bincount(problem.obs_point[use], minlength=problem.num_points)
        rb = use & (n_views[problem.obs_point] >= 4)
        try:
            rba = radial_bundle_adjust(
                problem.R, t12_all, X, obs_cam[rb], problem.obs_point[rb],
                problem.centred()[rb], max_iterations=config.radial_ba_max_iterations,
            )  # fmt: skip
        except ValueError as e:
            warnings.append(f"radial bundle adjustment skipped: {e}")
        else:
            t12_all = np.where(lp.camera_solved[:, None], rba.t, 0.0)
            X = np.where(lp.point_solved[:, None], rba.X, 0.0)
            few = use & (n_views[problem.obs_point] < 4)
            if few.any():
                Xf = radial_points(problem.R, t12_all, obs_cam[few], problem.obs_point[few],
                                   problem.centred()[few], problem.num_points)  # fmt: skip
                fix = np.flatnonzero(np.isfinite(Xf[:, 0]) & lp.point_solved & (n_views < 4))
                Xtry = X.copy()
                Xtry[fix] = Xf[fix]
                r_try = radial_residuals(problem.R, t12_all, Xtry, obs_cam, problem.obs_point,
                                         problem.centred())  # fmt: skip
                # keep the LP position where the linear one puts the point behind a view
                bad_pt = np.zeros(problem.num_points, bool)
                bad_pt[problem.obs_point[few & ~np.isfinite(r_try)]] = True
                fix = fix[~bad_pt[fix]]
                X[fix] = Xf[fix]
            radial_res = np.full(M, np.nan)
            radial_res[use] = radial_residuals(
                problem.R, t12_all, X, obs_cam, problem.obs_point, problem.centred()
            )[use]
            n_rb = max(int(rb.sum()), 1)
            radial_ba_stats = {
                "run": True,
                "observations": int(rb.sum()),
                "points_seen_by_3_views": int(np.sum(n_views == 3)),
                "iterations": rba.iterations,
                "termination": rba.termination,
                "rms_before_px": float(np.sqrt(2 * rba.initial_cost / n_rb)),
                "rms_after_px": float(np.sqrt(2 * rba.final_cost / n_rb)),
                "max_after_px": float(np.max(np.abs(rba.residuals), initial=0.0)),
            }
        timings["radial_ba_s"] = time.perf_counter() - t0
    keep_point = lp.point_solved.copy()
    cam_records: list[dict[str, Any]] = []
    poses: dict[int, pycolmap.Rigid3d] = {}
    new_cams: dict[int, tuple[pycolmap.Camera, pycolmap.Rigid3d]] = {}
    ba_images: list[int] = []
    code_req = parse_distortion(config.distortion, "known_rotation.distortion")
    target = check_camera_model(config.camera_model) if config.camera_model else ""
    t0 = time.perf_counter()
    for i in range(n_cams):
        iid = int(views.image_ids[i])
        im = rec_in.images[iid]
        cam_in = im.camera
        R = problem.R[i]
        rec_i: dict[str, Any] = {"image_id": iid, "name": im.name, "solved": False,
                                 "upgraded": False, "reason": None}  # fmt: skip
        cam_records.append(rec_i)
        if progress is not None:
            progress(i + 1, n_cams)
        if not lp.camera_solved[i]:
            rec_i["reason"] = "not_determined_by_lp"
            continue
        rec_i["solved"] = True
        t12 = t12_all[i]
        rec_i["t12"] = t12.tolist()
        m = use & (obs_cam == i)
        rec_i["inlier_observations"] = int(m.sum())
        rec_i["radial_error_max_px"] = float(np.nanmax(radial_res[m])) if m.any() else None
        rot_in = im.cam_from_world().rotation  # the input quaternion, kept bit for bit
        pose_radial = pycolmap.Rigid3d(rot_in, np.array([*t12, 0.0]))
        poses[iid] = pose_radial
        if config.no_upgrade:
            continue
        pp = problem.principal_point[i]
        width, height = int(cam_in.width), int(cam_in.height)
        scale = 0.5 * math.hypot(width, height)
        if m.sum() < config.min_observations:
            rec_i["reason"] = f"too_few_observations ({int(m.sum())} < {config.min_observations})"
            continue
        Xi = X[problem.obs_point[m]]
        sol, info = _upgrade_camera(code_req, xy[m], Xi, R, t12, pp, scale)
        rec_i.update(info)
        if sol is None:
            sol = _pinhole_upgrade(xy[m], Xi, R, t12, pp, float(cam_in.mean_focal_length()))
            rec_i["fallback"] = sol["fallback"] if sol is not None else None
        if sol is None:
            rec_i["reason"] = "upgrade_ill_posed (no valid solution)"
            continue
        Xc = Xi @ R.T + sol["t"]
        # A radial camera does not see depth: a few LP points may come out behind the upgraded
        # camera or past the distortion model's fold. Those observations are detached (counted
        # in the report); more than 10% makes the camera's upgrade ill-posed.
        bad = (Xc[:, 2] <= 0) | ~np.isfinite(sol["errors"])
        if bad.mean() > 0.1:
            rec_i["reason"] = (
                f"upgrade_ill_posed ({int(bad.sum())} of {len(bad)} points behind the camera "
                "or outside the distortion model's valid range)"
            )
            continue
        if bad.any():
            use[np.flatnonzero(m)[bad]] = False
            rec_i["observations_detached_upgrade"] = int(bad.sum())
        try:
            cam, fit = camera_for(sol["code"], sol["f"], sol["mu"], sol["lambda"], pp, width,
                                  height, Xc[~bad], target, config.fit_grid)  # fmt: skip
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as e:
            rec_i["reason"] = f"camera_conversion_failed ({type(e).__name__}: {e})"
            continue
        rec_i.update(
            upgraded=True,
            distortion=paper_name(sol["code"]),
            f=sol["f"],
            mu=sol["mu"],
            **{"lambda": sol["lambda"]},
            t3=float(sol["t"][2]),
            upgrade_error_px=error_stats(sol["errors"][~bad]),
            **fit,
        )
        pose = pycolmap.Rigid3d(rot_in, sol["t"])
        poses[iid] = pose
        new_cams[iid] = (cam, pose)
        ba_images.append(iid)
    timings["upgrade_s"] = time.perf_counter() - t0

    # The model: poses (input rotations), cameras, points (outliers detached, dropped deleted).
    t0 = time.perf_counter()
    _set_poses(rec, {k: v for k, v in poses.items() if k not in new_cams})
    if new_cams:
        from radsfm.localize import apply_localizations

        apply_localizations(rec, new_cams)
    keep_obs = use & keep_point[problem.obs_point]
    keep_point = apply_points(rec, tracks, X, keep_point, keep_obs)
    keep_obs &= keep_point[problem.obs_point]
    timings["model_s"] = time.perf_counter() - t0

    stats: dict[str, Any] = {
        "lp": lp.summary(),
        "num_cameras": n_cams,
        "num_points_input": int(problem.num_points),
        "num_observations_input": int(M),
        "linf_radial_error_px": lp.eps,
        "outliers_removed": int(len(lp.outliers)),
        "observations_dropped_underdetermined": int(np.sum(lp.dropped_obs)),
        "points_dropped": int(lp.num_points_dropped),
        "cameras_dropped": int(lp.num_cameras_dropped),
        "num_components": len(lp.components),
        "bisection": [
            {
                "component": c,
                "cameras": len(comp.cameras),
                "points": comp.num_points,
                "observations": comp.num_observations,
                "lp_rows": comp.lp_rows,
                "lp_cols": comp.lp_cols,
                "lp_nonzeros": comp.lp_nonzeros,
                "lp_method": comp.lp_method,
                "eps": comp.eps,
                "eps_lower": comp.eps_lower,
                "outlier_rounds": comp.outlier_rounds,
                "steps": [
                    {
                        "eps": s.eps,
                        "feasible": s.feasible,
                        "max_residual": s.max_residual,
                        "slack": s.slack,
                        "lp_time_s": s.lp_time,
                        "status": s.status,
                    }
                    for s in comp.steps
                ],
            }
            for c, comp in enumerate(lp.components)
        ],  # fmt: skip
        "radial_residuals_px": error_stats(lp.residuals[use]),
        "radial_ba": radial_ba_stats,
        "radial_residuals_after_radial_ba_px": error_stats(radial_res[use]),
        "no_upgrade": bool(config.no_upgrade),
        "upgraded_cameras": len(new_cams),
        "points_written": int(rec.num_points3D()),
        "warnings": warnings,
    }
    out = KnownRotationSfMResult(
        rec, lp, stats, timings, cam_records, radial_residuals=lp.residuals
    )
    if not config.no_upgrade:
        failed = [c for c in cam_records if c["solved"] and not c["upgraded"]]
        if failed:
            warnings.append(
                f"{len(failed)} camera(s) not upgraded (input camera and t3 = 0 kept, constant "
                "in the bundle adjustment): see cameras[].reason"
            )
        keep_obs_up = keep_obs & np.isin(views.image_ids[obs_cam], np.array(ba_images, np.int64))
        out.errors_before_ba = _observation_errors(
            rec, views.image_ids, obs_cam, problem.obs_point, xy, X, keep_obs_up
        )
        stats["reprojection_error_before_ba_px"] = error_stats(out.errors_before_ba[keep_obs_up])
        if config.ba and ba_images:
            t0 = time.perf_counter()
            # Cameras whose upgrade fits poorly (e.g. the pinhole fallback of a narrow-angle
            # photo) would drag the points: first adjust without them, then re-solve their
            # pose and focal length on the adjusted points, then adjust everything.
            poor = [
                c
                for c in cam_records
                if c["upgraded"]
                and c["upgrade_error_px"]["median"] > POOR_UPGRADE_FACTOR * config.max_error
            ]
            poor_ids = {c["image_id"] for c in poor}
            first = [iid for iid in ba_images if iid not in poor_ids]
            if poor and first:
                stats["ba_first_stage"] = _bundle_adjust(
                    rec, first, config, problem.R, views.image_ids
                )
                for c in poor:
                    c["resolved_after_first_ba"] = _resolve_pinhole(rec, c["image_id"])
                    if not c["resolved_after_first_ba"]:
                        c["upgraded"] = False
                        c["reason"] = "upgrade_poor (no valid pose on the adjusted points)"
                        ba_images.remove(c["image_id"])
            stats["ba"] = _bundle_adjust(rec, ba_images, config, problem.R, views.image_ids)
            rec.update_point_3d_errors()
            timings["ba_s"] = time.perf_counter() - t0
            for c in cam_records:
                if c["upgraded"]:
                    cam = rec.images[c["image_id"]].camera
                    c["camera_params_after_ba"] = [float(v) for v in cam.params]
                    c["f_after_ba"] = float(cam.mean_focal_length())
        Xa = np.zeros_like(X)
        ids = tracks.point3D_ids
        for k in np.flatnonzero(keep_point):
            Xa[k] = rec.points3D[int(ids[k])].xyz
        out.errors_after_ba = _observation_errors(
            rec, views.image_ids, obs_cam, problem.obs_point, xy, Xa, keep_obs_up
        )
        if config.ba and ba_images:
            # As COLMAP's mapper after each bundle adjustment: detach the observations whose
            # reprojection error exceeds max_error (points left with < 2 are deleted).
            big = keep_obs_up & ~(out.errors_after_ba <= config.max_error)
            stats["observations_filtered_after_ba"] = int(big.sum())
            if big.sum() > 0.5 * max(int(keep_obs_up.sum()), 1):
                warnings.append(
                    f"the bundle adjustment left {int(big.sum())} of {int(keep_obs_up.sum())} "
                    f"observations above {config.max_error:g} px (detached): the distortion "
                    "model cannot fit these cameras; try --distortion auto or another model"
                )
            if big.any():
                keep_point = detach_observations(rec, tracks, keep_point, keep_obs, big)
                keep_obs &= ~big & keep_point[problem.obs_point]
                keep_obs_up &= keep_obs
                out.errors_after_ba[~keep_obs_up] = np.nan
        stats["reprojection_error_after_ba_px"] = error_stats(out.errors_after_ba[keep_obs_up])
    # Points for the PLY, coloured by mean reprojection error (radial residual with no_upgrade).
    ids_w = np.array(sorted(rec.points3D.keys()), dtype=np.int64)
    out.point_xyz = np.array([rec.points3D[int(p)].xyz for p in ids_w]).reshape(-1, 3)
    per_obs = out.errors_after_ba if out.errors_after_ba is not None else lp.residuals
    owner = problem.obs_point
    fin = np.isfinite(per_obs) & keep_obs
    s = np.bincount(owner[fin], per_obs[fin], minlength=problem.num_points)
    n = np.bincount(owner[fin], minlength=problem.num_points)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s / n
    index = {int(p): k for k, p in enumerate(tracks.point3D_ids)}
    out.point_errors = np.array([mean[index[int(p)]] for p in ids_w])
    stats["cameras"] = cam_records
    stats["cameras_summary"] = {
        "solved": int(sum(c["solved"] for c in cam_records)),
        "upgraded": int(sum(c["upgraded"] for c in cam_records)),
        "f_px": [c.get("f_after_ba", c.get("f")) for c in cam_records],
    }
    return out


def _final_cost(summary) -> float:
    """Ceres' final cost of a pycolmap BA summary (inf if unavailable)."""
    ceres = getattr(summary, "ceres_summary", None)
    cost = getattr(ceres, "final_cost", None)
    if cost is None:
        import re

        m = re.search(r"Final cost: ([0-9.eE+-]+)", summary.brief_report())
        cost = float(m.group(1)) if m else math.inf
    return float(cost)


def _bundle_adjust(
    rec: pycolmap.Reconstruction,
    image_ids: list[int],
    config: KnownRotationConfig,
    R_in: np.ndarray,
    all_ids: np.ndarray,
) -> dict[str, Any]:
    """Points, translations, focal lengths and distortion by Ceres; rotations constant."""
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_focal_length = True
    opts.refine_principal_point = False
    opts.refine_extra_params = True
    opts.refine_rig_from_world = True
    opts.constant_rig_from_world_rotation = True
    opts.refine_sensor_from_rig = False
    opts.refine_points3D = True
    opts.print_summary = False
    opts.ceres.solver_options.max_num_iterations = int(config.ba_max_iterations)
    # Robust loss at the outlier threshold: the LP removed radial outliers, but an observation
    # can be consistent with its radial line and still far off along it (depth is not observed).
    opts.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    opts.ceres.loss_function_scale = float(config.max_error)
    cfg = pycolmap.BundleAdjustmentConfig()
    for iid in image_ids:
        cfg.add_image(iid)
    # Gauge (rotations known): one camera's translation and one point fix translation and scale.
    first = rec.images[image_ids[0]]
    cfg.set_constant_rig_from_world_pose(first.frame_id)
    c0 = first.projection_center()
    far = max(rec.points3D.items(), key=lambda kv: np.linalg.norm(kv[1].xyz - c0), default=None)
    if far is not None:
        cfg.add_constant_point(int(far[0]))
    adjuster = pycolmap.create_default_bundle_adjuster(opts, cfg, rec)
    summary = adjuster.solve()
    index = {int(i): k for k, i in enumerate(all_ids)}
    change = max(
        (rotation_angle_deg(rec.images[iid].cam_from_world().rotation.matrix(), R_in[index[iid]])
         for iid in image_ids),
        default=0.0,
    )  # fmt: skip
    return {
        "termination_type": str(summary.termination_type),
        "usable": bool(summary.is_solution_usable()),
        "num_residuals": int(summary.num_residuals),
        "rotations": "constant",
        "loss": f"cauchy (scale {config.max_error:g} px)",
        "max_rotation_change_deg": change,
        "brief_report": summary.brief_report(),
        "final_cost": _final_cost(summary),
    }


def write_outputs(out_dir, result: KnownRotationSfMResult, model_format: str,
                  config: KnownRotationConfig) -> None:  # fmt: skip
    """Model files + points.ply + plots/*.png into ``out_dir`` (report.json by the caller)."""
    from pathlib import Path

    from radsfm.io.colmap import write_model
    from radsfm.report.ply import error_colors, write_ply

    out_dir = Path(out_dir)
    t = time.perf_counter()
    write_model(result.reconstruction, out_dir, model_format)
    write_ply(out_dir / "points.ply", result.point_xyz,
              error_colors(result.point_errors, config.max_error))  # fmt: skip
    result.timings["write_model_s"] = time.perf_counter() - t
    if config.plots:
        t = time.perf_counter()
        (out_dir / "plots").mkdir(exist_ok=True)
        _plot_bisection(out_dir / "plots" / "bisection.png", result)
        _plot_residuals(out_dir / "plots" / "residuals.png", result, config.max_error)
        result.timings["plots_s"] = time.perf_counter() - t


def _plot_bisection(path, result: KnownRotationSfMResult) -> None:
    from radsfm.report.plots import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    for c, comp in enumerate(result.lp.components):
        eps = np.array([s.eps for s in comp.steps])
        feas = np.array([s.feasible for s in comp.steps], bool)
        k = np.arange(1, len(eps) + 1)
        (line,) = ax.plot(k, eps, "-", lw=1, label=f"component {c} (eps* {comp.eps:.4g} px)")
        ax.plot(k[feas], eps[feas], "o", color=line.get_color(), ms=4)
        ax.plot(k[~feas], eps[~feas], "x", color=line.get_color(), ms=5)
    ax.set_yscale("log")
    ax.set_xlabel("LP (o feasible, x infeasible)")
    ax.set_ylabel("tested epsilon (px)")
    ax.set_title("L-infinity bisection convergence (final round)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _plot_residuals(path, result: KnownRotationSfMResult, max_error: float) -> None:
    from radsfm.report.plots import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    series = [("LP radial residual", result.radial_residuals),
              ("reprojection before BA", result.errors_before_ba),
              ("reprojection after BA", result.errors_after_ba)]  # fmt: skip
    hi = 2.0 * max_error
    bins = np.linspace(0.0, hi, 49)
    for name, vals in series:
        if vals is None:
            continue
        v = vals[np.isfinite(vals)]
        if not v.size:
            continue
        counts, _ = np.histogram(np.clip(v, 0, hi), bins=bins)
        ax.stairs(counts, bins, fill=True, alpha=0.4, label=f"{name}: median {np.median(v):.3g} px")
    ax.axvline(max_error, color="k", ls="--", lw=1, label=f"max_error {max_error:g} px")
    ax.set_xlabel("error (px); the last bin holds the overflow")
    ax.set_ylabel("observations")
    ax.set_title("Residuals")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(
    input_path,
    output_path,
    config: KnownRotationConfig = KnownRotationConfig(),  # noqa: B008
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    full_config: dict[str, Any] | None = None,
) -> tuple[KnownRotationSfMResult, dict[str, Any]]:
    """Folder in, folder out: reads INPUT, writes OUTPUT atomically (model, report.json, plots/,
    points.ply), returns the result and the report. Raises ModelError/ConfigError on bad input;
    never touches INPUT and writes nothing on failure."""
    from pathlib import Path

    from radsfm.config import to_dict
    from radsfm.io.colmap import atomic_output_dir, check_output, read_model
    from radsfm.report.json_report import build_report, write_report

    input_path, output_path = Path(input_path), Path(output_path)
    config.check()
    check_output(input_path, output_path, overwrite)
    t0 = time.perf_counter()
    model = read_model(input_path)
    t_read = time.perf_counter() - t0
    try:
        result = known_rotation_sfm(model, config, progress=progress)
    except (ValueError, RuntimeError) as e:
        if isinstance(e, (ModelError, ConfigError)):
            raise
        raise ModelError(f"known-rotation failed: {type(e).__name__}: {e}") from None
    result.timings = {"read_model_s": t_read, **result.timings}
    report = build_report(
        "known-rotation",
        full_config if full_config is not None else {"known_rotation": to_dict(config)},
        config.seed,
        result.stats,
        result.timings,
        extra={"input": str(input_path), "output": str(output_path), "input_format": model.format},
    )
    with atomic_output_dir(output_path, overwrite) as tmp:
        write_outputs(tmp, result, model.format, config)
        result.timings["total_s"] = time.perf_counter() - t0
        report["timings_s"] = dict(result.timings)
        write_report(tmp / "report.json", report)
    return result, report

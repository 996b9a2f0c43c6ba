"""``radsfm known-rotation``: globally optimal L-infinity SfM of 1D radial cameras, then full
cameras.

``known_rotation_sfm(model, config)`` is the library entry point (the CLI only parses, loads, writes
and renders):

1. The input's rotations, tracks and principal points (its translations, points and distortion are
   ignored: they may be garbage) go to the L-infinity LP of ``known_rotation.bisection`` (paper
   002): per camera t1, t2 and per point X, bisection to ``tolerance`` px, outlier rounds until
   the radial error is <= ``max_error`` px; removed outliers are detached, under-determined
   points dropped.
2. Points the radial views do not determine (``degeneracy.determined_points``: their planes
   through the optical axes nearly share a line, e.g. cameras moving along their own axes) are
   said (warning), kept out of the upgrade and triangulated with the upgraded cameras instead.
   Unless ``no_upgrade``: per camera the upgrade of paper 001 (``_core.radial_upgrade``) with R,
   t1, t2 known from the LP on that camera's inlier observations gives t3, f and the distortion
   ``distortion`` (or ``auto``: the auto score of ``radsfm.rational`` over the candidates); of
   the solver's solutions the one with the lowest pixel reprojection error wins. Each image gets
   its own new COLMAP camera (``radsfm.localize.camera_fit.camera_for``: D(2,0) -> RADIAL
   exactly, ...); the principal point is the input's. Images the data do not determine (not
   solved by the LP, or whose upgrade is ill-posed: too few observations, no valid solution)
   are left out of the output (unregistered, their observations detached: COLMAP writes only
   registered images), so that no pose with an unknown t3 is written as if solved; the report
   names each with its reason.
3. A full bundle adjustment through pycolmap (Ceres) of points, translations and intrinsics
   (focal length and distortion; principal point fixed) with the rotations held constant
   (``constant_rig_from_world_rotation``): the rotations of the output are the input's exactly.
   Then the points still missing are triangulated with the adjusted cameras, detached
   observations within ``max_error`` readmitted (``writing.complete_model``) and one more
   adjustment runs; each adjustment is guarded (``guard_bundle_adjustment``).

The LP solution has a global scale (the cheirality bound of the LP sets it); it is kept.

With ``no_upgrade`` the output model holds what a COLMAP model can of a radial solution: every
solved image's pose with the input rotation, t = (t1, t2, 0) (t3 is not observed by a radial
camera; a COLMAP projection of this pose is meaningless, only the radial line through the
principal point is), the input cameras unchanged, and the LP points (outlier observations
detached, under-determined points deleted).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pycolmap

from radsfm.config import KnownRotationConfig
from radsfm.errors import KnownRotationError, ModelError
from radsfm.io.colmap import (
    Model,
    apply_points,
    detach_observations,
    extract_arrays,
)
from radsfm.io.model_edits import apply_localizations
from radsfm.known_rotation.bisection import KnownRotationResult, solve_known_rotation
from radsfm.known_rotation.bundle_adjust import bundle_adjust, guard_bundle_adjustment
from radsfm.known_rotation.degeneracy import (
    COMMON_AXIS_POINT_RATIO,
    PARALLEL_AXES_DEG,
    axes_common_point,
    axis_spread_deg,
    determined_points,
)
from radsfm.known_rotation.finish import filter_and_readmit, written_points
from radsfm.known_rotation.problem import problem_from_model
from radsfm.known_rotation.radial_ba import adjust_lp_solution
from radsfm.known_rotation.resect import resect_images
from radsfm.known_rotation.summary import bisection_stats
from radsfm.known_rotation.summary import per_image as outliers_per_image
from radsfm.known_rotation.upgrade import resolve_pinhole, upgrade_cameras
from radsfm.known_rotation.writing import (
    behind_cameras,
    complete_model,
    observation_errors,
    point_xyz,
    set_poses,
    triangulate_with_cameras,
    unregister,
)
from radsfm.report.stats import error_stats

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
    # (J,) points the radial views determine (degeneracy.determined_points)
    point_determined: np.ndarray | None = None
    radial_points: np.ndarray | None = None  # (J, 3) the radial solution the upgrade used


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
    registered = {
        k: sum(bool(c.get("registered")) for c in r.stats["cameras"])
        for k, r in (("radial_ba", first), ("lp", second))
    }
    chosen = choose_start(costs, registered)
    best = first if chosen == "radial_ba" else second
    best.stats["ba_start"] = {"final_cost": costs, "registered": registered, "chosen": chosen}
    best.timings["second_start_s"] = t_second
    return best


def choose_start(costs: dict[str, float], registered: dict[str, int]) -> str:
    """The start whose bundle adjustment to keep. A start that leaves images out has fewer
    residuals, so a lower cost by that alone: costs are compared only between starts that
    register as many images; more images registered win first."""
    return min(costs, key=lambda k: (-registered[k], costs[k]))


def _known_rotation_sfm(
    model: Model,
    config: KnownRotationConfig,
    progress: Callable[[int, int], None] | None = None,
    lp: KnownRotationResult | None = None,
) -> KnownRotationSfMResult:
    """One start of ``known_rotation_sfm`` (same errors); ``lp``: an LP solution to reuse."""
    config.check()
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
    spread = axis_spread_deg(problem.R)
    if spread < PARALLEL_AXES_DEG:
        warnings.append(
            f"the cameras' optical axes are parallel (at most {spread:.2g} deg apart): 1D radial "
            "cameras then do not determine the positions along the axis nor the focal lengths "
            "(paper 002 Sec. 4), so the upgrade and the bundle adjustment are ill-posed"
        )

    t0 = time.perf_counter()
    if lp is None:
        try:
            lp = solve_known_rotation(problem, config)
        except KnownRotationError as e:
            hint = f" ({warnings[-1]})" if spread < PARALLEL_AXES_DEG else ""
            raise ModelError(f"known-rotation LP failed: {e}{hint}") from None
        timings["lp_total_s"] = time.perf_counter() - t0
        timings["lp_solve_s"] = lp.lp_time
    if not lp.camera_solved.any():
        # With parallel optical axes the outlier rounds can remove everything (nothing fits):
        # name the cause as the LP failure above does.
        hint = f" ({warnings[0]})" if spread < PARALLEL_AXES_DEG else ""
        raise ModelError(
            f"known-rotation LP: no camera could be solved (view graph too weak){hint}"
        )
    if len(lp.components) > 1:
        warnings.append(
            f"the view graph has {len(lp.components)} connected components: their relative "
            "position and scale are not determined (each has its own gauge)"
        )
    unsolved = int(np.sum(~lp.camera_solved))  # dropped by the LP or never observed
    if unsolved:
        warnings.append(
            f"{unsolved} camera(s) are not determined (too few observations of "
            f"points seen by >= {config.min_views} views): left out of the output (unregistered)"
        )
    if lp.eps > config.max_error:
        warnings.append(
            f"L-infinity radial error {lp.eps:.3g} px > max_error {config.max_error:g} px "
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
    radial_res: np.ndarray = lp.residuals
    if config.radial_ba and use.any():
        t0 = time.perf_counter()
        try:
            t12_all, X, radial_res, radial_ba_stats = adjust_lp_solution(
                problem, lp.point_solved, lp.camera_solved, use, t12_all, X,
                config.radial_ba_max_iterations,
            )  # fmt: skip
        except ValueError as e:
            warnings.append(f"radial bundle adjustment skipped: {e}")
        timings["radial_ba_s"] = time.perf_counter() - t0
    common = axes_common_point(
        problem.R[lp.camera_solved], t12_all[lp.camera_solved], X[lp.point_solved]
    )
    if common is not None and common[1] < COMMON_AXIS_POINT_RATIO:
        warnings.append(
            "every camera's optical axis passes within "
            f"{100 * common[1]:.2g}% of the scene size of one point (zero baseline, or every "
            "camera aimed at one point): 1D radial cameras do not determine the depths along the "
            "rays from it, so the points' depths, the positions along the axes and the focal "
            "lengths written are not determined by the data"
        )
    keep_point = lp.point_solved.copy()
    # Points the radial views do not determine (degeneracy.point_uncertainty) would feed the
    # upgrade arbitrary depths: each camera is upgraded on its determined points, or on all of
    # its points (then as a poor upgrade, re-solved after a first adjustment) with too few.
    pt = problem.obs_point
    det, rel = determined_points(problem.R, t12_all, X, obs_cam[use], pt[use],
                                 problem.centred()[use], lp.point_solved, lp.eps)  # fmt: skip
    few = np.bincount(obs_cam[use & det[pt]], minlength=n_cams) < config.min_observations
    use_up = use & (det[pt] | few[obs_cam])
    undet = lp.point_solved & ~det
    X_radial = np.where(lp.point_solved[:, None], X, np.nan)
    t0 = time.perf_counter()
    cam_records, poses, new_cams, ba_images = upgrade_cameras(
        rec_in, views.image_ids, problem, lp.camera_solved, t12_all, X, use_up, radial_res, config,
        progress,
    )  # fmt: skip
    use &= use_up | ~(use & (det[pt] | few[obs_cam]))  # behind an upgraded camera: detached
    for c, f in zip(cam_records, few, strict=True):
        c["few_determined_points"] = bool(f and c["upgraded"] and undet.any())
    point_stats = {"solved": int(lp.point_solved.sum()), "determined_radial": int(det.sum())}
    # Points the LP dropped with too few radial views (not outliers) are triangulated too.
    extra = lp.dropped_obs & ~lp.point_solved[pt] & lp.camera_solved[obs_cam]
    cand = undet | (np.bincount(pt[extra], minlength=len(X)) >= 2)
    if cand.any() and not config.no_upgrade:
        tri = {c["image_id"]: new_cams[c["image_id"]] for c in cam_records if c["upgraded"]
               and not c["few_determined_points"] and not _poor(c, config)}  # fmt: skip
        Xt, ok = triangulate_with_cameras(
            tri, views.image_ids, obs_cam, pt, xy, use | extra, np.flatnonzero(cand), len(X),
            config.max_error,
        )  # fmt: skip
        X[ok] = Xt[ok]
        added = ok & ~lp.point_solved
        use |= extra & added[pt]
        # Undetermined by the radial views and not triangulated: not written.
        keep_point = (keep_point & ~(undet & ~ok)) | added
        point_stats.update(triangulated_undetermined=int((ok & undet).sum()),
                           dropped_undetermined=int((undet & ~ok).sum()),
                           triangulated_few_views=int(added.sum()))  # fmt: skip
    if undet.sum() > 0.1 * lp.point_solved.sum():
        warnings.append(
            f"{int(undet.sum())} of {int(lp.point_solved.sum())} points are not determined by "
            "their radial views (their planes through the optical axes nearly share a line: e.g. "
            "cameras moving along their own optical axes): their LP positions are arbitrary"
            + ("" if config.no_upgrade else
               f"; {point_stats['triangulated_undetermined']} were triangulated with the upgraded "
               f"cameras, {point_stats['dropped_undetermined']} dropped; "
               f"{int(np.sum(few & lp.camera_solved))} camera(s) see too few determined points "
               "and are re-solved after a first adjustment")
        )  # fmt: skip
    timings["upgrade_s"] = time.perf_counter() - t0

    # The model: poses (input rotations), cameras, points (outliers detached, dropped deleted).
    # Images the data do not determine get no pose: their observations are detached here (before
    # the BA, where COLMAP's adjuster would add them with the t3 = 0 pose held constant, which
    # can make its first evaluation fail) and their frames are deregistered.
    t0 = time.perf_counter()
    undetermined = {
        c["image_id"]
        for c in cam_records
        if not c["solved"] or (not config.no_upgrade and not c["upgraded"])
    }
    use &= ~np.isin(views.image_ids[obs_cam], np.array(sorted(undetermined), np.int64))
    for c in cam_records:
        c["registered"] = c["image_id"] not in undetermined
    set_poses(rec, {k: v for k, v in poses.items() if k not in new_cams and k not in undetermined})
    if new_cams:
        apply_localizations(rec, new_cams)
    keep_obs = use & keep_point[problem.obs_point]
    keep_point = apply_points(rec, tracks, X, keep_point, keep_obs)
    keep_obs &= keep_point[problem.obs_point]
    unregister(rec, undetermined)
    timings["model_s"] = time.perf_counter() - t0

    stats: dict[str, Any] = {
        "lp": lp.summary(),
        "num_cameras": n_cams,
        "num_points_input": int(problem.num_points),
        "num_observations_input": int(M),
        "linf_radial_error_px": lp.eps,
        "outliers_removed": int(len(lp.outliers)),
        "outlier_method": lp.outlier_method,
        "outliers_readmitted": int(len(lp.readmitted)),
        "outliers_removed_per_image": outliers_per_image(lp.outliers, obs_cam, views.image_ids),
        "observations_dropped_underdetermined": int(np.sum(lp.dropped_obs)),
        "points_dropped": int(lp.num_points_dropped),
        "cameras_dropped": int(lp.num_cameras_dropped),
        "num_components": len(lp.components),
        "bisection": bisection_stats(lp),
        "radial_residuals_px": error_stats(lp.residuals[use]),
        "radial_ba": radial_ba_stats,
        "points": point_stats,
        "radial_residuals_after_radial_ba_px": error_stats(radial_res[use]),
        "no_upgrade": bool(config.no_upgrade),
        "upgraded_cameras": len(new_cams),
        "points_written": int(rec.num_points3D()),
        "warnings": warnings,
    }
    out = KnownRotationSfMResult(
        rec,
        lp,
        stats,
        timings,
        cam_records,
        radial_residuals=lp.residuals,
        point_determined=det,
        radial_points=X_radial,
    )
    if not config.no_upgrade:
        failed = [c for c in cam_records if c["solved"] and not c["upgraded"]]
        if failed:
            warnings.append(
                f"{len(failed)} camera(s) not upgraded (the data do not determine them): left out "
                "of the output (unregistered); see cameras[].reason"
            )
        keep_obs_up = keep_obs & np.isin(views.image_ids[obs_cam], np.array(ba_images, np.int64))
        out.errors_before_ba = observation_errors(
            rec, views.image_ids, obs_cam, problem.obs_point, xy, X, keep_obs_up
        )
        stats["reprojection_error_before_ba_px"] = error_stats(out.errors_before_ba[keep_obs_up])
        if config.ba and ba_images:
            t0 = time.perf_counter()
            # Cameras whose upgrade fits poorly (e.g. the pinhole fallback of a narrow-angle
            # photo) would drag the points: first adjust without them, then re-solve their
            # pose and focal length on the adjusted points, then adjust everything.
            poor = [c for c in cam_records if c["upgraded"]
                    and (_poor(c, config) or c.get("few_determined_points"))]  # fmt: skip
            poor_ids = {c["image_id"] for c in poor}
            first = [iid for iid in ba_images if iid not in poor_ids]
            if poor and first:
                gone = behind_cameras(rec, tracks, views.image_ids, obs_cam, problem.obs_point,
                                      keep_obs)  # fmt: skip
                keep_point = detach_observations(rec, tracks, keep_point, keep_obs, gone)
                keep_obs &= ~gone & keep_point[problem.obs_point]
                keep_obs_up &= keep_obs
                stats["ba_first_stage"] = bundle_adjust(
                    rec, first, config, problem.R, views.image_ids
                )
                lost = []
                for c in poor:
                    c["resolved_after_first_ba"] = resolve_pinhole(rec, c["image_id"])
                    if not c["resolved_after_first_ba"]:
                        c["upgraded"] = False
                        c["reason"] = "upgrade_poor (no valid pose on the adjusted points)"
                        ba_images.remove(c["image_id"])
                        lost.append(c["image_id"])
                        c["registered"] = False
                if lost:  # no pose: detached and unregistered as the undetermined ones above
                    gone = np.isin(views.image_ids[obs_cam], np.array(lost, np.int64)) & keep_obs
                    keep_point = detach_observations(rec, tracks, keep_point, keep_obs, gone)
                    keep_obs &= ~gone & keep_point[problem.obs_point]
                    keep_obs_up &= keep_obs
                    unregister(rec, set(lost))
                    warnings.append(
                        f"{len(lost)} camera(s) found no valid pose after the first adjustment: "
                        "left out of the output (unregistered)"
                    )
            gone = behind_cameras(rec, tracks, views.image_ids, obs_cam, problem.obs_point,
                                  keep_obs)  # fmt: skip
            stats["observations_detached_behind"] = int(gone.sum())
            keep_point = detach_observations(rec, tracks, keep_point, keep_obs, gone)
            keep_obs &= ~gone & keep_point[problem.obs_point]
            keep_obs_up &= keep_obs
            before_ba = pycolmap.Reconstruction(rec)
            stats["ba"] = bundle_adjust(rec, ba_images, config, problem.R, views.image_ids)
            rec = guard_bundle_adjustment(
                rec, before_ba, ba_images, cam_records, config, stats["ba"], warnings
            )
            # Images still unregistered: resected on the adjusted points (``resect``).
            todo = [int(i) for i in views.image_ids if int(i) not in ba_images]
            resected = resect_images(rec, rec_in, views.image_ids, tracks.point3D_ids, problem,
                                     todo, cam_records, config) if todo else []  # fmt: skip
            ba_images += resected
            stats["resected_after_ba"] = resected
            if resected:
                warnings.append(
                    f"{len(resected)} camera(s) left out above were resected on the adjusted "
                    "points and registered (cameras[].resected_on_adjusted_points)"
                )
            # Points still missing (no two good rays before the adjustment, or not within
            # max_error of the upgraded cameras) triangulated with the adjusted cameras, then one
            # more adjustment (guarded as the first).
            added, new_obs, stats["points"]["after_ba"] = complete_model(
                rec, tracks, views.image_ids, obs_cam, problem.obs_point, xy, keep_obs,
                config.max_error,
            )  # fmt: skip
            if new_obs.any():
                keep_point |= added
                keep_obs |= new_obs
                keep_obs_up |= new_obs
                before_ba = pycolmap.Reconstruction(rec)
                stats["ba_completion"] = bundle_adjust(
                    rec, ba_images, config, problem.R, views.image_ids
                )
                rec = guard_bundle_adjustment(
                    rec, before_ba, ba_images, cam_records, config, stats["ba_completion"],
                    warnings,
                )  # fmt: skip
            out.reconstruction = rec
            rec.update_point_3d_errors()
            timings["ba_s"] = time.perf_counter() - t0
            for c in cam_records:
                if c["upgraded"]:
                    cam = rec.images[c["image_id"]].camera
                    c["camera_params_after_ba"] = [float(v) for v in cam.params]
                    c["f_after_ba"] = float(cam.mean_focal_length())
        if config.ba and ba_images:
            keep_point, keep_obs, keep_obs_up, out.errors_after_ba = filter_and_readmit(
                rec, tracks, views.image_ids, problem, keep_point, keep_obs, keep_obs_up, config,
                stats, warnings,
            )  # fmt: skip
        else:
            Xa = np.nan_to_num(point_xyz(rec, tracks.point3D_ids)[0])
            out.errors_after_ba = observation_errors(
                rec, views.image_ids, obs_cam, problem.obs_point, xy, Xa, keep_obs_up
            )
        stats["reprojection_error_after_ba_px"] = error_stats(out.errors_after_ba[keep_obs_up])
    # Points for the PLY, coloured by mean reprojection error (radial residual with no_upgrade).
    per_obs = out.errors_after_ba if out.errors_after_ba is not None else lp.residuals
    out.point_xyz, out.point_errors = written_points(rec, tracks, problem.obs_point, per_obs,
                                                     keep_obs)  # fmt: skip
    stats["points_written"] = int(rec.num_points3D())  # after the post-BA filter and readmission
    stats["upgraded_cameras"] = int(sum(bool(c["upgraded"]) for c in cam_records))
    stats["observations_written"] = int(sum(p.track.length() for p in rec.points3D.values()))
    per_image = stats["outliers_removed_per_image"]
    for c in cam_records:
        c["outliers_removed"] = per_image.get(str(c["image_id"]), 0)
    stats["cameras"] = cam_records
    stats["cameras_summary"] = {
        "solved": int(sum(c["solved"] for c in cam_records)),
        "upgraded": int(sum(c["upgraded"] for c in cam_records)),
        "f_px": [c.get("f_after_ba", c.get("f")) for c in cam_records],
    }
    return out


def _poor(c: dict[str, Any], config: KnownRotationConfig) -> bool:
    """An upgraded camera whose median upgrade error exceeds POOR_UPGRADE_FACTOR x max_error."""
    return bool(c["upgrade_error_px"]["median"] > POOR_UPGRADE_FACTOR * config.max_error)

"""``radsfm refine``: localise, re-triangulate and bundle-adjust in rounds (issue 15).

``refine(model, config)`` is the library entry point. From the input model (its matches; poses,
points and intrinsics only as a start):

0. with ``refine.known_rotation`` the start is ``radsfm known-rotation``'s positions and points
   from the input's rotations (``known_rotation_start``), not the input's;
1. the camera model: ``refine.camera_model: auto`` gives each camera the best of its input model
   and ``model_candidates`` (COLMAP models at the input focal length, zero distortion), by a short
   bundle adjustment of each on an even subsample of the points and the auto score of the fit
   (truncated squared errors over the subsample's observations + parameters x ln(observations));
   a model name is used for every camera;
2. a bundle adjustment with those models (``bundle.bundle_adjust``: poses, points, focal length
   and distortion, Cauchy loss, COLMAP's filter, again; ``first_ba_iterations``, as the rounds
   continue it), started from the chosen model's fit on
   the subsample (its camera and poses; every track re-triangulated with them);
3. rounds of ``refine.steps``: ``localize`` (shared cameras: one camera per input camera, the
   rational model voted by its images; exact or refitted COLMAP camera), ``retriangulate`` (ITD
   over every track with the new cameras), ``ba``; the rounds keep each camera's COLMAP model
   (localize's ``camera_model: input``); a step that raises the cost (the auto score of the
   input's observations) is undone (an adjustment: by more than ``ba_cost_tolerance``); a
   round that does not lower it by ``min_improvement`` ends the run, and the best model so far
   is kept (an adjustment within ``ba_cost_tolerance`` of the best is preferred);
4. never worse than the input: a step's model is a candidate for the output only if it is no
   worse than the input in what a user of COLMAP compares (``worse_than_input``: mean and median
   reprojection error of the model's observations, the input's observations within
   ``max_error`` kept to ``min_kept_inliers``, images registered); the lowest cost among those is
   written; if none qualifies the input is returned unchanged and the report says why.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pycolmap

from radsfm.config import KEEP_INPUT_MODEL, Config
from radsfm.engine import Executor, command_executor, distributes
from radsfm.errors import ModelError
from radsfm.io.colmap import Model, check_model, extract_arrays
from radsfm.localize import localize
from radsfm.localize.joint_refinement import refined_param_indices
from radsfm.rational import noise_sigma, truncated_score
from radsfm.refine.bundle import (
    bundle_adjust,
    convert_camera,
    invalid_camera,
    observation_errors,
    observation_keys,
)
from radsfm.refine.known_rotation_start import known_rotation_start
from radsfm.refine.lens_report import lens_curves, radius_table
from radsfm.refine.model_state import model_state, worse_than_input
from radsfm.refine.tracks import restore_tracks
from radsfm.retriangulate import retriangulate

SELECT_ITERATIONS = 25  # Ceres iterations of a model-selection run


@dataclass
class RefineResult:
    reconstruction: pycolmap.Reconstruction
    stats: dict[str, Any]
    timings: dict[str, float] = field(default_factory=dict)
    errors_before: np.ndarray | None = None  # the input's observations, px (inf: dropped)
    errors_after: np.ndarray | None = None


def _subsample(rec: pycolmap.Reconstruction, n: int) -> pycolmap.Reconstruction:
    """A copy keeping ``n`` points, evenly over the point ids."""
    sub = pycolmap.Reconstruction(rec)
    ids = sorted(sub.points3D)
    if len(ids) > n:
        keep = set(np.asarray(ids)[np.linspace(0, len(ids) - 1, n).astype(int)].tolist())
        for pid in ids:
            if pid not in keep:
                sub.delete_point3D(pid)
    return sub


def _projection_std(loc_stats: dict[str, Any]) -> dict[str, Any]:
    """Per output camera id, how well localize's joint fit determines it (the std of a fixed
    ray's projection, ``joint_refinement.projection_std_px``: the expected dense-grid error)."""
    return {
        str(c["camera_id_out"]): c.get("projection_std_px")
        for c in loc_stats.get("shared_cameras", [])
        if "camera_id_out" in c
    }


def _ba_principal_point(rc) -> bool:
    """The adjustments refine the principal point on a calibration target (``fix_points``: known
    3D points determine it) when localize refines it (``refine_principal_point``). On SfM data
    it stays, as in COLMAP: the model selection then compares the candidates at one principal
    point."""
    return bool(rc.fix_points and rc.refine_principal_point)


def select_camera_models(rec, cfg, threads: int) -> dict[str, Any]:
    """Step 1 of the module docstring, in place on ``rec``; the scores in the returned record."""
    rc = cfg.refine
    sub = _subsample(rec, rc.select_points)
    obs = observation_keys(sub)
    image_ids = (obs >> 32).astype(np.int64)
    camera_of = {int(i): int(sub.images[int(i)].camera_id) for i in np.unique(image_ids)}
    obs_camera = np.array([camera_of[int(i)] for i in image_ids], dtype=np.int64)
    per_camera = {c: np.flatnonzero(obs_camera == c) for c in sorted(set(camera_of.values()))}
    candidates: list[str] = []
    for c in [*(sub.cameras[i].model_name for i in sorted(per_camera)), *rc.model_candidates]:
        if c not in candidates:
            candidates.append(str(c))
    errors: dict[str, np.ndarray] = {}
    params: dict[str, dict[int, int]] = {}
    fitted: dict[str, dict[int, pycolmap.Camera]] = {}
    poses: dict[str, dict[int, pycolmap.Rigid3d]] = {}
    failed: dict[str, str] = {}
    for m in candidates:
        trial = pycolmap.Reconstruction(sub)
        for cid in per_camera:
            trial.cameras[cid] = convert_camera(trial.cameras[cid], m)
        try:
            bundle_adjust(trial, rc.max_error, rc.min_tri_angle, SELECT_ITERATIONS, threads,
                          rc.fix_points, _ba_principal_point(rc))  # fmt: skip
        except (RuntimeError, ValueError) as e:
            failed[m] = f"{type(e).__name__}: {e}"
            continue
        bad = invalid_camera(trial)
        if bad is not None:  # the adjustment diverged (e.g. a negative focal length)
            failed[m] = bad
            continue
        errors[m] = observation_errors(trial, obs)
        params[m] = {cid: len(refined_param_indices(trial.cameras[cid])) for cid in per_camera}
        fitted[m] = {cid: trial.cameras[cid] for cid in per_camera}
        poses[m] = {int(i): trial.images[i].cam_from_world() for i in trial.reg_image_ids()}
    record: dict[str, Any] = {"candidates": candidates, "points": int(sub.num_points3D())}
    if failed:
        record["failed"] = failed
    if not errors:  # no candidate could be adjusted: the cameras stay as they are
        record["chosen"] = "none (every candidate's adjustment failed)"
        return record
    chosen: dict[int, str] = {}
    for cid, ks in per_camera.items():
        sigma = noise_sigma([errors[m][ks] for m in errors], rc.max_error)
        scores = {
            m: truncated_score(errors[m][ks], rc.max_error, params[m][cid], sigma) for m in errors
        }
        best = min(scores, key=lambda m: scores[m])
        chosen[cid] = best
        record[f"camera {cid}"] = {"scores": scores, "chosen": best}
        rec.cameras[cid] = convert_camera(rec.cameras[cid], best)
        # start the full adjustment from the subsample's fit of the chosen model
        rec.cameras[cid].params = np.asarray(fitted[best][cid].params, dtype=np.float64)
    # ... and from its poses, where an image is alone in its frame (then the other points are
    # re-triangulated before the adjustment: they are still where the input had them)
    moved = 0
    for iid in rec.reg_image_ids():
        im = rec.images[iid]
        model_of = chosen.get(int(im.camera_id))
        frame = rec.frames[im.frame_id]
        if model_of is None or int(iid) not in poses[model_of]:
            continue
        if len(list(frame.data_ids)) != 1 or rec.rigs[frame.rig_id].num_sensors() != 1:
            continue
        frame.rig_from_world = poses[model_of][int(iid)]
        moved += 1
    record["chosen"] = {str(c): m for c, m in chosen.items()}
    record["poses_from_selection"] = moved
    return record


PROBE_IMAGES = 5  # images (most matches first) localised to test the input's points
PROBE_MIN_INLIER_RATIO = 0.5
PROBE_MODEL = "U(0,2)"  # flexible from phone lenses to ~180 deg, two parameters
PROBE_MAX_ITERATIONS = 2000


def probe_points(src: pycolmap.Reconstruction, loc_cfg) -> dict[str, Any]:
    """Are the input's 3D points right (only poses / intrinsics off)? The images with the most
    matches are localised from them with one flexible rational model; a median inlier ratio of
    at least PROBE_MIN_INLIER_RATIO says the points explain the images under some lens."""
    counts = {
        int(i): sum(1 for p in src.images[i].points2D if p.has_point3D())
        for i in src.reg_image_ids()
    }
    ids = sorted(counts, key=lambda i: (-counts[i], i))[:PROBE_IMAGES]
    cfg = dataclasses.replace(
        loc_cfg, distortion=PROBE_MODEL, cameras="per-image",
        max_iterations=min(PROBE_MAX_ITERATIONS, loc_cfg.max_iterations),
        min_iterations=min(loc_cfg.min_iterations, PROBE_MAX_ITERATIONS),
    )  # fmt: skip
    res = localize(Model.from_reconstruction(src), cfg, ids)
    ratios = [
        float(r.get("inlier_ratio", 0.0)) if r["localized"] else 0.0 for r in res.stats["images"]
    ]
    med = float(np.median(ratios)) if ratios else 0.0
    return {
        "images": ids,
        "model": PROBE_MODEL,
        "inlier_ratios": ratios,
        "points_trusted": bool(med >= PROBE_MIN_INLIER_RATIO),
    }


def refine(
    model: Model,
    config: Config = Config(),  # noqa: B008 (frozen)
    progress: Callable[[str], None] | None = None,
    executor: Executor | None = None,
) -> RefineResult:
    """Refines ``model`` (module docstring); the input is never modified.

    The localize and retriangulate steps run their tasks on ``executor`` (``radsfm.engine``),
    one for the whole run, made from the localize section's engine / address / workers when
    None and they ask for it (the bundle adjustments run in this process, on ``threads``)."""
    config.check()
    lc = config.localize
    if executor is None and distributes(lc.engine, lc.workers):
        with command_executor(lc.engine, lc.address, lc.workers) as (ex, t_start):
            result = refine(model, config, progress, ex)
        result.timings = {"engine_start_s": t_start, **result.timings}
        result.stats["engine"] = ex.describe() if ex is not None else {"engine": "local"}
        return result
    rc = config.refine
    src = model.reconstruction
    if src.num_points3D() == 0 or src.num_reg_images() == 0:
        raise ModelError("the model has no registered images or no 3D points: nothing to refine")
    warnings = check_model(src)
    timings: dict[str, float] = {}
    obs = observation_keys(src)
    # the input as it is: a camera of it that folds inside its field is reported, not refused
    e_in = observation_errors(src, obs, fold=False)
    fold_in = invalid_camera(src)
    if fold_in is not None:
        warnings.append(f"the input's {fold_in}")
    sigma_in = noise_sigma([e_in], rc.max_error)
    state_in = model_state(src, e_in, rc.max_error, sigma_in)
    steps: list[dict[str, Any]] = []

    def say(msg: str) -> None:
        if progress:
            progress(msg)

    start, start_info = src, None
    if rc.known_rotation:
        say("positions and points from the input's rotations (known-rotation)")
        t = time.perf_counter()
        start, start_info = known_rotation_start(src, config)
        timings["known_rotation_s"] = time.perf_counter() - t
    rec = pycolmap.Reconstruction(start)
    loc_cfg = dataclasses.replace(
        config.localize,
        cameras="shared",
        camera_model="" if rc.camera_model == "auto" else rc.camera_model,
        refine_principal_point=rc.refine_principal_point,
        seed=rc.seed,
        threads=rc.threads,
        plots=False,
    )
    steps_used = [s for s in rc.steps if not (rc.fix_points and s == "retriangulate")]
    t = time.perf_counter()
    probe = probe_points(start, loc_cfg)
    timings["probe_s"] = time.perf_counter() - t
    trusted = (probe["points_trusted"] or rc.fix_points) and "localize" in rc.steps
    # Every step's model is a candidate; the best on the input's observations is written. The
    # costs share one noise scale: that of the first refined model.
    sigma: float | None = None
    best: dict[str, Any] = {}  # the lowest cost among the models no worse than the input
    best_any: dict[str, Any] = {}  # the lowest cost of all (reported when it was refused)

    def consider(rnd: int, step: str, rec_: pycolmap.Reconstruction, extra: dict) -> float:
        nonlocal sigma
        bad: list[str] = []
        e = observation_errors(rec_, obs, why=bad)
        if bad:  # every error is inf: the step is undone, and the record says why
            extra = {**extra, "invalid_camera": bad[0]}
        if sigma is None:
            sigma = noise_sigma([e], rc.max_error)
        state = model_state(rec_, e, rc.max_error, sigma)
        why = worse_than_input(state, state_in, e, e_in, rc.max_error, rc.min_kept_inliers)
        steps.append({"round": rnd, "step": step, **extra, **state, "worse_than_input": why})
        if not best_any or state["cost"] < best_any["cost"]:
            best_any.update(cost=state["cost"], round=rnd, step=step, why=why)
        # an adjustment within ba_cost_tolerance of the best is preferred (config's reason)
        tol = rc.ba_cost_tolerance if step == "ba" else 0.0
        if not why and (not best or state["cost"] < best["cost"] * (1 + tol)):
            best.update(rec=pycolmap.Reconstruction(rec_), cost=state["cost"], round=rnd,
                        step=step, errors=e, state=state)  # fmt: skip
        return float(state["cost"])

    voted: set[str] = set()  # the rational models the last localize step chose
    if trusted:
        # the points explain the images under some lens (the poses and intrinsics may be far
        # off): localising every image from them is the better start than an adjustment
        say("localising from the input's points")
        t = time.perf_counter()
        res = localize(Model.from_reconstruction(rec), loc_cfg, executor=executor)
        timings["localize_0_s"] = time.perf_counter() - t
        if res.stats["images_localized"] > 0:
            rec = res.reconstruction
            voted.update(res.stats["distortion_chosen"])
            extra0 = {
                "images_localized": res.stats["images_localized"],
                "projection_std_px": _projection_std(res.stats),
            }
            consider(0, "localize", rec, extra0)
    t = time.perf_counter()
    if trusted:
        selection: dict[str, Any] = {"chosen": "by localize (the input's points were trusted)"}
    elif rc.camera_model == "auto":
        say("choosing the camera model")
        selection = select_camera_models(rec, config, rc.threads)
    else:
        for cid in {int(im.camera_id) for im in rec.images.values()}:
            rec.cameras[cid] = convert_camera(rec.cameras[cid], rc.camera_model)
        selection = {"chosen": rc.camera_model}
    selection["probe"] = probe
    tri_cfg = dataclasses.replace(
        config.retriangulate, seed=rc.seed, threads=rc.threads, plots=False
    )
    start_tracks = extract_arrays(Model.from_reconstruction(start))[1]

    def retriangulated(rec_: pycolmap.Reconstruction):
        # every track of the start, with what earlier steps detached, triangulated again
        # with the current cameras and poses (refine.tracks); ``rec_`` is not modified
        full = pycolmap.Reconstruction(rec_)
        restored = restore_tracks(full, start_tracks, observation_keys(full))
        return retriangulate(Model.from_reconstruction(full), tri_cfg, executor=executor), restored

    if selection.get("poses_from_selection") and not rc.fix_points:
        say("re-triangulating with the selection's cameras and poses")
        rec = retriangulated(rec)[0].reconstruction
    timings["select_s"] = time.perf_counter() - t
    say("bundle adjustment")
    t = time.perf_counter()
    before_ba = pycolmap.Reconstruction(rec)
    first_iterations = (
        min(rc.first_ba_iterations, rc.ba_max_iterations) if rc.rounds else (rc.ba_max_iterations)
    )  # without rounds, the first adjustment is the last one
    # with rounds to follow, one pass: the rounds re-localise, re-triangulate the full tracks
    # and adjust again (a second pass of the capped first adjustment moved the 60-image room's
    # cost by 0.07% for a third of the first adjustment's time)
    ba0 = bundle_adjust(rec, rc.max_error, rc.min_tri_angle, first_iterations, rc.threads,
                        rc.fix_points, _ba_principal_point(rc), second=not rc.rounds)  # fmt: skip
    bad = invalid_camera(rec)
    if bad is not None:  # diverged: the rounds start from the model before it
        ba0["undone"] = bad
        rec = before_ba
    timings["ba_0_s"] = time.perf_counter() - t
    cost_prev = consider(0, "ba", rec, {"ba": ba0})

    # Later rounds keep every camera's model (the first adjustment's choice): re-voting the
    # COLMAP model each round let it wander (measured on Tears of Steel problem_02: OPENCV_FISHEYE,
    # then FULL_OPENCV with k1 = 18, then SIMPLE_RADIAL with the median error at 3.3 px).
    loc_rounds = (
        dataclasses.replace(loc_cfg, camera_model=KEEP_INPUT_MODEL)
        if rc.camera_model == "auto"
        else loc_cfg
    )
    ended = f"{rc.rounds} rounds (--rounds)" if rc.rounds else "no rounds asked"
    for r in range(1, rc.rounds + 1):
        cost = cost_prev
        settled = False
        for step in steps_used:
            say(f"round {r}: {step}")
            t = time.perf_counter()
            extra: dict[str, Any] = {}
            before = rec if step != "ba" else pycolmap.Reconstruction(rec)  # BA works in place
            cost_before = cost
            if step == "localize":
                # With distortion auto, once a localisation has voted, the next ones solve only
                # the models it chose (the vote is stable; solving all seven candidates per image
                # was most of a round's localize time).
                cfg_r = loc_rounds
                if voted and loc_rounds.distortion == "auto":
                    cfg_r = dataclasses.replace(loc_rounds, candidates=sorted(voted))
                res = localize(Model.from_reconstruction(rec), cfg_r, executor=executor)
                if res.stats["images_localized"] == 0:
                    extra = {"skipped": "no image localised"}
                else:
                    rec = res.reconstruction
                    voted = set(res.stats["distortion_chosen"])
                    extra = {
                        "images_localized": res.stats["images_localized"],
                        "distortion_chosen": res.stats["distortion_chosen"],
                        "projection_std_px": _projection_std(res.stats),
                    }
            elif step == "retriangulate":
                tri, restored = retriangulated(rec)
                rec = tri.reconstruction
                extra = {k: tri.stats.get(k) for k in ("points_out", "observations_kept")}
                extra["observations_restored"] = restored
            else:
                extra = {
                    "ba": bundle_adjust(
                        rec,
                        rc.max_error,
                        rc.min_tri_angle,
                        rc.ba_max_iterations,
                        rc.threads,
                        rc.fix_points,
                        _ba_principal_point(rc),
                    )
                }
            timings[f"{step}_{r}_s"] = time.perf_counter() - t
            cost = consider(r, step, rec, extra)
            tol = rc.ba_cost_tolerance if step == "ba" else 0.0
            if cost > cost_before * (1 + tol):  # a step that made the model worse is undone
                steps[-1]["undone"] = True
                rec, cost = before, cost_before
            # An adjustment that no longer moves the cost leaves the cameras and poses the
            # round's re-triangulation saw: the next round would localise and re-triangulate
            # with the same ones (measured on the 60-image room: a third round, 22 s, changed
            # the cost by 1e-7).
            settled |= step == "ba" and not cost < cost_before * (1 - rc.min_improvement)
        if not cost < cost_prev * (1 - rc.min_improvement):
            ended = f"round {r} lowered the cost by less than min_improvement"
            break
        if settled and r < rc.rounds:
            ended = f"round {r}'s adjustment lowered the cost by less than min_improvement"
            break
        cost_prev = cost
    assert sigma is not None
    state_in_same = model_state(src, e_in, rc.max_error, sigma)
    if best and best["cost"] > state_in_same["cost"]:
        best["why"] = [f"cost {best['cost']:.6g} > input's {state_in_same['cost']:.6g}"]
    kept_input = not best or "why" in best
    if kept_input:
        why = best["why"] if best else best_any["why"]
        where = best if best else best_any
        warnings.append(
            f"no refined model is better than the input (the best, after round {where['round']}: "
            f"{where['step']}: {'; '.join(why)}): the input is written unchanged"
        )
        final, state_out, e_out = pycolmap.Reconstruction(src), state_in_same, e_in
        best_round = "input"
    else:
        final, state_out, e_out = best["rec"], best["state"], best["errors"]
        best_round = f"{best['round']}: {best['step']}"
    stats = {
        "camera_model": rc.camera_model,
        "known_rotation_start": start_info,
        "selection": selection,
        "input": {**state_in, "cost_same_sigma": state_in_same["cost"]},
        "output": state_out,
        "best_round": best_round,
        "rounds_ended": ended,
        "kept_input": kept_input,
        "steps": steps,
        "sigma_px": sigma,
        "lens_curves": lens_curves(src, final),
        "error_vs_radius": radius_table(src, obs, e_in, e_out),
        "warnings": warnings,
    }
    return RefineResult(final, stats, timings, errors_before=e_in, errors_after=e_out)

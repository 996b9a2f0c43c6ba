"""Shared intrinsics: the images of one input camera localised with ONE camera (shared cameras).

Paper 001 localises each image on its own; a COLMAP model mostly shares a camera over many images
(a video, a phone burst, ``single_camera``). Per input camera, from the per-image estimates of
``localize_image`` (robust poses and inlier sets, one rational model per candidate):

1. the model: ``distortion: auto`` sums every image's auto score per candidate (a joint BIC-like
   score: all images vote together), else the requested model; each image's estimate of it is
   converted to a COLMAP camera (``camera_for``: exact where COLMAP has the model, else refitted);
2. the consensus start: the medoid of those estimates, by the median pixel distance at which two
   estimates image the same ray over the inliers' radii (robust to a minority of wrong per-image
   estimates, e.g. face-on views whose f is undetermined, paper 001 Sec. 4.3), converted once to
   the COLMAP camera (``camera_for``: exact where COLMAP has the model, else refitted over the
   rays of every image's inliers);
3. images whose own camera is farther than ``max_error`` from the consensus, or whose per-image
   solve failed, are re-localised with the consensus intrinsics fixed (COLMAP's P3P LO-RANSAC
   through ``pycolmap.estimate_and_refine_absolute_pose``) instead of being dropped;
4. a joint Levenberg-Marquardt over all poses and the shared focal length and distortion on all
   inliers (``joint_refinement.refine_shared``), inliers re-selected with the joint camera, repeated
   until the inlier sets are stable (at most ``shared_rounds``); the covariance of the intrinsics
   (poses marginalised) is reported as their uncertainty.

Steps 3-4 for one start camera are ``shared_fit.fit_shared``; this module votes, finds the
medoid, compares the per-model joint fits and writes the records of the camera and its images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pycolmap

from radsfm import _core
from radsfm.cameras import colmap_project
from radsfm.config import LocalizeConfig
from radsfm.localize.camera_fit import (
    NATURAL_CAMERA,
    REFIT_TARGETS,
    camera_for,
    written_camera_model,
)
from radsfm.localize.joint_refinement import (
    projection_std_px,
    summary,
)
from radsfm.localize.model_choice import (
    auto_scores,
    choose_by_held_out,
    folds_in_field,
    held_out_scores,
)
from radsfm.localize.shared_fit import (
    SharedFit,
    fit_shared,
    principal_point_inside,
    reprojection_errors,
)
from radsfm.rational import model_codes, paper_name, parse_distortion
from radsfm.report.stats import error_stats

MEDOID_CANDIDATES = 30  # images tried as the consensus start (most inliers first)
MEDOID_COMPARE = 100  # images each candidate is compared with
FIT_RAYS = 2000  # inlier rays (evenly subsampled) that bound the refit's ray grid
MEDOID_RADII = 200  # quantiles of the inliers' pixel radii the estimates are compared on


@dataclass
class ImageInput:
    """What the shared stage needs of one image: its matches and its per-image estimates."""

    image_id: int
    x: np.ndarray  # (N, 2) all matches
    X: np.ndarray  # (N, 3)
    runs: dict[str, dict[str, Any]]  # rational code -> core result (R, t, f, mu, lambda, inliers)
    record: dict[str, Any]  # the per-image record (auto scores, sigma)
    seed: int


@dataclass
class SharedResult:
    """The outcome for one input camera."""

    camera: pycolmap.Camera | None  # the shared camera (None: nothing localised)
    poses: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # R, t
    inliers: dict[int, np.ndarray] = field(default_factory=dict)  # per image, over all matches
    errors: dict[int, np.ndarray] = field(default_factory=dict)  # per image, all matches (px)
    how: dict[int, str] = field(default_factory=dict)  # "own estimate" / "re-localised"
    record: dict[str, Any] = field(default_factory=dict)


def vote_model(images: list[ImageInput], codes: list[str], max_error: float) -> str | None:
    """The candidate with the lowest sum of per-image auto scores; an image where a candidate
    failed scores it as if every match were at ``max_error`` (the score's cap)."""
    totals = dict.fromkeys(codes, 0.0)
    voters = 0
    for im in images:
        auto = im.record.get("auto") or {}
        sigma = im.record.get("auto_sigma_px")
        if not sigma or not any("score" in a for a in auto.values()):
            continue
        voters += 1
        cap = im.record["matches"] * (max_error / float(sigma)) ** 2
        for c in codes:
            a = auto.get(paper_name(c), {})
            totals[c] += float(a["score"]) if "score" in a else cap
    if not voters:
        return None
    return min(codes, key=lambda c: totals[c])


@dataclass(frozen=True)
class RadialEstimate:
    """One image's estimate of the rational model: f and the distortion coefficients."""

    f: float
    mu: tuple[float, ...]
    lam: tuple[float, ...]


def model_distance_px(a: RadialEstimate, b: RadialEstimate, code: str, rho: np.ndarray) -> float:
    """Median over the pixel radii rho of |rho_a - rho|, rho_a the radius at which estimate a
    images the ray that estimate b sees at radius rho (both radially symmetric about the same
    principal point, so 1D): b undistorts rho / f_b to the pinhole radius, a distorts it back
    (``_core.undistort_radius`` / ``distort_radius``). inf when under 90% of the rays are valid
    for both."""
    ru, ok = _core.undistort_radius(np.ascontiguousarray(rho / b.f), list(b.mu), list(b.lam), code)
    rd, ok2 = _core.distort_radius(np.ascontiguousarray(ru), list(a.mu), list(a.lam), code)
    ok = np.asarray(ok, dtype=bool) & np.asarray(ok2, dtype=bool)
    if ok.mean() < 0.9:
        return math.inf
    return float(np.median(np.abs(a.f * np.asarray(rd)[ok] - rho[ok])))


def medoid(
    estimates: dict[int, RadialEstimate], counts: dict[int, int], code: str, rho: np.ndarray
) -> int:
    """The estimate (key) with the smallest median distance to the others
    (``model_distance_px``); candidates and comparators are the ones with the most inliers."""
    ranked = sorted(estimates, key=lambda i: (-counts[i], i))
    candidates, others = ranked[:MEDOID_CANDIDATES], ranked[:MEDOID_COMPARE]
    if len(candidates) == 1:
        return candidates[0]
    best, best_score = candidates[0], math.inf
    for a in candidates:
        d = [model_distance_px(estimates[a], estimates[b], code, rho) for b in others if b != a]
        score = float(np.median(d))
        if score < best_score:
            best, best_score = a, score
    return best


def localize_shared(
    camera_in: pycolmap.Camera, images: list[ImageInput], codes: list[str], cfg: LocalizeConfig
) -> SharedResult:
    """One input camera: the shared camera and every image's pose (module docstring)."""
    pp = np.array([camera_in.principal_point_x, camera_in.principal_point_y], dtype=np.float64)
    width, height = int(camera_in.width), int(camera_in.height)
    rec: dict[str, Any] = {
        "camera_id_in": int(camera_in.camera_id),
        "camera_model_in": camera_in.model_name,
        "images": len(images),
    }
    out = SharedResult(camera=None, record=rec)
    usable = [im for im in images if len(im.x) >= cfg.min_matches]
    if cfg.distortion == "auto" and len(codes) > 1:
        code = vote_model(usable, codes, cfg.max_error)
    else:
        code = codes[0]
    if code is None:
        rec["reason"] = "no image of this camera was localised on its own"
        return out
    rec["distortion"] = paper_name(code)

    # 1. each image's own estimate of the model
    estimates: dict[int, RadialEstimate] = {}
    counts: dict[int, int] = {}
    rays, radii = [], []
    for im in usable:
        r = im.runs.get(code)
        if not r or not r.get("success"):
            continue
        inl = np.asarray(r["inliers"], dtype=bool).reshape(-1)
        f = float(r["f"])
        if inl.sum() < cfg.min_inliers or not (math.isfinite(f) and f > 0):
            continue
        R = np.asarray(r["R"], dtype=np.float64).reshape(3, 3)
        t = np.asarray(r["t"], dtype=np.float64).reshape(3)
        estimates[im.image_id] = RadialEstimate(f, tuple(r["mu"]), tuple(r["lambda"]))
        counts[im.image_id] = int(inl.sum())
        rays.append(im.X[inl] @ R.T + t)
        radii.append(np.linalg.norm(im.x[inl] - pp, axis=1))
    if not estimates:
        rec["reason"] = f"no image of this camera was localised on its own with {paper_name(code)}"
        return out

    # 2. consensus start: the medoid of the estimates, as a COLMAP camera fitted over the rays
    # of every image's inliers (exact where COLMAP has the model). Without an exact conversion
    # (and no camera_model given) each refit target is tried and the joint fits compared by the
    # auto score (truncated squared errors over every match + auto_penalty * parameters *
    # ln(matches)).
    rho = np.quantile(np.concatenate(radii), np.linspace(0.0, 1.0, MEDOID_RADII))
    start_id = medoid(estimates, counts, code, rho)
    est0 = estimates[start_id]
    rec["start_image_id"] = int(start_id)
    ray_set = np.vstack(rays)
    ray_set = ray_set[np.linspace(0, len(ray_set) - 1, min(len(ray_set), FIT_RAYS)).astype(int)]
    if cfg.camera_model:
        targets: tuple[str, ...] = (written_camera_model(cfg.camera_model, camera_in),)
    elif code in NATURAL_CAMERA:
        targets = (NATURAL_CAMERA[code],)
    else:
        targets = REFIT_TARGETS
    by_id = {im.image_id: im for im in usable}
    distances = {
        i: model_distance_px(est0, e, code, rho) for i, e in estimates.items()
    }  # each image's own estimate against the start's (step 3)
    fits: dict[str, SharedFit] = {}
    for target in targets:
        try:
            camera, fit = camera_for(
                code, est0.f, est0.mu, est0.lam, pp, width, height, ray_set, target,
                cfg.fit_grid,
            )  # fmt: skip
        except (RuntimeError, ValueError, np.linalg.LinAlgError) as e:
            rec[f"conversion_{target}"] = f"failed ({type(e).__name__}: {e})"
            continue
        camera.camera_id = int(camera_in.camera_id)
        one = fit_shared(camera, usable, code, distances, cfg, cfg.refine_principal_point)
        pp_note = None
        if one is not None and cfg.refine_principal_point and not principal_point_inside(one):
            fixed_pp = fit_shared(camera, usable, code, distances, cfg, False)
            if fixed_pp is not None:
                pp_note = "the input's: the refined one left the image"
                one = fixed_pp
        if one is not None:
            one.start = {"params": [float(v) for v in camera.params], **fit}
            if pp_note:
                one.start["principal_point"] = pp_note
            fits[target] = one
    if not fits:
        rec["reason"] = "no image could be posed with the consensus camera"
        return out
    if len(fits) > 1:  # a refit that folds inside its field is refused while another remains
        folded = {m: why for m in fits if (why := folds_in_field(fits[m], usable)) is not None}
        for m in folded if len(folded) < len(fits) else ():
            rec[f"conversion_{m}"] = f"refused: {folded[m]}"
            del fits[m]
    if len(fits) > 1:
        # model_choice's docstring: the held-out error over images decides where there are
        # enough images; the in-sample auto score is reported beside it
        scores = auto_scores(fits, usable, cfg)
        held = held_out_scores(fits, usable, cfg)
        rec["camera_model_scores"] = scores
        rec["camera_model_projection_std_px"] = {
            m: projection_std_px(f.ref) if f.ref is not None else None for m, f in fits.items()
        }
        if held is not None:
            best, rule = choose_by_held_out(fits, held)
            rec["camera_model_held_out_px2"] = held.totals
            rec["camera_model_choice"] = {
                "by": "held-out error (cross-validation over images), one-standard-error rule",
                **rule,
            }
        else:
            best = min(fits, key=lambda m: scores[m])
            rec["camera_model_choice"] = {"by": "auto score (too few images to hold out)"}
    else:
        best = next(iter(fits))
    chosen = fits[best]
    camera, poses, inliers, ref = chosen.camera, chosen.poses, chosen.inliers, chosen.ref
    out.how = chosen.how
    rec["camera_model"] = camera.model_name
    rec["start"] = chosen.start
    rounds = chosen.rounds
    out.camera = camera
    for i in sorted(poses):
        out.poses[i] = poses[i]
        out.inliers[i] = inliers[i]
        out.errors[i] = reprojection_errors(
            camera, poses[i][0], poses[i][1], by_id[i].x, by_id[i].X
        )
    fi = list(camera.focal_length_idxs())
    f = float(np.mean([camera.params[j] for j in fi]))
    std = summary(ref)["params"]
    f_std = [std[n]["std"] for n in std if n in ("f", "fx", "fy")]
    rec.update(
        {
            "params": [float(v) for v in camera.params],
            "params_info": str(camera.params_info),
            "f": f,
            "focal_rel_std": float(np.mean(f_std) / f) if f_std else None,
            "images_localized": len(out.poses),
            "images_own_estimate": sum(1 for h in out.how.values() if h == "own estimate"),
            "images_relocalized": sum(1 for h in out.how.values() if h != "own estimate"),
            "rounds": rounds,
            "uncertainty": std,
            "projection_std_px": projection_std_px(ref) if ref is not None else None,
        }
    )
    return out


def share_cameras(
    src: pycolmap.Reconstruction,
    results: dict[int, Any],
    items: list[tuple[Any, ...]],
    cfg: LocalizeConfig,
) -> tuple[list[dict[str, Any]], dict[int, tuple[str, int]]]:
    """Replaces the per-image outcome of ``localize`` (``results``: image id ->
    ImageLocalization, updated in place) by the shared-camera one, per input camera of the
    selected images (``items``: the localisation tasks). Returns the per-camera records and the
    groups (image id -> ("camera", input camera id)) of the localised images, for the writer."""
    code_req = parse_distortion(cfg.distortion)
    codes = model_codes(code_req, cfg.candidates, "localize.candidates")
    by_camera: dict[int, list[tuple[Any, ...]]] = {}
    for it in items:
        by_camera.setdefault(int(it[2].camera_id), []).append(it)
    records: list[dict[str, Any]] = []
    groups: dict[int, tuple[str, int]] = {}
    for cid in sorted(by_camera):
        its = by_camera[cid]
        inputs = [
            ImageInput(
                int(i), x, X, results[int(i)].runs, results[int(i)].record, results[int(i)].seed
            )
            for i, _, _, _, x, X in its
        ]
        shared = localize_shared(src.cameras[cid], inputs, codes, cfg)
        srec = shared.record
        srec["images_in_model"] = sum(1 for im in src.images.values() if int(im.camera_id) == cid)
        warns: list[str] = []
        rel = srec.get("focal_rel_std")
        if shared.camera is not None and rel is not None and rel > cfg.max_focal_rel_std:
            warns.append(
                f"the shared focal length is poorly determined by the {len(shared.poses)} "
                f"images (relative std {rel:.1%} > max_focal_rel_std {cfg.max_focal_rel_std:g})"
            )
        srec["warnings"] = warns
        reject = bool(warns) and cfg.on_degenerate == "reject"
        for i, _, _, _, x, X in its:
            _apply_to_image(results[int(i)], shared, int(i), x, X, cfg, warns, reject)
            if results[int(i)].record["localized"]:
                groups[int(i)] = ("camera", cid)
        records.append(srec)
    return records, groups


def _apply_to_image(res, shared: SharedResult, i: int, x, X, cfg, warns, reject) -> None:
    """One image's record and arrays after the shared stage (its own estimate kept beside)."""
    r = res.record
    # what describes the image's own estimate moves beside the shared one (no stale top level)
    own_keys = ("localized", "reason", "distortion", "camera_model", "f", "mu", "lambda",
                "inliers", "inlier_ratio", "degenerate", "warnings", "focal_rel_std",
                "reprojection_error_after_px", "reprojection_error_after_all_px",
                "cam_from_world", "rotation_change_deg", "center_change", "conversion",
                "camera_params", "solver_error_px", "camera_vs_solver_inliers_max_px")  # fmt: skip
    r["own_estimate"] = {k: r[k] for k in own_keys if k in r}
    r["own_estimate"].update({k: r[k] for k in list(r) if k.startswith("fit_")})
    for k in ("rotation_change_deg", "center_change", "conversion", "camera_params",
              "solver_error_px", "mu", "lambda", "camera_vs_solver_inliers_max_px",
              *[k for k in r if k.startswith("fit_")]):  # fmt: skip
        r.pop(k, None)
    if shared.camera is None or i not in shared.poses:
        r["localized"] = False
        r["reason"] = (
            "not_posed_with_shared_camera ("
            + (shared.record.get("reason") or "too few inliers with the shared camera")
            + ")"
            if len(x) >= cfg.min_matches
            else r["reason"]
        )
        r["degenerate"], r["warnings"] = False, []
        res.camera = res.cam_from_world = None
        res.errors_after = np.zeros(0)
        return
    cam = shared.camera
    R, t = shared.poses[i]
    inl = shared.inliers[i]
    e = shared.errors[i]
    res.inliers = inl
    r.update(
        {
            "shared": shared.how[i],
            "camera_model": cam.model_name,
            "distortion": shared.record["distortion"],
            "f": shared.record["f"],
            "inliers": int(inl.sum()),
            "inlier_ratio": float(inl.mean()) if len(inl) else 0.0,
            "reprojection_error_after_px": error_stats(e[inl]),
            "reprojection_error_after_all_px": error_stats(e),
            "cam_from_world": {"R": R.tolist(), "t": t.tolist()},
            "degenerate": bool(warns),
            "warnings": list(warns),
        }
    )
    if reject:
        r["localized"] = False
        r["reason"] = "degenerate: " + "; ".join(warns)
        res.camera = res.cam_from_world = None
        res.errors_after = np.zeros(0)
        return
    r["localized"], r["reason"] = True, None
    res.camera = cam
    res.cam_from_world = pycolmap.Rigid3d(pycolmap.Rotation3d(R), t)
    res.errors_after = e[inl]
    if res.curves:
        r_u = res.curves["r_u"]
        rays = np.column_stack([r_u, np.zeros_like(r_u), np.ones_like(r_u)])
        pp0 = float(cam.principal_point_x)
        res.curves = {k: v for k, v in res.curves.items() if not k.startswith("written")} | {
            f"written {cam.model_name} (shared)": colmap_project(cam, rays)[:, 0] - pp0
        }

"""Steps 3-4 of ``localize.shared`` for one start camera: the images posed with it (their own
estimate where it agrees with the start, else re-localised with its intrinsics fixed), then joint
rounds of the shared intrinsics and every pose (``joint_refinement.refine_shared``), inliers
re-selected with each round's camera until they are stable, and one more chance for the images
the refined camera explains and the start camera did not."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pycolmap

from radsfm.cameras import colmap_project
from radsfm.config import LocalizeConfig
from radsfm.localize.joint_refinement import View, refine_shared, summary

RELOCALIZED = "re-localised with the shared intrinsics"


def reprojection_errors(camera: pycolmap.Camera, R, t, x, X) -> np.ndarray:
    """Per match, px between the projection of X with (R, t) and x; inf where invalid."""
    e = np.linalg.norm(colmap_project(camera, X @ np.asarray(R).T + t) - x, axis=1)
    return np.where(np.isfinite(e), e, np.inf)


def relocalize_fixed(
    camera: pycolmap.Camera, x: np.ndarray, X: np.ndarray, cfg: LocalizeConfig, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Pose of an image with the intrinsics known: COLMAP's P3P LO-RANSAC + pose refinement
    (pycolmap). (R, t, inlier mask) or None."""
    est = pycolmap.AbsolutePoseEstimationOptions()
    est.estimate_focal_length = False
    est.ransac.max_error = float(cfg.max_error)
    est.ransac.min_num_trials = int(cfg.min_iterations)
    est.ransac.max_num_trials = int(cfg.max_iterations)
    est.ransac.confidence = float(cfg.confidence)
    est.ransac.random_seed = int(seed)
    est.ransac.num_threads = 1
    ref = pycolmap.AbsolutePoseRefinementOptions()
    ref.refine_focal_length = False
    ref.refine_extra_params = False
    cam = copy.copy(camera)
    try:
        r = pycolmap.estimate_and_refine_absolute_pose(
            np.ascontiguousarray(x, dtype=np.float64),
            np.ascontiguousarray(X, dtype=np.float64),
            cam,
            est,
            ref,
        )
    except (RuntimeError, ValueError):
        return None
    if r is None:
        return None
    pose = r["cam_from_world"]
    return (
        np.asarray(pose.rotation.matrix(), dtype=np.float64),
        np.asarray(pose.translation, dtype=np.float64),
        np.asarray(r["inlier_mask"], dtype=bool).reshape(-1),
    )


@dataclass
class SharedFit:
    """The joint fit of one COLMAP model for the shared camera."""

    camera: pycolmap.Camera
    poses: dict[int, tuple[np.ndarray, np.ndarray]]
    inliers: dict[int, np.ndarray]
    how: dict[int, str]
    rounds: list[dict[str, Any]]
    ref: Any
    start: dict[str, Any] = field(default_factory=dict)
    principal_point: bool = False  # whether the joint rounds could refine it


def fit_shared(
    camera: pycolmap.Camera,
    usable: list[Any],
    code: str,
    distances: dict[int, float],
    cfg: LocalizeConfig,
    principal_point: bool,
) -> SharedFit | None:
    """Steps 3-4 of ``localize.shared``'s docstring for one start camera. ``usable``: the images
    (``shared.ImageInput``); ``code``: the rational model whose per-image runs give the own
    estimates; ``distances``: image id -> px between its own estimate of the
    model and the start's (an image without one is re-localised); ``principal_point``: it is
    refined too. None if no image could be posed."""
    poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    inliers: dict[int, np.ndarray] = {}
    how: dict[int, str] = {}
    by_id = {im.image_id: im for im in usable}
    for im in usable:
        i = im.image_id
        if distances.get(i, math.inf) <= cfg.max_error:
            r = im.runs[code]
            poses[i] = (
                np.asarray(r["R"], dtype=np.float64).reshape(3, 3),
                np.asarray(r["t"], dtype=np.float64).reshape(3),
            )
            inliers[i] = np.asarray(r["inliers"], dtype=bool).reshape(-1)
            how[i] = "own estimate"
        else:
            fixed = relocalize_fixed(camera, im.x, im.X, cfg, im.seed)
            if fixed is not None and fixed[2].sum() >= cfg.min_inliers:
                poses[i], inliers[i] = (fixed[0], fixed[1]), fixed[2]
                how[i] = RELOCALIZED
    if not poses:
        return None
    rounds: list[dict[str, Any]] = []
    ref = None
    for _ in range(int(cfg.shared_rounds)):
        ref, camera = _refine_round(camera, poses, inliers, by_id, cfg, principal_point, rounds)
        if rounds[-1]["inliers_changed"] == 0:
            break
    # One more chance, with the refined camera, for every image it does not explain: those
    # left with too few inliers, and those the start camera could not pose at all (an image
    # whose matches lie where the start camera was furthest off, e.g. at a fisheye's border).
    # Images posed here join one more joint round, so the written camera fits them too.
    added = 0
    for im in usable:
        i = im.image_id
        if i in poses and inliers[i].sum() >= cfg.min_inliers:
            continue
        fixed = relocalize_fixed(camera, im.x, im.X, cfg, im.seed)
        if fixed is not None and fixed[2].sum() >= cfg.min_inliers:
            added += int(i not in poses)
            poses[i], inliers[i] = (fixed[0], fixed[1]), fixed[2]
            how[i] = RELOCALIZED
        elif i in poses:
            del poses[i], inliers[i]
            how.pop(i, None)
    if not poses:
        return None
    if added:
        ref, camera = _refine_round(camera, poses, inliers, by_id, cfg, principal_point, rounds)
        rounds[-1]["images_added"] = added
        for i in [i for i in poses if inliers[i].sum() < cfg.min_inliers]:
            del poses[i], inliers[i]
            how.pop(i, None)
        if not poses:
            return None
    return SharedFit(camera, poses, inliers, how, rounds, ref, principal_point=principal_point)


def _refine_round(camera, poses, inliers, by_id, cfg, principal_point: bool, rounds: list):
    """One joint refinement of the shared camera and the posed images (their inliers); the
    poses and inlier masks are updated in place and the round's summary appended."""
    ids = sorted(poses)
    views = [
        View(poses[i][0], poses[i][1], by_id[i].x[inliers[i]], by_id[i].X[inliers[i]]) for i in ids
    ]
    ref = refine_shared(
        camera,
        views,
        loss_scale=0.5 * float(cfg.max_error),
        refine_principal_point=principal_point,
    )
    camera = ref.camera
    changed = 0
    for i, v in zip(ids, ref.views, strict=True):
        poses[i] = (v.R, v.t)
        new = reprojection_errors(camera, v.R, v.t, by_id[i].x, by_id[i].X) < cfg.max_error
        changed += int(np.sum(new != inliers[i]))
        inliers[i] = new
    rounds.append({**summary(ref), "images": len(ids), "inliers_changed": changed})
    return ref, camera


def principal_point_inside(fit: SharedFit) -> bool:
    """The refined principal point lies inside the image. Whether the data determine its move
    is decided in each joint round (``refine_shared``'s Wald test against the round's start,
    so a point moved in round 1 and confirmed within the noise later stays moved); a point
    that left the image is a degenerate fit, and the camera is refitted with the input's."""
    cam = fit.camera
    return bool(
        0 <= cam.principal_point_x <= cam.width and 0 <= cam.principal_point_y <= cam.height
    )

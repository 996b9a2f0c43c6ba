"""Resection of the images the upgrade left out, on the adjusted points.

An image can end unregistered after the upgrade although the data determine it: its upgrade ran
on the LP points, which the radial views may not determine (forward motion: the planes of a
point's views nearly share a line, ``degeneracy``), and on so few or so badly placed points the
solvers of paper 001 find no valid solution. After the first bundle adjustment the points are
those of the full cameras (triangulated where the radial views did not determine them): each
such image is resected on them, with its input rotation held (known-rotation SfM):

1. its translation (t1, t2) as a 1D radial camera (``radial_translation``): with R known the
   line constraint of an observation, xp^T (R_12 X + t12) = 0 (xp the unit normal of the
   observed direction), is linear in t12, so RANSAC over pairs of observations, the radial
   residual |x| |sin angle(v, x)| <= max_error and v on the observed side (xh^T v > 0) as the
   inlier test, then iteratively reweighted least squares on the inliers (weights |x| / |v|
   turn the algebraic residual into the radial residual at the current solution);
2. t3, the focal length and the distortion as for every other camera (``upgrade.upgrade_one``:
   paper 001's solvers with R, t1, t2 known, the same checks and pinhole fallbacks), on the
   radial inliers;
3. kept only if its median pixel error on them is <= max_error; then it joins the model (its
   observations within max_error are attached by ``writing.complete_model``) and the next
   bundle adjustment.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pycolmap

from radsfm.cameras import check_camera_model
from radsfm.config import KnownRotationConfig
from radsfm.io.model_edits import apply_localizations
from radsfm.known_rotation.problem import KnownRotationProblem
from radsfm.known_rotation.upgrade import CameraObservations, colmap_camera, upgrade_one
from radsfm.known_rotation.writing import point_xyz
from radsfm.rational import parse_distortion

# Pairs of observations tried by the RANSAC of the radial translation.
RANSAC_PAIRS = 300
# Reweighted least-squares refinements of the radial translation on its inliers.
IRLS_STEPS = 5


def radial_residual_t(P: np.ndarray, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Radial residuals (px) of centred observations x (n, 2) of the rotated points P = R_12 X
    (n, 2) for translations t (S, 2): (S, n) residuals |x| |sin angle(v, x)| with v = P + t, and
    (S, n) whether v is on the observed side (x^T v > 0)."""
    v = P[None] + t[:, None, :]
    cross = x[None, :, 0] * v[..., 1] - x[None, :, 1] * v[..., 0]  # |x| |v| sin
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.abs(cross) / np.linalg.norm(v, axis=2)
    front = np.einsum("na,sna->sn", x, v) > 0
    return np.where(np.isfinite(r), r, np.inf), front


def radial_translation(
    R: np.ndarray, X: np.ndarray, x: np.ndarray, max_error: float, seed: int = 0
) -> tuple[np.ndarray, np.ndarray] | None:
    """(t12, inlier mask) of a 1D radial camera with known rotation R (3, 3) from the points X
    (n, 3) and their centred observations x (n, 2); None with fewer than 2 inliers."""
    n = len(x)
    if n < 2:
        return None
    nx = np.linalg.norm(x, axis=1)
    xp = np.stack([x[:, 1], -x[:, 0]], axis=1) / np.maximum(nx, 1e-300)[:, None]
    P = X @ R[:2].T
    b = -np.einsum("na,na->n", xp, P)  # xp^T t = b: the line through the observation
    rng = np.random.default_rng(seed)
    pairs = rng.integers(0, n, size=(RANSAC_PAIRS, 2))
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    A = xp[pairs]  # (S, 2, 2)
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    ok = np.abs(det) > 1e-3  # nearly parallel lines: the pair does not fix t
    if not ok.any():
        return None
    t = np.linalg.solve(A[ok], b[pairs[ok]][:, :, None])[:, :, 0]
    r, front = radial_residual_t(P, x, t)
    inl_all = (r <= max_error) & front
    best = int(np.argmax(inl_all.sum(1)))
    t_best, inl = t[best], inl_all[best]
    for _ in range(IRLS_STEPS):
        if inl.sum() < 2:
            return None
        v = P[inl] + t_best
        w = nx[inl] / np.maximum(np.linalg.norm(v, axis=1), 1e-300)
        t_new = np.linalg.lstsq(xp[inl] * w[:, None], b[inl] * w, rcond=None)[0]
        r1, f1 = radial_residual_t(P, x, t_new[None])
        inl_new = (r1[0] <= max_error) & f1[0]
        if inl_new.sum() < inl.sum():
            break  # the refinement lost inliers: keep the previous solution
        t_best, inl = t_new, inl_new
    return (t_best, inl) if inl.sum() >= 2 else None


def resect_images(
    rec: pycolmap.Reconstruction,
    rec_in: pycolmap.Reconstruction,
    image_ids: np.ndarray,
    point3D_ids: np.ndarray,
    problem: KnownRotationProblem,
    todo: list[int],
    cam_records: list[dict[str, Any]],
    config: KnownRotationConfig,
) -> list[int]:
    """The images ``todo`` (ids, unregistered in ``rec``) resected on the points of ``rec``
    (module docstring) and registered in it with their new camera and pose (input rotation).
    Their records say how (``resected_on_adjusted_points``) or why not (``resection``).
    Returns the ids registered."""
    code_req = parse_distortion(config.distortion, "known_rotation.distortion")
    target = check_camera_model(config.camera_model) if config.camera_model else ""
    X_all, present = point_xyz(rec, point3D_ids)
    index = {int(i): k for k, i in enumerate(image_ids)}
    by_id = {c["image_id"]: c for c in cam_records}
    new: dict[int, tuple[pycolmap.Camera, pycolmap.Rigid3d]] = {}
    for iid in todo:
        k = index[iid]
        rec_i = by_id[iid]
        m = (problem.obs_cam == k) & present[problem.obs_point]
        if m.sum() < config.min_observations:
            rec_i["resection"] = f"too few observations of adjusted points ({int(m.sum())})"
            continue
        pp = problem.principal_point[k]
        xy, X = problem.obs_xy[m], X_all[problem.obs_point[m]]
        R = problem.R[k]
        radial = radial_translation(R, X, xy - pp, config.max_error, seed=int(config.seed))
        if radial is None or radial[1].sum() < config.min_observations:
            fit = 0 if radial is None else int(radial[1].sum())
            rec_i["resection"] = (
                f"no radial pose on the adjusted points ({fit} of {int(m.sum())} within max_error)"
            )
            continue
        t12, inl = radial
        cam_in = rec_in.images[iid].camera
        width, height = int(cam_in.width), int(cam_in.height)
        obs = CameraObservations(xy[inl], X[inl], R, t12, pp, 0.5 * math.hypot(width, height))
        trial: dict[str, Any] = {}
        sol = upgrade_one(code_req, obs, width, height, float(cam_in.mean_focal_length()),
                          config, trial)  # fmt: skip
        if sol is None:
            rec_i["resection"] = trial.get("reason", "no upgrade")
            continue
        Xc = obs.X @ R.T + sol["t"]
        good = (Xc[:, 2] > 0) & np.isfinite(sol["errors"])
        med = float(np.median(np.where(good, sol["errors"], np.inf)))
        if not med <= config.max_error:
            rec_i["resection"] = f"median error {med:.3g} px > max_error on the adjusted points"
            continue
        cam = colmap_camera(sol, Xc[good], sol["errors"][good], pp, width, height, target,
                            config, trial)  # fmt: skip
        if cam is None:
            rec_i["resection"] = trial["reason"]
            continue
        for key in ("reason", "fallback", "resolved_after_first_ba"):
            rec_i.pop(key, None)
        rec_i.update(trial, registered=True, resected_on_adjusted_points=True,
                     radial_inliers=int(inl.sum()))  # fmt: skip
        rec_i["reason"] = None
        rot_in = rec_in.images[iid].cam_from_world().rotation  # the input quaternion
        new[iid] = (cam, pycolmap.Rigid3d(rot_in, sol["t"]))
    apply_localizations(rec, new)
    return sorted(new)

"""The upgrade of solved radial cameras to full cameras (paper 002 Sec. 4.4 with paper 001's
solvers): per camera, with R, t1, t2 known from the LP, the minimal/non-minimal upgrade
(``_core.radial_upgrade``) gives t3, f and the distortion on that camera's inlier observations;
of its solutions the one with the lowest pixel error wins, and ``distortion: auto`` picks the
model by the one auto score of ``radsfm.rational``. The pinhole fallbacks handle cameras whose
distortion terms are ill-posed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pycolmap

from radsfm import _core
from radsfm.cameras import check_camera_model
from radsfm.config import KnownRotationConfig
from radsfm.known_rotation.problem import KnownRotationProblem
from radsfm.localize.camera_fit import camera_for
from radsfm.rational import auto_scores, model_codes, paper_name, parse_distortion, project
from radsfm.report.stats import error_stats


@dataclass(frozen=True)
class CameraObservations:
    """One camera's observations for its upgrade: pixels, their points, the radial pose (input
    rotation R, t1, t2), the principal point and the normalisation scale of the solvers."""

    xy: np.ndarray  # (n, 2) pixels
    X: np.ndarray  # (n, 3) points
    R: np.ndarray  # (3, 3)
    t12: np.ndarray  # (2,)
    pp: np.ndarray  # (2,)
    scale: float  # half the image diagonal (px)

    def subset(self, m: np.ndarray) -> CameraObservations:
        return CameraObservations(self.xy[m], self.X[m], self.R, self.t12, self.pp, self.scale)


def upgrade_camera(
    code_req: str,
    obs: CameraObservations,
    candidates: list[str] | tuple[str, ...],
    max_error: float,
    auto_penalty: float,
) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """Best upgrade of one camera (``code_req`` or, for 'auto', the ``candidates`` compared by
    ``rational.auto_scores``); returns (solution or None, info)."""
    xy, X, R, t12, pp, scale = obs.xy, obs.X, obs.R, obs.t12, obs.pp, obs.scale
    codes = model_codes(code_req, candidates, "known_rotation.candidates")
    xn = np.ascontiguousarray((xy - pp) / scale)
    Xc = np.ascontiguousarray(X, dtype=np.float64)
    Rc = np.ascontiguousarray(R, dtype=np.float64)
    tc = np.ascontiguousarray(t12, dtype=np.float64)
    best_of: dict[str, dict[str, Any]] = {}
    tried: dict[str, Any] = {}
    for code in codes:
        try:
            sols = _core.radial_upgrade(code.lower(), xn, Xc, Rc, tc)
        except (RuntimeError, ValueError) as exc:
            tried[paper_name(code)] = f"{type(exc).__name__}: {exc}"
            continue
        best_code: dict[str, Any] | None = None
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
        best_of[code] = best_code
    if not best_of:
        return None, {"candidates": tried}
    scores = auto_scores({c: b["errors"] for c, b in best_of.items()}, max_error, auto_penalty)
    for code, b in best_of.items():
        b["score"] = scores[code]["score"]
        tried[paper_name(code)] = {"rms_px": b["rms"], "score": b["score"]}
    key = "score" if code_req == "auto" else "rms"
    best = min(best_of.values(), key=lambda b: b[key])
    return best, {"candidates": tried}


def refit_on_inliers(
    sol: dict[str, Any], code_req: str, obs: CameraObservations, config: KnownRotationConfig
) -> dict[str, Any]:
    """One re-solve of an upgrade on the observations it fits within max(max_error, 3 x its
    median pixel error): an observation on its radial line can still be far off along it (the
    LP does not see the distance from the principal point), and the upgrade's least squares
    follows it. The re-solve is kept if its RMS on those observations is lower; its errors are
    then those of every observation (``refit`` set)."""
    e = sol["errors"]
    fin = np.isfinite(e)
    if not fin.any():
        return sol
    inl = e <= max(config.max_error, 3.0 * float(np.median(e[fin])))
    if inl.all() or inl.sum() < config.min_observations:
        return sol
    new, _ = upgrade_camera(code_req, obs.subset(inl), config.candidates, config.max_error,
                            config.auto_penalty)  # fmt: skip
    if new is None:
        return sol
    uv, valid = project(obs.X, obs.R, new["t"], new["f"], new["mu"], new["lambda"], new["code"],
                        obs.pp)  # fmt: skip
    e2 = np.where(valid, np.linalg.norm(np.nan_to_num(uv) - obs.xy, axis=1), np.inf)
    if not np.sqrt(np.mean(e2[inl] ** 2)) < np.sqrt(np.mean(e[inl] ** 2)):
        return sol
    return {**new, "errors": e2, "refit": True}


def focal_rel_std(
    sol: dict[str, Any], xy: np.ndarray, X: np.ndarray, R: np.ndarray, pp: np.ndarray
) -> float:
    """Relative standard deviation of an upgrade's focal length from the normal equations of
    its pixel residuals in (t3, f, distortion) with R, t1, t2 and the points held:
    sigma^2 = |e|^2 / (2n - p), cov = sigma^2 (J^T J)^-1, std(f) / f. J by central differences
    (relative steps) through ``rational.project`` on the observations it projects. Large when
    the data do not determine f: points at nearly one depth (f against t3), or f against the
    distortion terms. inf when J^T J is singular or too few observations."""
    code, t, f = sol["code"], np.asarray(sol["t"], float), float(sol["f"])
    mu, lam = list(sol["mu"]), list(sol["lambda"])
    theta = np.array([t[2], f, *mu, *lam], float)
    nm = len(mu)

    def pixels(th: np.ndarray) -> np.ndarray:
        tt = np.array([t[0], t[1], th[0]])
        uv, _ = project(X, R, tt, th[1], th[2 : 2 + nm], th[2 + nm :], code, pp)
        return uv

    base = pixels(theta)
    ok = np.all(np.isfinite(base), axis=1)
    cols = []
    for k in range(len(theta)):
        h = 1e-6 * max(abs(theta[k]), 1e-3 if k >= 2 else 1.0)
        up, dn = theta.copy(), theta.copy()
        up[k] += h
        dn[k] -= h
        d = (pixels(up) - pixels(dn)) / (2 * h)
        ok &= np.all(np.isfinite(d), axis=1)
        cols.append(d)
    J = np.stack([d[ok].ravel() for d in cols], axis=1)
    e = (base[ok] - xy[ok]).ravel()
    dof = len(e) - len(theta)
    if dof <= 0:
        return math.inf
    sigma2 = float(e @ e) / dof
    try:
        cov = sigma2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return math.inf
    var_f = float(cov[1, 1])
    return math.sqrt(var_f) / f if var_f >= 0 and math.isfinite(var_f) else math.inf


def pinhole_upgrade(
    xy: np.ndarray,
    X: np.ndarray,
    R: np.ndarray,
    t12: np.ndarray,
    pp: np.ndarray,
    f_input: float,
    max_rel_std: float = math.inf,
) -> dict[str, Any] | None:
    """Fallback upgrade without distortion where the rational upgrade returns no valid solution
    (e.g. nearly distortion-free narrow-angle photos of a distant scene, where its distortion
    terms are ill-posed). With R, t1, t2 known the pinhole projection ``x_a (R_3 X + t3) =
    f (R_a X + t_a)`` (a = 1, 2; x centred) is linear in (t3, f): least squares over every
    observation. When the scene's depth range is small against its distance only f / t3 is
    observed and that fit can come out with f < 0, or with a relative std of f above
    ``max_rel_std``; then the input camera's focal length is used and t3 alone is fitted. The
    bundle adjustment refines f and the distortion from there."""
    x = xy - pp
    Y = X @ R.T
    lateral = Y[:, :2] + t12
    A = np.concatenate([np.stack([x[:, 0], -lateral[:, 0]], 1),
                        np.stack([x[:, 1], -lateral[:, 1]], 1)])  # fmt: skip
    b = -np.concatenate([x[:, 0] * Y[:, 2], x[:, 1] * Y[:, 2]])
    candidates = []
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    # Relative std of the free focal length from this linear least squares' normal equations:
    # when it is large the data do not determine f (only f / t3), so the input focal is used.
    res = A @ sol - b
    try:
        cov = float(res @ res) / max(len(b) - 2, 1) * np.linalg.inv(A.T @ A)
        rel_std = math.sqrt(max(float(cov[1, 1]), 0.0)) / abs(float(sol[1]))
    except (np.linalg.LinAlgError, ZeroDivisionError):
        rel_std = math.inf
    if rel_std <= max_rel_std:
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


def resolve_pinhole(rec: pycolmap.Reconstruction, image_id: int) -> bool:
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


def upgrade_one(
    code_req: str,
    obs: CameraObservations,
    width: int,
    height: int,
    f_input: float,
    config: KnownRotationConfig,
    rec_i: dict[str, Any],
) -> dict[str, Any] | None:
    """The upgrade of one camera on its observations: paper 001's solvers (``upgrade_camera``),
    one re-solve on its inliers, then the checks (focal length within ``focal_range`` x the
    diagonal, determined by the data: ``focal_rel_std``) with the pinhole fallbacks. Returns the
    solution or None (``rec_i["reason"]`` says why); ``rec_i`` gets the report entries."""
    sol, info = upgrade_camera(code_req, obs, config.candidates, config.max_error,
                               config.auto_penalty)  # fmt: skip
    rec_i.update(info)
    if sol is not None:
        sol = refit_on_inliers(sol, code_req, obs, config)
        rec_i["refit_on_inliers"] = bool(sol.get("refit"))
    diag = math.hypot(width, height)
    lo, hi = config.focal_range
    if sol is not None and not lo * diag <= sol["f"] <= hi * diag:
        rec_i["implausible_focal_px"] = sol["f"]
        sol = None  # the data do not determine a usable camera: try the pinhole fallback
    if sol is not None:
        rel = focal_rel_std(sol, obs.xy, obs.X, obs.R, obs.pp)
        rec_i["focal_rel_std"] = rel
        if not rel <= config.max_focal_rel_std:
            rec_i["undetermined_focal_px"] = sol["f"]
            sol = None  # f not determined by the data (e.g. against t3): pinhole fallback
    if sol is None:
        sol = pinhole_upgrade(obs.xy, obs.X, obs.R, obs.t12, obs.pp, f_input,
                              config.max_focal_rel_std)  # fmt: skip
        if sol is not None and not lo * diag <= sol["f"] <= hi * diag:
            rec_i["implausible_focal_px"] = sol["f"]
            sol = None
        rec_i["fallback"] = sol["fallback"] if sol is not None else None
    if sol is None:
        rec_i["reason"] = (
            f"upgrade_ill_posed (focal length {rec_i['implausible_focal_px']:.4g} px outside "
            f"focal_range [{lo:g}, {hi:g}] x the image diagonal)"
            if "implausible_focal_px" in rec_i
            else "upgrade_ill_posed (no valid solution)"
        )
    return sol


def colmap_camera(
    sol: dict[str, Any],
    Xc: np.ndarray,
    errors: np.ndarray,
    pp: np.ndarray,
    width: int,
    height: int,
    target: str,
    config: KnownRotationConfig,
    rec_i: dict[str, Any],
) -> pycolmap.Camera | None:
    """The COLMAP camera of an upgrade (``camera_for``; ``Xc``: its points in camera
    coordinates, ``errors`` their pixel errors), the record marked upgraded; None (with the
    reason) if the conversion fails."""
    try:
        cam, fit = camera_for(sol["code"], sol["f"], sol["mu"], sol["lambda"], pp, width, height,
                              Xc, target, config.fit_grid)  # fmt: skip
    except (RuntimeError, ValueError, np.linalg.LinAlgError) as e:
        rec_i["reason"] = f"camera_conversion_failed ({type(e).__name__}: {e})"
        return None
    rec_i.update(
        upgraded=True,
        distortion=paper_name(sol["code"]),
        f=sol["f"],
        mu=sol["mu"],
        **{"lambda": sol["lambda"]},
        t3=float(sol["t"][2]),
        upgrade_error_px=error_stats(errors),
        **fit,
    )
    return cam


def upgrade_cameras(
    rec_in: pycolmap.Reconstruction,
    image_ids: np.ndarray,
    problem: KnownRotationProblem,
    camera_solved: np.ndarray,
    t12_all: np.ndarray,
    X: np.ndarray,
    use: np.ndarray,
    radial_res: np.ndarray,
    config: KnownRotationConfig,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[
    list[dict[str, Any]],
    dict[int, pycolmap.Rigid3d],
    dict[int, tuple[pycolmap.Camera, pycolmap.Rigid3d]],
    list[int],
]:
    """Every solved camera (index i of ``problem``, COLMAP id ``image_ids[i]``) upgraded from its
    radial pose (input rotation, ``t12_all[i]``) to a full camera on its used observations.

    Returns the per-camera records of the report, the pose of every solved image (t3 = 0 where
    not upgraded), the new (camera, pose) of the upgraded ones and their ids (the images of the
    bundle adjustment). Observations of points that land behind an upgraded camera or past its
    model's fold are cleared in ``use`` (in place) and counted in the record."""
    code_req = parse_distortion(config.distortion, "known_rotation.distortion")
    target = check_camera_model(config.camera_model) if config.camera_model else ""
    obs_cam, xy = problem.obs_cam, problem.obs_xy
    cam_records: list[dict[str, Any]] = []
    poses: dict[int, pycolmap.Rigid3d] = {}
    new_cams: dict[int, tuple[pycolmap.Camera, pycolmap.Rigid3d]] = {}
    ba_images: list[int] = []
    n_cams = problem.num_cameras
    for i in range(n_cams):
        iid = int(image_ids[i])
        im = rec_in.images[iid]
        cam_in = im.camera
        R = problem.R[i]
        rec_i: dict[str, Any] = {"image_id": iid, "name": im.name, "solved": False,
                                 "upgraded": False, "reason": None}  # fmt: skip
        cam_records.append(rec_i)
        if progress is not None:
            progress(i + 1, n_cams)
        if not camera_solved[i]:
            rec_i["reason"] = "not_determined_by_lp"
            continue
        rec_i["solved"] = True
        t12 = t12_all[i]
        rec_i["t12"] = t12.tolist()
        m = use & (obs_cam == i)
        rec_i["inlier_observations"] = int(m.sum())
        rec_i["radial_error_max_px"] = float(np.nanmax(radial_res[m])) if m.any() else None
        rot_in = im.cam_from_world().rotation  # the input quaternion, kept bit for bit
        poses[iid] = pycolmap.Rigid3d(rot_in, np.array([*t12, 0.0]))
        if config.no_upgrade:
            continue
        pp = problem.principal_point[i]
        width, height = int(cam_in.width), int(cam_in.height)
        scale = 0.5 * math.hypot(width, height)
        if m.sum() < config.min_observations:
            rec_i["reason"] = f"too_few_observations ({int(m.sum())} < {config.min_observations})"
            continue
        Xi = X[problem.obs_point[m]]
        obs = CameraObservations(xy[m], Xi, R, t12, pp, scale)
        sol = upgrade_one(code_req, obs, width, height, float(cam_in.mean_focal_length()),
                          config, rec_i)  # fmt: skip
        if sol is None:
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
        cam = colmap_camera(sol, Xc[~bad], sol["errors"][~bad], pp, width, height, target,
                            config, rec_i)  # fmt: skip
        if cam is None:
            continue
        pose = pycolmap.Rigid3d(rot_in, sol["t"])
        poses[iid] = pose
        new_cams[iid] = (cam, pose)
        ba_images.append(iid)
    return cam_records, poses, new_cams, ba_images

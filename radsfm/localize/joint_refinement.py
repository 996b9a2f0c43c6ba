"""Joint Levenberg-Marquardt over the poses of many images and the intrinsics they share.

``refine_shared(camera, views)`` minimises the robust (Cauchy) sum of squared distorted
reprojection errors of every view's inlier matches over every view's pose (R_i, t_i) and the
camera's focal length(s) and extra (distortion) parameters; the principal point and the 3D points
stay fixed (localisation takes both from the input model). Any COLMAP camera model: residuals and
the exact Jacobians come from the core's camera models (``_core.camera_img_from_cam_jacobian``,
d pixel / d camera-frame point, and ``_core.camera_params_jacobian``, d pixel / d params).

Structure (the normal equations of bundle adjustment with the points removed): with the pose
update (w_i, dt_i), R_i <- exp([w_i]x) R_i, t_i <- t_i + dt_i, so that d(R X + t) / dw = -[R X]x
and d / dt = I, and the intrinsics update dp,

    [ U_1          W_1 ] [dpose_1]   [g_1]
    [      ...     ... ] [  ...  ] = [...]
    [          U_n W_n ] [dpose_n]   [g_n]
    [ W_1^T ... W_n^T V ] [  dp   ]   [g_p]

U_i (6 x 6) per view, W_i (6 x k) couples it to the k shared intrinsics. Eliminating the poses
gives the k x k Schur complement S = V - sum W_i^T U_i^-1 W_i, so one LM step costs O(n) small
solves however many views share the camera. The covariance of the intrinsics, with the poses
marginalised, is sigma^2 S^-1 (sigma^2 = weighted residual sum / (2N - 6n - k)); that is the
uncertainty the report gives.

Why not Ceres through pycolmap: a pycolmap.Reconstruction of 40 views x 7,000 matches takes
~2.6 s to build in Python (one ``add_point3D`` per observation) before Ceres starts; this LM takes
a few tenths of a second on problems of that size (``shared_s`` in localize's report.json).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pycolmap

from radsfm import _core
from radsfm.cameras import model_id_of
from radsfm.geometry import rotation_from_vector

MAX_ITERATIONS = 50


@dataclass
class View:
    """One image in the joint problem: its pose and its inlier matches (pixels x, points X)."""

    R: np.ndarray  # (3, 3) cam_from_world rotation
    t: np.ndarray  # (3,)
    x: np.ndarray  # (N, 2) pixels
    X: np.ndarray  # (N, 3) world points


@dataclass
class SharedRefinement:
    camera: pycolmap.Camera  # the refined camera (a copy)
    views: list[View]  # refined poses, same matches
    cost_initial: float
    cost_final: float
    iterations: int
    converged: bool
    param_names: list[str]  # the refined parameters, in order
    param_indices: list[int]  # their indices in camera.params
    param_std: np.ndarray  # their standard deviations (poses marginalised); inf if undetermined
    sigma_px: float  # residual scale of the covariance
    residuals: list[np.ndarray] = field(default_factory=list)  # per view, px (final)
    # "fixed" (not asked), "refined", or why a refined one was put back (see refine_shared)
    principal_point: str = "fixed"
    param_cov: np.ndarray | None = None  # their covariance (poses marginalised), px-scaled


def refined_param_indices(camera: pycolmap.Camera, principal_point: bool = False) -> list[int]:
    """Focal length(s) and extra params of a COLMAP camera, and the principal point if asked."""
    idx = list(camera.focal_length_idxs()) + list(camera.extra_params_idxs())
    if principal_point:
        idx += list(camera.principal_point_idxs())
    return sorted(int(i) for i in idx)


def _camera_args(camera: pycolmap.Camera, params: np.ndarray) -> tuple[int, int, int, np.ndarray]:
    return (
        model_id_of(camera),
        int(camera.width),
        int(camera.height),
        np.ascontiguousarray(params, dtype=np.float64),
    )


def _residuals(camera, params, views: list[View]) -> list[np.ndarray]:
    """Per view (N_i, 2) residuals (pixels - observed); rows of invalid projections NaN."""
    out = []
    for v in views:
        Xc = np.ascontiguousarray(v.X @ v.R.T + v.t)
        px, ok = _core.camera_img_from_cam(*_camera_args(camera, params), Xc)
        r = np.asarray(px) - v.x
        r[~np.asarray(ok, dtype=bool)] = np.nan
        out.append(r)
    return out


def _robust_cost(res: list[np.ndarray], c: float) -> float:
    """Cauchy cost sum c^2 log(1 + |r|^2 / c^2); an invalid projection costs as much as an
    error of 100 c (it cannot be reached by a step that keeps the cost finite)."""
    s = np.concatenate([np.sum(r * r, axis=1) for r in res]) if res else np.zeros(0)
    s = np.where(np.isfinite(s), s, (100.0 * c) ** 2)
    return float(np.sum(c * c * np.log1p(s / (c * c))))


def refine_shared(
    camera: pycolmap.Camera,
    views: list[View],
    loss_scale: float,
    refine_intrinsics: bool = True,
    max_iterations: int = MAX_ITERATIONS,
    refine_principal_point: bool = False,
    tolerance: float = 1e-10,
    covariance: bool = True,
) -> SharedRefinement:
    """Joint LM (module docstring) from ``camera`` and the views' poses; nothing is modified in
    place. ``loss_scale`` is the Cauchy scale in px. ``refine_intrinsics=False`` refines the poses
    only (each view independently: the Schur complement is empty).

    ``refine_principal_point``: the principal point is refined too, and kept only if the data
    determine its move: its Wald statistic d^T C^-1 d (d the move, C its covariance with the
    poses marginalised; for a quadratic cost, the chi^2 its two parameters gain) must exceed
    2 ln N, N the residuals, the parameter penalty of the auto score (BIC). Otherwise the fit is
    redone with it fixed. SfM data rarely determine it (so COLMAP keeps it); a calibration
    target, or a camera with a principal point off the image centre and many views, does.

    ``tolerance``: the LM stops when a step lowers the cost by less than this fraction;
    ``covariance=False`` skips the uncertainty (std inf, no covariance) where only the fit is
    wanted (model_choice's folds)."""
    cam = copy.copy(camera)
    params = np.asarray(cam.params, dtype=np.float64).copy()
    free = refined_param_indices(cam, refine_principal_point) if refine_intrinsics else []
    k = len(free)
    Rs = [np.asarray(v.R, dtype=np.float64).copy() for v in views]
    ts = [np.asarray(v.t, dtype=np.float64).reshape(3).copy() for v in views]
    c2 = float(loss_scale) ** 2

    def current_views(Rs_, ts_) -> list[View]:
        return [View(R, t, v.x, v.X) for R, t, v in zip(Rs_, ts_, views, strict=True)]

    res = _residuals(cam, params, current_views(Rs, ts))
    cost0 = cost = _robust_cost(res, loss_scale)
    lam = 1e-4
    it = 0
    converged = False
    for it in range(1, max_iterations + 1):  # noqa: B007 (reported)
        U, Wb, g, V, gp = _normal_equations(cam, params, free, Rs, ts, views, res, c2)
        improved = False
        for _ in range(10):  # LM: raise the damping until a step lowers the cost
            Ud = [u + lam * np.diag(np.diag(u) + 1e-12) for u in U]
            Uinv = [np.linalg.inv(u) for u in Ud]
            if k:
                Vd = V + lam * np.diag(np.diag(V) + 1e-12)
                S = Vd.copy()
                rhs = gp.copy()
                for ui, wi, gi in zip(Uinv, Wb, g, strict=True):
                    S -= wi.T @ ui @ wi
                    rhs -= wi.T @ ui @ gi
                try:
                    dp = np.linalg.solve(S, rhs)
                except np.linalg.LinAlgError:
                    lam *= 10.0
                    continue
                dposes = [ui @ (gi - wi @ dp) for ui, wi, gi in zip(Uinv, Wb, g, strict=True)]
            else:
                dp = np.zeros(0)
                dposes = [ui @ gi for ui, gi in zip(Uinv, g, strict=True)]
            p_new = params.copy()
            p_new[free] += dp
            R_new = [rotation_from_vector(d[:3]) @ R for d, R in zip(dposes, Rs, strict=True)]
            t_new = [t + d[3:] for d, t in zip(dposes, ts, strict=True)]
            res_new = _residuals(cam, p_new, current_views(R_new, t_new))
            cost_new = _robust_cost(res_new, loss_scale)
            if cost_new < cost:
                step_small = bool(
                    np.all(np.abs(dp) <= 1e-10 * (np.abs(params[free]) + 1e-10))
                    and all(np.max(np.abs(d)) < 1e-12 for d in dposes)
                )
                rel = (cost - cost_new) / max(cost, 1e-300)
                params, Rs, ts, res, cost = p_new, R_new, t_new, res_new, cost_new
                lam = max(lam / 10.0, 1e-12)
                improved = True
                if rel < tolerance or step_small:
                    converged = True
                break
            lam *= 10.0
        if not improved:
            converged = True  # no step lowers the cost: a minimum to working precision
        if converged:
            break

    # Covariance of the intrinsics with the poses marginalised: sigma^2 S^-1 at the solution.
    std = np.zeros(0)
    cov: np.ndarray | None = None
    n_res = sum(2 * int(np.all(np.isfinite(r), axis=1).sum()) for r in res)
    dof = n_res - 6 * len(views) - k
    all_r: Any = (
        np.concatenate([r[np.all(np.isfinite(r), axis=1)].ravel() for r in res]) if res else []
    )
    sigma = float(np.sqrt(np.sum(np.square(all_r)) / dof)) if dof > 0 else math.inf
    if k and not covariance:
        std = np.full(k, np.inf)
    elif k:
        U, Wb, _, V, _ = _normal_equations(cam, params, free, Rs, ts, views, res, c2)
        S = V - sum(
            wi.T @ np.linalg.solve(u + 1e-12 * np.eye(6), wi) for u, wi in zip(U, Wb, strict=True)
        )
        try:
            cov = np.linalg.inv(S) * sigma**2
            std = np.sqrt(np.where(np.diag(cov) > 0, np.diag(cov), np.inf))
        except np.linalg.LinAlgError:
            std = np.full(k, np.inf)
    pp_note = "fixed"
    if refine_intrinsics and refine_principal_point and k:
        pos = [free.index(i) for i in camera.principal_point_idxs()]
        d = (
            params[camera.principal_point_idxs()]
            - np.asarray(camera.params)[camera.principal_point_idxs()]
        )
        wald = 0.0  # undetermined (no covariance): no evidence for the move
        if cov is not None and np.all(np.isfinite(std[pos])):
            try:
                wald = float(d @ np.linalg.solve(cov[np.ix_(pos, pos)], d))
            except np.linalg.LinAlgError:
                pass
        threshold = 2.0 * math.log(max(n_res, 2))
        if not wald > threshold:
            fixed = refine_shared(camera, views, loss_scale, True, max_iterations, False)
            fixed.principal_point = (
                f"kept (its move of {float(np.linalg.norm(d)):.3g} px is not determined by the "
                f"data: Wald {wald:.3g} <= 2 ln N = {threshold:.3g})"
            )
            return fixed
        pp_note = f"refined (Wald {wald:.3g} > 2 ln N = {threshold:.3g})"
    cam.params = params
    names = [n.strip() for n in str(cam.params_info).split(",")]
    return SharedRefinement(
        camera=cam,
        views=current_views(Rs, ts),
        cost_initial=cost0,
        cost_final=cost,
        iterations=it,
        converged=converged,
        param_names=[names[i] if i < len(names) else f"p{i}" for i in free],
        param_indices=list(free),
        param_std=std,
        sigma_px=sigma,
        residuals=res,
        principal_point=pp_note,
        param_cov=cov,
    )


def _normal_equations(cam, params, free, Rs, ts, views, res, c2):
    """Gauss-Newton blocks of the module docstring with IRLS Cauchy weights w = 1 / (1 + s / c^2)
    at the current residuals ``res``: per view U_i (6 x 6), W_i (6 x k), g_i, and the shared V
    (k x k), g_p. Rows whose projection is invalid get weight 0."""
    k = len(free)
    U, Wb, g = [], [], []
    V = np.zeros((k, k))
    gp = np.zeros(k)
    for R, t, v, r in zip(Rs, ts, views, res, strict=True):
        RX = v.X @ R.T
        Xc = np.ascontiguousarray(RX + t)
        _, Jx, _ = _core.camera_img_from_cam_jacobian(*_camera_args(cam, params), Xc)
        ok = np.all(np.isfinite(r), axis=1)
        rr = np.where(ok[:, None], r, 0.0)
        w = np.where(ok, 1.0 / (1.0 + np.sum(rr * rr, axis=1) / c2), 0.0)
        Jx = np.asarray(Jx)
        # d pixel / d (w, t) = Jx [-[RX]x | I]; -[a]x has the columns (0, -a2, a1),
        # (a2, 0, -a0), (-a1, a0, 0)
        Jpose = np.empty((len(RX), 2, 6))
        Jpose[:, :, 3:] = Jx
        a0, a1, a2 = RX[:, 0:1], RX[:, 1:2], RX[:, 2:3]
        Jpose[:, :, 0] = Jx[:, :, 2] * a1 - Jx[:, :, 1] * a2
        Jpose[:, :, 1] = Jx[:, :, 0] * a2 - Jx[:, :, 2] * a0
        Jpose[:, :, 2] = Jx[:, :, 1] * a0 - Jx[:, :, 0] * a1
        Jpose[~ok] = 0.0
        A = Jpose.reshape(-1, 6)
        ww = np.repeat(w, 2)
        U.append(A.T @ (A * ww[:, None]))
        g.append(-(A.T @ (ww * rr.ravel())))
        if k:
            uv = Xc[:, :2] / np.where(np.abs(Xc[:, 2:3]) > 1e-12, Xc[:, 2:3], 1e-12)
            _, Jp, _ = _core.camera_params_jacobian(
                *_camera_args(cam, params), np.ascontiguousarray(uv)
            )
            Jp = np.asarray(Jp)[:, :, free]
            Jp[~ok] = 0.0
            B = Jp.reshape(-1, k)
            Wb.append(A.T @ (B * ww[:, None]))
            V += B.T @ (B * ww[:, None])
            gp -= B.T @ (ww * rr.ravel())
    return U, Wb, g, V, gp


PROJECTION_STD_POINTS = 2000  # inlier pixels (evenly subsampled) the projection std is taken over


def projection_std_px(ref: SharedRefinement) -> dict[str, float] | None:
    """How well the data determine the camera where they see it: at each inlier pixel p (ray
    u = cam_from_img(p) of the refined camera), the standard deviation of the projection of
    that fixed ray, sqrt(trace(J C J^T)), J = d pixel / d intrinsics (2 x k) and C the
    intrinsics' covariance with the poses marginalised. It is the expected dense-grid error of
    the camera against the truth, if the model is right: a model whose parameters trade against
    each other (the principal point against tangential terms, a rational model's numerator
    against its denominator) shows it here even when every parameter's std looks small.
    Conditional on the 3D points (held exact in this fit: their errors are not in C) and
    taken where the inliers are (outside their coverage a camera is extrapolated).
    Median / p90 / max over the inliers; None without a covariance."""
    C = ref.param_cov
    if C is None or not len(ref.param_indices) or not np.all(np.isfinite(C)):
        return None
    pts = [
        v.x[np.all(np.isfinite(r), axis=1) & (np.linalg.norm(r, axis=1) < 3.0 * ref.sigma_px)]
        for v, r in zip(ref.views, ref.residuals, strict=False)
    ]
    xy = np.vstack(pts) if pts else np.zeros((0, 2))
    if not len(xy):
        return None
    xy = xy[np.linspace(0, len(xy) - 1, min(len(xy), PROJECTION_STD_POINTS)).astype(int)]
    cam = ref.camera
    uv = np.asarray(cam.cam_from_img(np.ascontiguousarray(xy, dtype=np.float64)), dtype=np.float64)
    uv = uv[np.all(np.isfinite(uv), axis=1)]
    if not len(uv):
        return None
    params = np.asarray(cam.params, dtype=np.float64)
    _, Jp, _ = _core.camera_params_jacobian(*_camera_args(cam, params), np.ascontiguousarray(uv))
    J = np.asarray(Jp)[:, :, ref.param_indices]  # (n, 2, k)
    var = np.einsum("nik,kl,nil->n", J, C, J)
    std = np.sqrt(np.maximum(var, 0.0))
    return {
        "median": float(np.median(std)),
        "p90": float(np.quantile(std, 0.9)),
        "max": float(np.max(std)),
    }


def summary(ref: SharedRefinement) -> dict[str, Any]:
    """JSON-able record of a refinement."""
    return {
        "iterations": int(ref.iterations),
        "converged": bool(ref.converged),
        "cost_initial": float(ref.cost_initial),
        "cost_final": float(ref.cost_final),
        "sigma_px": float(ref.sigma_px),
        "principal_point": ref.principal_point,
        "params": {
            n: {"value": float(ref.camera.params[i]), "std": float(s)}
            for n, i, s in zip(ref.param_names, ref.param_indices, ref.param_std, strict=False)
        },
    }

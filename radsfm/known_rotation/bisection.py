"""The L-infinity solve of paper 002: bisection over the LP feasibility tests, per connected
component, with outlier rounds (``solve_known_rotation``).

Each component of the camera-point graph is solved on its own (its gauge is its own). The
bisection brackets eps between a lower bound (infeasible LPs) and an upper bound (the max residual
that a feasible LP's solution certifies) until they are within ``tolerance``. Before it, outlier
rounds at ``max_error`` remove observations until the LP at ``max_error`` is feasible, by one of
two rules (``outliers``):

The rules and what each guarantees: ``known_rotation.outliers``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from radsfm.config import KnownRotationConfig
from radsfm.errors import KnownRotationError
from radsfm.known_rotation.lp import (
    HYBRID_GAP,
    HYBRID_MAX_OBS,
    L1Solution,
    LPStep,
    _KnownRotationLP,
)
from radsfm.known_rotation.outliers import positive_slacks, readmit_removed
from radsfm.known_rotation.problem import (
    KnownRotationProblem,
    graph_components,
    local_indices,
    prune_views,
)

# --------------------------------------------------------------------------------------------
# Bisection


@dataclass
class _Bisection:
    eps: float
    t: np.ndarray
    X: np.ndarray
    residuals: np.ndarray
    eps_lower: float
    steps: list[LPStep]
    certified: bool  # eps_upper - eps_lower <= tolerance


def _bisect(
    lp: _KnownRotationLP,
    options: KnownRotationConfig,
    eps_upper: float,
    init: tuple[np.ndarray, np.ndarray] | None,
    steps: list[LPStep] | None = None,
    eps_lower: float = 0.0,
    probe: float | None = None,
) -> _Bisection:
    """Algorithm 1 with the upper bound tightened to each solution's max residual.

    'bisection': next eps is the midpoint. 'dinkelbach': next eps is just below the current upper
    bound (eps_u - tolerance/2): the LP's max-margin solution at that level is the Dinkelbach step
    (its max residual is the next upper bound), and an infeasible answer there certifies the
    optimum within the tolerance; when a step gains less than a quarter of the gap the next one is
    a bisection step (safeguard against slow Dinkelbach tails).
    """
    tol = options.tolerance
    steps = [] if steps is None else steps
    eps_l = eps_lower  # a known lower bound (infeasible level), or none
    eps_u = eps_upper
    best_t: np.ndarray | None = None
    best_X: np.ndarray | None = None
    best_r: np.ndarray | None = None
    r: np.ndarray | None
    if init is not None:
        r = lp.residuals(*init)
        if np.max(r) <= eps_u:
            best_t, best_X, best_r = init[0], init[1], r
            eps_u = float(np.max(r))
    max_x = float(np.max(lp.norm_x)) if lp.model == "radial" else 1e7

    if best_t is None:
        # Find a first feasible level (doubling), starting at eps_upper.
        eps = eps_u
        while True:
            t, X, s, status, dt = lp.solve(eps)
            rmax = float(np.max(lp.residuals(t, X))) if t is not None else np.inf
            ok = t is not None and rmax <= eps * (1 + 1e-9) + 1e-12
            steps.append(LPStep(eps, bool(ok), s, rmax, dt, status))
            if t is not None and np.isfinite(rmax):
                best_t, best_X, best_r = t, X, lp.residuals(t, X)
                eps_u = rmax
                break
            eps_l = eps
            if eps > max_x:
                raise KnownRotationError(
                    "the cheirality constraints alone are infeasible (no positions put every "
                    "point in front of its cameras): wrong rotations or gross outliers"
                )
            eps = min(2 * eps, max_x * (1 + 1e-6) + 1.0)

    last_gain = np.inf
    best_not_central = False
    while len(steps) < options.max_lps:
        gap = eps_u - eps_l
        if gap <= tol * (1 + 1e-9):  # eps_u - tol as eps_l below: rounding
            break
        if probe is not None and eps_l < probe < eps_u:
            eps, probe = probe, None  # the caller's first level
        elif options.scheme == "dinkelbach" and last_gain > 0.25 * gap:
            eps = max(eps_u - tol / 2, 0.5 * (eps_l + eps_u))
        elif eps_l <= 0.0:
            eps = eps_u / 4  # no lower bound yet: descend fast (eps* is usually ~1 px)
        elif eps_u > 2 * eps_l:
            eps = float(np.sqrt(eps_l * eps_u))  # geometric while the bracket is wide
        else:
            eps = 0.5 * (eps_l + eps_u)
        warm = (
            options.hybrid
            and lp.method != "structured"  # already fast; the hybrid is for HiGHS's IPM
            and lp.m <= HYBRID_MAX_OBS
            and eps_l > 0.0
            and gap < HYBRID_GAP * eps_u
        )
        # Undecided at eps (|s*| within the solver's accuracy: eps is next to eps*), the solver
        # tries a lower level. Half a tolerance lower once the bracket is within 2 tolerances
        # made a Zeno sequence (measured: 190 LPs on a 16k-observation scene, each infeasible
        # answer moving eps_l half-way to eps_u - tol, never reaching it); eps_u - tol closes
        # the bracket when infeasible, and is above eps_l (gap > tol).
        retry = eps - tol / 2 if gap > 2 * tol else eps_u - tol
        t, X, s, status, dt = lp.solve(eps, warm_simplex=warm, retry_eps=retry)
        eps = getattr(lp, "last_eps", eps)  # the level actually decided (see solve)
        if t is None and np.isnan(s):
            # undecided at the solver's accuracy: stop with the bracket so far (reported as
            # not certified when it is wider than the tolerance)
            steps.append(LPStep(eps, False, s, np.inf, dt, status))
            break
        r = lp.residuals(t, X) if t is not None else None
        rmax = float(np.max(r)) if r is not None else np.inf
        ok = rmax <= eps * (1 + 1e-9) + 1e-12
        steps.append(
            LPStep(eps, bool(ok), s, rmax, dt, status + (" (warm simplex)" if warm else ""))
        )
        prev_u = eps_u
        if r is not None and rmax < eps_u:
            best_t, best_X, best_r, eps_u = t, X, r, rmax
            # a warm-simplex vertex, or an interior point solve stopped at its infeasibility
            # certificate: an upper bound, but not a central point of the sublevel set
            best_not_central = warm or lp.last_not_central
        if not ok and s > 0:
            eps_l = max(eps_l, eps)
        elif not ok:
            # s* <= 0 but the solution misses eps by solver tolerance: count it as feasible
            # at its own residual (already taken as upper bound), no lower bound.
            pass
        last_gain = prev_u - eps_u if ok else 0.0
    if best_not_central:
        # A warm-simplex vertex or an early-stopped interior point iterate certified the upper
        # bound: not a central point of the sublevel set. One interior point solve at that
        # level gives a central solution (max residual <= eps_u, much closer to the truth).
        t, X, s, status, dt = lp.solve(eps_u * (1 + 1e-9))
        r = lp.residuals(t, X) if t is not None else None
        rmax = float(np.max(r)) if r is not None else np.inf
        steps.append(LPStep(eps_u, rmax <= eps_u * (1 + 1e-6), s, rmax, dt, status + " (central)"))
        if r is not None and rmax <= eps_u * (1 + 1e-6):
            best_t, best_X, best_r, eps_u = t, X, r, max(rmax, eps_l)
    assert best_t is not None and best_X is not None and best_r is not None
    return _Bisection(eps_u, best_t, best_X, best_r, eps_l, steps, bool(eps_u - eps_l <= tol))


# --------------------------------------------------------------------------------------------
# Driver: preprocessing, components, outliers


@dataclass
class ComponentReport:
    cameras: np.ndarray  # global camera indices
    num_points: int
    num_observations: int  # in the final LP
    lp_rows: int
    lp_cols: int
    lp_nonzeros: int
    lp_method: str
    eps: float  # final L-infinity radial error (px)
    eps_lower: float
    outlier_rounds: int
    steps: list[LPStep]  # the final round's LPs (outlier test, then the bisection)


@dataclass
class KnownRotationResult:
    t: np.ndarray  # (I, d) NaN for cameras not solved
    X: np.ndarray  # (J, 3) NaN for dropped points
    eps: float  # max over components of the L-infinity error (px)
    residuals: np.ndarray  # (M,) px, NaN for observations not in the final LPs
    obs_used: np.ndarray  # (M,) bool
    outliers: np.ndarray  # (K,) observation indices removed as outliers, in removal order
    dropped_obs: np.ndarray  # (M,) bool: dropped as under-determined (point < min_views, ...)
    point_solved: np.ndarray  # (J,) bool
    camera_solved: np.ndarray  # (I,) bool
    num_points_dropped: int
    num_cameras_dropped: int
    components: list[ComponentReport]
    total_time: float
    lp_time: float
    num_lps: int
    model: str = "radial"
    removed_pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    outlier_method: str = "witness"
    # One record per outlier round's LP (duality: the L1 LP; witness: the infeasible LP).
    outlier_rounds: list[dict] = field(default_factory=list)
    readmitted: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def summary(self) -> dict:
        return {
            "model": self.model,
            "eps": self.eps,
            "num_lps": self.num_lps,
            "lp_time": self.lp_time,
            "total_time": self.total_time,
            "outlier_method": self.outlier_method,
            "outliers_removed": len(self.outliers),
            "outliers_readmitted": len(self.readmitted),
            "outlier_lps": len(self.outlier_rounds),
            "outlier_rounds": self.outlier_rounds,
            "points_dropped": self.num_points_dropped,
            "cameras_dropped": self.num_cameras_dropped,
            "components": [
                {
                    "cameras": len(c.cameras),
                    "points": c.num_points,
                    "observations": c.num_observations,
                    "lp_rows": c.lp_rows,
                    "lp_cols": c.lp_cols,
                    "lp_nonzeros": c.lp_nonzeros,
                    "lp_method": c.lp_method,
                    "eps": c.eps,
                    "outlier_rounds": c.outlier_rounds,
                    "lps_final_round": len(c.steps),
                }
                for c in self.components
            ],
        }


def solve_known_rotation(
    problem: KnownRotationProblem,
    options: KnownRotationConfig | None = None,
    model: str = "radial",
) -> KnownRotationResult:
    """Globally optimal L-infinity positions and points (per component) with outlier rounds."""
    options = options or KnownRotationConfig()
    options.check()
    if model not in ("radial", "pinhole"):
        raise ValueError("model must be radial or pinhole")
    if model == "pinhole" and problem.focal is None:
        raise ValueError("the pinhole baseline needs focal lengths")
    t_start = time.perf_counter()
    d = 2 if model == "radial" else 3
    cam, pt = problem.obs_cam, problem.obs_point
    x_all = problem.centred()
    M = problem.num_observations
    if M == 0:
        raise KnownRotationError("the problem has no observations")
    obs0 = prune_views(np.arange(M), cam, pt, options.min_views)
    dropped_obs = np.ones(M, bool)
    dropped_obs[obs0] = False
    if len(obs0) == 0:
        raise KnownRotationError(
            f"no point is seen by {options.min_views} or more cameras: nothing is determined"
        )
    t_out = np.full((problem.num_cameras, d), np.nan)
    X_out = np.full((problem.num_points, 3), np.nan)
    res_out = np.full(M, np.nan)
    outliers: list[np.ndarray] = []
    removed_l1 = np.zeros(M, bool)  # removed by a duality round (candidates for readmit)
    readmitted = np.zeros(M, bool)
    round_log: list[dict] = []
    reports: list[ComponentReport] = []
    num_lps = 0
    lp_time = 0.0
    eps_max = 0.0

    # Work list: (observation subset, outlier rounds used, previous solution (global arrays)).
    work: list[tuple[np.ndarray, int, tuple[np.ndarray, np.ndarray] | None]] = [
        (c, 0, None) for c in graph_components(obs0, cam, pt)
    ]
    while work:
        obs, rounds, prev = work.pop()
        ucam, upt, ci, pi = local_indices(obs, cam, pt)
        lp = _component_lp(problem, options, model, obs, x_all)
        init = None
        if prev is not None:
            init = (prev[0][ucam], prev[1][upt])
            if not (np.all(np.isfinite(init[0])) and np.all(np.isfinite(init[1]))):
                init = None
        eps_u = (
            options.eps_upper_or_none
            if options.eps_upper_or_none is not None
            else float(np.max(lp.norm_x) if model == "radial" else 200.0)
        )
        steps: list[LPStep] = []
        tested = False  # the LP at max_error was solved and found feasible this round
        duality_rounds = min(options.duality_rounds, options.max_outlier_rounds)
        sol: L1Solution | None = None
        if options.outliers == "duality" and rounds < duality_rounds:
            try:
                sol = lp.solve_l1(options.max_error)
            except KnownRotationError as e:
                # Neither solver decided the L1 LP: this round falls back to the witness rule.
                num_lps += 1
                lp_time += getattr(lp, "l1_failed_time", 0.0)
                round_log.append({"method": "duality", "round": rounds, "failed": str(e)})
        if sol is not None:
            num_lps += 1
            lp_time += sol.lp_time
            bad_local, scale = positive_slacks(lp, sol, options.duality_tol)
            round_log.append({"method": "duality", "round": rounds, "observations": int(len(obs)),
                              "l1_objective": sol.objective, "scale": scale,
                              "removed": int(len(bad_local)), "lp_time_s": sol.lp_time,
                              "status": sol.status})  # fmt: skip
            if len(bad_local):
                bad = obs[bad_local]
                outliers.append(bad)
                removed_l1[bad] = True
                rest = prune_views(np.setdiff1d(obs, bad), cam, pt, options.min_views)
                dropped_obs[np.setdiff1d(obs, np.concatenate([rest, bad]))] = True
                full_t = np.full((problem.num_cameras, d), np.nan)
                full_X = np.full((problem.num_points, 3), np.nan)
                full_t[ucam], full_X[upt] = sol.t, sol.X
                for comp in graph_components(rest, cam, pt):
                    work.append((comp, rounds + 1, (full_t, full_X)))
                continue
            if not np.max(lp.residuals(sol.t, sol.X)) <= options.max_error * (1 + 1e-6):
                # No slack above the tolerance, yet the solution does not fit: the L1 optimum is
                # tiny but positive (measured on the pinhole baseline of Tears of Steel). This
                # round falls back to the witness rule.
                sol = None
        if sol is not None:
            # No slack: the LP at max_error is feasible and the L1 solution (a central point
            # of the feasible set) is the bisection's first upper bound.
            if options.readmit and removed_l1.any():
                flags = (removed_l1, readmitted, dropped_obs)
                obs2, upt, X2, n_back, n_tri = readmit_removed(
                    problem, model, options, flags, obs, ucam, upt, sol.t, sol.X, triangulate=True
                )
                if n_back:
                    obs, sol = obs2, dataclasses.replace(sol, X=X2)
                    lp = _component_lp(problem, options, model, obs, x_all)
                    round_log[-1].update(readmitted=n_back, readmitted_triangulated=n_tri)
            rmax = float(np.max(lp.residuals(sol.t, sol.X)))
            steps.append(
                LPStep(
                    options.max_error,
                    rmax <= options.max_error * (1 + 1e-9),
                    sol.objective,
                    rmax,
                    sol.lp_time,
                    sol.status,
                )
            )
            if np.isfinite(rmax):
                init, eps_u = (sol.t, sol.X), rmax
            tested = True
        if not tested and rounds < options.max_outlier_rounds:
            # Outlier test: one LP at max_error. Infeasible: the support of its multipliers is
            # a set of observations that cannot be fitted together within max_error (it bounds
            # the optimum from below): detach it and start again. Feasible: no outlier round
            # is needed, and its solution is the first upper bound of the bisection.
            t, X, s_val, status, dt = lp.solve(options.max_error, need_duals=True)
            r = lp.residuals(t, X) if t is not None else None
            rmax = float(np.max(r)) if r is not None else np.inf
            feasible = rmax <= options.max_error * (1 + 1e-9)
            steps.append(LPStep(options.max_error, feasible, s_val, rmax, dt, status))
            num_lps += 1
            lp_time += dt
            if feasible:
                init, eps_u = (t, X), rmax
            elif s_val > 0:
                w = lp.last_obs_weight
                if w is not None and np.max(w) > 0:
                    bad_local = np.flatnonzero(w > options.witness_rel * np.max(w))
                elif r is not None:  # primal form: the residuals that bound the optimum
                    bad_local = np.flatnonzero(r >= rmax - max(options.tolerance, 0.01 * rmax))
                else:
                    # No solution and no multipliers: the cheirality rows alone are
                    # infeasible (an observation moved across its optical axis: the sign of a
                    # radial cheirality row is read from the measurement). The L1 LP, whose
                    # cheirality rows are relaxed too, names the observations instead.
                    sol = lp.solve_l1(options.max_error)
                    num_lps += 1
                    lp_time += sol.lp_time
                    bad_local = positive_slacks(lp, sol, options.duality_tol)[0]
                    status = f"{status}; no multipliers: the L1 LP's positive slacks"
                    if not len(bad_local):
                        raise KnownRotationError(
                            "infeasible LP without multipliers, and no positive L1 slack"
                        )
                bad = obs[bad_local]
                outliers.append(bad)
                round_log.append({"method": "witness", "round": rounds,
                                  "observations": int(len(obs)), "removed": int(len(bad)),
                                  "lp_time_s": dt, "status": status})  # fmt: skip
                rest = prune_views(np.setdiff1d(obs, bad), cam, pt, options.min_views)
                dropped_obs[np.setdiff1d(obs, np.concatenate([rest, bad]))] = True
                full_t = np.full((problem.num_cameras, d), np.nan)
                full_X = np.full((problem.num_points, 3), np.nan)
                if t is not None:
                    full_t[ucam], full_X[upt] = t, X
                for comp in graph_components(rest, cam, pt):
                    work.append((comp, rounds + 1, (full_t, full_X)))
                continue
        b = _bisect(lp, options, eps_u, init)
        if options.readmit and removed_l1.any():
            # The optimum fits tighter than the first feasible solution: the removed
            # observations it fits within max_error are put back and the bisection resumed from
            # it (its lower bound holds for the larger set: the optimum can only grow), first at
            # lower bound + tolerance (the readmitted rarely raise the optimum: then one LP).
            flags = (removed_l1, readmitted, dropped_obs)
            obs, _, _, n_back, _ = readmit_removed(
                problem, model, options, flags, obs, ucam, upt, b.t, b.X, triangulate=False
            )
            if n_back:
                lp = _component_lp(problem, options, model, obs, x_all)
                round_log.append({"method": "readmit at the optimum", "readmitted": n_back})
                first, lo = b.steps, b.eps_lower
                b = _bisect(lp, options, float(np.max(lp.residuals(b.t, b.X))), (b.t, b.X),
                            eps_lower=lo, probe=lo + options.tolerance)  # fmt: skip
                b.steps = first + b.steps
        num_lps += len(b.steps)
        lp_time += sum(st.lp_time for st in b.steps)
        t_out[ucam], X_out[upt] = b.t, b.X
        res_out[obs] = b.residuals
        eps_max = max(eps_max, b.eps)
        reports.append(
            ComponentReport(
                cameras=ucam,
                num_points=len(upt),
                num_observations=len(obs),
                lp_rows=lp.num_row,
                lp_cols=lp.num_col,
                lp_nonzeros=lp.num_nz,
                lp_method=lp.method,
                eps=b.eps,
                eps_lower=b.eps_lower,
                outlier_rounds=rounds,
                steps=steps + b.steps,
            )
        )
    out_idx = np.concatenate(outliers) if outliers else np.zeros(0, np.int64)
    out_idx = out_idx[~readmitted[out_idx]]
    used = np.isfinite(res_out)
    point_solved = np.all(np.isfinite(X_out), axis=1)
    camera_solved = np.all(np.isfinite(t_out), axis=1)
    seen_pts = np.unique(pt)
    seen_cams = np.unique(cam)
    return KnownRotationResult(
        t=t_out,
        X=X_out,
        eps=eps_max,
        residuals=res_out,
        obs_used=used,
        outliers=out_idx,
        dropped_obs=dropped_obs,
        point_solved=point_solved,
        camera_solved=camera_solved,
        num_points_dropped=int(np.sum(~point_solved[seen_pts])),
        num_cameras_dropped=int(np.sum(~camera_solved[seen_cams])),
        components=reports,
        total_time=time.perf_counter() - t_start,
        lp_time=lp_time,
        num_lps=num_lps,
        model=model,
        removed_pairs=np.stack([cam[out_idx], pt[out_idx]], 1)
        if len(out_idx)
        else np.zeros((0, 2), np.int64),
        outlier_method=options.outliers,
        outlier_rounds=round_log,
        readmitted=np.flatnonzero(readmitted),
    )


def _component_lp(problem, options, model, obs, x_all) -> _KnownRotationLP:
    """The LP of the observations ``obs`` (local camera / point indices as ``_local``)."""
    ucam, upt, ci, pi = local_indices(obs, problem.obs_cam, problem.obs_point)
    return _KnownRotationLP(
        problem.R[ucam],
        ci,
        pi,
        x_all[obs],
        len(upt),
        options,
        model,
        problem.focal[ucam] if problem.focal is not None else None,
    )

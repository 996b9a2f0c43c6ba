"""Scaling section of ``radsfm bench known-rotation``: the radial solve against problem size.

Two kinds of synthetic scene (0.5 px noise, distortion (18), no outliers):
``cloud`` (``make_scene``: every camera sees the same point cloud, so every pair of cameras shares
points and the camera Schur complement of the LP is dense) and ``ring`` (``make_ring_scene``:
cameras around a ring facade, each sharing points with its neighbours only, as in large real
scenes: the Schur complement is sparse). Per scene: the whole bisection (``solve_known_rotation``,
wall and process time, LPs, LP time per LP), the L2 radial bundle adjustment of its solution that
``known_rotation_sfm`` runs next (``adjust_lp_solution``, wall time and iterations), then one LP
at 1.1 x the optimum by the structured interior point method and by HiGHS's IPM on the dual form,
same LP, same process, HiGHS capped at ``HIGHS_CAP_S`` (reported as not finished; larger scenes
then skip HiGHS).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from radsfm.config import KnownRotationConfig
from radsfm.known_rotation import KnownRotationError, solve_known_rotation
from radsfm.known_rotation.lp import _KnownRotationLP
from radsfm.known_rotation.radial_ba import adjust_lp_solution
from radsfm.synthetic.known_rotation import make_ring_scene, make_scene

# HiGHS's time limit on the side-by-side LP (s).
HIGHS_CAP_S = 300.0
# (kind, cameras, points or observations per camera)
SIZES_QUICK = (("cloud", 10, 100), ("cloud", 20, 400), ("ring", 60, 30))
SIZES = (
    ("cloud", 10, 100), ("cloud", 20, 400), ("cloud", 40, 1000), ("cloud", 60, 2500),
    ("ring", 500, 200), ("ring", 5000, 100),
)  # fmt: skip


def _scene(kind: str, cams: int, size: int, seed: int):
    if kind == "cloud":
        return make_scene(cams, size, seed=seed)[0]
    return make_ring_scene(cams, size, seed=seed)[0]


def _lp(problem, method: str, time_limit: float = 300.0) -> _KnownRotationLP:
    options = KnownRotationConfig(lp_method=method, time_limit=time_limit)
    return _KnownRotationLP(problem.R, problem.obs_cam, problem.obs_point, problem.centred(),
                            problem.num_points, options)  # fmt: skip


def same_lp(problem, eps: float, highs: bool, highs_cap: float = HIGHS_CAP_S) -> dict[str, Any]:
    """One LP at eps by the structured IPM (seconds, its status naming the Schur complement)
    and, if ``highs``, by HiGHS (seconds, or ``highs_dnf_s``: the cap it hit)."""
    lp = _lp(problem, "structured")
    t0 = time.perf_counter()
    _, _, _, status, _ = lp.solve(eps)
    out: dict[str, Any] = {"one_lp_structured_s": time.perf_counter() - t0,
                           "schur": next(k for k in ("point", "sparse", "dense")
                                         if f"{k} Schur" in status)}  # fmt: skip
    if not highs:
        return out
    lp = _lp(problem, "ipm", highs_cap)
    t0 = time.perf_counter()
    try:
        lp.solve(eps)
    except KnownRotationError as e:
        if "time limit" not in str(e):
            raise
        out["highs_dnf_s"] = highs_cap
        return out
    out["one_lp_highs_s"] = time.perf_counter() - t0
    out["highs_ratio"] = out["one_lp_highs_s"] / out["one_lp_structured_s"]
    return out


def scaling(quick: bool, seed: int, highs_cap: float = HIGHS_CAP_S) -> list[dict[str, Any]]:
    """Rows per scene size (see the module docstring)."""
    out = []
    highs_finished = True  # HiGHS runs until it first hits its cap
    for kind, cams, size in SIZES_QUICK if quick else SIZES:
        problem = _scene(kind, cams, size, seed)
        t0, c0 = time.perf_counter(), time.process_time()
        res = solve_known_rotation(problem, KnownRotationConfig(max_error=4.0, tolerance=1e-2))
        row = {"scene": kind, "cameras": cams, "points": problem.num_points,
               "observations": problem.num_observations, "lps": res.num_lps,
               "lp_time_s": res.lp_time, "lp_per_s": res.lp_time / max(res.num_lps, 1),
               "lp_method": res.components[0].lp_method if res.components else "-",
               "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
               "eps": res.eps}  # fmt: skip
        cfg = KnownRotationConfig()
        t0 = time.perf_counter()
        *_, rba = adjust_lp_solution(problem, res.point_solved, res.camera_solved, res.obs_used,
                                     np.where(res.camera_solved[:, None], res.t, 0.0),
                                     np.where(res.point_solved[:, None], res.X, 0.0),
                                     cfg.radial_ba_max_iterations)  # fmt: skip
        row.update(radial_ba_s=time.perf_counter() - t0, radial_ba_iterations=rba["iterations"])
        row.update(same_lp(problem, 1.1 * res.eps, highs_finished, highs_cap))
        highs_finished = "highs_dnf_s" not in row and highs_finished
        out.append(row)
    return out


def print_scaling(rows: list[dict[str, Any]], console) -> None:
    from rich.table import Table

    s = Table(title="radial known-rotation: time against size")
    columns = (
        "scene",
        "cameras",
        "points",
        "observations",
        "LPs",
        "LP s",
        "s / LP",
        "wall s",
        "CPU s",
        "radial BA s (it)",
        "method",
        "Schur",
        "1 LP ours s",
        "1 LP HiGHS s",
        "HiGHS / ours",
    )
    for c in columns:
        s.add_column(c)
    for r in rows:
        if "highs_ratio" in r:
            cmp = (f"{r['one_lp_highs_s']:.3f}", f"{r['highs_ratio']:.1f}x")
        elif "highs_dnf_s" in r:
            cmp = (f"did not finish in {r['highs_dnf_s']:g} s", "-")
        else:
            cmp = ("not run", "-")
        s.add_row(r["scene"], str(r["cameras"]), str(r["points"]), str(r["observations"]),
                  str(r["lps"]), f"{r['lp_time_s']:.2f}", f"{r['lp_per_s']:.2f}",
                  f"{r['wall_s']:.2f}", f"{r['cpu_s']:.2f}",
                  f"{r['radial_ba_s']:.2f} ({r['radial_ba_iterations']})", r["lp_method"],
                  r["schur"],
                  f"{r['one_lp_structured_s']:.3f}", *cmp)  # fmt: skip
    console.print(s)

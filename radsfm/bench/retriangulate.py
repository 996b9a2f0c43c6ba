"""`radsfm bench retriangulate`: ITD against its peers on the same seeded data.

1. Two-view solver cost, single thread, timed inside C++ (paper 000 Table 1): ITD with Newton and
   with the closed-form quartic for lambda, the generic-model ITD, Lindstrom's niter2 (IT) and DLT.
2. Optimality: fraction of points whose distorted two-view cost is within 1e-6 (relative) of an
   independent reference optimum (LM from the ground truth and from DLT, pycolmap projection).
3. Paper 000 Fig. 2: ratio of 3D errors IT / ITD, all points and the 20% nearest the border
   (GoPro Wide: f = 1300, 3000 x 3000 px, k = -0.3, 1 px noise, 5% error on k).
4. End to end: the `radsfm retriangulate` CLI (read, solve, write, report) on a ~1M-observation
   synthetic model against COLMAP's way on the same input (estimate_triangulation on every track +
   Ceres point-only BA), both scored against the ground truth.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from radsfm import _core, _testing
from radsfm.baselines.colmap_triangulation import colmap_retriangulate
from radsfm.synthetic import SyntheticOptions, make_synthetic_model
from radsfm.synthetic.reference import reference_optimum, two_view_cost
from radsfm.synthetic.two_view import default_camera, make_two_view
from radsfm.two_view import correct, intersect_rays, triangulate_linear

PAPER_NS = {"itd_quartic": 1190, "itd_newton": 141, "itd_newton_batch": 141, "lindstrom": 52}
# (the paper has no Halley or batched variant: they are compared with its Newton figure)
PAPER_NS["itd_halley"] = PAPER_NS["itd_halley_batch"] = 141


def _rays_to_points(data, res) -> np.ndarray:
    return intersect_rays(data.R, data.t, res["ray1"], res["ray2"])


def _solve(data, method: str, solver: str = "newton", generic: bool = False):
    return correct(
        data.camera,
        data.camera,
        data.E12,
        data.px1,
        data.px2,
        method=method,
        lambda_solver=solver,
        force_generic=generic,
    )


def _dlt_points(data) -> np.ndarray:
    """Linear triangulation of the measured points (an LM start independent of ITD)."""
    return triangulate_linear(
        data.camera, data.camera, data.R, data.t, data.px1, data.px2, fallback=data.X
    )


def solver_timings(seed: int, quick: bool) -> dict[str, Any]:
    data = make_two_view(2000, default_camera("SIMPLE_DIVISION"), noise_px=1.0, seed=seed)
    reps = 10 if quick else 50
    px1 = np.ascontiguousarray(np.tile(data.px1, (reps, 1)))
    px2 = np.ascontiguousarray(np.tile(data.px2, (reps, 1)))
    cam = data.camera
    p = np.asarray(cam.params, float)
    out: dict[str, Any] = {}
    for method in (
        "itd_newton",
        "itd_halley",
        "itd_newton_batch",
        "itd_halley_batch",
        "itd_quartic",
        "itd_generic",
        "lindstrom",
        "dlt",
    ):
        ns = _testing.bench_two_view(
            method,
            int(cam.model),
            cam.width,
            cam.height,
            p,
            data.E12,
            px1,
            px2,
            _core.ITDOptions(),
            5,
            False,
        )
        ns_pt = _testing.bench_two_view(
            method,
            int(cam.model),
            cam.width,
            cam.height,
            p,
            data.E12,
            px1,
            px2,
            _core.ITDOptions(),
            5,
            True,
        )
        out[method] = {
            "ns_per_point": ns,
            "ns_per_point_with_3d": ns_pt,
            "paper_ns": PAPER_NS.get(method),
        }
    return out


def optimality(seed: int, quick: bool) -> dict[str, Any]:
    out = {}
    for model in ("SIMPLE_DIVISION", "OPENCV", "OPENCV_FISHEYE"):
        for noise in (1.0, 20.0):
            data = make_two_view(
                500 if quick else 2000,
                default_camera(model),
                noise_px=noise,
                seed=seed + int(noise),
            )
            generic = model != "SIMPLE_DIVISION"
            res = _solve(data, "itd", "newton", generic)
            X = _rays_to_points(data, res)
            c = two_view_cost(data.camera, data.R, data.t, X, data.px1, data.px2)
            dlt = _dlt_points(data)
            _, c_ref = reference_optimum(
                data.camera, data.R, data.t, [data.X.copy(), dlt], data.px1, data.px2
            )
            front = np.isfinite(c) & np.isfinite(c_ref)
            excess = (c[front] - c_ref[front]) / np.maximum(c_ref[front], 1e-12)
            it = res["iterations"][res["status"] == 0]
            out[f"{model} noise {noise:g}px"] = {
                "points": int(len(c)),
                "behind_cameras": int(np.sum(~np.isfinite(c))),
                "within_1e-6": float(np.mean(excess <= 1e-6)),
                "better_than_reference": float(np.mean(excess < -1e-9)),
                "mean_iterations": float(it.mean()) if it.size else None,
                "max_iterations": int(it.max()) if it.size else None,
            }
    return out


def border_ratio(seed: int, quick: bool) -> dict[str, Any]:
    scenes = 20 if quick else 200
    ratios_all, ratios_border, wins_all, wins_border = [], [], [], []
    for s in range(scenes):
        data = make_two_view(
            2000,
            default_camera("SIMPLE_DIVISION"),
            noise_px=1.0,
            distortion_error=0.05,
            seed=seed * 1000 + s,
        )
        e_itd = np.linalg.norm(_rays_to_points(data, _solve(data, "itd")) - data.X, axis=1)
        e_it = np.linalg.norm(_rays_to_points(data, _solve(data, "lindstrom")) - data.X, axis=1)
        ok = np.isfinite(e_itd) & np.isfinite(e_it) & (e_itd > 0)
        r1 = np.linalg.norm(
            data.px1 - [data.camera.principal_point_x, data.camera.principal_point_y], axis=1
        )
        r2 = np.linalg.norm(
            data.px2 - [data.camera.principal_point_x, data.camera.principal_point_y], axis=1
        )
        dist = np.maximum(r1, r2)
        border = ok & (dist >= np.quantile(dist[ok], 0.8))
        ratios_all.append(np.median(e_it[ok] / e_itd[ok]))
        ratios_border.append(np.median(e_it[border] / e_itd[border]))
        wins_all.append(np.mean(e_itd[ok] < e_it[ok]))
        wins_border.append(np.mean(e_itd[border] < e_it[border]))
    return {
        "scenes": scenes,
        "median_ratio_IT_over_ITD_all": float(np.median(ratios_all)),
        "median_ratio_IT_over_ITD_border20": float(np.median(ratios_border)),
        "fraction_ITD_better_all": float(np.mean(wins_all)),
        "fraction_ITD_better_border20": float(np.mean(wins_border)),
    }


# The whole-command scenes of issue 12: (name, images, points, points with --quick). Short
# tracks: ~7 views per point out of 8 (about 1M observations at 125k points); long: 20 views.
E2E_SCENES = (
    ("demo size", 10, 5000, 5000),
    ("short tracks", 8, 125000, 12500),
    ("long tracks", 20, 60000, 6000),
)
# The scenes above have 2% outlier observations; these rows repeat one without any (scene name
# from E2E_SCENES, distortion error): what the outliers cost the per-track RANSAC.
E2E_OUTLIER_RATIO = 0.02
E2E_OUTLIER_FREE = (("short tracks", 0.0), ("short tracks", 0.05))


def end_to_end(
    seed: int,
    num_images: int,
    num_points: int,
    distortion_error: float = 0.05,
    outlier_ratio: float = E2E_OUTLIER_RATIO,
) -> dict[str, Any]:
    """radsfm's CLI (a subprocess: start-up, read, solve, write, report, plots, PLY) against
    COLMAP's way in this process (read, estimate_triangulation per track + point BA, write) on
    one synthetic binary model (``outlier_ratio``: the fraction of observations replaced by
    outliers); 3D errors against the truth on the points both keep."""
    import json

    import pycolmap

    synth = make_synthetic_model(
        SyntheticOptions(
            num_images=num_images,
            num_points=num_points,
            noise_px=1.0,
            distortion_error=distortion_error,
            point_init_noise=0.05,
            outlier_ratio=outlier_ratio,
            seed=seed,
        )
    )
    gt = synth.points3D_true
    out: dict[str, Any] = {
        "distortion_error": distortion_error,
        "outlier_ratio": outlier_ratio,
        "observations": synth.reconstruction.compute_num_observations(),
        "points": synth.reconstruction.num_points3D(),
    }
    with tempfile.TemporaryDirectory() as tmp:
        inp = Path(tmp) / "input"
        inp.mkdir()
        synth.reconstruction.write_binary(str(inp))
        del synth
        t = time.perf_counter()
        cmd = [
            sys.executable,
            "-m",
            "radsfm.cli",
            "retriangulate",
            str(inp),
            str(Path(tmp) / "ours"),
            "--quiet",
        ]
        subprocess.run(cmd, check=True)
        t_ours = time.perf_counter() - t
        report = json.loads((Path(tmp) / "ours" / "report.json").read_text())
        stages = report["timings_s"]
        work = report["stats"].get("work_per_track")
        tri_us = 1e6 * stages.get("triangulate_s", 0.0) / max(1, out["points"])
        t = time.perf_counter()
        rec = pycolmap.Reconstruction(str(inp))
        colmap, stats = colmap_retriangulate(rec)
        (Path(tmp) / "colmap").mkdir()
        colmap.write_binary(str(Path(tmp) / "colmap"))
        t_colmap = time.perf_counter() - t
        ours = pycolmap.Reconstruction(str(Path(tmp) / "ours"))
    common = sorted(set(ours.points3D.keys()) & set(colmap.points3D.keys()))

    def err(r, ids):
        return np.array([np.linalg.norm(r.points3D[p].xyz - gt[p]) for p in ids])

    e_o, e_c = err(ours, common), err(colmap, common)
    e_o_all = err(ours, list(ours.points3D.keys()))
    e_c_all = err(colmap, list(colmap.points3D.keys()))
    out.update(
        {
            "radsfm_cli_s": t_ours,
            "radsfm_stage_s": stages,
            # triangulate stage per track (us of wall time) and the core's work per track
            "radsfm_triangulate_us_per_track": tri_us,
            "radsfm_work_per_track": work,
            "colmap_way_s": t_colmap,
            "speedup": t_colmap / t_ours,
            "colmap_stage_s": {k: v for k, v in stats.items() if k.endswith("_s")}
            if isinstance(stats, dict)
            else None,
            "radsfm_points": ours.num_points3D(),
            "colmap_points": colmap.num_points3D(),
            "radsfm_observations": ours.compute_num_observations(),
            "colmap_observations": colmap.compute_num_observations(),
            "common_points": len(common),
            "median_3d_error_common": {
                "radsfm": float(np.median(e_o)),
                "colmap": float(np.median(e_c)),
            },
            "mean_3d_error_common": {"radsfm": float(np.mean(e_o)), "colmap": float(np.mean(e_c))},
            "median_3d_error_own_points": {
                "radsfm": float(np.median(e_o_all)),
                "colmap": float(np.median(e_c_all)),
            },
            "mean_reprojection_px": {
                "radsfm": ours.compute_mean_reprojection_error(),
                "colmap": colmap.compute_mean_reprojection_error(),
            },
        }
    )
    return out


def run(quick: bool = False, seed: int = 0, console=None) -> dict[str, Any]:
    from rich.table import Table

    def show(t):
        if console is not None:
            console.print(t)

    figures: dict[str, Any] = {"seed": seed, "quick": quick}
    figures["solvers"] = solver_timings(seed, quick)
    t = Table(title="two-view solvers, single thread (GoPro Wide, 1 px noise)")
    for c in ("method", "ns/point", "ns/point incl. 3D point", "paper (ns)"):
        t.add_column(c, justify="right")
    for k, v in figures["solvers"].items():
        t.add_row(
            k,
            f"{v['ns_per_point']:.0f}",
            f"{v['ns_per_point_with_3d']:.0f}",
            "-" if v["paper_ns"] is None else str(v["paper_ns"]),
        )
    show(t)

    figures["optimality"] = optimality(seed, quick)
    t = Table(title="ITD vs independent two-view optimum (LM from truth and DLT)")
    for c in ("data", "points", "within 1e-6", "behind cameras", "mean / max iterations"):
        t.add_column(c, justify="right")
    for k, v in figures["optimality"].items():
        t.add_row(
            k,
            str(v["points"]),
            f"{100 * v['within_1e-6']:.2f}%",
            str(v["behind_cameras"]),
            f"{v['mean_iterations']:.2f} / {v['max_iterations']}",
        )
    show(t)

    figures["border"] = border_ratio(seed, quick)
    b = figures["border"]
    t = Table(
        title=f"paper 000 Fig. 2: 3D error IT / ITD ({b['scenes']} scenes, k = -0.3, "
        "5% error on k, 1 px)"
    )
    for c in ("points", "median ratio IT/ITD", "ITD better"):
        t.add_column(c, justify="right")
    t.add_row(
        "all",
        f"{b['median_ratio_IT_over_ITD_all']:.4f}",
        f"{100 * b['fraction_ITD_better_all']:.1f}%",
    )
    t.add_row(
        "20% nearest the border",
        f"{b['median_ratio_IT_over_ITD_border20']:.4f}",
        f"{100 * b['fraction_ITD_better_border20']:.1f}%",
    )
    show(t)

    figures["end_to_end"] = []
    for name, n_img, n_pts, n_quick in E2E_SCENES:
        for derr in (0.0, 0.05):
            e = end_to_end(seed, n_img, n_quick if quick else n_pts, derr)
            e["scene"] = name
            figures["end_to_end"].append(e)
            show(_e2e_table(e, name, derr))
    sizes = {
        name: (n_img, n_quick if quick else n_pts) for name, n_img, n_pts, n_quick in E2E_SCENES
    }
    for name, derr in E2E_OUTLIER_FREE:
        e = end_to_end(seed, *sizes[name], derr, outlier_ratio=0.0)
        e["scene"] = name
        figures["end_to_end"].append(e)
        show(_e2e_table(e, name, derr))
    return figures


def _e2e_table(e: dict[str, Any], name: str, derr: float):
    from rich.table import Table

    t = Table(
        title=f"end to end, {name}: {e['observations']:,} observations / {e['points']:,} "
        f"points, {100 * derr:g}% error on the distortion, "
        f"{100 * e.get('outlier_ratio', E2E_OUTLIER_RATIO):g}% outliers"
    )
    for c in ("", "radsfm CLI", "COLMAP's way"):
        t.add_column(c, justify="right")
    t.add_row("wall time (s)", f"{e['radsfm_cli_s']:.2f}", f"{e['colmap_way_s']:.2f}")
    t.add_row("speed-up", f"{e['speedup']:.1f}x", "")
    st = e["radsfm_stage_s"]
    t.add_row(
        "radsfm stages (s)",
        " ".join(
            f"{k.removesuffix('_s')} {st[k]:.2f}"
            for k in ("read_model_s", "triangulate_s", "write_model_s", "plots_s")
            if k in st
        ),
        "",
    )
    w = e.get("radsfm_work_per_track") or {}
    t.add_row(
        "triangulate per track",
        f"{e.get('radsfm_triangulate_us_per_track', float('nan')):.1f} us"
        + (
            f" ({w['itd_calls']:.1f} ITD solves, {w['hypotheses']:.1f} hypotheses, "
            f"{w['lo_runs']:.2f} LO)"
            if w
            else ""
        ),
        "",
    )
    t.add_row(
        "points / observations",
        f"{e['radsfm_points']} / {e['radsfm_observations']}",
        f"{e['colmap_points']} / {e['colmap_observations']}",
    )
    t.add_row(
        "median 3D error (common points)",
        f"{e['median_3d_error_common']['radsfm']:.5f}",
        f"{e['median_3d_error_common']['colmap']:.5f}",
    )
    t.add_row(
        "mean 3D error (common points)",
        f"{e['mean_3d_error_common']['radsfm']:.5f}",
        f"{e['mean_3d_error_common']['colmap']:.5f}",
    )
    t.add_row(
        "mean reprojection error (px)",
        f"{e['mean_reprojection_px']['radsfm']:.3f}",
        f"{e['mean_reprojection_px']['colmap']:.3f}",
    )
    return t

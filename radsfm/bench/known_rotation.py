"""``radsfm bench known-rotation``: paper 002 Table 1 (radial vs pinhole L-infinity) and scaling.

Table 1 protocol: ground-truth rotations, points and tracks; every observation re-projected with
the polynomial distortion (18), (k1, k2, k3) = s (-1.5, 0.75, 0.5), s ~ U[0, 1] per image on
normalised coordinates, plus 0.5 px noise; solved as 1D radial cameras and as the classic pinhole
L-infinity problem with the true focal lengths (distortion ignored: the paper's baseline), both
with outlier rounds to ``max_error``. Figures: L-infinity error, inlier observations, 3D-RMS
of the points after a robust similarity registration to the truth (open3d correspondence RANSAC
with scaling, threshold 0.1 x the truth cloud's standard deviation), over all solved points and
over the registration's inliers. Data: synthetic scenes and, where ``../shared/data`` is present,
the real geometry of libmv Tears of Steel and hloc Sacre Coeur (their rotations, points and
tracks as ground truth). Scaling: wall and LP time of the radial solve against the number of
observations. Library code: returns figures; ``print_figures`` renders them.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from radsfm.bench.known_rotation_data import K_DIRECTION, distort_project, make_scene
from radsfm.known_rotation import KnownRotationOptions, KnownRotationProblem, solve_known_rotation

DATA_ROOT = Path("../shared/data")
REAL_MODELS = (
    "libmv-tears-of-steel/colmap_converted/problem_01",
    "libmv-tears-of-steel/colmap_converted/problem_02",
    "hloc-sacre-coeur/colmap_sfm",
)
# Paper 002 Table 1, first dataset (Corner, 6558 points, 9 cameras): radial / pinhole.
PAPER_CORNER = {
    "radial": {"linf": 1.8, "inliers": "6545/6558", "rms_all": 0.049, "rms_inliers": 0.028},
    "pinhole": {"linf": 27.0, "inliers": "5631/6558", "rms_all": 0.137, "rms_inliers": None},
}


def problem_from_geometry(rec, seed: int, noise: float = 0.5, max_r2: float = 0.36):
    """A Table 1 problem from a COLMAP reconstruction's geometry: (problem, X_true)."""
    rng = np.random.default_rng(seed)
    ids = sorted(rec.points3D)
    index = {p: k for k, p in enumerate(ids)}
    X = np.array([rec.points3D[p].xyz for p in ids])
    images = [im for im in rec.images.values() if im.has_pose]
    R, pp, focal, cams, pts, xy = [], [], [], [], [], []
    for im in images:
        P = im.cam_from_world()
        Ri, ti = P.rotation.matrix(), np.asarray(P.translation)
        cam = im.camera
        f = float(cam.mean_focal_length())
        c = np.array([cam.principal_point_x, cam.principal_point_y])
        k = rng.uniform(0, 1) * K_DIRECTION
        obs = [index[p.point3D_id] for p in im.points2D if p.has_point3D()]
        if not obs:
            continue
        j = np.array(obs)
        px, r2, z = distort_project(Ri, ti, X[j], f, c, k)
        ok = (z > 0) & (r2 < max_r2)
        R.append(Ri)
        pp.append(c)
        focal.append(f)
        n = len(R) - 1
        cams.append(np.full(ok.sum(), n))
        pts.append(j[ok])
        xy.append(px[ok] + rng.normal(size=(ok.sum(), 2)) * noise)
    cam_a, pt_a = np.concatenate(cams), np.concatenate(pts)
    problem = KnownRotationProblem(
        np.array(R), np.array(pp), cam_a, pt_a, np.concatenate(xy), len(X), focal=np.array(focal)
    )
    return problem, X


def evaluate(problem, X_true, model: str, options: KnownRotationOptions, seed: int) -> dict:
    """L-infinity, inliers and registered 3D-RMS of one solve."""
    from radsfm.pointclouds import similarity_registration

    t0 = time.perf_counter()
    res = solve_known_rotation(problem, options, model=model)
    wall = time.perf_counter() - t0
    solved = res.point_solved & np.all(np.isfinite(res.X), axis=1)
    reg = similarity_registration(res.X[solved], X_true[solved], seed=seed)
    return {
        "linf_px": float(res.eps),
        "inliers": int(res.obs_used.sum()),
        "observations": int(problem.num_observations),
        "points_solved": int(solved.sum()),
        "rms_all": reg.rms_all,
        "rms_inliers": reg.rms_inliers,
        "registration_inliers": reg.num_inliers,
        "lps": int(res.num_lps),
        "lp_time_s": float(res.lp_time),
        "wall_s": wall,
    }


def table1(
    quick: bool, seed: int, data_root: Path = DATA_ROOT, synthetic: bool = True
) -> list[dict[str, Any]]:
    """Rows (dataset, model, figures) of the Table 1 comparison."""
    import pycolmap

    options = KnownRotationOptions(max_error=4.0, tolerance=1e-2)
    rows = []
    scenes = [("synthetic 15 cams / 300 pts", make_scene(15, 300, seed=seed))] if synthetic else []
    if synthetic and not quick:
        scenes.append(("synthetic 30 cams / 800 pts", make_scene(30, 800, seed=seed + 1)))
    for name, (problem, truth) in scenes:
        for model in ("radial", "pinhole"):
            rows.append({"dataset": name, "model": model,
                         **evaluate(problem, truth["X"], model, options, seed)})  # fmt: skip
    real = REAL_MODELS[:1] if quick else REAL_MODELS
    for rel in real:
        path = Path(data_root) / rel
        if not path.exists():
            rows.append({"dataset": rel, "model": "-", "skipped": f"{path} is absent"})
            continue
        problem, X = problem_from_geometry(pycolmap.Reconstruction(str(path)), seed)
        for model in ("radial", "pinhole"):
            rows.append({"dataset": rel, "model": model,
                         **evaluate(problem, X, model, options, seed)})  # fmt: skip
    return rows


def scaling(quick: bool, seed: int) -> list[dict[str, Any]]:
    """Radial solve time against problem size (synthetic, 0.5 px noise, no outliers)."""
    sizes = [(10, 100), (20, 400)] if quick else [(10, 100), (20, 400), (40, 1000), (60, 2500)]
    out = []
    for cams, pts in sizes:
        problem, _ = make_scene(cams, pts, seed=seed)
        t0 = time.perf_counter()
        res = solve_known_rotation(problem, KnownRotationOptions(max_error=4.0, tolerance=1e-2))
        out.append({"cameras": cams, "points": pts, "observations": problem.num_observations,
                    "lps": res.num_lps, "lp_time_s": res.lp_time,
                    "wall_s": time.perf_counter() - t0})  # fmt: skip
    return out


def run(quick: bool = False, seed: int = 0, console=None) -> dict[str, Any]:
    figures = {"table1": table1(quick, seed), "scaling": scaling(quick, seed),
               "paper_corner": PAPER_CORNER, "seed": seed}  # fmt: skip
    if console is not None:
        print_figures(figures, console)
    return figures


def print_figures(figures: dict[str, Any], console) -> None:
    from rich.table import Table

    t = Table(title="paper 002 Table 1: radial vs pinhole L-infinity (distortion (18) injected)")
    for c in ("dataset", "model", "L-inf px", "inliers", "3D-RMS all", "3D-RMS inl", "LPs", "s"):
        t.add_column(c)
    for r in figures["table1"]:
        if "skipped" in r:
            t.add_row(r["dataset"], "-", f"skipped: {r['skipped']}", *[""] * 5)
            continue
        t.add_row(r["dataset"], r["model"], f"{r['linf_px']:.2f}",
                  f"{r['inliers']}/{r['observations']}", f"{r['rms_all']:.4g}",
                  f"{r['rms_inliers']:.4g}", str(r["lps"]), f"{r['wall_s']:.1f}")  # fmt: skip
    pc = figures["paper_corner"]
    for m in ("radial", "pinhole"):
        p = pc[m]
        t.add_row("paper: Corner", m, f"{p['linf']}", p["inliers"], f"{p['rms_all']}",
                  str(p["rms_inliers"] or "-"), "", "")  # fmt: skip
    console.print(t)
    s = Table(title="radial known-rotation: time against size")
    for c in ("cameras", "points", "observations", "LPs", "LP s", "wall s"):
        s.add_column(c)
    for r in figures["scaling"]:
        s.add_row(str(r["cameras"]), str(r["points"]), str(r["observations"]), str(r["lps"]),
                  f"{r['lp_time_s']:.2f}", f"{r['wall_s']:.2f}")  # fmt: skip
    console.print(s)

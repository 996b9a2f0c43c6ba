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
tracks as ground truth). Scaling (``known_rotation_scaling``): wall and LP time of the radial solve
against the number of observations, and one LP by ours and by HiGHS. Outliers: BAL Ladybug's
geometry with the same injection, then 2% of the observations moved to uniform random pixels; the
whole command (LP with outlier removal by duality or by the witness rule, upgrade, bundle
adjustment) against the truth: recall of the moved observations that are outliers of the true
geometry (absent from the output model; removed by the LP's outlier rounds; removed or dropped with
an under-determined point), good observations removed by the outlier rounds, L-infinity, points
within the registration threshold, focal errors of the upgrade, final reprojection error,
observations kept. Library code: returns figures; ``print_figures`` renders them.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from radsfm.bench.known_rotation_scaling import print_scaling, scaling
from radsfm.config import KnownRotationConfig
from radsfm.datasets.root import data_root
from radsfm.io.colmap import Model, extract_arrays
from radsfm.known_rotation import (
    KnownRotationProblem,
    problem_from_model,
    radial_residuals,
    solve_known_rotation,
)
from radsfm.known_rotation.problem import prune_views
from radsfm.pointclouds import similarity_registration
from radsfm.synthetic.known_rotation import K_DIRECTION, make_scene

DATA_ROOT = data_root()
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
    """A Table 1 problem from a COLMAP reconstruction's geometry: (problem, X_true). The tracks
    come from ``problem_from_model`` (bulk arrays); every observation is re-projected with (18)
    at a random strength per image, observations past r^2 = max_r2 or behind the camera dropped."""
    problem, X, _ = _inject_distortion(rec, seed, noise, max_r2)
    return problem, X


def _inject_distortion(rec, seed: int, noise: float, max_r2: float):
    """``problem_from_geometry`` and the mask of the model's observations (extract_arrays
    order) it kept."""
    model = Model.from_reconstruction(rec)
    views, tracks = extract_arrays(model)
    base = problem_from_model(model)
    assert base.focal is not None  # problem_from_model fills it from the model's cameras
    X = np.array([rec.points3D[int(p)].xyz for p in tracks.point3D_ids]).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    k = rng.uniform(0, 1, base.num_cameras)[:, None] * K_DIRECTION  # per image, (18)
    cam, pt = base.obs_cam, base.obs_point
    Y = np.einsum("mab,mb->ma", views.R[cam], X[pt]) + views.t[cam]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = Y[:, :2] / Y[:, 2:3]
    r2 = (u * u).sum(1)
    kc = k[cam]
    fr = 1 + kc[:, 0] * r2 + kc[:, 1] * r2**2 + kc[:, 2] * r2**3
    xy = base.focal[cam][:, None] * u * fr[:, None] + base.principal_point[cam]
    ok = (Y[:, 2] > 0) & (r2 < max_r2)
    xy = xy[ok] + rng.normal(size=(int(ok.sum()), 2)) * noise
    problem = KnownRotationProblem(
        base.R,
        base.principal_point,
        cam[ok],
        pt[ok],
        xy,
        len(X),
        focal=base.focal,
        image_ids=base.image_ids,
        point3D_ids=base.point3D_ids,
    )
    return problem, X, ok


def evaluate(problem, X_true, model: str, options: KnownRotationConfig, seed: int) -> dict:
    """L-infinity, inliers and registered 3D-RMS of one solve."""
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

    options = KnownRotationConfig(max_error=4.0, tolerance=1e-2)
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


LADYBUG = "bal/ladybug/problem-49-7776-pre.txt.xz"
# Outlier section: the fraction of the observations moved to uniform random pixels.
OUTLIER_FRACTION = 0.02


def outlier_model(rec, seed: int, fraction: float = OUTLIER_FRACTION, max_error: float = 4.0):
    """Paper 002's distortion injection (``problem_from_geometry``) on a reconstruction's
    geometry, then ``fraction`` of the kept observations moved to uniform random pixels of their
    image, written back as a COLMAP model (observations the injection dropped detached).
    Returns (model, truth): truth holds the true points by point3D id, the focal length per
    image and the (image_id, point2D_idx) keys of the moved observations that are outliers of
    the true geometry (radial residual > max_error; a moved pixel can land near its line)."""
    import pycolmap

    from radsfm.io.colmap import detach_observations

    problem, X, ok = _inject_distortion(rec, seed, 0.5, 0.36)
    views, tracks = extract_arrays(Model.from_reconstruction(rec))
    rng = np.random.default_rng(seed + 1)
    xy = problem.obs_xy.copy()
    moved = rng.choice(len(xy), int(round(fraction * len(xy))), replace=False)
    cams = [rec.images[int(views.image_ids[c])].camera for c in problem.obs_cam[moved]]
    size = np.array([[c.width, c.height] for c in cams], float).reshape(-1, 2)
    xy[moved] = rng.uniform(size=(len(moved), 2)) * size
    r_true = radial_residuals(views.R, views.t[:, :2], X, problem.obs_cam, problem.obs_point,
                              xy - problem.principal_point[problem.obs_cam])  # fmt: skip
    out = pycolmap.Reconstruction(rec)
    kept = np.flatnonzero(ok)
    img, p2d = tracks.obs_image_ids[kept], tracks.obs_point2D_idxs[kept]
    for k in range(len(kept)):  # one step per observation: a bench, not library code
        out.images[int(img[k])].points2D[int(p2d[k])].xy = xy[k]
    n = tracks.num_tracks
    detach_observations(out, tracks, np.ones(n, bool), np.ones(len(ok), bool), ~ok)
    bad = moved[r_true[moved] > max_error]
    truth = {
        "X": {int(p): X[k] for k, p in enumerate(tracks.point3D_ids)},
        "focal": {
            int(i): float(rec.images[int(i)].camera.mean_focal_length()) for i in views.image_ids
        },  # fmt: skip
        "outliers": {(int(img[k]), int(p2d[k])) for k in bad},
        "moved": int(len(moved)),
        "observations": int(len(kept)),
    }
    return Model.from_reconstruction(out), truth


def shipped_model(rec, max_error: float = 4.0):
    """A model as shipped (its own observations, no injection) with its own geometry as the
    truth: the points, the focal lengths and, as outliers, the observations whose radial
    residual under the model's own cameras exceeds ``max_error`` (its gross outliers)."""
    model = Model.from_reconstruction(rec)
    views, tracks = extract_arrays(model)
    problem = problem_from_model(model)
    X = np.array([rec.points3D[int(p)].xyz for p in tracks.point3D_ids]).reshape(-1, 3)
    r = radial_residuals(views.R, views.t[:, :2], X, problem.obs_cam, problem.obs_point,
                         problem.centred())  # fmt: skip
    bad = np.flatnonzero(~(r <= max_error))
    img, p2d = tracks.obs_image_ids, tracks.obs_point2D_idxs
    truth = {
        "X": {int(p): X[k] for k, p in enumerate(tracks.point3D_ids)},
        "focal": {int(i): float(rec.images[int(i)].camera.mean_focal_length())
                  for i in views.image_ids},
        "outliers": {(int(img[k]), int(p2d[k])) for k in bad},
        "moved": 0,
        "observations": int(problem.num_observations),
    }  # fmt: skip
    return model, truth


def synthetic_outlier_options(seed: int):
    """The synthetic outlier row's scene: 40 images, one RADIAL camera each, 1000 points (~16k
    observations)."""
    from radsfm.synthetic import SyntheticOptions

    return SyntheticOptions(num_images=40, num_points=1000, width=1600, height=1200,
                            focal=900.0, camera_model="RADIAL", noise_px=0.0,
                            shared_camera=False, seed=seed)  # fmt: skip


def evaluate_outliers(model, truth, method: str, seed: int, max_error: float = 4.0) -> dict:
    """The whole ``known_rotation_sfm`` (LP with outlier removal, upgrade, bundle adjustment)
    with ``outliers`` = method, measured against the truth of ``outlier_model``."""
    from radsfm.known_rotation import known_rotation_sfm

    cfg = KnownRotationConfig(max_error=max_error, outliers=method, plots=False)
    t0 = time.perf_counter()
    res = known_rotation_sfm(model, cfg)
    wall = time.perf_counter() - t0
    _, tracks = extract_arrays(model)
    keys = list(zip(tracks.obs_image_ids.tolist(), tracks.obs_point2D_idxs.tolist(), strict=True))
    is_bad = np.array([k in truth["outliers"] for k in keys])
    removed = np.zeros(len(keys), bool)
    removed[res.lp.outliers] = True
    # The observations the LP sees at all: points seen by >= min_views images (the others are
    # dropped before any LP, outlier or not).
    problem = problem_from_model(model)
    in_lp = np.zeros(len(keys), bool)
    pruned = prune_views(np.arange(len(keys)), problem.obs_cam, problem.obs_point, cfg.min_views)
    in_lp[pruned] = True
    lost = removed | res.lp.dropped_obs
    # Found: absent from the output model. An outlier the LP never saw (its point has too few
    # views) or dropped with its point counts only if no later stage (triangulation with the
    # full cameras, readmission within max_error) attached it again.
    out_rec = res.reconstruction
    attached_keys = {(int(el.image_id), int(el.point2D_idx))
                     for p in out_rec.points3D.values() for el in p.track.elements}  # fmt: skip
    attached = np.array([k in attached_keys for k in keys], bool)
    solved = np.flatnonzero(res.lp.point_solved)
    X_true = np.array([truth["X"][int(tracks.point3D_ids[k])] for k in solved]).reshape(-1, 3)
    reg = similarity_registration(res.lp.X[solved], X_true, seed=seed)
    # The points the radial views determine (degeneracy.determined_points), and the written ones.
    det = solved[res.point_determined[solved]] if res.point_determined is not None else solved
    X_det = np.array([truth["X"][int(tracks.point3D_ids[k])] for k in det]).reshape(-1, 3)
    radial = res.radial_points if res.radial_points is not None else res.lp.X
    # The threshold of every registration: 0.1 x the std of the truth of all solved points (a
    # subset's own std would make it stricter).
    std = float(np.mean(np.std(X_true, axis=0)))

    def register(est: np.ndarray, ref: np.ndarray):
        if len(ref) < 3:
            return None
        factor = 0.1 * std / max(float(np.mean(np.std(ref, axis=0))), 1e-300)
        return similarity_registration(est, ref, threshold_factor=factor, seed=seed)

    reg_det = register(radial[det], X_det)
    pts = res.reconstruction.points3D
    ids_w = sorted(pts.keys())
    reg_w = register(np.array([pts[p].xyz for p in ids_w]).reshape(-1, 3),
                     np.array([truth["X"][int(p)] for p in ids_w]).reshape(-1, 3))  # fmt: skip
    f_err = []
    for c in res.cameras:
        if c.get("upgraded"):
            f = c.get("f_after_ba", c.get("f"))
            f_err.append(abs(f - truth["focal"][c["image_id"]]) / truth["focal"][c["image_id"]])
    f_err_a = np.array(f_err) if f_err else np.full(1, np.nan)
    st = res.stats
    after = st.get("reprojection_error_after_ba_px", {})
    good = int((~is_bad).sum())
    return {
        "method": method,
        "observations": len(keys),
        "outliers_true": int(is_bad.sum()),
        "wall_s": wall,
        "lp_s": float(st["lp"]["lp_time"]),
        "lps": int(st["lp"]["num_lps"]),
        "outlier_lps": int(st["lp"]["outlier_lps"]),
        "recall": float((~attached[is_bad]).mean()) if is_bad.any() else float("nan"),
        "recall_lp": float(removed[is_bad].mean()) if is_bad.any() else float("nan"),
        "outliers_attached": int((attached & is_bad).sum()),
        "recall_removed_or_dropped": float(lost[is_bad].mean()) if is_bad.any() else float("nan"),
        "outliers_in_lp": int((is_bad & in_lp).sum()),
        "recall_in_lp": float(removed[is_bad & in_lp].mean()) if (is_bad & in_lp).any() else 1.0,
        "good_removed": int(removed[~is_bad].sum()),
        "good_removed_pct": 100.0 * float(removed[~is_bad].mean()),
        "good_dropped": int((res.lp.dropped_obs & ~is_bad).sum()),
        "linf_px": float(st["linf_radial_error_px"]),
        "points_registered_pct": 100.0 * reg.num_inliers / max(len(solved), 1),
        "points_determined_pct": 100.0 * len(det) / max(len(solved), 1),
        "points_registered_determined_pct": (
            100.0 * reg_det.num_inliers / len(det) if reg_det is not None else float("nan")
        ),
        "points_written": len(ids_w),
        "points_registered_written_pct": (
            100.0 * reg_w.num_inliers / len(ids_w) if reg_w is not None else float("nan")
        ),
        "rms_inliers": reg.rms_inliers,
        "cameras_upgraded": f"{st['upgraded_cameras']}/{len(res.cameras)}",
        "focal_rel_err_median": float(np.median(f_err_a)),
        "focal_rel_err_max": float(np.max(f_err_a)),
        "focal_within_10pct": f"{int(np.sum(f_err_a <= 0.1))}/{len(res.cameras)}",
        # The pinhole fallback with the input camera's focal length: here the true one.
        "input_focal_fallbacks": sum(
            c.get("fallback") == "pinhole_input_focal" for c in res.cameras
        ),
        "reproj_mean_px": float(after.get("mean", float("nan"))),
        "observations_kept": int(st["observations_written"]),
        "observations_kept_pct_of_good": 100.0 * st["observations_written"] / max(good, 1),
    }


def outliers_section(quick: bool, seed: int, data_root: Path = DATA_ROOT) -> list[dict]:
    """Ladybug (BAL, as converted by ``radsfm.datasets.bal``) + paper 002's distortion
    injection + 2% random outliers: duality against witness (duality only with quick), and the
    same scene without outliers as the reference of what the radial solution and the upgrade
    reach on this geometry at all; without quick also Ladybug as shipped, a synthetic 16k-
    observation scene and a video (Tears of Steel problem_02: 440 frames tracking 71 points)
    with the same injection and outliers."""
    from radsfm.datasets.bal import bal_model

    path = Path(data_root) / LADYBUG
    if not path.exists():
        return [{"dataset": LADYBUG, "skipped": f"{path} is absent"}]
    rec, _ = bal_model(path)
    rows = []
    clean, clean_truth = outlier_model(rec, seed, fraction=0.0)
    rows.append({"dataset": "BAL ladybug-49 + (18), no outliers",
                 **evaluate_outliers(clean, clean_truth, "duality", seed)})  # fmt: skip
    model, truth = outlier_model(rec, seed)
    methods = ("duality",) if quick else ("duality", "witness")
    rows += [{"dataset": "BAL ladybug-49 + (18) + 2% random",
              **evaluate_outliers(model, truth, m, seed)} for m in methods]  # fmt: skip
    if not quick:
        shipped, shipped_truth = shipped_model(rec)
        rows.append({"dataset": "BAL ladybug-49 as shipped (own outliers, own cameras)",
                     **evaluate_outliers(shipped, shipped_truth, "duality", seed)})  # fmt: skip
        from radsfm.synthetic import make_synthetic_model

        syn = make_synthetic_model(synthetic_outlier_options(seed))
        s_model, s_truth = outlier_model(syn.reconstruction, seed)
        rows.append({"dataset": f"synthetic {s_truth['observations']} obs + (18) + 2% random",
                     **evaluate_outliers(s_model, s_truth, "duality", seed)})  # fmt: skip
        video = Path(data_root) / REAL_MODELS[1]
        if video.exists():
            import pycolmap

            v_model, v_truth = outlier_model(pycolmap.Reconstruction(str(video)), seed)
            rows.append({"dataset": "Tears of Steel problem_02 (video) + (18) + 2% random",
                         **evaluate_outliers(v_model, v_truth, "duality", seed)})  # fmt: skip
        else:
            rows.append({"dataset": REAL_MODELS[1], "skipped": f"{video} is absent"})
    return rows


def run(
    quick: bool = False, seed: int = 0, console=None, data: str | Path | None = None
) -> dict[str, Any]:
    figures = {"table1": table1(quick, seed, data_root(data)), "scaling": scaling(quick, seed),
               "outliers": outliers_section(quick, seed, data_root(data)),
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
    print_scaling(figures["scaling"], console)
    print_outliers(figures.get("outliers", []), console)


# The outlier table in two parts (LP, then upgrade and bundle adjustment): (header, key, format).
OUTLIER_COLUMNS = (
    (
        ("method", "method", "{}"), ("wall s", "wall_s", "{:.1f}"), ("LP s", "lp_s", "{:.1f}"),
        ("LPs", "lps", "{}"), ("outlier LPs", "outlier_lps", "{}"),
        ("recall", "recall", "{:.3f}"), ("recall LP", "recall_lp", "{:.3f}"),
        ("recall in LP", "recall_in_lp", "{:.3f}"),
        ("good removed", "good_removed", "{}"), ("good %", "good_removed_pct", "{:.2f}"),
        ("L-inf px", "linf_px", "{:.3g}"), ("pts reg %", "points_registered_pct", "{:.1f}"),
        ("determined %", "points_determined_pct", "{:.1f}"),
        ("det reg %", "points_registered_determined_pct", "{:.1f}"),
    ),
    (
        ("method", "method", "{}"), ("upgraded", "cameras_upgraded", "{}"),
        ("f err med", "focal_rel_err_median", "{:.3g}"),
        ("f err max", "focal_rel_err_max", "{:.3g}"), ("f in 10%", "focal_within_10pct", "{}"),
        ("input-f", "input_focal_fallbacks", "{}"), ("reproj px", "reproj_mean_px", "{:.3g}"),
        ("obs kept", "observations_kept", "{}"),
        ("kept % good", "observations_kept_pct_of_good", "{:.1f}"),
        ("pts written", "points_written", "{}"),
        ("written reg %", "points_registered_written_pct", "{:.1f}"),
    ),
)  # fmt: skip


def print_outliers(rows: list[dict], console) -> None:
    from rich.table import Table

    titles = ("known-rotation with outliers: LP and outlier removal",
              "known-rotation with outliers: upgrade and bundle adjustment")  # fmt: skip
    for title, columns in zip(titles, OUTLIER_COLUMNS, strict=True):
        t = Table(title=title)
        t.add_column("dataset")
        for name, _, _ in columns:
            t.add_column(name)
        for r in rows:
            if "skipped" in r:
                t.add_row(r["dataset"], f"skipped: {r['skipped']}", *[""] * (len(columns) - 1))
                continue
            t.add_row(r["dataset"], *(fmt.format(r[key]) for _, key, fmt in columns))
        console.print(t)

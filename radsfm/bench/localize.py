"""`radsfm bench localize`: the radial absolute-pose solvers and LO-RANSAC against their peers.

1. Per-solver runtime, single thread, timed in a C++ loop (`_testing.bench_radial_solver`) on
   noise-free random minimal instances (normalised units, as in tests/test_radial_solvers.py):
   1D radial P5P and each upgrade, against the paper's Table 2 (paper 001, univariate column;
   the PEP column too where the paper recommends it). D(3,3) (8-point upgrade, solved as the
   PEP (14)) is exact when the recovered distortion function h matches the truth on [0, max |p|]
   (its six coefficients trade off between numerator and denominator, cf. tests).
2. Per-image localisation with unknown focal length and distortion: `_core.localize_radial`
   (LO-RANSAC over P5P + upgrade, LM) against `pycolmap.estimate_and_refine_absolute_pose`
   (COLMAP's P4Pf RANSAC with ``estimate_focal_length`` + refinement of the focal length and the
   extra params, camera of the model matching the data) on the same matches in the same process:
   500 and 7000 matches per image (``Sizes.matches``), 30% uniform outliers, 1 px noise,
   1920 x 1080 image, f in [1000, 1500] px and strong distortion of each model's type (~15-25% at
   the image corner; D(3,3): OpenCV's rational model, COLMAP FULL_OPENCV). Figures: median time,
   rotation error, relative focal error, the paper's Sec. 5.3 dense-grid distortion error
   (undistort an image grid with the true model, re-distort with the estimate -- for the
   undistortion models U the other way round, as in the paper), recall of the true inliers,
   success (returned a pose) and "correct" (rotation < 1 deg and focal within 2%) rates; for
   radsfm also the camera hypotheses generated and those scored on all the matches (the rest
   were rejected by the preemptive test of robust/lo_ransac.h).
3. The real fisheye chessboard (`/work/shared/data/ros-fisheye-chessboard/mono`, 24 photos): model
   from `radsfm.datasets.chessboard.chessboard_model` (OpenCV fisheye calibration as reference),
   `radsfm.localize.localize` per distortion model and auto, against COLMAP's way (unknown focal,
   SIMPLE_RADIAL / RADIAL); localised / 24 and agreement with the OpenCV calibration. Skipped, with
   the reason, without the data, OpenCV or that module.

Nothing here asserts on time: the figures are printed and returned (``--json`` writes them).

Long module: its sections (solver timings, minimal-solver accuracy, localisation against pycolmap,
the chessboard set, the report table) share one instance generator and one figure format, and are
only ever run together by ``radsfm bench localize``.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from radsfm import _core, _testing
from radsfm.datasets.root import data_root
from radsfm.geometry import rotation_angle_deg
from radsfm.synthetic.radial import (
    radial_instance,
    radial_instance_wide,
    random_rotation,
    rational_h,
)

# --- paper 001, Table 2 (microseconds; rows lambda, columns mu) -----------------------------------
# Univariate-polynomial solvers (Sec. 4.1.1) and polynomial-eigenvalue (PEP, Sec. 4.1.2) versions.
PAPER_UNIV_US = {
    "d10": 1.4, "d20": 5.3, "d30": 15.7, "d33": 64.0,
    "u10": 0.4, "u01": 0.2, "u02": 0.3, "u03": 0.4,
}  # fmt: skip
PAPER_PEP_US = {
    "d10": 3.8, "d20": 16.3, "d30": 49.0, "d33": 111.2,
    "u10": 0.3, "u01": 0.0, "u02": 0.0, "u03": 0.2,
}  # fmt: skip

# solver -> (paper name, kind, mu template, lambda template, minimal points); normalised units
SOLVERS: dict[str, tuple[str, str, list[float], list[float], int]] = {
    "p5p": ("1D radial P5P", "D", [-0.2, 0.05], [], 5),
    "u01": ("U(0,1)", "U", [], [-0.15], 3),
    "u10": ("U(1,0)", "U", [0.1], [], 3),
    "d10": ("D(1,0)", "D", [-0.2], [], 3),
    "d20": ("D(2,0)", "D", [-0.2, 0.05], [], 4),
    "d30": ("D(3,0)", "D", [-0.2, 0.05, -0.01], [], 5),
    "u02": ("U(0,2)", "U", [], [-0.15, 0.02], 4),
    "u03": ("U(0,3)", "U", [], [-0.15, 0.02, -0.005], 5),
    "d33": ("D(3,3)", "D", [-0.3, 0.08, -0.01], [0.2, 0.05, 0.01], 8),
}
# "exact": some returned solution within this error of the truth (D(3,3): 1e-4 on h, as in tests)
EXACT_TOL = {"d33": 1e-4}
IMPLEMENTED_SOLVERS = ("p5p", "u01", "u10", "d10", "d20", "d30", "u02", "u03", "d33")

# --- figure 2: the synthetic localisation problem -------------------------------------------------
WIDTH, HEIGHT = 1920, 1080
FOCAL_RANGE = (1000.0, 1500.0)
# Strong distortion of each model's type (scale-free convention of _core.localize_radial): about
# 15-25% radial displacement at the image corner for f = 1000 px. Scaled per image by U(0.8, 1.2).
TRUE_DISTORTION: dict[str, tuple[list[float], list[float]]] = {
    "D10": ([-0.10], []),
    "D20": ([-0.12, 0.01], []),
    "D30": ([-0.12, 0.01, -0.0005], []),
    "U01": ([], [-0.18]),
    "U10": ([0.15], []),
    "U02": ([], [-0.15, 0.01]),
    "U03": ([], [-0.15, 0.01, -0.001]),
    # OpenCV's rational model k1..k3 / k4..k6 (monotone over the image for f >= 1000 px)
    "D33": ([-0.05, 0.01, -0.0005], [0.1, 0.01, 0.0005]),
}
# The COLMAP camera model given to pycolmap for each kind of data ("exact" when it contains the
# true model; U(1,0), U(0,2), U(0,3) have no COLMAP counterpart: the closest, the division model).
COLMAP_MODEL: dict[str, tuple[str, bool]] = {
    "D10": ("SIMPLE_RADIAL", True),
    "D20": ("RADIAL", True),
    "D30": ("FULL_OPENCV", True),
    "U01": ("SIMPLE_DIVISION", True),
    "U10": ("SIMPLE_DIVISION", False),
    "U02": ("SIMPLE_DIVISION", False),
    "U03": ("SIMPLE_DIVISION", False),
    "D33": ("FULL_OPENCV", True),
}
# RANSAC settings shared by both estimators (ours: localize_radial's defaults).
MAX_ERROR_PX = 12.0
MIN_ITERATIONS = 100
MAX_ITERATIONS = 10000
CONFIDENCE = 0.9999
# "correct" localisation
CORRECT_ROT_DEG = 1.0
CORRECT_FOCAL_REL = 0.02

# The real fisheye chessboard set, below the data root (radsfm.datasets.root.data_root).
CHESSBOARD_SET = Path("ros-fisheye-chessboard/mono")
CHESSBOARD_PATTERN = (8, 6)
# COLMAP mapper's registration test (IncrementalMapper::Options defaults)
COLMAP_MIN_INLIERS = 30
COLMAP_MIN_INLIER_RATIO = 0.25
# agreement with the OpenCV fisheye calibration of the chessboard set
CHESSBOARD_ROT_DEG = 2.0
CHESSBOARD_FOCAL_REL = 0.10


@dataclass(frozen=True)
class Sizes:
    """Problem sizes (``run(sizes_override={...})`` replaces fields, e.g. for a smoke test)."""

    solver_instances: int = 50  # random instances per solver
    solver_iterations: int = 2000  # calls per instance in the C++ timing loop
    images_per_model: int = 50
    # matches per image: one localisation table per entry (an int: one size)
    matches: int | tuple[int, ...] = (500, 7000)
    outlier_ratio: float = 0.3
    noise_px: float = 1.0
    models: tuple[str, ...] = ("D10", "D20", "D30", "U01", "U10", "U02", "U03", "D33")
    grid: tuple[int, int] = (64, 36)  # dense distortion grid over the image
    colmap: bool = True  # run pycolmap on the same matches
    chessboard: bool = True


FULL = Sizes()
QUICK = Sizes(solver_instances=10, solver_iterations=500, images_per_model=5)


def match_counts(sizes: Sizes) -> tuple[int, ...]:
    """The matches-per-image sizes of the localisation tables."""
    m = sizes.matches
    return (int(m),) if isinstance(m, int | np.integer) else tuple(int(v) for v in m)


# --- small helpers --------------------------------------------------------------------------------


_rand_rot = random_rotation
_h = rational_h


rotation_error_deg = rotation_angle_deg


def _median(v) -> float | None:
    v = [float(a) for a in v if a is not None and np.isfinite(a)]
    return float(np.median(v)) if v else None


def _undistort_px(x, f, mu, lam, code, pp) -> tuple[np.ndarray, np.ndarray]:
    """Pixels -> pinhole rays (p, 1) through a rational model; invalid rows are NaN."""
    d = np.asarray(x, float) - pp
    r = np.linalg.norm(d, axis=1) / f
    ru, ok = _core.undistort_radius(np.ascontiguousarray(r), list(mu), list(lam), code)
    ru = np.asarray(ru, float)
    s = np.divide(ru, r, out=np.ones_like(r), where=r > 0)
    p = d / f * s[:, None]
    ok = np.asarray(ok, bool) & np.all(np.isfinite(p), axis=1)
    rays = np.column_stack([p, np.ones(len(p))])
    rays[~ok] = np.nan
    return rays, ok


def _distort_rays(rays, f, mu, lam, code, pp) -> np.ndarray:
    """Rays (N,3) in the camera frame -> pixels through a rational model (NaN where invalid)."""
    from radsfm.rational import project

    rays = np.nan_to_num(np.asarray(rays, float), nan=0.0)  # NaN rows give (0,0,0): invalid
    uv, _ = project(rays, np.eye(3), np.zeros(3), f, mu, lam, code, pp)
    return uv


# --- 1. solver runtime ----------------------------------------------------------------------------


def _solver_instance(rng, name: str):
    """Noise-free minimal instance in normalised units: x (n,2), X (n,3), R, t, f, mu, lambda."""
    _, kind, mu, lam, n = SOLVERS[name]
    if name == "d33":  # wide angle, as in tests/test_radial_solvers.py
        x, X, R, t, f = radial_instance_wide(rng, n, mu, lam)
    else:
        x, X, R, t, f = radial_instance(rng, n, kind, mu, lam)
    return np.ascontiguousarray(x), np.ascontiguousarray(X), R, t, f, mu, lam


def _solution_error(name: str, x, X, R, t, f, mu, lam) -> float:
    """Smallest error over the returned solutions (pose, f, distortion), inf if none."""
    if name == "p5p":
        sols = _core.p5p_radial_1d(x, X)
        errs = [
            np.linalg.norm(s["R"] - R) + np.linalg.norm(s["t"] - t[:2]) / np.linalg.norm(t[:2])
            for s in sols
        ]
    else:
        sols = _core.radial_upgrade(name, x, X, R, np.ascontiguousarray(t[:2]))
        errs = []
        for s in sols:
            e = [np.linalg.norm(s["R"] - R) + np.linalg.norm(s["t"] - t) / np.linalg.norm(t)]
            e.append(abs(s["f"] - f) / f)
            if name == "d33":  # the distortion function, not its (trading-off) coefficients
                p = (X @ R.T + t)[:, :2] / (X @ R.T + t)[:, 2:]
                rr = np.linspace(0.0, float(np.max(np.linalg.norm(p, axis=1))), 50)
                e.append(float(np.max(np.abs(_h(rr, s["mu"], s["lambda"]) - _h(rr, mu, lam)))))
            else:
                e += list(np.abs(np.asarray(s["mu"]) - mu)) + list(
                    np.abs(np.asarray(s["lambda"]) - lam)
                )
            errs.append(max(e))
    return float(min(errs)) if errs else math.inf


def solver_timings(seed: int, sizes: Sizes) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, name in enumerate(SOLVERS):
        paper_name, _, _, _, n = SOLVERS[name]
        row: dict[str, Any] = {
            "paper_name": paper_name,
            "minimal_points": n,
            "paper_univariate_us": PAPER_UNIV_US.get(name),
            "paper_pep_us": PAPER_PEP_US.get(name),
        }
        if name not in IMPLEMENTED_SOLVERS:
            row.update(implemented=False, us_median=None, us_min=None, solutions_per_call=None,
                       exact_fraction=None)  # fmt: skip
            out[name] = row
            continue
        rng = np.random.default_rng(seed * 7919 + 101 * k)
        us, sols, exact = [], [], []
        for _ in range(sizes.solver_instances):
            x, X, R, t, f, mu, lam = _solver_instance(rng, name)
            sec, sink = _testing.bench_radial_solver(
                name, x, X, R, np.ascontiguousarray(t), sizes.solver_iterations
            )
            us.append(1e6 * sec)
            sols.append(sink / max(sizes.solver_iterations, 1))
            exact.append(_solution_error(name, x, X, R, t, f, mu, lam) < EXACT_TOL.get(name, 1e-6))
        row.update(
            implemented=True,
            instances=sizes.solver_instances,
            iterations=sizes.solver_iterations,
            us_median=float(np.median(us)),
            us_min=float(np.min(us)),
            solutions_per_call=float(np.mean(sols)),
            exact_fraction=float(np.mean(exact)),
        )
        paper = PAPER_UNIV_US.get(name)
        row["ratio_to_paper_univariate"] = row["us_median"] / paper if paper else None
        out[name] = row
    return out


# --- 2. per-image localisation against pycolmap ---------------------------------------------------


@dataclass
class Scene:
    code: str
    f: float
    mu: list[float]
    lam: list[float]
    pp: np.ndarray
    R: np.ndarray
    t: np.ndarray
    x: np.ndarray  # (N,2) measured pixels (noise, outliers)
    X: np.ndarray  # (N,3) world points
    inlier: np.ndarray  # (N,) true inliers
    grid: np.ndarray  # (M,2) dense image grid, valid under the true model


def _image_grid(nx: int, ny: int) -> np.ndarray:
    gx, gy = np.meshgrid(np.linspace(0.5, WIDTH - 0.5, nx), np.linspace(0.5, HEIGHT - 0.5, ny))
    return np.column_stack([gx.ravel(), gy.ravel()])


def make_scene(
    rng: np.random.Generator, code: str, sizes: Sizes, matches: int | None = None
) -> Scene:
    """A seeded scene of `matches` (default: the first of sizes.matches) 2D-3D matches."""
    grid = _image_grid(*sizes.grid)
    for _ in range(100):
        f = float(rng.uniform(*FOCAL_RANGE))
        s = float(rng.uniform(0.8, 1.2))
        mu = [s * v for v in TRUE_DISTORTION[code][0]]
        lam = [s * v for v in TRUE_DISTORTION[code][1]]
        pp = np.array([WIDTH / 2, HEIGHT / 2]) + rng.uniform(-20, 20, size=2)
        # the true model must be invertible over the whole image (the grid of the error measure)
        rays, ok = _undistort_px(grid, f, mu, lam, code, pp)
        if not ok.all():
            continue
        back = _distort_rays(rays, f, mu, lam, code, pp)
        if np.nanmax(np.linalg.norm(back - grid, axis=1)) < 1e-6:
            break
    else:  # pragma: no cover - the templates above are invertible over the image
        raise RuntimeError(f"no invertible {code} camera found")
    n = int(matches if matches is not None else match_counts(sizes)[0])
    x_true = rng.uniform([0, 0], [WIDTH, HEIGHT], size=(n, 2))
    rays, ok = _undistort_px(x_true, f, mu, lam, code, pp)
    assert ok.all()
    z = rng.uniform(4.0, 12.0, size=n)
    Xc = rays * z[:, None]
    R = _rand_rot(rng)
    t = rng.normal(size=3)
    X = (Xc - t) @ R  # R^T (Xc - t)
    x = x_true + rng.normal(size=x_true.shape) * sizes.noise_px
    n_out = int(round(sizes.outlier_ratio * n))
    idx = rng.permutation(n)[:n_out]
    x[idx] = rng.uniform([0, 0], [WIDTH, HEIGHT], size=(n_out, 2))
    inlier = np.ones(n, bool)
    inlier[idx] = False
    return Scene(code, f, mu, lam, pp, R, t, np.ascontiguousarray(x), np.ascontiguousarray(X),
                 inlier, grid)  # fmt: skip


def grid_error_ours(sc: Scene, f, mu, lam) -> float:
    """Paper Sec. 5.3: D data: undistort the grid with the truth, re-distort with the estimate;
    U data (undistortion models): undistort with the estimate, re-distort with the truth.
    Median px."""
    if sc.code[0] == "D":
        rays, _ = _undistort_px(sc.grid, sc.f, sc.mu, sc.lam, sc.code, sc.pp)
        uv = _distort_rays(rays, f, mu, lam, sc.code, sc.pp)
    else:
        rays, _ = _undistort_px(sc.grid, f, mu, lam, sc.code, sc.pp)
        uv = _distort_rays(rays, sc.f, sc.mu, sc.lam, sc.code, sc.pp)
    e = np.linalg.norm(uv - sc.grid, axis=1)
    return float(np.median(np.where(np.isfinite(e), e, np.inf)))


def grid_error_colmap(sc: Scene, cam) -> float:
    """The same measure, in the same direction as for our estimate, with a pycolmap camera."""
    if sc.code[0] == "D":
        rays, _ = _undistort_px(sc.grid, sc.f, sc.mu, sc.lam, sc.code, sc.pp)
        uv = np.array(cam.img_from_cam(np.nan_to_num(rays, nan=0.0)), float).reshape(-1, 2)
        uv[~np.isfinite(rays).all(axis=1)] = np.nan
    else:
        p = np.array(cam.cam_from_img(sc.grid), float).reshape(-1, 2)
        rays = np.column_stack([p, np.ones(len(p))])
        uv = _distort_rays(rays, sc.f, sc.mu, sc.lam, sc.code, sc.pp)
    e = np.linalg.norm(uv - sc.grid, axis=1)
    return float(np.median(np.where(np.isfinite(e), e, np.inf)))


def _recall(mask, truth) -> float:
    mask = np.asarray(mask, bool).reshape(-1)
    return float((mask & truth).sum() / max(truth.sum(), 1))


def run_ours(sc: Scene, seed: int) -> dict[str, Any]:
    scale = 0.5 * math.hypot(WIDTH, HEIGHT)
    t0 = time.perf_counter()
    r = _core.localize_radial(
        sc.x,
        sc.X,
        sc.pp,
        scale,
        sc.code,
        max_error=MAX_ERROR_PX,
        min_iterations=MIN_ITERATIONS,
        max_iterations=MAX_ITERATIONS,
        confidence=CONFIDENCE,
        seed=seed,
    )
    dt = time.perf_counter() - t0
    out: dict[str, Any] = {"time_s": dt, "success": bool(r["success"])}
    if not r["success"]:
        return out
    out.update(
        rotation_error_deg=rotation_error_deg(r["R"], sc.R),
        focal_error_rel=abs(float(r["f"]) - sc.f) / sc.f,
        grid_error_px=grid_error_ours(sc, float(r["f"]), r["mu"], r["lambda"]),
        inlier_recall=_recall(r["inliers"], sc.inlier),
        num_inliers=int(r["num_inliers"]),
        iterations=int(r["iterations"]),
        poses=int(r["poses"]),
        hypotheses=int(r["models_evaluated"]),
        hypotheses_scored_full=int(r["hypotheses_scored_full"]),
    )
    return out


def colmap_camera(sc: Scene):
    """pycolmap camera of the model matching the data, a rough initial focal length (COLMAP's
    default guess without EXIF, 1.2 max(width, height)), zero distortion, the true principal
    point."""
    import pycolmap

    name, _ = COLMAP_MODEL[sc.code]
    cam = pycolmap.Camera.create_from_model_name(0, name, 1.2 * max(WIDTH, HEIGHT), WIDTH, HEIGHT)
    p = np.array(cam.params, float)
    p[list(cam.principal_point_idxs())] = sc.pp
    cam.params = p
    return cam


def colmap_options(seed: int):
    import pycolmap

    est = pycolmap.AbsolutePoseEstimationOptions()
    est.estimate_focal_length = True
    est.ransac.max_error = MAX_ERROR_PX
    est.ransac.min_num_trials = MIN_ITERATIONS
    est.ransac.max_num_trials = MAX_ITERATIONS
    est.ransac.confidence = CONFIDENCE
    est.ransac.random_seed = int(seed)
    est.ransac.num_threads = 1
    ref = pycolmap.AbsolutePoseRefinementOptions()
    ref.refine_focal_length = True
    ref.refine_extra_params = True
    return est, ref


def run_colmap(sc: Scene, seed: int) -> dict[str, Any]:
    import pycolmap

    cam = colmap_camera(sc)
    est, ref = colmap_options(seed)
    t0 = time.perf_counter()
    r = pycolmap.estimate_and_refine_absolute_pose(sc.x, sc.X, cam, est, ref)
    dt = time.perf_counter() - t0
    out: dict[str, Any] = {"time_s": dt, "success": r is not None}
    if r is None:
        return out
    R = r["cam_from_world"].rotation.matrix()
    f = float(np.mean([cam.params[i] for i in cam.focal_length_idxs()]))  # refined in place
    out.update(
        rotation_error_deg=rotation_error_deg(R, sc.R),
        focal_error_rel=abs(f - sc.f) / sc.f,
        grid_error_px=grid_error_colmap(sc, cam),
        inlier_recall=_recall(r["inlier_mask"], sc.inlier),
        num_inliers=int(r["num_inliers"]),
    )
    return out


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in runs if r["success"]]
    correct = [
        r
        for r in ok
        if r["rotation_error_deg"] < CORRECT_ROT_DEG and r["focal_error_rel"] < CORRECT_FOCAL_REL
    ]
    return {
        "images": len(runs),
        "success_rate": len(ok) / max(len(runs), 1),
        "correct_rate": len(correct) / max(len(runs), 1),
        "median_time_s": _median(r["time_s"] for r in runs),
        # accuracies over the images where a pose was returned
        "median_rotation_error_deg": _median(r["rotation_error_deg"] for r in ok),
        "median_focal_error_rel": _median(r["focal_error_rel"] for r in ok),
        "median_grid_error_px": _median(r["grid_error_px"] for r in ok),
        "median_inlier_recall": _median(r["inlier_recall"] for r in ok),
        # radsfm only: RANSAC iterations, 1D radial poses, camera hypotheses (upgrade solutions
        # of the poses that passed the radial checks), those scored on all the matches
        "median_ransac_iterations": _median(r.get("iterations") for r in ok),
        "median_poses": _median(r.get("poses") for r in ok),
        "median_hypotheses": _median(r.get("hypotheses") for r in ok),
        "median_hypotheses_scored_full": _median(r.get("hypotheses_scored_full") for r in ok),
    }


def localisation(seed: int, sizes: Sizes, matches: int | None = None) -> dict[str, Any]:
    """Per model: radsfm and pycolmap on the same scenes of `matches` (default: the first of
    sizes.matches) matches each."""
    n = int(matches if matches is not None else match_counts(sizes)[0])
    out: dict[str, Any] = {}
    for k, code in enumerate(sizes.models):
        rng = np.random.default_rng((seed, 17 * k + 5, n))
        ours, colmap = [], []
        for i in range(sizes.images_per_model):
            sc = make_scene(rng, code, sizes, n)
            s = seed * 100_000 + 1000 * k + i
            ours.append(run_ours(sc, s))
            if sizes.colmap:
                colmap.append(run_colmap(sc, s))
        row: dict[str, Any] = {"radsfm": _summary(ours)}
        if sizes.colmap:
            row["colmap"] = _summary(colmap)
            row["colmap_camera_model"], row["colmap_model_exact"] = COLMAP_MODEL[code]
            to, tc = row["radsfm"]["median_time_s"], row["colmap"]["median_time_s"]
            row["speedup_colmap_over_radsfm"] = tc / to if to and tc else None
        out[code] = row
    return out


# --- 3. the real fisheye chessboard ---------------------------------------------------------------


def _skip(reason: str) -> dict[str, Any]:
    return {"skipped": True, "reason": reason}


def chessboard(seed: int, data: str | Path | None = None) -> dict[str, Any]:
    chessboard_dir = data_root(data) / CHESSBOARD_SET
    if not chessboard_dir.is_dir():
        return _skip(f"{chessboard_dir} is absent (--data DIR)")
    try:
        import cv2  # noqa: F401
    except ImportError:
        return _skip("OpenCV (cv2) is not installed")
    try:
        from radsfm.datasets.chessboard import chessboard_model
    except ImportError as e:
        return _skip(f"radsfm.datasets.chessboard is not available ({e})")
    import pycolmap

    from radsfm.config import LocalizeConfig
    from radsfm.io.colmap import Model
    from radsfm.localize import localize
    from radsfm.rational import IMPLEMENTED, paper_name

    try:
        rec, info = chessboard_model(chessboard_dir, pattern=CHESSBOARD_PATTERN)
    except Exception as e:  # the dataset module is another engineer's work in progress
        return _skip(f"chessboard_model failed: {type(e).__name__}: {e}")
    ref_cam = rec.cameras[int(next(iter(rec.images.values())).camera_id)]
    ref_f = float(np.mean([ref_cam.params[i] for i in ref_cam.focal_length_idxs()]))
    ref_R = {int(i): im.cam_from_world().rotation.matrix() for i, im in rec.images.items()}
    total = len(rec.images)
    out: dict[str, Any] = {
        "skipped": False,
        "images": total,
        "reference": f"OpenCV {info.get('opencv_model', 'calibration')}, "
        f"RMS {info.get('opencv_rms_px', float('nan')):.2f} px",
        "reference_focal_px": ref_f,
        "radsfm": {},
        "colmap": {},
    }
    model = Model.from_reconstruction(rec)
    for d in ["auto"] + [paper_name(c) for c in IMPLEMENTED]:
        cfg = LocalizeConfig(distortion=d, seed=seed, threads=1, plots=False)
        t0 = time.perf_counter()
        res = localize(model, cfg)
        wall = time.perf_counter() - t0
        rot, foc, agree = [], [], 0
        for r in res.stats["images"]:
            if not r["localized"]:
                continue
            e_r = rotation_error_deg(np.array(r["cam_from_world"]["R"]), ref_R[int(r["image_id"])])
            e_f = abs(float(r["f"]) - ref_f) / ref_f
            rot.append(e_r)
            foc.append(e_f)
            agree += int(e_r < CHESSBOARD_ROT_DEG and e_f < CHESSBOARD_FOCAL_REL)
        out["radsfm"][d] = {
            "localized": int(res.stats["images_localized"]),
            "agree_with_reference": agree,
            "median_rotation_error_deg": _median(rot),
            "median_focal_error_rel": _median(foc),
            "median_time_s": _median(r.get("time_s") for r in res.stats["images"]),
            "wall_s": wall,
            "distortion_chosen": res.stats["distortion_chosen"],
            "failed_by_reason": res.stats["images_failed_by_reason"],
        }
    # COLMAP's way for an unknown focal length (the mapper sets estimate_focal_length without a
    # focal prior), and, as a control, the rough guess taken as a prior (RANSAC with that fixed
    # focal, then refined with the extra params).
    for name, estimate_focal in (("SIMPLE_RADIAL", True), ("RADIAL", True), ("RADIAL", False)):
        returned = registered = agree = 0
        rot, foc, times = [], [], []
        for k, (iid, im) in enumerate(sorted(rec.images.items())):
            obs = [p for p in im.points2D if p.has_point3D()]
            x = np.array([p.xy for p in obs], float)
            X = np.array([rec.points3D[p.point3D_id].xyz for p in obs], float)
            cam = pycolmap.Camera.create_from_model_name(
                0, name, 1.2 * max(ref_cam.width, ref_cam.height), ref_cam.width, ref_cam.height
            )
            p = np.array(cam.params, float)
            p[list(cam.principal_point_idxs())] = [ref_cam.principal_point_x,
                                                   ref_cam.principal_point_y]  # fmt: skip
            cam.params = p
            est, ref = colmap_options(seed * 1000 + k)
            est.estimate_focal_length = estimate_focal
            t0 = time.perf_counter()
            r = pycolmap.estimate_and_refine_absolute_pose(x, X, cam, est, ref)
            times.append(time.perf_counter() - t0)
            if r is None:
                continue
            returned += 1
            f = float(cam.params[0])
            e_r = rotation_error_deg(r["cam_from_world"].rotation.matrix(), ref_R[int(iid)])
            e_f = abs(f - ref_f) / ref_f
            rot.append(e_r)
            foc.append(e_f)
            ok = (
                r["num_inliers"] >= COLMAP_MIN_INLIERS
                and r["num_inliers"] >= COLMAP_MIN_INLIER_RATIO * len(x)
                and not cam.has_bogus_params(0.1, 10.0, 1.0)
            )
            registered += int(ok)
            agree += int(ok and e_r < CHESSBOARD_ROT_DEG and e_f < CHESSBOARD_FOCAL_REL)
        key = name if estimate_focal else f"{name}, prior f"
        out["colmap"][key] = {
            "camera_model": name,
            "estimate_focal_length": estimate_focal,
            "initial_focal_px": float(1.2 * max(ref_cam.width, ref_cam.height)),
            "returned": returned,
            "registered": registered,
            "agree_with_reference": agree,
            "median_rotation_error_deg": _median(rot),
            "median_focal_error_rel": _median(foc),
            "median_time_s": _median(times),
        }
    return out


# --- figures --------------------------------------------------------------------------------------


def _fmt(v, spec: str = ".2f", scale: float = 1.0, suffix: str = "") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not np.isfinite(v):
        return "inf"
    return f"{v * scale:{spec}}{suffix}"


def _pair(a, b, spec=".2f", scale=1.0, suffix="") -> str:
    return f"{_fmt(a, spec, scale, suffix)} / {_fmt(b, spec, scale, suffix)}"


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def run(
    quick: bool = False,
    seed: int = 0,
    console=None,
    sizes_override: dict[str, Any] | None = None,
    data: str | Path | None = None,
) -> dict[str, Any]:
    from rich.table import Table

    def show(t):
        if console is not None:
            console.print(t)

    sizes = replace(QUICK if quick else FULL, **(sizes_override or {}))
    figures: dict[str, Any] = {"seed": seed, "quick": quick, "sizes": asdict(sizes)}

    # 1. solvers
    figures["solvers"] = solver_timings(seed, sizes)
    t = Table(
        title=f"radial absolute-pose solvers, single thread, noise-free minimal samples "
        f"({sizes.solver_instances} instances x {sizes.solver_iterations} calls; paper 001 Table 2)"
    )
    for c in ("solver", "points", "us/call (median)", "solutions/call", "exact", "paper univ. (us)",
              "paper PEP (us)", "ours / paper univ."):  # fmt: skip
        t.add_column(c, justify="right")
    for v in figures["solvers"].values():
        t.add_row(
            v["paper_name"],
            str(v["minimal_points"]),
            _fmt(v["us_median"], ".2f"),
            _fmt(v["solutions_per_call"], ".2f"),
            _fmt(v["exact_fraction"], ".0f", 100, "%"),
            _fmt(v["paper_univariate_us"], ".1f"),
            _fmt(v["paper_pep_us"], ".1f"),
            _fmt(v.get("ratio_to_paper_univariate"), ".2f", 1, "x"),
        )
    show(t)

    # 2. per-image LO-RANSAC localisation vs pycolmap, one table per number of matches
    from radsfm.rational import paper_name

    by_matches: dict[str, Any] = {}
    for n in match_counts(sizes):
        loc = by_matches[str(n)] = localisation(seed, sizes, n)
        t = Table(
            title=f"per-image localisation, {n} matches, {100 * sizes.outlier_ratio:g}% "
            f"outliers, {sizes.noise_px:g} px noise, {WIDTH}x{HEIGHT}, f {FOCAL_RANGE[0]:g}-"
            f"{FOCAL_RANGE[1]:g} px, {sizes.images_per_model} images/model: radsfm / "
            "pycolmap.estimate_and_refine_absolute_pose (same matches, threshold "
            f"{MAX_ERROR_PX:g} px, {MIN_ITERATIONS}-{MAX_ITERATIONS} iterations, "
            f"confidence {CONFIDENCE})"
        )
        for c in ("data", "method", "time (ms)", "COLMAP / ours", "rot. err (deg)", "focal err",
                  "grid err (px)", "inlier recall", "success", "correct",
                  "poses / cams / full"):  # fmt: skip
            t.add_column(c, justify="right", no_wrap=c == "method")
        for code, v in loc.items():
            rows = [("radsfm", v["radsfm"], "")]
            if "colmap" in v:
                cam = v["colmap_camera_model"] + ("" if v["colmap_model_exact"] else " (approx.)")
                rows.append(("COLMAP " + cam, v["colmap"],
                             _fmt(v.get("speedup_colmap_over_radsfm"), ".1f", 1, "x")))  # fmt: skip
            for j, (method, a, ratio) in enumerate(rows):
                hyp = ""
                if a.get("median_hypotheses") is not None:
                    hyp = " / ".join(
                        _fmt(a[k], ".0f")
                        for k in (
                            "median_poses",
                            "median_hypotheses",
                            "median_hypotheses_scored_full",
                        )
                    )
                t.add_row(
                    paper_name(code) if j == 0 else "",
                    method,
                    _fmt(a["median_time_s"], ".2f", 1e3),
                    ratio,
                    _fmt(a["median_rotation_error_deg"], ".3f"),
                    _fmt(a["median_focal_error_rel"], ".2f", 100, "%"),
                    _fmt(a["median_grid_error_px"], ".2f"),
                    _fmt(a["median_inlier_recall"], ".1f", 100, "%"),
                    _fmt(a["success_rate"], ".0f", 100, "%"),
                    _fmt(a["correct_rate"], ".0f", 100, "%"),
                    hyp,
                    end_section=j == len(rows) - 1,
                )
        show(t)
    # the first size under "localization" (as with one size), every size by its match count
    figures["localization"] = next(iter(by_matches.values()))
    figures["localization_by_matches"] = by_matches
    if console is not None:
        console.print(
            f"  correct: rotation < {CORRECT_ROT_DEG:g} deg and focal within "
            f"{100 * CORRECT_FOCAL_REL:g}%; accuracies are medians over the images with a pose; "
            "grid err: paper 001 Sec. 5.3 (median over a "
            f"{sizes.grid[0]}x{sizes.grid[1]} image grid); poses / cams / full (radsfm, median "
            "per image): 1D radial P5P poses, camera hypotheses upgraded from the poses that "
            "passed the radial checks, hypotheses scored on all the matches (the others "
            "rejected by the preemptive test on a subset)"
        )

    # 3. real fisheye chessboard
    if sizes.chessboard:
        figures["chessboard"] = chessboard(seed, data)
    else:
        figures["chessboard"] = _skip("disabled (sizes.chessboard = False)")
    cb = figures["chessboard"]
    if cb["skipped"]:
        if console is not None:
            console.print(f"[bold]fisheye chessboard:[/bold] skipped: {cb['reason']}")
    else:
        n = cb["images"]
        t = Table(
            title=f"real fisheye chessboard ({n} photos, 8x6 corners; reference {cb['reference']}, "
            f"f = {cb['reference_focal_px']:.1f} px): localised / {n}"
        )
        for c in ("method", "localised", "agrees with ref.", "rot. err (deg)", "focal err",
                  "time (ms)", "note"):  # fmt: skip
            t.add_column(c, justify="right", no_wrap=c == "method")
        auto_chosen: dict[str, int] = {}
        for d, v in cb["radsfm"].items():
            extra = v["failed_by_reason"]
            t.add_row(
                f"radsfm {d}",
                f"{v['localized']}/{n}",
                f"{v['agree_with_reference']}/{n}",
                _fmt(v["median_rotation_error_deg"], ".2f"),
                _fmt(v["median_focal_error_rel"], ".1f", 100, "%"),
                _fmt(v["median_time_s"], ".2f", 1e3),
                ", ".join(f"{k} {c}" for k, c in extra.items()) if extra else "",
            )
            if d == "auto":
                auto_chosen = v["distortion_chosen"]
        for name, v in cb["colmap"].items():
            t.add_row(
                f"COLMAP {name}",
                f"{v['registered']}/{n}",
                f"{v['agree_with_reference']}/{n}",
                _fmt(v["median_rotation_error_deg"], ".2f"),
                _fmt(v["median_focal_error_rel"], ".1f", 100, "%"),
                _fmt(v["median_time_s"], ".2f", 1e3),
                (
                    "unknown f"
                    if v["estimate_focal_length"]
                    else f"RANSAC with f = {v['initial_focal_px']:g}, then refined"
                )
                + f"; pose returned {v['returned']}/{n}",
            )
        show(t)
        if console is not None:
            console.print(
                "  auto chose: " + ", ".join(f"{k} {c}" for k, c in sorted(auto_chosen.items()))
            )
            console.print(
                f"  agrees: rotation within {CHESSBOARD_ROT_DEG:g} deg and focal within "
                f"{100 * CHESSBOARD_FOCAL_REL:g}% of the OpenCV fisheye calibration; COLMAP "
                f"localised = registration test of its mapper (>= {COLMAP_MIN_INLIERS} inliers, "
                f">= {100 * COLMAP_MIN_INLIER_RATIO:g}%, no bogus camera params)"
            )
    return _jsonable(figures)

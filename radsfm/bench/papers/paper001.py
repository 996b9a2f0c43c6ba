"""Paper 001 (Larsson, Sattler, Kukelova, Pollefeys, *Revisiting Radial Distortion Absolute Pose*,
ICCV 2019), Sec. 5.2 and Tables 4-5, on real chessboard photos.

Reference ("ground truth"): an OpenCV calibration of all photos of the set
(``radsfm.datasets.chessboard.chessboard_model``): OPENCV_FISHEYE for the ROS fisheye mono set,
FULL_OPENCV (k1 k2 p1 p2 k3) for the OpenCV left camera; its per-photo cam_from_board poses.

* **Table 4 protocol (reference poses except t3)**: per photo and model, ``samples`` random
  minimal samples of N = 2 + n_mu + n_lambda corners; the upgrade solver
  (``_core.radial_upgrade``) gets the reference rotation and (t1, t2) and returns t3, f and the
  distortion; of its solutions the one with the largest consensus set over the photo's corners
  (< 10 px) is kept; *failure*: no solution with the sample in front of the camera.
* **Table 5 protocol (estimated poses)**: ``radsfm.localize.localize_image`` with the distortion
  model forced (LO-RANSAC over 1D radial P5P + upgrade, then LM; threshold 10 px); *failure*: the
  photo is not localised. (The paper scores minimal samples here too; ours is the library's full
  estimator, one result per photo.)

Figures per model (medians over instances, as the paper): camera position error (mm, square size
in ``common.SQUARE_MM``), relative focal error against the reference mean focal length, inliers
(% of the photo's corners within 10 px), failures (%), and the mean over instances of

* *Dist. inliers* (the paper's Tables 4-5 measure, Fig. 4): a dense grid (~8000 points) on the
  board plane, one square beyond the outer corners, projected with the reference pose and
  calibration (the true pixels) and with the estimate; % within the threshold;
* *image-grid inliers* (the Sec. 5.3 measure, pose-free): a pixel grid over the calibrated part of
  the image (radius <= the largest corner radius of the set), undistorted with the reference and
  re-distorted with the estimate (for the undistortion models U the other way round); % within
  the threshold.

Both are given at the paper's 10 px and at 2 px (our images are ~800 px wide, the paper's GoPro
photos several times larger, so 10 px is lenient here).

Long module: one paper's reproduction (its tables and figures, one section each) on the shared real
data; a benchmark, outside the library's hot paths.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from radsfm import _core
from radsfm.bench.papers.common import (
    OPENCV_STEREO,
    ROS_FISHEYE,
    SQUARE_MM,
    BoardView,
    Context,
    SectionResult,
    Table,
    board_views,
    calibrated_board,
    fmt,
    jsonable,
    plt,
    run_sets,
)
from radsfm.config import LocalizeConfig
from radsfm.localize import localize_image
from radsfm.rational import project

MODELS = ("U01", "U10", "D20", "D30", "D33")
MODEL_NAMES = {"U01": "U(0,1)", "U10": "U(1,0)", "D20": "D(2,0)", "D30": "D(3,0)", "D33": "D(3,3)"}
MINIMAL = {"U01": 3, "U10": 3, "D20": 4, "D30": 5, "D33": 8}  # N = 2 + n_mu + n_lambda
THRESHOLD_PX = 10.0  # the paper's inlier threshold
TIGHT_PX = 2.0

# Paper 001 Tables 4 and 5 (GoPro checkerboard): model -> (position mm, focal %, inliers %,
# failure %, dist. inliers %).
PAPER = {
    "gt_pose": {  # Table 4
        "U01": (0.42, 0.21, 99.8, 0.0, 99.5),
        "U10": (0.81, 0.78, 94.1, 2.9, 90.6),
        "D20": (0.46, 0.36, 95.4, 0.7, 91.2),
        "D30": (0.44, 0.33, 94.5, 0.7, 90.0),
        "D33": (0.27, 0.25, 98.1, 0.1, 95.5),
    },
    "estimated_pose": {  # Table 5
        "U01": (1.73, 0.82, 90.5, 0.9, 88.6),
        "U10": (2.23, 1.55, 85.4, 3.3, 81.3),
        "D20": (2.05, 1.21, 83.4, 1.0, 77.8),
        "D30": (2.13, 1.31, 80.8, 0.5, 74.5),
        "D33": (1.49, 0.80, 87.4, 0.4, 83.0),
    },
}


@dataclass(frozen=True)
class PhotoSet:
    key: str
    title: str
    folder: str
    glob: str
    pattern: tuple[int, int]
    calibration: str
    camera_model: str
    square_mm: float


SETS: tuple[PhotoSet, ...] = (
    PhotoSet(
        "ros_fisheye_mono",
        "ROS fisheye mono (8x6 corners, OPENCV_FISHEYE ref.)",
        f"{ROS_FISHEYE}/mono",
        "*.png",
        (8, 6),
        "fisheye",
        "OPENCV_FISHEYE",
        SQUARE_MM[ROS_FISHEYE],
    ),
    PhotoSet(
        "opencv_left",
        "OpenCV left camera (9x6 corners, FULL_OPENCV ref.)",
        OPENCV_STEREO,
        "left*.jpg",
        (9, 6),
        "opencv",
        "FULL_OPENCV",
        SQUARE_MM[OPENCV_STEREO],
    ),
)


@dataclass(frozen=True)
class Sizes:
    max_images: int | None = None
    samples: int = 200  # minimal samples per photo and model (Table 4 protocol; paper: 1000)
    board_grid: int = 90  # per axis: ~8000 board points
    image_grid: int = 90  # per axis, before the calibrated-radius cut


FULL = Sizes()
QUICK = Sizes(max_images=3, samples=25, board_grid=40, image_grid=40)


# --- the grids (tested on synthetic data) ---------------------------------------------------------


def board_grid(pattern: tuple[int, int], n: int) -> np.ndarray:
    """(n*n, 3) points on the board plane from one square before the first inner corner to one
    after the last (the printed board), Z = 0, in squares."""
    cols, rows = pattern
    gx, gy = np.meshgrid(np.linspace(-1.0, cols, n), np.linspace(-1.0, rows, n))
    return np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])


def rational_pixels(X_cam: np.ndarray, f: float, mu, lam, code: str, pp) -> np.ndarray:
    """Camera-frame points through the rational model (NaN where invalid)."""
    uv, _ = project(
        np.ascontiguousarray(X_cam, dtype=np.float64),
        np.eye(3),
        np.zeros(3),
        f,
        mu,
        lam,
        code,
        np.asarray(pp, dtype=np.float64),
    )
    return uv


def rational_rays(px: np.ndarray, f: float, mu, lam, code: str, pp) -> np.ndarray:
    """Pixels -> pinhole rays (p, 1) through the rational model (NaN where invalid)."""
    d = np.asarray(px, dtype=np.float64) - pp
    r = np.linalg.norm(d, axis=1) / f
    ru, ok = _core.undistort_radius(
        np.ascontiguousarray(r), [float(v) for v in mu], [float(v) for v in lam], code
    )
    ru = np.asarray(ru, dtype=np.float64)
    s = np.divide(ru, r, out=np.ones_like(r), where=r > 0)
    rays = np.column_stack([d / f * s[:, None], np.ones(len(d))])
    rays[~(np.asarray(ok, bool) & np.all(np.isfinite(rays), axis=1))] = np.nan
    return rays


def colmap_pixels(camera, X_cam: np.ndarray) -> np.ndarray:
    X_cam = np.ascontiguousarray(X_cam, dtype=np.float64)
    out = np.full((len(X_cam), 2), np.nan)
    ok = np.all(np.isfinite(X_cam), axis=1) & (X_cam[:, 2] > 0)
    if ok.any():
        out[ok] = np.asarray(camera.img_from_cam(np.ascontiguousarray(X_cam[ok])))
    return out


def image_grid(camera, r_max: float, n: int) -> np.ndarray:
    """Pixels of an n x n grid over the image within r_max of the principal point where the
    reference camera undistorts and re-distorts to itself (1e-6 px)."""
    w, h = int(camera.width), int(camera.height)
    pp = np.array([camera.principal_point_x, camera.principal_point_y])
    gx, gy = np.meshgrid(np.linspace(0.5, w - 0.5, n), np.linspace(0.5, h - 0.5, n))
    px = np.column_stack([gx.ravel(), gy.ravel()])
    px = px[np.linalg.norm(px - pp, axis=1) <= r_max]
    uv = np.asarray(camera.cam_from_img(px), dtype=np.float64)
    ok = np.all(np.isfinite(uv), axis=1)
    back = colmap_pixels(camera, np.column_stack([np.nan_to_num(uv), np.ones(len(uv))]))
    ok &= np.linalg.norm(np.nan_to_num(back, nan=1e9) - px, axis=1) < 1e-6
    return px[ok]


def image_grid_errors(
    camera, grid_px: np.ndarray, f: float, mu, lam, code: str, ref_rays: np.ndarray | None = None
) -> np.ndarray:
    """Paper 001 Sec. 5.3: D models: undistort the grid with the reference camera, re-distort
    with the estimate; U models: undistort with the estimate, re-distort with the reference.
    Per grid pixel error (px, inf where invalid). ``ref_rays``: the grid's rays through the
    reference (``image_reference``), precomputed."""
    pp = np.array([camera.principal_point_x, camera.principal_point_y])
    if code[0] == "D":
        rays = image_reference(camera, grid_px) if ref_rays is None else ref_rays
        px = rational_pixels(rays, f, mu, lam, code, pp)
    else:
        px = colmap_pixels(camera, rational_rays(grid_px, f, mu, lam, code, pp))
    e = np.linalg.norm(px - grid_px, axis=1)
    return np.where(np.isfinite(e), e, np.inf)


def image_reference(camera, grid_px: np.ndarray) -> np.ndarray:
    """Rays (p, 1) of the grid pixels through the reference camera."""
    uv = np.asarray(camera.cam_from_img(np.ascontiguousarray(grid_px)), dtype=np.float64)
    return np.column_stack([uv, np.ones(len(uv))])


def board_reference(camera, pose_ref: np.ndarray, grid_X: np.ndarray):
    """(board points whose reference projection falls in the image, their reference pixels)."""
    ref = colmap_pixels(camera, grid_X @ pose_ref[:, :3].T + pose_ref[:, 3])
    inside = np.all(np.isfinite(ref), axis=1)
    inside &= (ref[:, 0] >= 0) & (ref[:, 0] <= camera.width)
    inside &= (ref[:, 1] >= 0) & (ref[:, 1] <= camera.height)
    return grid_X[inside], ref[inside]


def board_grid_errors(camera, board_ref, R, t, f, mu, lam, code) -> np.ndarray:
    """Paper 001 Tables 4-5 'Dist. inliers' (Fig. 4): board points projected with the reference
    pose + calibration (``board_ref = board_reference(...)``) vs the estimated pose + model. Per
    point error (px, inf where the estimate is invalid)."""
    pp = np.array([camera.principal_point_x, camera.principal_point_y])
    X, ref = board_ref
    est = rational_pixels(X @ np.asarray(R).T + np.asarray(t), f, mu, lam, code, pp)
    e = np.linalg.norm(est - ref, axis=1)
    return np.where(np.isfinite(e), e, np.inf)


# --- the two protocols ----------------------------------------------------------------------------


def _metrics(camera, view: BoardView, ref_f, square_mm, R, t, f, mu, lam, code, grids) -> dict:
    pp = np.array([camera.principal_point_x, camera.principal_point_y])
    uv = rational_pixels(view.X @ np.asarray(R).T + t, f, mu, lam, code, pp)
    e = np.linalg.norm(uv - view.x, axis=1)
    e = np.where(np.isfinite(e), e, np.inf)
    C = -np.asarray(R).T @ t
    C_ref = -view.pose[:, :3].T @ view.pose[:, 3]
    gb = board_grid_errors(camera, grids["board", view.name], R, t, f, mu, lam, code)
    gi = image_grid_errors(camera, grids["image"], f, mu, lam, code, grids["image_rays"])
    return {
        "position_mm": float(square_mm * np.linalg.norm(C - C_ref)),
        "focal_rel": abs(f - ref_f) / ref_f,
        "inliers_pct": float(100 * np.mean(e < THRESHOLD_PX)),
        "board_inliers_pct": float(100 * np.mean(gb < THRESHOLD_PX)) if gb.size else None,
        "board_inliers_tight_pct": float(100 * np.mean(gb < TIGHT_PX)) if gb.size else None,
        "board_median_px": float(np.median(gb)) if gb.size else None,
        "image_inliers_pct": float(100 * np.mean(gi < THRESHOLD_PX)) if gi.size else None,
        "image_inliers_tight_pct": float(100 * np.mean(gi < TIGHT_PX)) if gi.size else None,
    }


def gt_pose_instances(
    camera, view: BoardView, code: str, samples: int, rng, ref_f: float, square_mm: float, grids
) -> list[dict | None]:
    """Table 4 protocol on one photo: per minimal sample the metrics of the best-consensus
    solution, or None (failure)."""
    pp = np.array([camera.principal_point_x, camera.principal_point_y])
    scale = 0.5 * math.hypot(camera.width, camera.height)
    xn = np.ascontiguousarray((view.x - pp) / scale)
    R0, t0 = view.pose[:, :3], view.pose[:, 3]
    t12 = np.ascontiguousarray(t0[:2])
    n = len(view.x)
    out: list[dict | None] = []
    for _ in range(samples):
        s = rng.choice(n, size=MINIMAL[code], replace=False)
        try:
            sols = _core.radial_upgrade(
                code.lower(), np.ascontiguousarray(xn[s]), np.ascontiguousarray(view.X[s]), R0, t12
            )
        except (RuntimeError, ValueError):
            sols = []
        best, best_key = None, None
        for sol in sols:
            t = np.asarray(sol["t"], dtype=np.float64)
            f = float(sol["f"]) * scale
            if not (f > 0 and np.all(np.isfinite(t))):
                continue
            Xc = view.X @ R0.T + t
            if not np.all(Xc[s, 2] > 0):
                continue
            uv = rational_pixels(Xc, f, sol["mu"], sol["lambda"], code, pp)
            e = np.linalg.norm(uv - view.x, axis=1)
            e = np.where(np.isfinite(e), e, np.inf)
            key = (int(np.sum(e < THRESHOLD_PX)), -float(np.sum(np.minimum(e, THRESHOLD_PX) ** 2)))
            if best_key is None or key > best_key:
                best, best_key = (t, f, list(sol["mu"]), list(sol["lambda"])), key
        if best is None:
            out.append(None)
            continue
        t, f, mu, lam = best
        out.append(_metrics(camera, view, ref_f, square_mm, R0, t, f, mu, lam, code, grids))
    return out


def estimated_pose_instance(
    camera,
    view: BoardView,
    code: str,
    seed: int,
    ref_f: float,
    square_mm: float,
    grids,
    image_id: int = 1,
) -> dict | None:
    """Table 5 protocol on one photo: radsfm.localize.localize_image with the model forced."""
    cfg = LocalizeConfig(distortion=code, seed=seed, threads=1, plots=False, max_error=THRESHOLD_PX)
    r = localize_image(image_id, view.name, camera, view.pose, view.x, view.X, cfg)
    rec = r.record
    if not rec["localized"]:
        return None
    R = np.array(rec["cam_from_world"]["R"], dtype=np.float64)
    t = np.array(rec["cam_from_world"]["t"], dtype=np.float64)
    m = _metrics(
        camera, view, ref_f, square_mm, R, t, float(rec["f"]), rec["mu"], rec["lambda"], code, grids
    )
    m["degenerate"] = bool(rec.get("degenerate"))
    return m


def summarize(instances: list[dict | None]) -> dict[str, Any]:
    ok = [m for m in instances if m is not None]

    def med(k):
        v = [m[k] for m in ok if m.get(k) is not None]
        return float(np.median(v)) if v else None

    def mean(k):
        v = [m[k] for m in ok if m.get(k) is not None]
        return float(np.mean(v)) if v else None

    return {
        "instances": len(instances),
        "position_mm": med("position_mm"),
        "focal_pct": None if med("focal_rel") is None else 100 * med("focal_rel"),
        "inliers_pct": med("inliers_pct"),
        "failure_pct": 100 * (1 - len(ok) / max(len(instances), 1)),
        "board_inliers_pct": mean("board_inliers_pct"),
        "board_inliers_tight_pct": mean("board_inliers_tight_pct"),
        "board_median_px": med("board_median_px"),
        "image_inliers_pct": mean("image_inliers_pct"),
        "image_inliers_tight_pct": mean("image_inliers_tight_pct"),
        "degenerate": sum(1 for m in ok if m.get("degenerate")),
        "board_median_px_all": [
            m["board_median_px"] for m in ok if m.get("board_median_px") is not None
        ],
    }


def run_set(s: PhotoSet, ctx: Context, sizes: Sizes) -> dict[str, Any]:
    folder = Path(ctx.data_root) / s.folder
    rec, info = calibrated_board(folder, s.glob, s.pattern, s.calibration, s.camera_model)
    camera, views = board_views(rec, info)
    if sizes.max_images is not None and len(views) > sizes.max_images:
        step = len(views) / sizes.max_images
        views = [views[int(k * step)] for k in range(sizes.max_images)]
    pp = np.array([camera.principal_point_x, camera.principal_point_y])
    _, all_views = board_views(rec, info)
    r_max = max(float(np.max(np.linalg.norm(v.x - pp, axis=1))) for v in all_views)
    grid_X = board_grid(s.pattern, sizes.board_grid)
    grids: dict[Any, Any] = {
        ("board", v.name): board_reference(camera, v.pose, grid_X) for v in views
    }
    grids["image"] = image_grid(camera, r_max, sizes.image_grid)
    grids["image_rays"] = image_reference(camera, grids["image"])
    ref_f = float(camera.mean_focal_length())
    out: dict[str, Any] = {
        "photos": len(views),
        "reference": {
            "camera_model": s.camera_model,
            "opencv_rms_px": info["opencv_rms_px"],
            "params": info["camera_params"],
            "focal_px": ref_f,
        },
        "image_grid_points": int(len(grids["image"])),
        "gt_pose": {},
        "estimated_pose": {},
    }
    for k, code in enumerate(MODELS):
        rng = np.random.default_rng([ctx.seed, k])
        inst: list[dict | None] = []
        for v in views:
            inst += gt_pose_instances(
                camera, v, code, sizes.samples, rng, ref_f, s.square_mm, grids
            )
        out["gt_pose"][code] = summarize(inst)
        est = [
            estimated_pose_instance(
                camera, v, code, ctx.seed * 1000 + i, ref_f, s.square_mm, grids, i + 1
            )
            for i, v in enumerate(views)
        ]
        out["estimated_pose"][code] = summarize(est)
    return out


# --- the section ----------------------------------------------------------------------------------

ROWS = (
    ("Position (mm)", "position_mm", 0, ".2f"),
    ("Focal (%)", "focal_pct", 1, ".2f"),
    (f"Inliers (%) < {THRESHOLD_PX:g} px", "inliers_pct", 2, ".1f"),
    ("Failure (%)", "failure_pct", 3, ".1f"),
    (f"Dist. inliers (%) < {THRESHOLD_PX:g} px (board grid)", "board_inliers_pct", 4, ".1f"),
    (f"Dist. inliers (%) < {TIGHT_PX:g} px (board grid)", "board_inliers_tight_pct", None, ".1f"),
    ("board grid median error (px)", "board_median_px", None, ".2f"),
    (f"image-grid inliers (%) < {THRESHOLD_PX:g} px (Sec. 5.3)", "image_inliers_pct", None, ".1f"),
    (
        f"image-grid inliers (%) < {TIGHT_PX:g} px (Sec. 5.3)",
        "image_inliers_tight_pct",
        None,
        ".1f",
    ),
)


def _table(s: PhotoSet, protocol: str, res: dict[str, Any], sizes: Sizes) -> Table:
    tno = 4 if protocol == "gt_pose" else 5
    cols = ["metric"]
    for code in MODELS:
        cols += [f"{MODEL_NAMES[code]} ours", "paper"]
    rows = []
    for label, key, pidx, spec in ROWS:
        row = [label]
        for code in MODELS:
            row.append(fmt(res[protocol][code][key], spec))
            row.append(fmt(PAPER[protocol][code][pidx], spec) if pidx is not None else "")
        rows.append(row)
    if protocol == "gt_pose":
        what = (
            f"reference poses except t3, {sizes.samples} minimal samples per photo and "
            "model, best-consensus solution"
        )
    else:
        deg = sum(res[protocol][c]["degenerate"] for c in MODELS)
        what = (
            "estimated poses, radsfm.localize.localize_image (LO-RANSAC + LM, model "
            f"forced, 10 px), one run per photo; {deg} localisations flagged degenerate"
        )
    return Table(
        title=f"{s.title}, {res['photos']} photos: {what} -- beside paper 001 Table {tno}",
        columns=cols,
        rows=rows,
        note="Medians over instances for position / focal / inliers; means for the grid "
        "inliers; failure = no valid solution (Table 4) / not localised (Table 5).",
    )


def _plot(path: Path, s: PhotoSet, res: dict[str, Any]) -> None:
    """Paper 001 Fig. 5: cumulative histogram of the per-instance median board-grid error."""
    pyplot = plt()
    fig, axes = pyplot.subplots(1, 2, figsize=(10, 4), dpi=100, sharey=True)
    for ax, protocol, title in (
        (axes[0], "gt_pose", "reference poses except t3 (Table 4)"),
        (axes[1], "estimated_pose", "estimated poses (Table 5)"),
    ):
        for code in MODELS:
            v = np.sort(np.asarray(res[protocol][code]["board_median_px_all"], dtype=float))
            if v.size:
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=MODEL_NAMES[code])
        ax.set_xscale("log")
        ax.set_xlabel("median board-grid reprojection error (px)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("fraction of instances")
    fig.suptitle(s.title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    pyplot.close(fig)


def section(ctx: Context) -> SectionResult:
    t0 = time.perf_counter()
    sizes = QUICK if ctx.quick else FULL
    res = SectionResult(
        key="paper001",
        title="Paper 001 -- Larsson et al., Revisiting Radial Distortion Absolute Pose "
        "(ICCV 2019), Tables 4-5: calibration from a checkerboard",
    )
    res.intro.append(
        "Reference: OpenCV calibration of all photos of the set (intrinsics and per-photo board "
        "poses). Table 4 protocol: reference rotation and (t1, t2), the upgrade solver estimates "
        f"t3, f and the distortion from random minimal samples ({sizes.samples} per photo and "
        "model), best consensus kept. Table 5 protocol: the library's full estimator "
        "(radsfm.localize.localize_image with the distortion model forced: LO-RANSAC over 1D "
        "radial P5P + upgrade, then LM). Dist. inliers: the paper's dense board grid (one "
        "square beyond the outer corners) projected with the reference and with the estimate; "
        "image-grid inliers: the Sec. 5.3 measure (undistort an image grid with the reference, "
        "re-distort with the estimate; U models the other way round). Position in mm (square: "
        "ROS 39.2 mm inferred, OpenCV 25 mm nominal); the paper's GoPro images are larger, "
        "so its 10 px threshold is lenient here, 2 px is given too."
    )
    for s, r in run_sets(ctx, res, SETS, lambda s: run_set(s, ctx, sizes)):
        res.tables.append(_table(s, "gt_pose", r, sizes))
        res.tables.append(_table(s, "estimated_pose", r, sizes))
        ref = r["reference"]
        res.notes.append(
            f"*{s.title}:* reference {ref['camera_model']} (OpenCV RMS "
            f"{ref['opencv_rms_px']:.3f} px, f = {ref['focal_px']:.1f} px); image grid "
            f"{r['image_grid_points']} pixels."
        )
        name = f"paper001_{s.key}.png"
        _plot(ctx.plots_dir / name, s, r)
        res.plots.append(f"plots/{name}")
        for protocol in ("gt_pose", "estimated_pose"):
            for code in MODELS:
                r[protocol][code].pop("board_median_px_all")
        res.figures[s.key] = jsonable(r)
    res.time_s = time.perf_counter() - t0
    return res

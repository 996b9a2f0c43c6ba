"""Paper 000 (Kukelova & Larsson, *Radial Distortion Triangulation*, CVPR 2019), Sec. 4.1 and
Tables 2-5, on real chessboard photos: ITD against IT.

* **ITD**: ``radsfm.two_view.correct(..., method="itd")``, the two-view triangulation that is
  L2-optimal in the *distorted* images (Problem 1), for the camera model at hand.
* **IT**, as the paper defines it (Sec. 4.1: "the IT solver from [25] which performs triangulation
  on undistorted image points (i.e. is optimal in the undistorted space)"): undistort the
  measured pixels with the *same* (possibly perturbed) calibration, then Lindstrom's niter2
  (``method="lindstrom"``), optimal for the pinhole L2 cost in the undistorted image.

Ground truth (the paper's: "images containing a checkerboard calibration pattern ... reliable ground
truth for 3D point positions"). Each camera is calibrated by OpenCV from all of its photos
(``radsfm.datasets.chessboard.chessboard_model``), which gives the intrinsics and one
cam_from_board pose per photo. For a pair of photos (a, b) the relative pose is
cam_b_from_cam_a = P_b P_a^-1 of the calibrated poses (as the paper: "for each pair of images, we
computed the relative pose" from the calibration), and the true 3D points are the board's known
corners placed in camera a by P_a. Both methods get the same pose and pixels (the detected
corners); the 3D error is |X - P_a X_board| in mm (square size in ``common.SQUARE_MM``), the
reprojection error the RMS over the two views of |x - project(X)| in the distorted images with
the camera the method was given (so ITD <= IT for every point: it is the optimum of that cost).

Error injection (Tables 2-5 rows): each distortion parameter of each camera is scaled by
U[1 - e, 1 + e] (``radsfm.synthetic.two_view.perturb_distortion``; the paper's "k drawn from
[0.95 k_GT, 1.05 k_GT]"), ``repeats`` draws per pair; one camera photographed twice gets one
draw per pair. "Most distorted": the 5% of points farthest from the principal point (max over
the two views), the paper's "closest to the borders".

Camera models: the calibration's own (OPENCV_FISHEYE for the ROS fisheye set, OPENCV k1 k2 p1 p2
for the OpenCV set), and, as the paper (which refits the one-parameter division model (7) to its
calibration), a DIVISION model (fx fy cx cy k, principal point kept) least-squares fitted to the
calibration on a pixel grid over the part of the image the corners cover
(``radsfm.localize.fit_camera``); ITD and IT then both use it. Its fit error is reported.

Long module: one paper's reproduction (its tables and figures, one section each) on the shared real
data; a benchmark, outside the library's hot paths.
"""

from __future__ import annotations

import itertools
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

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
from radsfm.localize.camera_fit import fit_camera
from radsfm.synthetic.two_view import essential_from_pose, perturb_distortion
from radsfm.two_view import correct, intersect_rays

LEVELS = (0.0, 0.01, 0.05, 0.10)
TOP_FRACTION = 0.05
DIVISION_MODEL = "DIVISION"

# Paper 000 Tables 2-5: per distortion error, 3D error [mm] mean IT, ITD, median IT, ITD,
# ITD < IT; reprojection error [px] mean IT, ITD, median IT, ITD, ITD < IT (GoPro Hero4,
# division model refitted to a Bouguet calibration).
PAPER: dict[tuple[str, str], dict[float, tuple[float, ...]]] = {
    ("medium", "all"): {  # Table 2
        0.0: (0.0794, 0.0793, 0.0637, 0.0635, 52.0, 0.1211, 0.1205, 0.0910, 0.0908, 100),
        0.01: (0.0994, 0.0971, 0.0719, 0.0712, 60.5, 0.1709, 0.1699, 0.1217, 0.1213, 100),
        0.05: (0.2728, 0.2563, 0.1472, 0.1416, 77.7, 0.5307, 0.5269, 0.2881, 0.2876, 100),
        0.10: (0.5005, 0.4712, 0.2632, 0.2537, 82.8, 0.9865, 0.9788, 0.4953, 0.4940, 100),
    },
    ("wide", "all"): {  # Table 3
        0.0: (0.1020, 0.1013, 0.0748, 0.0747, 51.6, 0.1902, 0.1853, 0.1439, 0.1407, 100),
        0.01: (0.1774, 0.1603, 0.1078, 0.1026, 68.0, 0.3667, 0.3549, 0.2536, 0.2496, 100),
        0.05: (0.7240, 0.6255, 0.3720, 0.3375, 83.7, 1.4505, 1.3970, 0.8300, 0.8151, 100),
        0.10: (1.4032, 1.1967, 0.7254, 0.6512, 88.1, 2.8881, 2.7800, 1.6210, 1.5905, 100),
    },
    ("medium", "top5"): {  # Table 4
        0.0: (0.1339, 0.1319, 0.0993, 0.0966, 61.2, 0.1856, 0.1829, 0.1410, 0.1391, 100),
        0.01: (0.2260, 0.2064, 0.1551, 0.1447, 74.8, 0.4158, 0.4097, 0.3294, 0.3275, 100),
        0.05: (0.9282, 0.8086, 0.5185, 0.4732, 86.5, 1.7028, 1.6783, 1.3161, 1.2907, 100),
        0.10: (1.6981, 1.5176, 1.1234, 1.0288, 88.0, 3.1144, 3.0666, 2.5120, 2.4858, 100),
    },
    ("wide", "top5"): {  # Table 5
        0.0: (0.2314, 0.2162, 0.1756, 0.1725, 61.8, 0.3273, 0.3064, 0.2441, 0.2324, 100),
        0.01: (0.5222, 0.4180, 0.3272, 0.2752, 77.9, 0.8825, 0.8279, 0.7542, 0.7164, 100),
        0.05: (2.2356, 1.7182, 1.3063, 1.0553, 88.1, 3.9506, 3.7037, 3.2601, 3.0760, 100),
        0.10: (4.5794, 3.4405, 2.6298, 1.9991, 90.7, 8.1388, 7.6161, 6.3812, 6.0055, 100),
    },
}
PAPER_TABLE_NUMBER = {
    ("medium", "all"): 2,
    ("wide", "all"): 3,
    ("medium", "top5"): 4,
    ("wide", "top5"): 5,
}
STAT_NAMES = (
    "mean_3d_it",
    "mean_3d_itd",
    "median_3d_it",
    "median_3d_itd",
    "itd_better_3d_pct",
    "mean_reproj_it",
    "mean_reproj_itd",
    "median_reproj_it",
    "median_reproj_itd",
    "itd_better_reproj_pct",
)


@dataclass(frozen=True)
class PairSet:
    """A set of photo pairs of a chessboard."""

    key: str
    title: str
    folder: str  # relative to the data root
    glob1: str
    glob2: str | None  # None: every pair of glob1's photos (one camera, the paper's protocol)
    pattern: tuple[int, int]
    calibration: str  # chessboard_model's calibration
    camera_model: str
    square_mm: float
    paper_setting: str  # the paper's closest setting: "wide" (122 deg) or "medium" (94 deg)


SETS: tuple[PairSet, ...] = (
    PairSet(
        "ros_fisheye_stereo",
        "ROS fisheye stereo rig (800x503, ~110 deg): left/right pairs",
        f"{ROS_FISHEYE}/stereo",
        "left-*.png",
        "right-*.png",
        (8, 6),
        "fisheye",
        "OPENCV_FISHEYE",
        SQUARE_MM[ROS_FISHEYE],
        "wide",
    ),
    PairSet(
        "opencv_stereo",
        "OpenCV stereo rig (640x480, k1 ~ -0.28): left/right pairs",
        OPENCV_STEREO,
        "left*.jpg",
        "right*.jpg",
        (9, 6),
        "opencv",
        "OPENCV",
        SQUARE_MM[OPENCV_STEREO],
        "medium",
    ),
    PairSet(
        "ros_fisheye_mono",
        "ROS fisheye mono (800x503): every pair of the 24 photos of one "
        "camera (the paper's protocol)",
        f"{ROS_FISHEYE}/mono",
        "*.png",
        None,
        (8, 6),
        "fisheye",
        "OPENCV_FISHEYE",
        SQUARE_MM[ROS_FISHEYE],
        "wide",
    ),
)


@dataclass(frozen=True)
class Sizes:
    max_pairs: int | None = None  # per set (None: all)
    repeats: int = 10  # error draws per pair for a non-zero error level
    division_grid: int = 60  # pixel grid per axis of the division fit


FULL = Sizes()
QUICK = Sizes(max_pairs=4, repeats=2, division_grid=30)


# --- the computation (tested on synthetic data) --------------------------------------------------


def relative_pose(pose_a: np.ndarray, pose_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cam_b_from_cam_a (R, t) of two cam_from_board poses (3x4): x_b = R x_a + t."""
    R = pose_b[:, :3] @ pose_a[:, :3].T
    return R, pose_b[:, 3] - R @ pose_a[:, 3]


def reprojection_rms(cam1, cam2, R, t, X, x1, x2) -> np.ndarray:
    """Per point sqrt((|x1 - pi1(X)|^2 + |x2 - pi2(R X + t)|^2) / 2) in the distorted images; X in
    camera 1's frame; inf where a projection is invalid."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    out = np.full(len(X), np.inf)
    ok = np.all(np.isfinite(X), axis=1)
    if not ok.any():
        return out
    X2 = X[ok] @ R.T + t
    p1 = np.asarray(cam1.img_from_cam(np.ascontiguousarray(X[ok])), dtype=np.float64)
    p2 = np.asarray(cam2.img_from_cam(np.ascontiguousarray(X2)), dtype=np.float64)
    e = np.sum((p1 - x1[ok]) ** 2, axis=1) + np.sum((p2 - x2[ok]) ** 2, axis=1)
    front = (X[ok, 2] > 0) & (X2[:, 2] > 0)
    out[ok] = np.where(front & np.isfinite(e), np.sqrt(e / 2), np.inf)
    return out


def triangulate_pair(cam1, cam2, R, t, x1, x2) -> dict[str, np.ndarray]:
    """ITD and IT on one pair: 3D points in camera 1 (N,3) per method and a validity mask."""
    E = essential_from_pose(R, t)
    out: dict[str, np.ndarray] = {}
    ok = np.ones(len(x1), bool)
    for name, method in (("itd", "itd"), ("it", "lindstrom")):
        res = correct(cam1, cam2, E, x1, x2, method=method)
        X = intersect_rays(R, t, np.asarray(res["ray1"]), np.asarray(res["ray2"]))
        ok &= (np.asarray(res["status"]) != 2) & np.all(np.isfinite(X), axis=1)
        out[name] = X
    out["ok"] = ok
    return out


def compare_stats(e_it, e_itd, r_it, r_itd) -> dict[str, float]:
    """The ten figures of a row of Tables 2-5 (3D errors e, reprojection errors r)."""
    e_it, e_itd, r_it, r_itd = (np.asarray(v, dtype=np.float64) for v in (e_it, e_itd, r_it, r_itd))
    if e_it.size == 0:
        return dict.fromkeys(STAT_NAMES, float("nan"))
    return {
        "mean_3d_it": float(np.mean(e_it)),
        "mean_3d_itd": float(np.mean(e_itd)),
        "median_3d_it": float(np.median(e_it)),
        "median_3d_itd": float(np.median(e_itd)),
        "itd_better_3d_pct": float(100 * np.mean(e_itd < e_it)),
        "mean_reproj_it": float(np.mean(r_it)),
        "mean_reproj_itd": float(np.mean(r_itd)),
        "median_reproj_it": float(np.median(r_it)),
        "median_reproj_itd": float(np.median(r_itd)),
        # ties to 1e-9 px count as "not worse": the optimum and IT's point agree there
        "itd_better_reproj_pct": float(100 * np.mean(r_itd <= r_it + 1e-9)),
    }


def most_distorted(dist: np.ndarray, fraction: float = TOP_FRACTION) -> np.ndarray:
    """Mask of the ``fraction`` of points with the largest ``dist`` (at least one point)."""
    dist = np.asarray(dist, dtype=np.float64)
    if dist.size == 0:
        return np.zeros(0, bool)
    k = max(1, int(round(fraction * dist.size)))
    mask = np.zeros(dist.size, bool)
    mask[np.argsort(-dist, kind="stable")[:k]] = True
    return mask


def run_pairs(
    cam1,
    cam2,
    views1: list[BoardView],
    views2: list[BoardView],
    pairs: list[tuple[int, int]],
    levels=LEVELS,
    repeats: int = 10,
    seed: int = 0,
    square_mm: float = 1.0,
    same_camera: bool = False,
) -> dict[float, dict[str, np.ndarray]]:
    """Per error level: concatenated per-point arrays e3d_it, e3d_itd (mm), reproj_it,
    reproj_itd (px), dist (px from the principal point, max over the views) and the number of
    points dropped because a method failed."""
    out: dict[float, dict[str, np.ndarray]] = {}
    pp1 = np.array([cam1.principal_point_x, cam1.principal_point_y])
    pp2 = np.array([cam2.principal_point_x, cam2.principal_point_y])
    for li, level in enumerate(levels):
        rng = np.random.default_rng([seed, li])
        acc: dict[str, list[np.ndarray]] = {
            k: [] for k in ("e3d_it", "e3d_itd", "reproj_it", "reproj_itd", "dist")
        }
        dropped = 0
        for a, b in pairs:
            va, vb = views1[a], views2[b]
            R, t = relative_pose(va.pose, vb.pose)
            X_true = va.X @ va.pose[:, :3].T + va.pose[:, 3]
            dist = np.maximum(
                np.linalg.norm(va.x - pp1, axis=1), np.linalg.norm(vb.x - pp2, axis=1)
            )
            for _ in range(repeats if level > 0 else 1):
                c1 = perturb_distortion(cam1, level, rng)
                c2 = c1 if same_camera else perturb_distortion(cam2, level, rng)
                tri = triangulate_pair(c1, c2, R, t, va.x, vb.x)
                r_it = reprojection_rms(c1, c2, R, t, tri["it"], va.x, vb.x)
                r_itd = reprojection_rms(c1, c2, R, t, tri["itd"], va.x, vb.x)
                ok = tri["ok"] & np.isfinite(r_it) & np.isfinite(r_itd)
                dropped += int(np.sum(~ok))
                acc["e3d_it"].append(square_mm * np.linalg.norm(tri["it"][ok] - X_true[ok], axis=1))
                acc["e3d_itd"].append(
                    square_mm * np.linalg.norm(tri["itd"][ok] - X_true[ok], axis=1)
                )
                acc["reproj_it"].append(r_it[ok])
                acc["reproj_itd"].append(r_itd[ok])
                acc["dist"].append(dist[ok])
        res = {k: np.concatenate(v) if v else np.zeros(0) for k, v in acc.items()}
        res["dropped"] = np.array(dropped)
        out[level] = res
    return out


def summarize(runs: dict[float, dict[str, np.ndarray]]) -> dict[str, dict[float, dict]]:
    """{"all": {level: stats}, "top5": {level: stats}}; top 5% per level."""
    out: dict[str, dict[float, dict]] = {"all": {}, "top5": {}}
    for level, r in runs.items():
        keys = ("e3d_it", "e3d_itd", "reproj_it", "reproj_itd")
        out["all"][level] = {
            **compare_stats(*(r[k] for k in keys)),
            "points": int(r["dist"].size),
            "dropped": int(r["dropped"]),
        }
        m = most_distorted(r["dist"])
        out["top5"][level] = {
            **compare_stats(*(r[k][m] for k in keys)),
            "points": int(m.sum()),
            "min_dist_px": float(r["dist"][m].min()) if m.any() else None,
        }
    return out


def fit_division(camera, views: list[BoardView], grid: int = 60, model: str = DIVISION_MODEL):
    """A division-model camera fitted to ``camera`` on a pixel grid over the part of the image
    covered by the corners (radius from the principal point <= the largest corner radius); the
    principal point is kept. Returns (camera, info: grid fit RMS / max px, corner reprojection
    RMS with the calibrated poses, fitted params)."""
    w, h = int(camera.width), int(camera.height)
    pp = np.array([camera.principal_point_x, camera.principal_point_y])
    r_max = max(float(np.max(np.linalg.norm(v.x - pp, axis=1))) for v in views)
    gx, gy = np.meshgrid(np.linspace(0.5, w - 0.5, grid), np.linspace(0.5, h - 0.5, grid))
    px = np.column_stack([gx.ravel(), gy.ravel()])
    px = px[np.linalg.norm(px - pp, axis=1) <= r_max]
    uv = np.asarray(camera.cam_from_img(px), dtype=np.float64)
    ok = np.all(np.isfinite(uv), axis=1)
    back = np.asarray(camera.img_from_cam(np.column_stack([np.nan_to_num(uv), np.ones(len(uv))])))
    ok &= np.linalg.norm(back - px, axis=1) < 1e-6
    px, uv = px[ok], uv[ok]
    rays = np.column_stack([uv, np.ones(len(uv))])
    f0 = float(camera.mean_focal_length())
    params, fit = fit_camera(model, w, h, pp, f0, rays, px)
    cam = pycolmap.Camera.create_from_model_name(int(camera.camera_id), model, f0, w, h)
    cam.params = params
    e_grid = np.linalg.norm(np.asarray(cam.img_from_cam(rays)) - px, axis=1)
    e_corner = []
    for v in views:
        Xc = v.X @ v.pose[:, :3].T + v.pose[:, 3]
        e_corner.append(np.linalg.norm(np.asarray(cam.img_from_cam(Xc)) - v.x, axis=1))
    ec = np.concatenate(e_corner)
    return cam, {
        "model": model,
        "params": [float(p) for p in params],
        "grid_points": int(len(px)),
        "fit_rms_px": float(np.sqrt(np.mean(e_grid**2))),
        "fit_max_px": float(np.max(e_grid)),
        "corner_rms_px": float(np.sqrt(np.mean(ec**2))),
        "fit_converged": bool(fit.get("converged")),
    }


def corner_rms(camera, views: list[BoardView]) -> float:
    e = [
        np.linalg.norm(
            np.asarray(camera.img_from_cam(v.X @ v.pose[:, :3].T + v.pose[:, 3])) - v.x, axis=1
        )
        for v in views
    ]
    return float(np.sqrt(np.mean(np.concatenate(e) ** 2)))


# --- the section ----------------------------------------------------------------------------------


def _pairs_of(s: PairSet, views1, views2, max_pairs: int | None) -> list[tuple[int, int]]:
    if s.glob2 is None:
        pairs = list(itertools.combinations(range(len(views1)), 2))
    else:

        def key(name: str) -> str:
            return re.sub(r"^(left|right)", "", Path(name).name)

        idx2 = {key(v.name): j for j, v in enumerate(views2)}
        pairs = [(i, idx2[key(v.name)]) for i, v in enumerate(views1) if key(v.name) in idx2]
    if max_pairs is not None and len(pairs) > max_pairs:
        step = len(pairs) / max_pairs
        pairs = [pairs[int(k * step)] for k in range(max_pairs)]
    return pairs


def run_set(s: PairSet, ctx: Context, sizes: Sizes) -> dict[str, Any]:
    folder = Path(ctx.data_root) / s.folder
    rec1, info1 = calibrated_board(folder, s.glob1, s.pattern, s.calibration, s.camera_model)
    cam1, views1 = board_views(rec1, info1)
    if s.glob2 is None:
        cam2, views2, info2 = cam1, views1, info1
    else:
        rec2, info2 = calibrated_board(folder, s.glob2, s.pattern, s.calibration, s.camera_model)
        cam2, views2 = board_views(rec2, info2)
    pairs = _pairs_of(s, views1, views2, sizes.max_pairs)
    same = s.glob2 is None
    div1, dinfo1 = fit_division(cam1, views1, sizes.division_grid)
    div2, dinfo2 = (div1, dinfo1) if same else fit_division(cam2, views2, sizes.division_grid)
    out: dict[str, Any] = {
        "pairs": len(pairs),
        "photos": [len(views1)] + ([] if same else [len(views2)]),
        "calibration": [
            {
                "camera_model": s.camera_model,
                "opencv_rms_px": info["opencv_rms_px"],
                "params": info["camera_params"],
            }
            for info in ([info1] if same else [info1, info2])
        ],
        "division_fit": [dinfo1] + ([] if same else [dinfo2]),
        "variants": {},
        "runs": {},
    }
    for variant, (c1, c2) in ((s.camera_model, (cam1, cam2)), (DIVISION_MODEL, (div1, div2))):
        runs = run_pairs(
            c1, c2, views1, views2, pairs, LEVELS, sizes.repeats, ctx.seed, s.square_mm, same
        )
        out["variants"][variant] = summarize(runs)
        out["runs"][variant] = runs
    return out


def _table(s: PairSet, variant: str, summary: dict[str, dict[float, dict]], pairs: int) -> Table:
    cols = [
        "error on distortion",
        "points",
        "3D mean IT",
        "3D mean ITD",
        "3D median IT",
        "3D median ITD",
        "3D ITD<IT",
        "reproj. mean IT",
        "reproj. mean ITD",
        "reproj. median IT",
        "reproj. median ITD",
        "reproj. ITD<IT",
    ]
    rows = []
    for subset, label in (("all", "all"), ("top5", "5% most distorted")):
        tno = PAPER_TABLE_NUMBER[(s.paper_setting, subset)]
        for level in LEVELS:
            st = summary[subset][level]
            vals = [st[k] for k in STAT_NAMES]
            rows.append(
                [f"{100 * level:g}% ({label})", str(st["points"])]
                + [
                    fmt(v, ".1f", suffix="%") if "pct" in k else fmt(v, ".4f")
                    for k, v in zip(STAT_NAMES, vals, strict=True)
                ]
            )
            p = PAPER[(s.paper_setting, subset)][level]
            rows.append(
                [f"paper Table {tno}", ""]
                + [
                    fmt(v, ".1f", suffix="%") if "pct" in k else fmt(v, ".4f")
                    for k, v in zip(STAT_NAMES, p, strict=True)
                ]
            )
    return Table(
        title=f"{s.title}, {pairs} pairs, camera model {variant} -- beside paper 000 "
        f"({s.paper_setting} FOV, Tables {PAPER_TABLE_NUMBER[(s.paper_setting, 'all')]} and "
        f"{PAPER_TABLE_NUMBER[(s.paper_setting, 'top5')]})",
        columns=cols,
        rows=rows,
        note="3D error in mm, reprojection error in px (RMS of the two views, distorted images); "
        "ITD<IT: % of points where ITD's error is smaller (reprojection: not larger).",
    )


def _plot(path: Path, s: PairSet, res: dict[str, Any]) -> None:
    pyplot = plt()
    fig, axes = pyplot.subplots(1, 2, figsize=(11, 4), dpi=100)
    ax = axes[0]
    for variant, summ in res["variants"].items():
        for subset, ls in (("all", "-"), ("top5", "--")):
            for meth, marker in (("it", "o"), ("itd", "s")):
                y = [summ[subset][lv][f"mean_3d_{meth}"] for lv in LEVELS]
                ax.plot(
                    [100 * lv for lv in LEVELS],
                    y,
                    ls=ls,
                    marker=marker,
                    label=f"{variant} {meth.upper()} {'all' if subset == 'all' else 'top 5%'}",
                )
    ax.set_xlabel("error on the distortion parameters (%)")
    ax.set_ylabel("mean 3D error (mm)")
    ax.set_yscale("log")
    ax.legend(fontsize=6)
    ax.set_title("3D error vs injected distortion error")
    ax = axes[1]
    for variant, runs in res["runs"].items():
        r = runs[0.05]
        if r["dist"].size == 0:
            continue
        ratio = r["e3d_it"] / np.maximum(r["e3d_itd"], 1e-12)
        edges = np.quantile(r["dist"], np.linspace(0, 1, 11))
        mids, med = [], []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            m = (r["dist"] >= lo) & (r["dist"] <= hi)
            if m.any():
                mids.append(0.5 * (lo + hi))
                med.append(float(np.median(ratio[m])))
        ax.plot(mids, med, marker="o", label=variant)
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel("distance from the principal point, max of the two views (px)")
    ax.set_ylabel("median 3D error IT / ITD")
    ax.set_title("5% distortion error: IT / ITD by radius (deciles)")
    ax.legend(fontsize=7)
    fig.suptitle(s.title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    pyplot.close(fig)


def section(ctx: Context) -> SectionResult:
    t0 = time.perf_counter()
    sizes = QUICK if ctx.quick else FULL
    res = SectionResult(
        key="paper000",
        title="Paper 000 -- Kukelova & Larsson, Radial Distortion Triangulation (CVPR 2019), "
        "Tables 2-5: ITD vs IT on real chessboard pairs",
    )
    res.intro.append(
        "IT = undistort the detected corners with the camera given (the same, possibly "
        "perturbed, calibration) and run Lindstrom's niter2, optimal in the *undistorted* "
        "image (the paper's definition of IT, Sec. 4.1); ITD = radsfm's two-view triangulation "
        "optimal in the *distorted* image, for the same camera. Ground truth: each camera is "
        "calibrated by OpenCV from all its photos; a pair's relative pose is P_b P_a^-1 of the "
        "calibrated board poses and the true points are the board's known corners placed in "
        "camera a by P_a (as the paper, which takes poses and ground truth from the "
        "calibration). Error injection: every distortion parameter of each camera scaled by "
        f"U[1-e, 1+e], {sizes.repeats} draws per pair. 5% most distorted: farthest from the "
        "principal point (max of the two views). Camera models: the calibration's own, and a "
        f"{DIVISION_MODEL} model (fx fy cx cy k) fitted to the calibration over the image "
        "region the corners cover (the paper refits the one-parameter division model). Our "
        "fisheye (~110 deg) sets are set beside the paper's GoPro wide (122 deg) tables, the "
        "OpenCV rig (~60 deg, milder distortion) beside its medium (94 deg) tables; absolute "
        "3D errors depend on the scene scale (square size: ROS 39.2 mm inferred, OpenCV 25 mm "
        "nominal) and are not comparable, the IT/ITD ordering and ITD<IT rates are."
    )
    for s, r in run_sets(ctx, res, SETS, lambda s: run_set(s, ctx, sizes)):
        for variant, summ in r["variants"].items():
            res.tables.append(_table(s, variant, summ, r["pairs"]))
        cal = "; ".join(
            f"{c['camera_model']} RMS {c['opencv_rms_px']:.3f} px" for c in r["calibration"]
        )
        div = "; ".join(
            f"fit RMS {d['fit_rms_px']:.3f} px (max {d['fit_max_px']:.2f}) over "
            f"{d['grid_points']} grid pixels, corner reprojection RMS {d['corner_rms_px']:.3f} px, "
            f"k = {d['params'][-1]:.4g}"
            for d in r["division_fit"]
        )
        res.notes.append(f"*{s.title}:* OpenCV calibration {cal}. {DIVISION_MODEL} fit: {div}.")
        name = f"paper000_{s.key}.png"
        _plot(ctx.plots_dir / name, s, r)
        res.plots.append(f"plots/{name}")
        r.pop("runs")
        res.figures[s.key] = jsonable(r)
    res.time_s = time.perf_counter() - t0
    return res

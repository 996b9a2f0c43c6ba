"""``radsfm bench localize-shared``: one camera shared by many images (``localize.cameras``).

1. Synthetic models (``radsfm.synthetic.make_synthetic_model``, stated in the figures): 40 images
   of one RADIAL or OPENCV_FISHEYE camera, the points exact, 1 px noise, 5% of the observations
   replaced by random pixels, the camera handed out with its focal length 30% too long and its
   distortion 20% off. radsfm localize (``cameras: shared`` and ``per-image``) against COLMAP's way
   on the same model in the same run: a Ceres bundle adjustment (pycolmap) of every pose and the
   shared intrinsics started from the TRUE poses with the handed-out intrinsics, Cauchy loss at
   the inlier threshold, points fixed (localisation's setting: the 3D points are given), then
   COLMAP's filter of observations above the threshold and a second adjustment.
2. The real fisheye chessboard (``ros-fisheye-chessboard``, 24 photos, one camera): shared and
   per-image against the joint OpenCV calibration of the same corners.

Figures: focal error (relative), dense-grid error of the written camera against the truth
(median px, pixels of a grid over the image / over the board's coverage mapped through the true
camera's rays), median rotation error, images localised, cameras written, wall time.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

from radsfm.config import LocalizeConfig
from radsfm.datasets.root import data_root
from radsfm.geometry import rotation_angle_deg
from radsfm.io.colmap import Model
from radsfm.localize import localize
from radsfm.refine.bundle import bundle_adjust
from radsfm.synthetic import SyntheticOptions, make_synthetic_model

CHESSBOARD_SET = Path("ros-fisheye-chessboard/mono")
MAX_ERROR_PX = 12.0
FOCAL_OFF = 1.3
DISTORTION_OFF = 0.2


def grid_error_px(cam: pycolmap.Camera, truth: pycolmap.Camera, pixels: np.ndarray) -> float:
    """Median |cam(truth^-1(p)) - p| over the pixels p (NaN rays dropped)."""
    uv = np.asarray(truth.cam_from_img(pixels), dtype=np.float64)
    ok = np.all(np.isfinite(uv), axis=1)
    rays = np.column_stack([uv[ok], np.ones(int(ok.sum()))])
    px = np.asarray(cam.img_from_cam(rays), dtype=np.float64)
    e = np.linalg.norm(px - pixels[ok], axis=1)
    return float(np.median(np.where(np.isfinite(e), e, np.inf)))


def _focal(cam: pycolmap.Camera) -> float:
    return float(np.mean([cam.params[i] for i in cam.focal_length_idxs()]))


def _image_grid(width: int, height: int, n: int = 40) -> np.ndarray:
    gx, gy = np.meshgrid(np.linspace(0.5, width - 0.5, n), np.linspace(0.5, height - 0.5, n))
    return np.column_stack([gx.ravel(), gy.ravel()])


def _evaluate(rec, truth_cam, truth_R, grid, wall: float, localized: int) -> dict[str, Any]:
    rot, foc, grd = [], [], []
    cams = set()
    ref_f = _focal(truth_cam)
    for iid, im in rec.images.items():
        if iid not in truth_R or not im.has_pose:
            continue
        cam = rec.cameras[int(im.camera_id)]
        cams.add(int(im.camera_id))
        rot.append(rotation_angle_deg(im.cam_from_world().rotation.matrix(), truth_R[iid]))
        foc.append(abs(_focal(cam) - ref_f) / ref_f)
        grd.append(grid_error_px(cam, truth_cam, grid))
    return {
        "images_localized": int(localized),
        "cameras_used": len(cams),
        "median_rotation_error_deg": float(np.median(rot)) if rot else None,
        "median_focal_error_rel": float(np.median(foc)) if foc else None,
        "median_grid_error_px": float(np.median(grd)) if grd else None,
        "wall_s": wall,
    }


def _radsfm_rows(rec, truth, truth_R, grid, seed: int, **options) -> dict[str, Any]:
    """radsfm localize with shared and with per-image cameras on ``rec``, evaluated."""
    rows: dict[str, Any] = {}
    for sharing in ("shared", "per-image"):
        cfg = LocalizeConfig(cameras=sharing, seed=seed, threads=1, plots=False, **options)
        t0 = time.perf_counter()
        res = localize(Model.from_reconstruction(rec), cfg)
        wall = time.perf_counter() - t0
        rows[f"radsfm {sharing}"] = {
            **_evaluate(
                res.reconstruction, truth, truth_R, grid, wall, res.stats["images_localized"]
            ),  # fmt: skip
            "distortion_chosen": res.stats["distortion_chosen"],
        }
    return rows


def handed_out_model(camera_model: str, seed: int, num_images: int = 40):
    """The synthetic scene of the module docstring: (model as handed out, true camera, true R)."""
    opts = SyntheticOptions(
        num_images=num_images,
        num_points=3000,
        camera_model=camera_model,
        distortion_error=DISTORTION_OFF,
        noise_px=1.0,
        outlier_ratio=0.05,
        seed=seed,
    )
    syn = make_synthetic_model(opts)
    rec = syn.reconstruction
    truth = syn.true_cameras[1]
    cam = rec.cameras[1]
    p = np.asarray(cam.params, dtype=np.float64).copy()
    for i in cam.focal_length_idxs():
        p[i] *= FOCAL_OFF
    cam.params = p
    truth_R = {int(i): pose.rotation.matrix() for i, pose in syn.cams_from_world.items()}
    return rec, truth, truth_R


def colmap_way(rec: pycolmap.Reconstruction, seed: int) -> tuple[pycolmap.Reconstruction, float]:
    """Ceres BA (pycolmap) of poses and shared intrinsics from the given poses, points fixed,
    Cauchy loss at the threshold; COLMAP's filter of large errors; a second adjustment."""
    rec = pycolmap.Reconstruction(rec)
    t0 = time.perf_counter()
    bundle_adjust(rec, MAX_ERROR_PX, 0.0, fix_points=True)
    return rec, time.perf_counter() - t0


def synthetic(seed: int, quick: bool) -> dict[str, Any]:
    out: dict[str, Any] = {
        "scene": f"40 images ({'20' if quick else '40'} quick), one camera, 3000 points, 1 px "
        f"noise, 5% random observations, focal handed out x{FOCAL_OFF}, distortion "
        f"{DISTORTION_OFF:.0%} off; COLMAP's way starts from the TRUE poses",
    }
    for model in ("RADIAL", "OPENCV_FISHEYE"):
        rec, truth, truth_R = handed_out_model(model, seed, 20 if quick else 40)
        grid = _image_grid(int(truth.width), int(truth.height))
        row: dict[str, Any] = {}
        row.update(_radsfm_rows(rec, truth, truth_R, grid, seed, max_error=MAX_ERROR_PX))
        start = pycolmap.Reconstruction(rec)
        ba, wall = colmap_way(start, seed)
        row["colmap BA from true poses"] = _evaluate(
            ba, truth, truth_R, grid, wall, sum(1 for im in ba.images.values() if im.has_pose)
        )
        out[model] = row
    return out


def chessboard(seed: int, data: str | Path | None) -> dict[str, Any]:
    folder = data_root(data) / CHESSBOARD_SET
    if not folder.is_dir():
        return {"skipped": True, "reason": f"{folder} is absent (--data DIR)"}
    try:
        from radsfm.datasets.chessboard import chessboard_model

        rec, info = chessboard_model(folder, pattern=(8, 6))
    except Exception as e:  # OpenCV missing, or no board found
        return {"skipped": True, "reason": f"{type(e).__name__}: {e}"}
    truth = copy.copy(rec.cameras[1])
    truth_R = {int(i): im.cam_from_world().rotation.matrix() for i, im in rec.images.items()}
    corners = np.vstack([np.array([p.xy for p in im.points2D]) for im in rec.images.values()])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 40), np.linspace(lo[1], hi[1], 30))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    out: dict[str, Any] = {
        "skipped": False,
        "reference": f"OpenCV fisheye calibration of the same corners, RMS "
        f"{info.get('opencv_rms_px', float('nan')):.2f} px",
        "grid": "40 x 30 pixels over the bounding box of every image's corners",
    }
    out.update(_radsfm_rows(rec, truth, truth_R, grid, seed))
    return out


def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def run(quick: bool = False, seed: int = 0, console=None, data=None) -> dict[str, Any]:
    syn: dict[str, Any] = synthetic(seed, quick)
    board: dict[str, Any] = chessboard(seed, data)
    figures: dict[str, Any] = {
        "seed": seed,
        "synthetic": syn,
        "chessboard": board,
    }
    if console is not None:
        from rich.table import Table

        t = Table(title="radsfm bench localize-shared", header_style="bold")
        for c in (
            "scene",
            "method",
            "localised",
            "cameras",
            "rot (deg)",
            "f err",
            "grid (px)",
            "s",
        ):
            t.add_column(c, justify="left" if c in ("scene", "method") else "right")
        rows = [(m, syn[m]) for m in ("RADIAL", "OPENCV_FISHEYE")]
        if not board.get("skipped"):
            rows.append(("fisheye chessboard", board))
        for scene, row in rows:
            for method, r in row.items():
                if not isinstance(r, dict):
                    continue
                t.add_row(
                    scene,
                    method,
                    str(r["images_localized"]),
                    str(r["cameras_used"]),
                    _fmt(r["median_rotation_error_deg"], ".3f"),
                    _fmt(r["median_focal_error_rel"], ".2%"),
                    _fmt(r["median_grid_error_px"], ".3f"),
                    f"{r['wall_s']:.2f}",
                )
        console.print(t)
        console.print(syn["scene"])
        if board.get("skipped"):
            console.print(f"chessboard skipped: {board['reason']}")
    return figures

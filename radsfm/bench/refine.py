"""``radsfm bench refine``: a broken wide-angle model repaired, against COLMAP's way.

The scene (``radsfm.synthetic.room``): a walk of N images through a 10 x 8 x 3 m room with one
~150-degree OPENCV_FISHEYE camera (1600 x 1200, f = 420 px, 0.5 px noise), handed out as one
SIMPLE_RADIAL camera at 1.4 x the focal length, rotations 8 deg off, centres 1 m and points 1 m
off (Gaussian). Same input, same run:

* ``radsfm refine`` with ``camera_model: auto`` (nothing chosen by the user);
* COLMAP's way: Ceres bundle adjustment of poses, points and intrinsics (Cauchy loss at 4 px),
  COLMAP's filter (4 px, 1.5 deg), a second adjustment (``radsfm.refine.bundle.bundle_adjust``,
  which is exactly that), once with the handed-out SIMPLE_RADIAL and once switched by hand to
  OPENCV_FISHEYE at the handed-out focal length.

The noise floor row: the same adjustment started from the truth and run to convergence (the
maximum-likelihood estimate's errors; what the observations allow).

Errors after a similarity alignment of the camera centres to the truth (Umeyama): median
rotation (deg), centre (m) and point (m) errors, dense-grid error of the camera (px, 40 x 40
pixels over the image through the true camera's rays), observations kept of the truth's.

The chessboard rows (where ``../shared/data/ros-fisheye-chessboard`` and OpenCV are present): the
24 views' corners with ONE SIMPLE_PINHOLE camera at a guessed focal length
(``chessboard_model(calibration="none")``), the board's points fixed; ``radsfm refine`` (auto)
against COLMAP's way (the same adjustment with the points fixed and the principal point refined,
as COLMAP calibrates from a known target) with the camera as handed out and switched by hand to
OPENCV_FISHEYE. Measured against OpenCV's fisheye calibration of the same corners: focal error,
dense-grid error over the corners' bounding box (40 x 30 pixels), rotation errors, views posed
on the camera.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

from radsfm.bench.localize_shared import _image_grid, grid_error_px
from radsfm.config import Config, RefineConfig
from radsfm.datasets.root import data_root
from radsfm.geometry import rotation_angle_deg, umeyama
from radsfm.io.colmap import Model
from radsfm.refine import refine
from radsfm.refine.bundle import bundle_adjust, convert_camera
from radsfm.synthetic.room import RoomOptions, RoomScene, make_room_scene

MAX_ERROR_PX = 4.0
MIN_TRI_ANGLE = 1.5


def evaluate(
    rec: pycolmap.Reconstruction, scene: RoomScene, wall: float, cpu: float | None = None
) -> dict[str, Any]:
    """The errors of the module docstring; ``wall`` and ``cpu`` (process time, all threads:
    less sensitive than wall time to other work on the machine) seconds as measured."""
    ids = [int(i) for i, im in rec.images.items() if im.has_pose and i in scene.true_poses]
    if len(ids) < 3:
        return {"images_registered": len(ids), "wall_s": wall, "cpu_s": cpu}
    C = np.array([rec.images[i].projection_center() for i in ids])
    Ct = np.array([-scene.true_poses[i][:, :3].T @ scene.true_poses[i][:, 3] for i in ids])
    s, Q, d = umeyama(C, Ct)
    rot = [
        rotation_angle_deg(
            rec.images[i].cam_from_world().rotation.matrix() @ Q.T, scene.true_poses[i][:, :3]
        )
        for i in ids
    ]
    cen = np.linalg.norm(s * C @ Q.T + d - Ct, axis=1)
    pts = [
        float(np.linalg.norm(s * Q @ p.xyz + d - scene.true_points[pid]))
        for pid, p in rec.points3D.items()
        if pid in scene.true_points
    ]
    truth = scene.true_camera
    grid = _image_grid(int(truth.width), int(truth.height))
    cams = {int(rec.images[i].camera_id) for i in ids}
    return {
        "images_registered": len(ids),
        "camera_models": sorted({rec.cameras[c].model_name for c in cams}),
        "median_rotation_error_deg": float(np.median(rot)),
        "median_center_error_m": float(np.median(cen)),
        "median_point_error_m": float(np.median(pts)) if pts else None,
        "median_grid_error_px": float(
            np.median([grid_error_px(rec.cameras[c], truth, grid) for c in cams])
        ),  # fmt: skip
        "observations_kept": int(rec.compute_num_observations()),
        "observations_truth": int(scene.reconstruction.compute_num_observations()),
        "wall_s": wall,
        "cpu_s": cpu,
    }


def colmap_way(scene: RoomScene, model_name: str | None, threads: int) -> dict[str, Any]:
    rec = pycolmap.Reconstruction(scene.reconstruction)
    t0, c0 = time.perf_counter(), time.process_time()
    if model_name:
        rec.cameras[1] = convert_camera(rec.cameras[1], model_name)
    try:
        bundle_adjust(rec, MAX_ERROR_PX, MIN_TRI_ANGLE, 100, threads)
    except (RuntimeError, ValueError) as e:
        return {"failed": f"{type(e).__name__}: {e}"}
    return evaluate(rec, scene, time.perf_counter() - t0, time.process_time() - c0)


NOISE_FLOOR_TOLERANCE = 1e-10  # converged: the noise floor is the optimum, not where Ceres stops


def true_reconstruction(scene: RoomScene) -> pycolmap.Reconstruction:
    """The handed-out model with the TRUE camera, poses and points (its observations: the true
    projections with the scene's noise)."""
    rec = pycolmap.Reconstruction(scene.reconstruction)
    rec.cameras[1] = scene.true_camera
    for i, P in scene.true_poses.items():  # the room's images are alone in trivial frames
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(P[:, :3]), P[:, 3])
        rec.frames[rec.images[int(i)].frame_id].rig_from_world = pose
    for pid, X in scene.true_points.items():
        if pid in rec.points3D:
            rec.points3D[pid].xyz = X
    return rec


def noise_floor(scene: RoomScene, threads: int) -> dict[str, Any]:
    """What the observations allow: the same bundle adjustment started from the TRUE camera,
    poses and points (every true observation) and run to convergence. Its errors are those of
    the maximum-likelihood estimate (for Gaussian noise), which no method can beat except by
    chance; a method below it on one figure is lucky there, not better."""
    rec = true_reconstruction(scene)
    t0, c0 = time.perf_counter(), time.process_time()
    bundle_adjust(rec, MAX_ERROR_PX, MIN_TRI_ANGLE, 300, threads, tolerance=NOISE_FLOOR_TOLERANCE)
    return evaluate(rec, scene, time.perf_counter() - t0, time.process_time() - c0)


def room(num_images: int, seed: int, threads: int) -> dict[str, Any]:
    scene = make_room_scene(RoomOptions(num_images=num_images, num_points=60 * num_images,
                                        seed=seed))  # fmt: skip
    out: dict[str, Any] = {
        "scene": f"{num_images} images, {scene.reconstruction.num_points3D()} points, "
        f"{scene.reconstruction.compute_num_observations()} observations; OPENCV_FISHEYE "
        "~150 deg handed out as SIMPLE_RADIAL x1.4 f, rotations 8 deg, centres 1 m, points 1 m off",
        "threads": threads,
    }
    cfg = Config(refine=RefineConfig(plots=False, seed=seed, threads=threads))
    t0, c0 = time.perf_counter(), time.process_time()
    res = refine(Model.from_reconstruction(scene.reconstruction), cfg)
    out["radsfm refine (auto)"] = {
        **evaluate(res.reconstruction, scene, time.perf_counter() - t0, time.process_time() - c0),
        "chosen": res.stats["selection"].get("chosen"),
        "timings": res.timings,
    }
    out["colmap BA, SIMPLE_RADIAL as handed out"] = colmap_way(scene, None, threads)
    out["colmap BA, OPENCV_FISHEYE by hand"] = colmap_way(scene, "OPENCV_FISHEYE", threads)
    out["noise floor: BA from the truth, converged"] = noise_floor(scene, threads)
    return out


CHESSBOARD = "ros-fisheye-chessboard/mono"


def _coverage_grid(rec: pycolmap.Reconstruction) -> np.ndarray:
    """40 x 30 pixels over the bounding box of every detected corner (the calibration's
    coverage: the dense-grid error is taken there)."""
    corners = np.vstack([np.array([p.xy for p in im.points2D]) for im in rec.images.values()])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 40), np.linspace(lo[1], hi[1], 30))
    return np.column_stack([gx.ravel(), gy.ravel()])


def _board_errors(rec, ref, grid: np.ndarray, wall: float, cpu: float) -> dict[str, Any]:
    truth = ref.cameras[1]
    posed = [i for i, im in rec.images.items() if im.has_pose]
    cams = sorted({int(rec.images[i].camera_id) for i in posed})
    cam = rec.cameras[cams[0]]
    f = float(np.mean([cam.params[i] for i in cam.focal_length_idxs()]))
    f_ref = float(np.mean([truth.params[i] for i in truth.focal_length_idxs()]))
    rot = [
        rotation_angle_deg(rec.images[i].cam_from_world().rotation.matrix(),
                           ref.images[i].cam_from_world().rotation.matrix())
        for i in posed
    ]  # fmt: skip
    return {
        "camera_model": cam.model_name,
        "cameras": len(cams),
        "views_posed": len(posed),
        "focal_error_rel": abs(f / f_ref - 1),
        "grid_error_px": grid_error_px(cam, truth, grid),
        "median_rotation_error_deg": float(np.median(rot)),
        "max_rotation_error_deg": float(np.max(rot)),
        "wall_s": wall,
        "cpu_s": cpu,
    }


def chessboard(root, threads: int, seed: int = 0) -> dict[str, Any]:
    """The chessboard rows of the module docstring; {"skipped": why} without the data."""
    from radsfm.datasets.chessboard import ChessboardError, chessboard_model

    folder = Path(root) / CHESSBOARD
    if not folder.is_dir():
        return {"skipped": f"{folder} is absent"}
    try:
        ref, _ = chessboard_model(folder, (8, 6))  # OpenCV's fisheye calibration: the reference
        guess, _ = chessboard_model(folder, (8, 6), calibration="none")
    except ChessboardError as e:
        return {"skipped": str(e)}
    grid = _coverage_grid(ref)
    out: dict[str, Any] = {"threads": threads}
    cfg = Config(refine=RefineConfig(plots=False, fix_points=True, seed=seed, threads=threads))
    t0, c0 = time.perf_counter(), time.process_time()
    res = refine(Model.from_reconstruction(guess), cfg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    out["radsfm refine (auto)"] = _board_errors(res.reconstruction, ref, grid, wall, cpu)
    for name, model_name in (("as handed out", None), ("OPENCV_FISHEYE by hand", "OPENCV_FISHEYE")):
        rec = pycolmap.Reconstruction(guess)
        t0, c0 = time.perf_counter(), time.process_time()
        if model_name:
            rec.cameras[1] = convert_camera(rec.cameras[1], model_name)
        try:
            bundle_adjust(rec, MAX_ERROR_PX, MIN_TRI_ANGLE, 100, threads, fix_points=True,
                          principal_point=True)  # fmt: skip
        except (RuntimeError, ValueError) as e:
            out[f"colmap BA, {name}"] = {"failed": f"{type(e).__name__}: {e}"}
            continue
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        out[f"colmap BA, {name}"] = _board_errors(rec, ref, grid, wall, cpu)
    return out


def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def run(quick: bool = False, seed: int = 0, console=None, data=None) -> dict[str, Any]:
    figures: dict[str, Any] = {"seed": seed, "rooms": {}}
    for n in (20,) if quick else (60, 120):
        for threads in (1, 2):
            figures["rooms"][f"{n} images, {threads} thread(s)"] = room(n, seed, threads)
    figures["chessboard"] = chessboard(data_root(data), 2, seed)
    if console is not None:
        from rich.table import Table

        t = Table(title="radsfm bench refine", header_style="bold")
        cols = ("scene", "method", "rot deg", "centre m", "point m", "grid px", "obs", "s", "cpu s")
        for c in cols:
            t.add_column(c, justify="left" if c in ("scene", "method") else "right")
        for name, row in figures["rooms"].items():
            for method, r in row.items():
                if not isinstance(r, dict) or "timings" in r and "wall_s" not in r:
                    continue
                if "failed" in r or "median_rotation_error_deg" not in r:
                    t.add_row(name, method, "failed", *[""] * (len(cols) - 3))
                    continue
                t.add_row(
                    name,
                    method,
                    _fmt(r["median_rotation_error_deg"], ".4f"),
                    _fmt(r["median_center_error_m"], ".4f"),
                    _fmt(r["median_point_error_m"], ".4f"),
                    _fmt(r["median_grid_error_px"], ".3f"),
                    f"{r['observations_kept']}/{r['observations_truth']}",
                    f"{r['wall_s']:.1f}",
                    _fmt(r.get("cpu_s"), ".1f"),
                )
        console.print(t)
        print_chessboard(figures["chessboard"], console)
    return figures


def print_chessboard(board: dict[str, Any], console) -> None:
    from rich.table import Table

    if "skipped" in board:
        console.print(f"chessboard rows skipped: {board['skipped']}")
        return
    t = Table(title="fisheye chessboard from a guessed pinhole (points fixed)", header_style="bold")
    cols = ("method", "model", "views", "f err %", "grid px", "rot med", "rot max", "s", "cpu s")
    for c in cols:
        t.add_column(c, justify="left" if c in ("method", "model") else "right")
    for method, r in board.items():
        if not isinstance(r, dict):
            continue
        if "failed" in r:
            t.add_row(method, "failed", *[""] * (len(cols) - 2))
            continue
        t.add_row(
            method,
            r["camera_model"],
            f"{r['views_posed']} on {r['cameras']}",
            f"{100 * r['focal_error_rel']:.3f}",
            f"{r['grid_error_px']:.3f}",
            f"{r['median_rotation_error_deg']:.3f}",
            f"{r['max_rotation_error_deg']:.3f}",
            f"{r['wall_s']:.1f}",
            f"{r['cpu_s']:.1f}",
        )
    console.print(t)

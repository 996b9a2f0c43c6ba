"""COLMAP's way of (re-)triangulating known tracks, as the peer to compare against.

For every track of a copy of the model:

1. ``pycolmap.estimate_triangulation``: LO-RANSAC over the track's observations,
   minimal/non-minimal DLT on the *undistorted* rays, inliers scored in the
   distorted image (``REPROJECTION_ERROR`` with ``max_error_px``, as COLMAP's
   ``IncrementalTriangulator::Complete`` does for existing tracks) or by ray
   angle (``ANGULAR_ERROR``, as ``IncrementalTriangulator::Create``), with the
   ``min_tri_angle`` check. Outlier observations are removed from the track,
   failed tracks are deleted.
2. Point-only Ceres bundle adjustment of the reprojection error in the
   distorted image: all images are in the ``BundleAdjustmentConfig``, every
   frame's ``rig_from_world`` and every camera's intrinsics are constant, only
   the 3D points are free.
3. COLMAP's post-BA filter (``ObservationManager.filter_all_points3D``):
   observations with reprojection error above ``max_error_px``, negative depth
   or insufficient triangulation angle are removed.

``pycolmap.triangulate_points`` is not offered as a mode: it re-creates the
tracks from the matches of a COLMAP database and needs the database and image
paths, whereas this baseline re-triangulates the tracks of the given model.
"""

from __future__ import annotations

import math
import time
from typing import Literal

import numpy as np
import pycolmap

__all__ = ["colmap_retriangulate"]

# COLMAP samples exhaustively for short tracks (IncrementalTriangulator).
_EXHAUSTIVE_SAMPLING_THRESHOLD = 15


def _triangulation_options(
    n: int,
    residual: str,
    max_error_px: float,
    max_angle_error_deg: float,
    min_tri_angle_deg: float,
    seed: int,
    exhaustive_sampling: bool,
) -> pycolmap.EstimateTriangulationOptions:
    options = pycolmap.EstimateTriangulationOptions()
    options.min_tri_angle = math.radians(min_tri_angle_deg)
    if residual == "reprojection":
        options.residual_type = pycolmap.TriangulationResidualType.REPROJECTION_ERROR
        options.ransac.max_error = float(max_error_px)
    elif residual == "angular":
        options.residual_type = pycolmap.TriangulationResidualType.ANGULAR_ERROR
        options.ransac.max_error = math.radians(max_angle_error_deg)
    else:
        raise ValueError(f"residual must be 'reprojection' or 'angular', got {residual!r}")
    options.ransac.confidence = 0.9999
    options.ransac.min_inlier_ratio = 0.02
    options.ransac.max_num_trials = 10000
    options.ransac.random_seed = seed
    if exhaustive_sampling and n <= _EXHAUSTIVE_SAMPLING_THRESHOLD:
        options.ransac.min_num_trials = math.comb(n, 2)
    return options


def colmap_retriangulate(
    reconstruction: pycolmap.Reconstruction,
    max_error_px: float = 4.0,
    min_tri_angle_deg: float = 1.5,
    refine: bool = True,
    *,
    residual: Literal["reprojection", "angular"] = "reprojection",
    max_angle_error_deg: float = 2.0,
    exhaustive_sampling: bool = True,
    filter_points: bool = True,
    ba_max_num_iterations: int = 100,
    ba_loss: Literal["TRIVIAL", "SOFT_L1", "HUBER", "CAUCHY"] = "TRIVIAL",
    ba_loss_scale: float = 1.0,
    num_threads: int = -1,
    seed: int = 0,
) -> tuple[pycolmap.Reconstruction, dict]:
    """Re-triangulate every track of a copy of ``reconstruction`` COLMAP's way.

    Args:
        reconstruction: input model; it is not modified.
        max_error_px: RANSAC inlier threshold (``residual="reprojection"``) and
            post-BA filter threshold, in pixels of the distorted image.
        min_tri_angle_deg: minimum triangulation angle (RANSAC model check and
            post-BA filter).
        refine: run the point-only bundle adjustment.
        residual: RANSAC residual; ``"angular"`` uses ``max_angle_error_deg``.
        exhaustive_sampling: as COLMAP's ``TriangulateTrack``, force at least
            ``C(n, 2)`` RANSAC trials for tracks of length n <= 15 (the bulk
            of the RANSAC time on short tracks).
        filter_points: apply COLMAP's post-BA observation filter.
        ba_max_num_iterations, ba_loss, ba_loss_scale, num_threads: Ceres options.
        seed: RANSAC seed (deterministic results).

    Returns:
        ``(new_reconstruction, stats)``; ``stats`` has the timings per stage in
        seconds (``time_copy``, ``time_estimate_triangulation`` of which
        ``time_estimate_triangulation_calls`` inside pycolmap,
        ``time_bundle_adjustment``, ``time_filter``, ``time_total``), point and
        observation counts in/out, ``failed_tracks`` (ids of the input points
        whose RANSAC failed or kept < 2 inliers), the number of RANSAC outlier
        and filtered observations, and the BA summary.
    """
    t_start = time.perf_counter()
    rec = pycolmap.Reconstruction(reconstruction)
    stats: dict = {
        "points_in": rec.num_points3D(),
        "observations_in": rec.compute_num_observations(),
    }
    t_copy = time.perf_counter()
    stats["time_copy"] = t_copy - t_start

    # --- 1. LO-RANSAC triangulation per track ----------------------------------
    keypoints: dict[int, np.ndarray] = {}
    poses: dict[int, pycolmap.Rigid3d] = {}
    cameras: dict[int, pycolmap.Camera] = {}
    for image_id, image in rec.images.items():
        if not image.has_pose:
            continue
        keypoints[image_id] = np.array([p.xy for p in image.points2D]).reshape(-1, 2)
        poses[image_id] = image.cam_from_world()
        cameras[image_id] = rec.cameras[image.camera_id]

    option_cache: dict[int, pycolmap.EstimateTriangulationOptions] = {}
    failed: list[int] = []
    num_ransac_outliers = 0
    t_calls = 0.0
    updates: list[tuple[int, np.ndarray, list[tuple[int, int]]]] = []
    for point3D_id, point3D in rec.points3D.items():
        elements = [(e.image_id, e.point2D_idx) for e in point3D.track.elements]
        elements = [e for e in elements if e[0] in keypoints]
        n = len(elements)
        if n < 2:
            failed.append(point3D_id)
            continue
        options = option_cache.get(n)
        if options is None:
            options = _triangulation_options(
                n,
                residual,
                max_error_px,
                max_angle_error_deg,
                min_tri_angle_deg,
                seed,
                exhaustive_sampling,
            )
            option_cache[n] = options
        points = np.array([keypoints[i][j] for i, j in elements])
        track_poses = [poses[i] for i, _ in elements]
        track_cameras = [cameras[i] for i, _ in elements]
        t0 = time.perf_counter()
        result = pycolmap.estimate_triangulation(points, track_poses, track_cameras, options)
        t_calls += time.perf_counter() - t0
        if result is None:
            failed.append(point3D_id)
            continue
        inliers = np.asarray(result["inliers"], dtype=bool)
        if inliers.sum() < 2:
            failed.append(point3D_id)
            continue
        outliers = [e for e, ok in zip(elements, inliers, strict=False) if not ok]
        num_ransac_outliers += len(outliers)
        updates.append((point3D_id, np.asarray(result["xyz"], dtype=np.float64), outliers))

    for point3D_id in failed:
        rec.delete_point3D(point3D_id)
    for point3D_id, xyz, outliers in updates:
        rec.point3D(point3D_id).xyz = xyz
        for image_id, point2D_idx in outliers:
            rec.delete_observation(image_id, point2D_idx)
    t_tri = time.perf_counter()
    stats["time_estimate_triangulation"] = t_tri - t_copy
    stats["time_estimate_triangulation_calls"] = t_calls
    stats["failed_tracks"] = failed
    stats["num_failed_tracks"] = len(failed)
    stats["num_ransac_outlier_observations"] = num_ransac_outliers
    stats["points_triangulated"] = rec.num_points3D()

    # --- 2. point-only bundle adjustment ---------------------------------------
    stats["ba_summary"] = None
    if refine and rec.num_points3D() > 0:
        ba_options = pycolmap.BundleAdjustmentOptions()
        ba_options.refine_focal_length = False
        ba_options.refine_principal_point = False
        ba_options.refine_extra_params = False
        ba_options.refine_rig_from_world = False
        ba_options.refine_sensor_from_rig = False
        ba_options.refine_points3D = True
        ba_options.print_summary = False
        ba_options.ceres.loss_function_type = getattr(pycolmap.LossFunctionType, ba_loss)
        ba_options.ceres.loss_function_scale = ba_loss_scale
        ba_options.ceres.solver_options.max_num_iterations = ba_max_num_iterations
        ba_options.ceres.solver_options.num_threads = num_threads

        config = pycolmap.BundleAdjustmentConfig()
        for image_id in keypoints:
            config.add_image(image_id)
        for camera_id in rec.cameras:
            config.set_constant_cam_intrinsics(camera_id)
        for frame_id in rec.frames:
            config.set_constant_rig_from_world_pose(frame_id)

        adjuster = pycolmap.create_default_bundle_adjuster(ba_options, config, rec)
        summary = adjuster.solve()
        stats["ba_summary"] = {
            "termination_type": str(summary.termination_type),
            "usable": bool(summary.is_solution_usable()),
            "num_residuals": int(summary.num_residuals),
            "brief_report": summary.brief_report(),
        }
    t_ba = time.perf_counter()
    stats["time_bundle_adjustment"] = t_ba - t_tri

    # --- 3. COLMAP's post-BA filter --------------------------------------------
    stats["num_filtered_observations"] = 0
    if filter_points and rec.num_points3D() > 0:
        manager = pycolmap.ObservationManager(rec)
        stats["num_filtered_observations"] = int(
            manager.filter_all_points3D(max_error_px, min_tri_angle_deg)
        )
    t_end = time.perf_counter()
    stats["time_filter"] = t_end - t_ba
    stats["time_total"] = t_end - t_start

    rec.update_point_3d_errors()
    stats["points_out"] = rec.num_points3D()
    stats["observations_out"] = rec.compute_num_observations()
    return rec, stats

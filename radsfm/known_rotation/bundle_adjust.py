"""The final bundle adjustment of known-rotation SfM: pycolmap / Ceres over points, translations
and intrinsics (focal length, distortion; principal point fixed), rotations held exactly
(``constant_rig_from_world_rotation``), a Cauchy loss at ``max_error``; and its guard
(``guard_bundle_adjustment``), which undoes what the adjustment made worse.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pycolmap

from radsfm.config import KnownRotationConfig
from radsfm.geometry import rotation_angle_deg

BA_FUNCTION_TOLERANCE = 1e-6


def final_cost(summary) -> float:
    """Ceres' final cost of a pycolmap BA summary (inf if unavailable)."""
    ceres = getattr(summary, "ceres_summary", None)
    cost = getattr(ceres, "final_cost", None)
    if cost is None:
        m = re.search(r"Final cost: ([0-9.eE+-]+)", summary.brief_report())
        cost = float(m.group(1)) if m else math.inf
    return float(cost)


def bundle_adjust(
    rec: pycolmap.Reconstruction,
    image_ids: list[int],
    config: KnownRotationConfig,
    R_in: np.ndarray,
    all_ids: np.ndarray,
) -> dict[str, Any]:
    """Points, translations, focal lengths and distortion by Ceres; rotations constant."""
    opts = pycolmap.BundleAdjustmentOptions()
    opts.refine_focal_length = True
    opts.refine_principal_point = False
    opts.refine_extra_params = True
    opts.refine_rig_from_world = True
    opts.constant_rig_from_world_rotation = True
    opts.refine_sensor_from_rig = False
    opts.refine_points3D = True
    opts.print_summary = False
    opts.ceres.solver_options.max_num_iterations = int(config.ba_max_iterations)
    # Stop when an iteration lowers the cost by less than this fraction (Ceres' own default;
    # COLMAP's BA options set 0, so every adjustment ran its 100 iterations)
    opts.ceres.solver_options.function_tolerance = BA_FUNCTION_TOLERANCE
    # Robust loss at the outlier threshold: the LP removed radial outliers, but an observation
    # can be consistent with its radial line and still far off along it (depth is not observed).
    opts.ceres.loss_function_type = pycolmap.LossFunctionType.CAUCHY
    opts.ceres.loss_function_scale = float(config.max_error)
    cfg = pycolmap.BundleAdjustmentConfig()
    for iid in image_ids:
        cfg.add_image(iid)
    # Gauge (rotations known): one camera's translation and one point fix translation and scale.
    first = rec.images[image_ids[0]]
    cfg.set_constant_rig_from_world_pose(first.frame_id)
    c0 = first.projection_center()
    far = max(rec.points3D.items(), key=lambda kv: np.linalg.norm(kv[1].xyz - c0), default=None)
    if far is not None:
        cfg.add_constant_point(int(far[0]))
    adjuster = pycolmap.create_default_bundle_adjuster(opts, cfg, rec)
    summary = adjuster.solve()
    index = {int(i): k for k, i in enumerate(all_ids)}
    change = max(
        (rotation_angle_deg(rec.images[iid].cam_from_world().rotation.matrix(), R_in[index[iid]])
         for iid in image_ids),
        default=0.0,
    )  # fmt: skip
    return {
        "termination_type": str(summary.termination_type),
        "usable": bool(summary.is_solution_usable()),
        "num_residuals": int(summary.num_residuals),
        "rotations": "constant",
        "loss": f"cauchy (scale {config.max_error:g} px)",
        "max_rotation_change_deg": change,
        "brief_report": summary.brief_report(),
        "final_cost": final_cost(summary),
    }


def guard_bundle_adjustment(
    rec: pycolmap.Reconstruction,
    before: pycolmap.Reconstruction,
    image_ids: list[int],
    cam_records: list[dict[str, Any]],
    config: KnownRotationConfig,
    ba: dict[str, Any],
    warnings: list[str],
) -> pycolmap.Reconstruction:
    """The bundle adjustment is kept only where it made sense. First, a camera whose focal length
    left ``focal_range`` (or is not finite) goes back to its upgraded camera and pose of before
    the adjustment, reported in its record; then, when Ceres reports an unusable solution or the
    median reprojection error (over the points) grew, the model before it is kept
    (``ba["kept"]`` says which and why)."""

    def median_error(r: pycolmap.Reconstruction) -> float:
        """Median over the 3D points of their mean reprojection error (px)."""
        e = np.array([p.error for p in r.points3D.values()], dtype=np.float64)
        e = e[np.isfinite(e) & (e >= 0)]
        return float(np.median(e)) if e.size else math.inf

    lo, hi = config.focal_range
    by_id = {c["image_id"]: c for c in cam_records}
    for iid in image_ids:
        im = rec.images[iid]
        cam = im.camera
        f = float(cam.mean_focal_length())
        diag = math.hypot(cam.width, cam.height)
        if math.isfinite(f) and lo * diag <= f <= hi * diag:
            continue
        old = before.images[iid]
        rec.cameras[cam.camera_id] = old.camera
        rec.frames[im.frame_id].rig_from_world = before.frames[old.frame_id].rig_from_world
        by_id[iid]["ba_rejected_focal_px"] = f
        warnings.append(
            f"image {iid} ({im.name}): the bundle adjustment moved its focal length to {f:.4g} px "
            f"(outside focal_range [{lo:g}, {hi:g}] x the diagonal); its upgraded camera is kept"
        )
    before.update_point_3d_errors()
    rec.update_point_3d_errors()
    med_before, med_after = median_error(before), median_error(rec)
    ba["median_error_before_px"], ba["median_error_after_px"] = med_before, med_after
    # A re-run on a converged model can move the median by rounding: 0.1% is not "worse".
    if not ba.get("usable", True) or not med_after <= med_before * (1 + 1e-3):
        why = (
            "Ceres reported an unusable solution"
            if not ba.get("usable", True)
            else f"it raised the median reprojection error ({med_before:.3g} -> {med_after:.3g} px)"
        )
        ba["kept"] = f"before (bundle adjustment undone: {why})"
        warnings.append(f"the bundle adjustment was undone: {why}")
        return before
    ba["kept"] = "after"
    return rec

"""The final bundle adjustment of known-rotation SfM: pycolmap / Ceres over points, translations
and intrinsics (focal length, distortion; principal point fixed), rotations held exactly
(``constant_rig_from_world_rotation``), a Cauchy loss at ``max_error``.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
import pycolmap

from radsfm.config import KnownRotationConfig
from radsfm.geometry import rotation_angle_deg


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

"""The state of a model in ``radsfm refine``: its errors on the input's observations, its cost
(the auto score at one noise scale) and cameras (``model_state``), and whether it is worse than
the input in what a user of COLMAP compares (``worse_than_input``)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pycolmap

from radsfm.localize.joint_refinement import refined_param_indices
from radsfm.rational import truncated_score
from radsfm.report.stats import error_stats


def cameras_summary(rec: pycolmap.Reconstruction) -> list[dict[str, Any]]:
    used: dict[int, int] = {}
    for im in rec.images.values():
        if im.has_pose:
            used[int(im.camera_id)] = used.get(int(im.camera_id), 0) + 1
    return [
        {
            "camera_id": int(cid),
            "model": rec.cameras[cid].model_name,
            "params": [float(v) for v in rec.cameras[cid].params],
            "images": n,
        }
        for cid, n in sorted(used.items())
    ]


def model_state(rec, e: np.ndarray, max_error: float, sigma: float) -> dict[str, Any]:
    """Error statistics of ``rec`` from its errors ``e`` on the input's observations (dropped
    ones, inf, count at max_error in the cost) and its size."""
    kept = np.isfinite(e)
    k = sum(len(refined_param_indices(rec.cameras[c["camera_id"]])) for c in cameras_summary(rec))
    return {
        "cost": truncated_score(e, max_error, k, sigma),
        "observations_kept": int(kept.sum()),
        "observations_input": len(e),
        "reprojection_error_px": error_stats(e[kept]),
        "images_registered": int(rec.num_reg_images()),
        "points": int(rec.num_points3D()),
        "cameras": cameras_summary(rec),
    }


def worse_than_input(
    state: dict[str, Any],
    state_in: dict[str, Any],
    e: np.ndarray,
    e_in: np.ndarray,
    max_error: float,
    min_kept_inliers: float,
) -> list[str]:
    """Why the model of ``state`` (errors ``e`` on the input's observations, inf where dropped)
    is worse than the input (``state_in``, ``e_in``); empty when it is not. The robust cost alone
    can fall while the median rises (the truncated sum rewards moving a few gross errors) or
    while inliers are dropped, which a user comparing models would call worse."""
    why = []
    a, b = state["reprojection_error_px"], state_in["reprojection_error_px"]
    if a["count"] == 0:  # e.g. an unusable camera: every error is inf
        why.append("no observation of the input is imaged by the model")
    for key in ("median", "mean"):
        if a["count"] and not a[key] <= b[key]:
            why.append(f"{key} error {a[key]:.4g} px > input's {b[key]:.4g} px")
    inl = e_in <= max_error
    kept = int(np.sum(np.isfinite(e) & inl))
    if kept < min_kept_inliers * int(inl.sum()):
        why.append(
            f"kept {kept} of the input's {int(inl.sum())} observations within {max_error:g} px "
            f"(< {100 * min_kept_inliers:g}%)"
        )
    if state["images_registered"] < state_in["images_registered"]:
        why.append(
            f"{state['images_registered']} images registered < input's "
            f"{state_in['images_registered']}"
        )
    return why

"""Report pieces of ``known_rotation_sfm``: removed outliers per image, the bisection per
component."""

from __future__ import annotations

from typing import Any

import numpy as np

from radsfm.known_rotation.bisection import KnownRotationResult


def per_image(outliers: np.ndarray, obs_cam: np.ndarray, image_ids: np.ndarray) -> dict[str, int]:
    """Removed outlier observations per image id (JSON keys: strings), images with none left
    out."""
    counts = np.bincount(obs_cam[outliers], minlength=len(image_ids))
    return {str(int(image_ids[k])): int(counts[k]) for k in np.flatnonzero(counts)}


def bisection_stats(lp: KnownRotationResult) -> list[dict[str, Any]]:
    """Per connected component: its LP's size and method, eps, and every bisection step."""
    return [
        {
            "component": c,
            "cameras": len(comp.cameras),
            "points": comp.num_points,
            "observations": comp.num_observations,
            "lp_rows": comp.lp_rows,
            "lp_cols": comp.lp_cols,
            "lp_nonzeros": comp.lp_nonzeros,
            "lp_method": comp.lp_method,
            "eps": comp.eps,
            "eps_lower": comp.eps_lower,
            "outlier_rounds": comp.outlier_rounds,
            "steps": [
                {
                    "eps": s.eps,
                    "feasible": s.feasible,
                    "max_residual": s.max_residual,
                    "slack": s.slack,
                    "lp_time_s": s.lp_time,
                    "status": s.status,
                }
                for s in comp.steps
            ],
        }
        for c, comp in enumerate(lp.components)
    ]

"""Error statistics for reports (pure numpy)."""

from __future__ import annotations

from typing import Any

import numpy as np


def error_stats(errors: np.ndarray) -> dict[str, Any]:
    """mean, median, p90, p99, max (px) over the finite errors, and how many were not finite."""
    e = np.asarray(errors, dtype=float)
    finite = e[np.isfinite(e)]
    out: dict[str, Any] = {"count": int(finite.size), "non_finite": int(e.size - finite.size)}
    if finite.size == 0:
        out.update({k: None for k in ("mean", "median", "p90", "p99", "max", "rms")})
        return out
    out.update(
        {
            "mean": float(finite.mean()),
            "median": float(np.median(finite)),
            "p90": float(np.percentile(finite, 90)),
            "p99": float(np.percentile(finite, 99)),
            "max": float(finite.max()),
            "rms": float(np.sqrt(np.mean(finite**2))),
        }
    )
    return out


def error_vs_radius(
    radius: np.ndarray, before: np.ndarray, after: np.ndarray, keep: np.ndarray, bins: int = 10
) -> list[dict[str, Any]]:
    """Median/mean error before and after per bin of distance from the principal point.

    ``radius`` is normalised by the half image diagonal (0 = principal point, 1 = corner).
    """
    edges = np.linspace(0.0, max(1.0, float(np.nanmax(radius)) if radius.size else 1.0), bins + 1)
    rows = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        m = (radius >= lo) & (radius < hi) if hi < edges[-1] else (radius >= lo) & (radius <= hi)
        b = before[m & keep]
        a = after[m & keep]
        b, a = b[np.isfinite(b)], a[np.isfinite(a)]
        rows.append(
            {
                "radius_from": float(lo),
                "radius_to": float(hi),
                "observations": int(m.sum()),
                "kept": int((m & keep).sum()),
                "median_before_px": float(np.median(b)) if b.size else None,
                "median_after_px": float(np.median(a)) if a.size else None,
                "mean_before_px": float(np.mean(b)) if b.size else None,
                "mean_after_px": float(np.mean(a)) if a.size else None,
            }
        )
    return rows

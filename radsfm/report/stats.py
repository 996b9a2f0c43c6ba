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
    median, p90, p99 = _order_statistics(finite, (50.0, 90.0, 99.0))
    out.update(
        {
            "mean": float(finite.mean()),
            "median": median,
            "p90": p90,
            "p99": p99,
            "max": float(finite.max()),
            "rms": float(np.sqrt(np.mean(finite**2))),
        }
    )
    return out


def _order_statistics(x: np.ndarray, qs: tuple[float, ...]) -> list[float]:
    """np.percentile(x, q) (its default linear method) for every q of ``qs``, with one
    partition of a copy of ``x`` for all of them (np.median and np.percentile partition once
    each); the same floats as numpy's, whose interpolation this repeats."""
    n = x.size
    pos = [q / 100.0 * (n - 1) for q in qs]
    lo = [int(np.floor(p)) for p in pos]
    kth = sorted({k for k0 in lo for k in (k0, min(k0 + 1, n - 1))})
    part = np.partition(x, kth)
    out = []
    for p, k0 in zip(pos, lo, strict=True):
        a, b, t = part[k0], part[min(k0 + 1, n - 1)], p - k0
        d = b - a
        out.append(float(b - d * (1 - t) if t >= 0.5 else a + d * t))  # numpy's _lerp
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

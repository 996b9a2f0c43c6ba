"""Error statistics for reports (one pass each in the core: ``_core.summarize_errors``,
``_core.errors_by_radius``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from radsfm import _core


def error_stats(errors: np.ndarray, mask: np.ndarray | None = None) -> dict[str, Any]:
    """mean, median, p90, p99, max (px) over the finite errors (of ``errors[mask]``), and how
    many were not finite. One pass in the core (``_core.summarize_errors``): the median and
    percentiles are np.median's / np.percentile's floats, without numpy's mask, copy and
    partition per statistic (a third of a second on the three summaries of a million errors)."""
    e = np.ascontiguousarray(errors, dtype=np.float64).reshape(-1)
    m = None if mask is None else np.ascontiguousarray(mask, dtype=bool).reshape(-1)
    s = _core.summarize_errors(e, m, [50.0, 90.0, 99.0])
    out: dict[str, Any] = {"count": int(s["count"]), "non_finite": int(s["non_finite"])}
    if s["count"] == 0:
        out.update({k: None for k in ("mean", "median", "p90", "p99", "max", "rms")})
        return out
    median, p90, p99 = (float(v) for v in s["percentiles"])
    out.update(
        {
            "mean": float(s["mean"]),
            "median": median,
            "p90": p90,
            "p99": p99,
            "max": float(s["max"]),
            "rms": float(s["rms"]),
        }
    )
    return out


def error_vs_radius(
    radius: np.ndarray, before: np.ndarray, after: np.ndarray, keep: np.ndarray, bins: int = 10
) -> list[dict[str, Any]]:
    """Median/mean error before and after per bin of distance from the principal point.

    ``radius`` is normalised by the half image diagonal (0 = principal point, 1 = corner). Bins
    are half-open [lo, hi) except the last, [lo, hi], over [0, max(1, largest finite radius)];
    a non-finite radius is in no bin. One pass in the core (``_core.errors_by_radius``: a bin
    index per observation, a counting sort of the kept finite errors by bin, a selection for
    each bin's median): np.median's floats and np.linspace's edges.
    """

    def f64(a):
        return np.ascontiguousarray(a, dtype=np.float64).reshape(-1)

    edges, rows = _core.errors_by_radius(
        f64(radius), f64(before), f64(after), np.ascontiguousarray(keep, dtype=bool), bins
    )
    return [
        {
            "radius_from": float(edges[k]),
            "radius_to": float(edges[k + 1]),
            "observations": int(r["observations"]),
            "kept": int(r["kept"]),
            "median_before_px": float(r["median_before"]) if r["count_before"] else None,
            "median_after_px": float(r["median_after"]) if r["count_after"] else None,
            "mean_before_px": float(r["mean_before"]) if r["count_before"] else None,
            "mean_after_px": float(r["mean_after"]) if r["count_after"] else None,
        }
        for k, r in enumerate(rows)
    ]


def histogram_summary(
    values: np.ndarray,
    max_error: float,
    median: float | None = None,
    mask: np.ndarray | None = None,
) -> dict[str, Any]:
    """What ``plot_error_histograms`` draws of one set of errors (``values[mask]``): the counts
    of its 60 bins over [0, 3 max_error] (errors above counted in the last bin), how many are
    above, the median and the count. Small and picklable: a command computes it where the errors
    are (``median``: one it already has) and sends the plot process kilobytes instead of the
    errors themselves. One pass in the core (bin floor(60 v / hi) clamped, as np.histogram's bins
    without its search over the edges)."""
    v = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    m = None if mask is None else np.ascontiguousarray(mask, dtype=bool).reshape(-1)
    s = _core.summarize_errors(v, m, [50.0] if median is None else [], 3.0 * max_error, 60)
    if median is None and s["count"]:
        median = float(s["percentiles"][0])
    return {
        "counts": np.asarray(s["histogram"], np.int64),
        "over": int(s["over"]),
        "median": median,
        "size": int(s["count"]),
    }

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


def median(x: np.ndarray) -> float:
    """np.median of a non-empty array without NaNs, the same float: the middle element, or the
    mean of the two middle ones as (a + b) / 2. (np.median also checks for NaN through numpy.ma,
    whose import alone costs a command tens of milliseconds.)"""
    n = x.size
    k = n // 2
    if n % 2:
        return float(np.partition(x, k)[k])
    part = np.partition(x, [k - 1, k])
    return float((part[k - 1] + part[k]) / 2.0)


def error_vs_radius(
    radius: np.ndarray, before: np.ndarray, after: np.ndarray, keep: np.ndarray, bins: int = 10
) -> list[dict[str, Any]]:
    """Median/mean error before and after per bin of distance from the principal point.

    ``radius`` is normalised by the half image diagonal (0 = principal point, 1 = corner). Bins
    are half-open [lo, hi) except the last, [lo, hi]; a non-finite radius is in no bin. One pass
    over the observations: each gets its bin index, counts and sums come from ``np.bincount``,
    and the medians from one stable sort of the (small integer) bin indices, which splits the
    errors into per-bin runs (no mask over all observations per bin).
    """
    radius = np.asarray(radius, dtype=float)
    finite_r = np.isfinite(radius)
    top = max(1.0, float(np.max(radius[finite_r])) if finite_r.any() else 1.0)
    edges = np.linspace(0.0, top, bins + 1)
    # bin k holds edges[k] <= r < edges[k + 1]; r == edges[-1] joins the last bin; "bins" is
    # the index of the observations outside every bin (non-finite radius, or below 0)
    idx = np.searchsorted(edges, radius, side="right") - 1
    idx = np.where(finite_r & (radius >= 0), np.minimum(idx, bins - 1), bins)
    small = idx.astype(np.int16)
    observations = np.bincount(small, minlength=bins + 1)
    kept = np.bincount(small[keep], minlength=bins + 1)
    per_bin = {}
    for name, e in (("before", before), ("after", after)):
        sel = keep & np.isfinite(e)
        b_idx, vals = small[sel], np.asarray(e, dtype=float)[sel]
        counts = np.bincount(b_idx, minlength=bins + 1)
        sums = np.bincount(b_idx, weights=vals, minlength=bins + 1)
        runs = vals[np.argsort(b_idx, kind="stable")]  # radix sort: bin by bin, in order
        starts = np.concatenate([[0], np.cumsum(counts)])
        per_bin[name] = [
            (median(runs[starts[k] : starts[k + 1]]), float(sums[k] / counts[k]))
            if counts[k]
            else (None, None)
            for k in range(bins)
        ]
    return [
        {
            "radius_from": float(edges[k]),
            "radius_to": float(edges[k + 1]),
            "observations": int(observations[k]),
            "kept": int(kept[k]),
            "median_before_px": per_bin["before"][k][0],
            "median_after_px": per_bin["after"][k][0],
            "mean_before_px": per_bin["before"][k][1],
            "mean_after_px": per_bin["after"][k][1],
        }
        for k in range(bins)
    ]


def histogram_summary(
    values: np.ndarray, max_error: float, median: float | None = None
) -> dict[str, Any]:
    """What ``plot_error_histograms`` draws of one set of errors: the counts of its 60 bins over
    [0, 3 max_error] (errors above counted in the last bin), how many are above, the median and
    the count. Small and picklable: a command computes it where the errors are (``median``: one
    it already has) and sends the plot process kilobytes instead of the errors themselves."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    hi = 3.0 * max_error
    # np.histogram's bins by index arithmetic, not its search over the edges (4x slower on a
    # million errors): bin floor(60 v / hi), errors <= 0 in the first, >= hi in the last
    index = np.clip(np.floor(v * (60.0 / hi)), 0, 59).astype(np.intp)
    counts = np.bincount(index, minlength=60)
    if median is None and v.size:
        median = float(np.median(v))
    return {"counts": counts, "over": int(np.sum(v > hi)), "median": median, "size": int(v.size)}

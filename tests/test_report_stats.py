"""The report's error statistics (radsfm.report.stats)."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.parametrize("n", [1, 2, 3, 10, 11, 1001, 100_000])
def test_error_stats_percentiles_are_numpys(n):
    """report.stats computes the median and percentiles with one partition: the same floats as
    np.median / np.percentile."""
    from radsfm.report.stats import error_stats

    rng = np.random.default_rng(n)
    e = rng.gamma(2.0, 1.0, n)
    e[rng.random(n) < 0.05] = np.nan
    s = error_stats(e)
    f = e[np.isfinite(e)]
    if f.size == 0:
        assert s["median"] is None
        return
    assert s["median"] == float(np.median(f))
    assert s["p90"] == float(np.percentile(f, 90)) and s["p99"] == float(np.percentile(f, 99))
    assert s["count"] == f.size and s["non_finite"] == n - f.size


@pytest.mark.parametrize("n", [0, 1, 7, 5000])
def test_error_vs_radius_matches_masks_per_bin(n):
    """error_vs_radius (one pass, bincount + a sort by bin) against the plain definition: a
    mask per bin ([lo, hi), the last [lo, hi]), np.median / np.mean of the kept finite errors."""
    from radsfm.report.stats import error_vs_radius

    rng = np.random.default_rng(n)
    r = rng.random(n) * 1.3
    if n > 5:
        r[:3] = [0.0, 1.3, np.nan]  # the first edge, exactly the last edge, no radius
        r[3] = r.max() if np.isfinite(r).any() else 1.0
    before = rng.gamma(2.0, 1.0, n)
    after = 0.5 * before
    before[rng.random(n) < 0.03] = np.nan
    after[rng.random(n) < 0.1] = np.nan
    keep = rng.random(n) < 0.9
    rows = error_vs_radius(r, before, after, keep, bins=7)
    edges = np.linspace(0.0, max(1.0, float(np.nanmax(r)) if n else 1.0), 8)
    assert len(rows) == 7
    for k, row in enumerate(rows):
        lo, hi = edges[k], edges[k + 1]
        m = (r >= lo) & ((r < hi) if k < 6 else (r <= hi))
        assert row["radius_from"] == lo and row["radius_to"] == hi
        assert row["observations"] == int(m.sum()) and row["kept"] == int((m & keep).sum())
        for name, e in (("before", before), ("after", after)):
            v = e[m & keep]
            v = v[np.isfinite(v)]
            if v.size == 0:
                assert row[f"median_{name}_px"] is None and row[f"mean_{name}_px"] is None
            else:
                assert row[f"median_{name}_px"] == float(np.median(v))
                assert row[f"mean_{name}_px"] == pytest.approx(float(np.mean(v)), rel=1e-12)
    assert sum(row["observations"] for row in rows) == int(np.isfinite(r).sum())


@pytest.mark.parametrize("n", [1, 2, 3, 4, 10, 11, 1000, 1001])
def test_medians_and_percentiles_are_numpys_with_ties_and_masks(n):
    """The core's selection (odd and even counts, repeated values, a mask) against np.median /
    np.percentile on the selected values, in error_stats and in one error_vs_radius bin."""
    from radsfm.report.stats import error_stats, error_vs_radius

    rng = np.random.default_rng(100 + n)
    for x in (rng.gamma(2.0, 1.0, n), rng.integers(0, 3, n).astype(float), np.full(n, 0.1)):
        mask = rng.random(n) < 0.7
        mask[0] = True
        s = error_stats(x, mask)
        v = x[mask]
        assert s["median"] == float(np.median(v)) and s["count"] == v.size
        assert s["p90"] == float(np.percentile(v, 90)) and s["p99"] == float(np.percentile(v, 99))
        assert s["max"] == float(v.max()) and s["mean"] == pytest.approx(float(v.mean()), rel=1e-12)
        (row,) = error_vs_radius(np.zeros(n), x, x, mask, bins=1)
        assert row["median_before_px"] == float(np.median(v)) == row["median_after_px"]


def test_histogram_summary_counts_as_numpy_histogram_with_the_overflow_in_the_last_bin():
    from radsfm.report.stats import histogram_summary

    rng = np.random.default_rng(3)
    v = np.concatenate([np.abs(rng.normal(0, 4, 5000)), [np.nan, np.inf, -1.0, 0.0, 12.0, 50.0]])
    h = histogram_summary(v, 4.0)
    finite = v[np.isfinite(v)]
    want, _ = np.histogram(np.clip(finite, 0, 12.0), bins=np.linspace(0.0, 12.0, 61))
    assert np.array_equal(h["counts"], want)
    assert h["size"] == finite.size and h["over"] == int(np.sum(finite > 12.0))
    assert h["median"] == float(np.median(finite))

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

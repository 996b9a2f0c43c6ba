"""The plots of ``radsfm retriangulate``, drawn with ``report.raster`` (Pillow, no matplotlib):
a few milliseconds each, in the command's own process (see raster's docstring for why).

The same three figures as before, with the same contents: the error histograms before / after
(``stats.histogram_summary``'s counts, log y), the median / mean error against the distance from
the principal point, and the histogram of ITD's iteration counts (red: reached the limit).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from radsfm.report.raster import BLUE, COLORS, RED, Chart


def plot_error_histogram_summaries(
    path: Path, before: dict[str, Any], after: dict[str, Any], max_error: float
) -> None:
    """The error histograms before / after from their ``stats.histogram_summary``."""
    hi = 3.0 * max_error  # errors above are counted in the last bin (labelled as overflow)
    bins = np.linspace(0.0, hi, len(before["counts"]) + 1)
    chart = Chart(
        "Reprojection error before / after re-triangulation",
        "reprojection error in the distorted image (px)",
        "observations",
        log_y=True,
    )
    for h, name, color in ((before, "before", COLORS[0]), (after, "after", COLORS[1])):
        label = (
            f"{name}: median {h['median']:.3g} px, {h['over']} above {hi:g} px (last bin)"
            if h["size"]
            else name
        )
        chart.stairs(h["counts"], bins, color, label)
    chart.vline(max_error, label=f"max_error {max_error:g} px")
    chart.save(path, xlim=(0.0, hi))


def plot_error_vs_radius(path: Path, rows: list[dict[str, Any]]) -> None:
    """Median (solid) and mean (dotted) error before / after per band of radius."""
    centers = [0.5 * (r["radius_from"] + r["radius_to"]) for r in rows]
    chart = Chart(
        "Error against distance from the principal point",
        "distance from the principal point / half image diagonal",
        "reprojection error (px)",
    )
    for k, (key, label) in enumerate(
        (
            ("median_before_px", "median before"),
            ("median_after_px", "median after"),
            ("mean_before_px", "mean before"),
            ("mean_after_px", "mean after"),
        )
    ):
        y = [np.nan if r[key] is None else r[key] for r in rows]
        chart.line(centers, y, COLORS[k], label, dotted="mean" in key)
    chart.save(path, ylim=(0.0, None))


def plot_iteration_histogram(path: Path, histogram: dict[int, int], max_iterations: int) -> None:
    """Two-view ITD solves by iteration count (Algorithm 1); red at the iteration limit."""
    ks = sorted(int(k) for k in histogram)
    chart = Chart(
        "ITD iterations per two-view solve",
        f"ITD iterations (Algorithm 1); red: reached max_iterations = {max_iterations}",
        "two-view solves",
        log_y=True,
    )
    chart.bars(ks, [histogram[k] for k in ks], [RED if k >= max_iterations else BLUE for k in ks])
    chart.save(path, xticks=range(1, max_iterations + 1))

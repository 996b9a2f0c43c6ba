"""Plots for the reports (matplotlib with the Agg backend, imported only when plotting)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    # The title at a fixed height: 'auto' measures every tick label's box to avoid them (a tenth
    # of a plot's time).
    matplotlib.rcParams["axes.titley"] = 1.0
    import matplotlib.pyplot as plt

    return plt


def _log_y(ax) -> None:
    """A log y axis labelled 1, 10, 100, 1k, ... in plain text, with no minor ticks: the default
    labels are mathtext ($10^{3}$), whose parser took a quarter of a histogram's time, and the
    eight unlabelled minor ticks per decade (a Tick object each) another 40%."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator

    def label(v, _pos):
        if v <= 0:
            return ""
        e = int(round(np.log10(v)))
        if abs(v - 10.0**e) > 1e-9 * v:
            return ""
        return f"{10**e:g}" if e < 3 else f"{10 ** (e % 3):g}" + ("k", "M", "G", "T")[e // 3 - 1]

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10.0))
    ax.yaxis.set_major_formatter(FuncFormatter(label))
    ax.yaxis.set_minor_locator(NullLocator())


def _savefig(fig, path: Path) -> None:
    """PNG at a low zlib level: the files are a little larger, the encoding ~4x faster; without
    zlib where pycolmap's is interposed (report.png)."""
    from radsfm.report.png import save_figure_png

    save_figure_png(fig, path)


def preload_in_background():
    """Imports matplotlib (~0.6 s) on a background thread, so that the import overlaps the C++
    work (which releases the GIL) instead of adding to the wall time. Returns the thread."""
    import threading

    t = threading.Thread(target=_plt, name="radsfm-preload-matplotlib", daemon=True)
    t.start()
    return t


def _save_per_image(fig, path: Path) -> None:
    """Saves a 7 x 4 in single-axes figure with fixed margins. tight_layout (one extra draw)
    and legend placement by `loc="best"` (a search over every data point) made up about half of
    a plot's cost, which dominated the wall time of `radsfm localize` (two plots per image) and
    of `radsfm retriangulate` on small models; every single-axes plot is saved this way."""
    right = 0.98 if len(fig.axes) == 1 else 0.88  # room for a twin axis' labels
    fig.subplots_adjust(left=0.13, right=right, bottom=0.12, top=0.92)
    _savefig(fig, path)


def plot_error_vs_radius(path: Path, rows: list[dict[str, Any]]) -> None:
    plt = _plt()
    centers = [0.5 * (r["radius_from"] + r["radius_to"]) for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    for key, label in (
        ("median_before_px", "median before"),
        ("median_after_px", "median after"),
        ("mean_before_px", "mean before"),
        ("mean_after_px", "mean after"),
    ):
        y = [np.nan if r[key] is None else r[key] for r in rows]
        ax.plot(centers, y, marker="o", ls="-" if "median" in key else ":", label=label)
    ax.set_xlabel("distance from the principal point / half image diagonal")
    ax.set_ylabel("reprojection error (px)")
    ax.set_ylim(bottom=0)
    ax.set_title("Error against distance from the principal point")
    ax.legend(loc="upper right")
    _save_per_image(fig, path)
    plt.close(fig)


def plot_distortion_curve(path: Path, curves: dict[str, Any], title: str) -> None:
    """Distorted radius (px from the principal point) against the pinhole radius |X.xy / X.z|.

    ``curves``: 'r_u' (the abscissa), one entry per labelled curve (same length), and optionally
    'inliers_r_u' / 'inliers_r_d' drawn as points."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    r_u = np.asarray(curves["r_u"])
    if "inliers_r_u" in curves:
        ax.plot(
            curves["inliers_r_u"],
            curves["inliers_r_d"],
            ".",
            ms=3,
            color="0.3",
            zorder=3,
            label="inliers",
        )
    styles = iter(["-", "--", ":", "-."])
    for label, r_d in curves.items():
        if label in ("r_u", "inliers_r_u", "inliers_r_d"):
            continue
        ax.plot(r_u, np.asarray(r_d), next(styles, "-"), lw=1.5, label=label)
    _finish_curve_plot(
        fig, ax, path, "undistorted (pinhole) radius r_u = |X.xy / X.z|",
        "distorted radius r_d (px from the principal point)", f"Distortion curve: {title}",
    )  # fmt: skip


def plot_lens_curves(path: Path, record: dict[str, Any]) -> None:
    """Input vs refined distortion curve of one camera (``refine.lens_report.lens_curves``):
    image radius against the ray's incidence angle, with the angles the observations cover."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    theta = np.asarray(record["theta_deg"], dtype=float)

    def _arr(v):
        return np.array([np.nan if x is None else x for x in v], dtype=float)

    if "r_d_in_px" in record:
        ax.plot(theta, _arr(record["r_d_in_px"]), "--", lw=1.5,
                label=f"input {record.get('model_in', '')}")  # fmt: skip
    ax.plot(theta, _arr(record["r_d_px"]), "-", lw=1.5, label=f"refined {record['model']}")
    if "r_d_in_px" in record:  # the change, which the radius scale can hide, on its own axis
        diff = _arr(record["r_d_px"]) - _arr(record["r_d_in_px"])
        ax2 = ax.twinx()
        ax2.plot(theta, diff, color="tab:red", lw=1, alpha=0.7)
        ax2.axhline(0.0, color="tab:red", lw=0.5, alpha=0.4)
        ax2.set_ylabel("refined - input (px)", color="tab:red")
        ax2.tick_params(axis="y", colors="tab:red")
    ax.axvline(record["theta_max_observed_deg"], color="0.5", ls=":", lw=1,
               label=f"widest observation {record['theta_max_observed_deg']:.1f} deg")  # fmt: skip
    _finish_curve_plot(
        fig, ax, path, "incidence angle of the ray (deg from the optical axis)",
        "image radius (px from the principal point)",
        f"Lens of camera {record['camera_id']} ({record['images']} images)",
    )  # fmt: skip


def _finish_curve_plot(fig, ax, path: Path, xlabel: str, ylabel: str, title: str) -> None:
    """Labels, limits at the origin, legend and save of a curve that rises from (0, 0)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.set_title(title)
    ax.legend(loc="upper left")  # the curves rise from the origin: that corner stays empty
    _save_per_image(fig, path)
    _plt().close(fig)


def plot_residual_histogram(
    path: Path, before: np.ndarray, after: np.ndarray, max_error: float, title: str
) -> None:
    """Per-image reprojection errors: input pose and camera (all matches) and the localisation's
    written camera (inliers)."""
    plt = _plt()
    b = np.asarray(before, dtype=float)
    a = np.asarray(after, dtype=float)
    b, a = b[np.isfinite(b)], a[np.isfinite(a)]
    hi = 2.0 * max_error
    bins = np.linspace(0.0, hi, 49)
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    for vals, name in ((b, "before (input pose and camera, all matches)"), (a, "after (inliers)")):
        if not vals.size:
            continue
        counts, _ = np.histogram(np.clip(vals, 0, hi), bins=bins)
        label = f"{name}: median {np.median(vals):.3g} px, {int(np.sum(vals > hi))} above {hi:g}"
        ax.stairs(counts, bins, fill=True, alpha=0.5, label=label)
    ax.axvline(max_error, color="k", ls="--", lw=1, label=f"max_error {max_error:g} px")
    ax.set_xlabel("reprojection error (px); the last bin holds the overflow")
    ax.set_ylabel("matches")
    ax.set_title(f"Residuals: {title}")
    ax.legend(fontsize=8, loc="upper right")  # errors pile up at the left
    _save_per_image(fig, path)
    plt.close(fig)


def plot_bisection(path: Path, components) -> None:
    """Tested epsilon per LP of each component's bisection (known-rotation)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    for c, comp in enumerate(components):
        eps = np.array([s.eps for s in comp.steps])
        feas = np.array([s.feasible for s in comp.steps], bool)
        k = np.arange(1, len(eps) + 1)
        (line,) = ax.plot(k, eps, "-", lw=1, label=f"component {c} (eps* {comp.eps:.4g} px)")
        ax.plot(k[feas], eps[feas], "o", color=line.get_color(), ms=4)
        ax.plot(k[~feas], eps[~feas], "x", color=line.get_color(), ms=5)
    _log_y(ax)
    ax.set_xlabel("LP (o feasible, x infeasible)")
    ax.set_ylabel("tested epsilon (px)")
    ax.set_title("L-infinity bisection convergence (final round)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def plot_residual_series(
    path: Path, series: list[tuple[str, np.ndarray | None]], max_error: float
) -> None:
    """Overlaid histograms of several error series (known-rotation: LP radial residual,
    reprojection before / after BA), the last bin holding the overflow."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
    hi = 2.0 * max_error
    bins = np.linspace(0.0, hi, 49)
    for name, vals in series:
        if vals is None:
            continue
        v = vals[np.isfinite(vals)]
        if not v.size:
            continue
        counts, _ = np.histogram(np.clip(v, 0, hi), bins=bins)
        ax.stairs(counts, bins, fill=True, alpha=0.4, label=f"{name}: median {np.median(v):.3g} px")
    ax.axvline(max_error, color="k", ls="--", lw=1, label=f"max_error {max_error:g} px")
    ax.set_xlabel("error (px); the last bin holds the overflow")
    ax.set_ylabel("observations")
    ax.set_title("Residuals")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)


def plot_batch_summary(path: Path, rows: list[dict[str, Any]]) -> None:
    """radsfm batch: mean reprojection error before / after and time per run."""
    plt = _plt()
    labels = [f"{r['dataset']}\n{r['command']}" for r in rows]
    x = np.arange(len(rows))
    nan = float("nan")
    before = [nan if r["error_before_px"] is None else r["error_before_px"] for r in rows]
    after = [nan if r["error_after_px"] is None else r["error_after_px"] for r in rows]
    times = [0.0 if r["time_s"] is None else r["time_s"] for r in rows]
    width = max(6.0, 0.9 * len(rows) + 2)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(width, 7), dpi=100, sharex=True)
    ax1.bar(x - 0.2, before, 0.4, label="before")
    ax1.bar(x + 0.2, after, 0.4, label="after")
    for i, r in enumerate(rows):
        if r["status"] != "ok":
            ax1.text(i, 0.03, "failed", transform=ax1.get_xaxis_transform(), ha="center",
                     va="bottom", color="red", rotation=90)  # fmt: skip
    if any(np.isfinite(before + after)):
        from matplotlib.ticker import FormatStrFormatter, NullFormatter

        _log_y(ax1)
        ax1.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax1.yaxis.set_minor_formatter(NullFormatter())
    ax1.set_ylabel("mean reprojection error (px)")
    ax1.set_title("radsfm batch: mean reprojection error before / after, time per run")
    ax1.legend()
    colors = ["tab:green" if r["status"] == "ok" else "tab:red" for r in rows]
    ax2.bar(x, times, 0.6, color=colors)
    ax2.set_ylabel("time (s; red: failed)")
    ax2.set_xticks(x, labels, rotation=60, ha="right", fontsize=8)
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)

"""report.raster: the Pillow charts of retriangulate put the data where the axes say it is."""

from __future__ import annotations

import math

import numpy as np
from PIL import Image

from radsfm.report import raster
from radsfm.report.raster import BLUE, RED, Chart, log_tick_label, nice_ticks


def _axes_box():
    """The axes' pixel box as Chart.save computes it."""
    return (
        raster.LEFT * raster.WIDTH,
        (1 - raster.TOP) * raster.HEIGHT,
        raster.RIGHT * raster.WIDTH,
        (1 - raster.BOTTOM) * raster.HEIGHT,
    )


def test_nice_ticks_cover_the_range_in_steps_of_1_2_or_5():
    for lo, hi in ((0.0, 12.0), (0.0, 0.95), (3.0, 17.0), (-2.5, 41.0), (0.0, 1e-3)):
        t = nice_ticks(lo, hi)
        assert 3 <= len(t) <= 13
        step = t[1] - t[0]
        mantissa = step / 10 ** math.floor(math.log10(step))
        assert min(abs(mantissa - m) for m in (1, 2, 2.5, 5, 10)) < 1e-9
        assert np.allclose(np.diff(t), step)
        assert lo <= t[0] < lo + step and hi - step < t[-1] <= hi + 1e-12


def test_log_tick_labels_are_plain_text_decades():
    assert [log_tick_label(10.0**e) for e in range(8)] == [
        "1", "10", "100", "1k", "10k", "100k", "1M", "10M"
    ]  # fmt: skip


def test_bars_and_a_dashed_line_land_at_their_data_coordinates(tmp_path):
    chart = Chart("t", "x", "y")
    chart.bars([1.0, 3.0], [10.0, 5.0], [BLUE, RED], width=0.5)
    chart.vline(2.0)
    path = tmp_path / "c.png"
    chart.save(path, xlim=(0.0, 4.0), ylim=(0.0, 20.0))
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    assert img.shape == (raster.HEIGHT, raster.WIDTH, 3)
    left, t, r, b = _axes_box()

    def px(x):
        return int(round(left + x / 4.0 * (r - left)))

    def py(y):
        return int(round(b - y / 20.0 * (b - t)))

    # the first bar: blue from the axis up to y = 10, white above; the second red up to y = 5
    assert (img[py(5), px(1)] == BLUE).all() and (img[py(9.5), px(1)] == BLUE).all()
    assert (img[py(10.5), px(1)] == 255).all()
    assert (img[py(4.5), px(3)] == RED).all() and (img[py(5.5), px(3)] == 255).all()
    assert (img[py(5), px(1.6)] == 255).all()  # between the bars: no bar
    # the dashed line at x = 2: dark pixels along it, on about 5 of every 8 rows
    column = img[int(t) + 2 : int(b) - 2, px(2.0) - 1 : px(2.0) + 2].min(axis=(1, 2))
    assert 0.45 < np.mean(column < 100) < 0.8


def test_a_log_histogram_fills_each_bin_to_its_count(tmp_path):
    counts = np.array([1000.0, 100.0, 10.0, 2.0, 0.0])
    chart = Chart("t", "x", "y", log_y=True)
    chart.stairs(counts, np.arange(6.0), (0, 0, 0), alpha=1.0)
    path = tmp_path / "h.png"
    chart.save(path, xlim=(0.0, 5.0))
    img = np.asarray(Image.open(path).convert("L")).astype(int)
    left, t, r, b = _axes_box()
    lo, hi = 1.0, 1000.0  # whole decades around the positive counts

    def at(x, y):
        xp = int(round(left + x / 5.0 * (r - left)))
        yp = int(round(b - (math.log10(y) - math.log10(lo)) / math.log10(hi / lo) * (b - t)))
        return img[yp, xp]

    for k, c in enumerate(counts):
        x = k + 0.5
        if c > 0:
            assert at(x, max(c / 1.5, 1.05)) < 50  # filled just below the count
        if c < 1000:
            assert at(x, max(c, 1.0) * 1.5) > 200  # empty above it


def test_the_legend_goes_where_it_hides_the_least_data(tmp_path):
    """A rising line fills the upper right: the legend's frame goes to the upper left and the
    line's last marker stays visible (it was drawn over when the legend sat upper right)."""
    x = np.linspace(0.05, 0.95, 10)
    y = 40.0 * x**3
    chart = Chart("t", "x", "y")
    chart.line(x, y, BLUE, "a long legend label for the rising curve")
    chart.save(tmp_path / "c.png")
    img = np.asarray(Image.open(tmp_path / "c.png").convert("RGB")).astype(int)
    frame = np.array([204, 204, 204])
    is_frame = np.all(img == frame, axis=2)
    ax_l, ax_t, ax_r, ax_b = _axes_box()
    edges = np.flatnonzero(is_frame.sum(axis=1) > 100)  # the frame's horizontal edges
    assert edges.size
    cols = np.flatnonzero(is_frame[edges[0]])
    assert cols.max() < (ax_l + ax_r) / 2 and edges[0] < (ax_t + ax_b) / 2  # upper left
    # the last marker: blue pixels near its position in the upper right
    x0, x1 = 0.05 - 0.045, 0.95 + 0.045
    mx = ax_l + (0.95 - x0) * (ax_r - ax_l) / (x1 - x0)
    near = img[int(ax_t) : int(ax_t) + 40, int(mx) - 6 : int(mx) + 7]
    assert np.any(np.all(np.abs(near - np.array(BLUE)) < 30, axis=2))

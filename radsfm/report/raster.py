"""Small PNG charts drawn with Pillow alone, for the plots of ``radsfm retriangulate``.

matplotlib costs a command ~0.5-1 s to import and ~0.1-0.3 s per figure: on a model of a few
thousand points that is more than reading, solving and writing it together, so much that the
command ran slower than COLMAP's way on such models however the plots were overlapped with the
work (a forked child, ``report.plot_process``, still had to be waited for). The three plots of a
re-triangulation are simple (filled step histograms, lines with markers, bars, a dashed vertical
line; linear or log y axis, title, axis labels, legend), so they are rasterised here directly:
Pillow imports in ~10 ms and a chart is drawn in a few ms, in this process, with nothing to wait
for. The look follows the matplotlib plots of the other commands (7 x 4 in at 100 dpi, the same
margins, matplotlib's default colour cycle).

A ``Chart`` collects its series in data coordinates; ``save`` fixes the axis limits from them
(or from ``xlim`` / ``ylim``), chooses ticks, and draws everything at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from radsfm.report.png import save_png

# matplotlib's default colour cycle ("tab10"): tab:blue, tab:orange, tab:green, tab:red, ...
COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189))
RED, BLUE, BLACK, GREY = COLORS[3], COLORS[0], (0, 0, 0), (80, 80, 80)
WIDTH, HEIGHT = 700, 400  # 7 x 4 in at 100 dpi
# the axes' box as fractions of the figure (report.plots._save_per_image's margins), y upwards
LEFT, RIGHT, BOTTOM, TOP = 0.13, 0.98, 0.12, 0.92
_fonts: dict[int, Any] = {}


def _font(size: int):
    """Pillow's built-in scalable font (FreeType), or its bitmap font where FreeType is missing."""
    if size not in _fonts:
        from PIL import ImageFont

        try:
            _fonts[size] = ImageFont.load_default(size=size)
        except (TypeError, OSError, ImportError, AttributeError):  # old Pillow / no FreeType
            _fonts[size] = ImageFont.load_default()
    return _fonts[size]


def nice_ticks(lo: float, hi: float, target: int = 6) -> list[float]:
    """Ticks at multiples of 1, 2 or 5 x 10^k covering [lo, hi] with about ``target`` intervals."""
    if not hi > lo:
        return [lo]
    raw = (hi - lo) / target
    mag = 10.0 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * mag >= raw * 0.999)
    first = math.ceil(lo / step - 1e-9)
    return [k * step for k in range(first, int(math.floor(hi / step + 1e-9)) + 1)]


def tick_label(v: float) -> str:
    """A linear tick's label: %g of the value rounded to 12 significant digits (0.30000000004)."""
    return f"{float(f'{v:.12g}'):g}"


def log_tick_label(v: float) -> str:
    """A decade as 1, 10, 100, 1k, 10k, 100k, 1M, ... (no mathtext, as in report.plots._log_y)."""
    e = int(round(math.log10(v)))
    return f"{10**e:g}" if e < 3 else f"{10 ** (e % 3):g}" + ("k", "M", "G", "T")[e // 3 - 1]


@dataclass
class Chart:
    """One single-axes chart (see the module docstring)."""

    title: str
    xlabel: str
    ylabel: str
    log_y: bool = False
    _items: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    _legend: list[tuple[str, tuple[int, int, int], str]] = field(default_factory=list)

    def stairs(self, counts, edges, color, label: str | None = None, alpha: float = 0.5) -> None:
        """A filled step histogram: ``counts[k]`` over [edges[k], edges[k + 1])."""
        self._items.append(
            ("stairs", {"y": np.asarray(counts, float), "x": np.asarray(edges, float),
                        "color": color, "alpha": alpha})
        )  # fmt: skip
        if label:
            self._legend.append((label, color, "patch"))

    def line(self, x, y, color, label: str | None = None, dotted: bool = False) -> None:
        """A polyline with round markers (NaN values break it)."""
        self._items.append(
            ("line", {"x": np.asarray(x, float), "y": np.asarray(y, float), "color": color,
                      "dotted": dotted})
        )  # fmt: skip
        if label:
            self._legend.append((label, color, "dotted" if dotted else "line"))

    def bars(self, x, heights, colors, width: float = 0.8) -> None:
        self._items.append(
            ("bars", {"x": np.asarray(x, float), "y": np.asarray(heights, float),
                      "colors": list(colors), "width": width})
        )  # fmt: skip

    def vline(self, x: float, color=BLACK, label: str | None = None) -> None:
        """A dashed vertical line across the axes."""
        self._items.append(("vline", {"x": float(x), "color": color}))
        if label:
            self._legend.append((label, color, "dashed"))

    # -- limits -------------------------------------------------------------------------------

    def _data_limits(self) -> tuple[float, float, float, float]:
        xs, ys = [], []
        for kind, it in self._items:
            if kind == "vline":
                xs.append(np.array([it["x"]]))
                continue
            x, y = it["x"], it["y"]
            if kind == "bars":
                xs.append(np.concatenate([x - it["width"] / 2, x + it["width"] / 2]))
            else:
                xs.append(x)
            ys.append(y[np.isfinite(y)])
        x = np.concatenate(xs) if xs else np.zeros(1)
        y = np.concatenate(ys) if ys else np.zeros(0)
        x = x[np.isfinite(x)]
        if self.log_y:
            y = y[y > 0]
        x0, x1 = (float(x.min()), float(x.max())) if x.size else (0.0, 1.0)
        y0, y1 = (float(y.min()), float(y.max())) if y.size else (1.0, 10.0)
        return x0, x1, y0, y1

    def _limits(self, xlim, ylim) -> tuple[float, float, float, float]:
        x0, x1, y0, y1 = self._data_limits()
        has_lines = any(k in ("line", "bars") for k, _ in self._items)
        if has_lines:  # matplotlib's 5% margins for points; histograms fill the axis
            pad = 0.05 * (x1 - x0 or 1.0)
            x0, x1 = x0 - pad, x1 + pad
        if self.log_y:  # whole decades around the positive values
            y0 = 10.0 ** math.floor(math.log10(y0))
            y1 = 10.0 ** math.ceil(math.log10(y1) - 1e-9)
            if y1 <= y0:
                y1 = 10.0 * y0
        else:
            lo = min(0.0, y0)
            y0, y1 = lo, max(y1, lo) + 0.05 * (max(y1, lo) - lo or 1.0)
        if xlim is not None:
            x0, x1 = (x0 if xlim[0] is None else xlim[0]), (x1 if xlim[1] is None else xlim[1])
        if ylim is not None:
            y0, y1 = (y0 if ylim[0] is None else ylim[0]), (y1 if ylim[1] is None else ylim[1])
        if not x1 > x0:
            x0, x1 = x0 - 0.5, x0 + 0.5
        if not y1 > y0:
            y1 = y0 + 1.0
        return x0, x1, y0, y1

    # -- drawing ------------------------------------------------------------------------------

    def save(self, path: Path, xlim=None, ylim=None, xticks=None) -> None:
        """Draws the chart into a PNG at ``path``; ``xlim`` / ``ylim``: (lo, hi), None = auto."""
        from PIL import Image, ImageDraw

        x0, x1, y0, y1 = self._limits(xlim, ylim)
        ax_l, ax_r = LEFT * WIDTH, RIGHT * WIDTH
        ax_t, ax_b = (1 - TOP) * HEIGHT, (1 - BOTTOM) * HEIGHT
        ly0, ly1 = (math.log10(y0), math.log10(y1)) if self.log_y else (y0, y1)

        def px(x):
            return ax_l + (np.asarray(x, float) - x0) * (ax_r - ax_l) / (x1 - x0)

        def py(y):
            y = np.asarray(y, float)
            if self.log_y:  # non-positive values sit below the axis (clipped to its bottom)
                y = np.log10(np.where(y > 0, y, 10.0 ** (ly0 - 1)))
            return ax_b - (y - ly0) * (ax_b - ax_t) / (ly1 - ly0)

        img = Image.new("RGB", (WIDTH, HEIGHT), "white")
        # The data on an image of the axes' box (clipped to it), alpha-blended as drawn ("RGBA"
        # drawing on an RGB image), then pasted into the figure.
        box = (int(round(ax_l)), int(round(ax_t)), int(round(ax_r)) + 1, int(round(ax_b)) + 1)
        area = Image.new("RGB", (box[2] - box[0], box[3] - box[1]), "white")
        da = ImageDraw.Draw(area, "RGBA")

        def apx(x):
            return px(x) - box[0]

        def apy(y):
            return py(y) - box[1]

        for kind, it in self._items:
            getattr(self, "_draw_" + kind)(da, it, apx, apy, (0.0, float(area.height)))
        img.paste(area, box[:2])
        d = ImageDraw.Draw(img)
        self._draw_axes(img, d, (ax_l, ax_t, ax_r, ax_b), (x0, x1, y0, y1), px, py, xticks)
        if self._legend:
            self._draw_legend(d, (ax_l, ax_t, ax_r, ax_b), px, py)
        save_png(img, path)

    @staticmethod
    def _draw_stairs(d, it, px, py, _box) -> None:
        xs, ys = px(it["x"]), py(it["y"])
        base = float(py(0.0))  # log y: below the axis, clipped with the data layer
        pts = [(float(xs[0]), base)]
        for k, y in enumerate(ys):
            pts += [(float(xs[k]), float(y)), (float(xs[k + 1]), float(y))]
        pts.append((float(xs[-1]), base))
        c = it["color"]
        d.polygon(pts, fill=(*c, int(255 * it["alpha"])))

    @staticmethod
    def _draw_line(d, it, px, py, _box) -> None:
        xs, ys = px(it["x"]), py(it["y"])
        ok = np.isfinite(xs) & np.isfinite(ys)
        c = (*it["color"], 255)
        for k in range(len(xs) - 1):
            if ok[k] and ok[k + 1]:
                _segment(
                    d,
                    (xs[k], ys[k]),
                    (xs[k + 1], ys[k + 1]),
                    c,
                    2,
                    (2, 3) if it["dotted"] else None,
                )
        for x, y in zip(xs[ok], ys[ok], strict=True):
            d.ellipse((x - 3.5, y - 3.5, x + 3.5, y + 3.5), fill=c)

    @staticmethod
    def _draw_bars(d, it, px, py, _box) -> None:
        base = float(py(0.0))
        for x, y, c in zip(it["x"], it["y"], it["colors"], strict=True):
            if not (np.isfinite(y) and y > 0):
                continue
            xa, xb = float(px(x - it["width"] / 2)), float(px(x + it["width"] / 2))
            d.rectangle((xa, float(py(y)), xb, base), fill=(*c, 255))

    @staticmethod
    def _draw_vline(d, it, px, _py, box) -> None:
        x = float(px(it["x"]))
        _segment(d, (x, box[0]), (x, box[1]), (*it["color"], 255), 1, (5, 3))

    def _draw_axes(self, img, d, box, lim, px, py, xticks) -> None:
        ax_l, ax_t, ax_r, ax_b = box
        x0, x1, y0, y1 = lim
        f = _font(12)
        d.rectangle((ax_l, ax_t, ax_r, ax_b), outline=BLACK, width=1)
        ticks = [float(t) for t in xticks] if xticks is not None else nice_ticks(x0, x1)
        for t in ticks:
            if not x0 - 1e-9 * abs(x1 - x0) <= t <= x1 + 1e-9 * abs(x1 - x0):
                continue
            x = float(px(t))
            d.line((x, ax_b, x, ax_b + 4), fill=BLACK)
            d.text((x, ax_b + 6), tick_label(t), fill=BLACK, font=f, anchor="ma")
        if self.log_y:
            yt = [10.0**e for e in range(round(math.log10(y0)), round(math.log10(y1)) + 1)]
            labels = [log_tick_label(v) for v in yt]
        else:
            yt = nice_ticks(y0, y1)
            labels = [tick_label(v) for v in yt]
        for v, s in zip(yt, labels, strict=True):
            y = float(py(v))
            if not ax_t - 0.5 <= y <= ax_b + 0.5:
                continue
            d.line((ax_l - 4, y, ax_l, y), fill=BLACK)
            d.text((ax_l - 6, y), s, fill=BLACK, font=f, anchor="rm")
        d.text(((ax_l + ax_r) / 2, HEIGHT - 6), self.xlabel, fill=BLACK, font=f, anchor="md")
        d.text(((ax_l + ax_r) / 2, ax_t - 6), self.title, fill=BLACK, font=_font(14), anchor="md")
        _vertical_text(img, self.ylabel, f, (ax_l - 50, (ax_t + ax_b) / 2))

    def _covered(self, rect, px, py) -> int:
        """How much of the data a box (x0, y0, x1, y1 in pixels) would hide: the line vertices
        inside it, and the histogram / bar columns that reach into it."""
        bx0, by0, bx1, by1 = rect
        n = 0
        for kind, it in self._items:
            if kind == "line":
                x, y = px(it["x"]), py(it["y"])
                n += int(np.sum((x >= bx0) & (x <= bx1) & (y >= by0) & (y <= by1)))
            elif kind in ("stairs", "bars"):
                if kind == "stairs":
                    lo, hi = px(it["x"][:-1]), px(it["x"][1:])
                else:
                    lo, hi = px(it["x"] - it["width"] / 2), px(it["x"] + it["width"] / 2)
                top = py(it["y"])
                n += int(np.sum((hi >= bx0) & (lo <= bx1) & (top <= by1) & np.isfinite(top)))
        return n

    def _draw_legend(self, d, axes, px, py) -> None:
        """In a framed box, at the corner of the axes where it hides the least data (upper
        right on a tie, as matplotlib's "best")."""
        ax_l, ax_t, ax_r, ax_b = axes
        f = _font(11)
        widths = [d.textbbox((0, 0), s, font=f)[2] for s, _, _ in self._legend]
        row, key = 17, 26
        w, h = max(widths) + key + 16, row * len(self._legend) + 8
        corners = [  # (x0, y0) of the box: upper right, upper left, lower left, lower right
            (ax_r - 8 - w, ax_t + 8),
            (ax_l + 8, ax_t + 8),
            (ax_l + 8, ax_b - 8 - h),
            (ax_r - 8 - w, ax_b - 8 - h),
        ]
        bx0, by0 = min(corners, key=lambda c: self._covered((c[0], c[1], c[0] + w, c[1] + h),
                                                              px, py))  # fmt: skip
        bx1 = bx0 + w
        d.rectangle((bx0, by0, bx1, by0 + h), fill=(255, 255, 255), outline=(204, 204, 204))
        for k, (s, c, kind) in enumerate(self._legend):
            y = by0 + 4 + row * k + row / 2
            kx = bx0 + 6
            if kind == "patch":
                d.rectangle((kx, y - 5, kx + key - 6, y + 5), fill=_blend(c, 0.5))
            else:
                dash = {"line": None, "dotted": (2, 3), "dashed": (5, 3)}[kind]
                _segment(d, (kx, y), (kx + key - 6, y), c, 2 if kind != "dashed" else 1, dash)
                if kind != "dashed":
                    d.ellipse((kx + 6.5, y - 3.5, kx + 13.5, y + 3.5), fill=c)
            d.text((kx + key, y), s, fill=BLACK, font=f, anchor="lm")


def _blend(c, alpha: float) -> tuple[int, int, int]:
    """``c`` at opacity ``alpha`` over white."""
    return tuple(int(round(255 - alpha * (255 - v))) for v in c)  # type: ignore[return-value]


def _segment(d, a, b, color, width: int, dash: tuple[int, int] | None) -> None:
    """A straight segment, solid or dashed (``dash`` = (on, off) pixels along it)."""
    (xa, ya), (xb, yb) = (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))
    if dash is None:
        d.line((xa, ya, xb, yb), fill=color, width=width)
        return
    length = math.hypot(xb - xa, yb - ya)
    if length == 0:
        return
    ux, uy = (xb - xa) / length, (yb - ya) / length
    s, on, off = 0.0, float(dash[0]), float(dash[1])
    while s < length:
        e = min(s + on, length)
        d.line((xa + ux * s, ya + uy * s, xa + ux * e, ya + uy * e), fill=color, width=width)
        s = e + off


def _vertical_text(img, text: str, font, center: tuple[float, float]) -> None:
    """``text`` rotated by 90 degrees (reading upwards), centred at ``center``."""
    from PIL import Image, ImageDraw

    w, h = (int(math.ceil(v)) for v in ImageDraw.Draw(img).textbbox((0, 0), text, font=font)[2:])
    mask = Image.new("L", (w + 2, h + 4), 0)
    ImageDraw.Draw(mask).text((1, 1), text, fill=255, font=font)
    mask = mask.rotate(90, expand=True)
    pos = (int(center[0] - mask.width / 2), int(center[1] - mask.height / 2))
    img.paste((0, 0, 0), (*pos, pos[0] + mask.width, pos[1] + mask.height), mask)

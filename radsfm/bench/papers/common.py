"""Shared pieces of the paper reproductions: data location, chessboard calibrations (cached),
the table / section containers the report renders, and small formatting helpers.

Nothing here prints: sections return :class:`SectionResult` objects (markdown-ready tables, plots
written under the report's ``plots/`` folder, JSON-able figures) and the CLI renders them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from radsfm.datasets.root import data_root

#: Default location of the real datasets (``radsfm.datasets.root.data_root``), overridable with
#: ``--data DIR`` (``Context.data_root``).
DEFAULT_DATA_ROOT = data_root()

ROS_FISHEYE = "ros-fisheye-chessboard"
OPENCV_STEREO = "opencv-stereo-chessboard"
# Square sizes (mm). The OpenCV set's 25 mm is the value of its left_intrinsics.yml (nominal);
# the ROS set states none: 117.03 mm (|T| of stereo/cam_stereo.yml) / 2.985 squares (the rig
# baseline in squares, SOURCE.md) = 39.2 mm, an inference.
SQUARE_MM = {ROS_FISHEYE: 117.03 / 2.985, OPENCV_STEREO: 25.0}


@dataclass
class Context:
    """What every section gets: where to write plots, the data, the size of the run."""

    out_dir: Path
    quick: bool = False
    seed: int = 0
    data_root: Path = field(default_factory=lambda: DEFAULT_DATA_ROOT)  # read at creation

    @property
    def plots_dir(self) -> Path:
        p = Path(self.out_dir) / "plots"
        p.mkdir(parents=True, exist_ok=True)
        return p


@dataclass
class Table:
    """A rendered table: strings only (the report writes markdown, the CLI rich)."""

    title: str
    columns: list[str]
    rows: list[list[str]]
    note: str = ""

    def markdown(self) -> str:
        head = "| " + " | ".join(self.columns) + " |"
        sep = "| " + " | ".join("---" for _ in self.columns) + " |"
        body = ["| " + " | ".join(r) + " |" for r in self.rows]
        out = [f"**{self.title}**", "", head, sep, *body]
        if self.note:
            out += ["", self.note]
        return "\n".join(out)


@dataclass
class SectionResult:
    """One paper's section of the report."""

    key: str
    title: str
    intro: list[str] = field(default_factory=list)  # markdown paragraphs
    tables: list[Table] = field(default_factory=list)
    plots: list[str] = field(default_factory=list)  # paths relative to the report folder
    notes: list[str] = field(default_factory=list)  # markdown paragraphs after the tables
    skipped: list[str] = field(default_factory=list)  # one line per part that could not run
    figures: dict[str, Any] = field(default_factory=dict)  # JSON-able numbers
    time_s: float = 0.0

    def markdown(self) -> str:
        out = [f"## {self.title}", ""]
        for p in self.intro:
            out += [p, ""]
        for s in self.skipped:
            out += [f"*Skipped:* {s}", ""]
        for t in self.tables:
            out += [t.markdown(), ""]
        for p in self.plots:
            out += [f"![{Path(p).stem}]({p})", ""]
        for p in self.notes:
            out += [p, ""]
        out.append(f"*Section time: {self.time_s:.1f} s.*")
        return "\n".join(out)


# --- optional dependencies and data ---------------------------------------------------------------


def opencv_missing() -> str | None:
    """None when OpenCV imports, else a one-line message (it is the [data] / [test] extra)."""
    try:
        import cv2  # noqa: F401
    except ImportError:
        from radsfm.datasets.chessboard import OPENCV_MISSING

        return OPENCV_MISSING
    return None


def data_missing(path: Path) -> str | None:
    return None if Path(path).is_dir() else f"{path} is absent"


_CALIBRATIONS: dict[tuple, tuple[Any, dict[str, Any]]] = {}


def calibrated_board(
    folder: Path, glob: str, pattern: tuple[int, int], calibration: str, camera_model: str
):
    """``chessboard_model`` (OpenCV detection + calibration), cached per process: (reconstruction,
    info). The reconstruction must not be modified."""
    from radsfm.datasets.chessboard import chessboard_model

    key = (str(folder), glob, tuple(pattern), calibration, camera_model)
    if key not in _CALIBRATIONS:
        _CALIBRATIONS[key] = chessboard_model(
            folder, pattern=pattern, calibration=calibration, camera_model=camera_model, glob=glob
        )
    return _CALIBRATIONS[key]


@dataclass
class BoardView:
    """One photo of the board: detected corners (COLMAP pixels), board corners (squares), the
    calibrated cam_from_board (3x4, squares)."""

    name: str
    x: np.ndarray  # (N, 2)
    X: np.ndarray  # (N, 3)
    pose: np.ndarray  # (3, 4)


def board_views(rec, info) -> tuple[Any, list[BoardView]]:
    """(the calibrated pycolmap camera, the views in name order) of a chessboard model."""
    from radsfm.datasets.chessboard import board_points

    X = board_points(info["pattern"], 1.0)
    views = []
    for im in sorted(rec.images.values(), key=lambda im: im.name):
        x = np.array([p.xy for p in im.points2D], dtype=np.float64)
        pose = np.array(info["per_image"][im.name]["cam_from_world"], dtype=np.float64)
        views.append(BoardView(im.name, x, X, pose))
    cam = rec.cameras[int(next(iter(rec.images.values())).camera_id)]
    return cam, views


# --- formatting -----------------------------------------------------------------------------------


def fmt(v: Any, spec: str = ".4f", scale: float = 1.0, suffix: str = "") -> str:
    if v is None:
        return "-"
    if isinstance(v, float | np.floating) and not math.isfinite(float(v)):
        return "inf" if float(v) > 0 else ("nan" if math.isnan(float(v)) else "-inf")
    return f"{float(v) * scale:{spec}}{suffix}"


def jsonable(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return jsonable(o.tolist())
    if isinstance(o, np.generic):
        return jsonable(o.item())
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def plt():
    """matplotlib.pyplot with the Agg backend (imported lazily)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as pyplot

    return pyplot


def run_sets(ctx: Context, res: SectionResult, sets, run: Callable[[Any], dict]) -> Iterator:
    """(data set, its figures) for every set of ``sets`` that runs; OpenCV or a set's data
    missing, or a set failing, become one line in ``res.skipped`` (a broken set must not stop
    the report)."""
    missing = opencv_missing()
    if missing:
        res.skipped.append(f"all real-data tables: {missing}")
        return
    for s in sets:
        absent = data_missing(Path(ctx.data_root) / s.folder)
        if absent:
            res.skipped.append(f"{s.title}: {absent}")
            continue
        try:
            r = run(s)
        except Exception as e:  # noqa: BLE001 - reported, the other sets still run
            res.skipped.append(f"{s.title}: failed ({type(e).__name__}: {e})")
            continue
        yield s, r

"""rich rendering: progress bars and summary tables."""

from __future__ import annotations

from contextlib import ExitStack, contextmanager
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

console = Console(stderr=True)


@contextmanager
def progress_bar(description: str):
    """Yields a progress(done, total) callback drawing a rich bar on stderr.

    The bar starts at the first call, so an error in the input (raised before any work) prints
    only its one-line message, without an empty bar above it.
    """
    with ExitStack() as stack:
        state: dict[str, Any] = {}

        def update(done: int, total: int) -> None:
            if not state:
                p = stack.enter_context(
                    Progress(
                        TextColumn("[bold]{task.description}"),
                        BarColumn(),
                        MofNCompleteColumn(),
                        TimeElapsedColumn(),
                        console=console,
                        transient=False,
                    )
                )
                state["p"], state["task"] = p, p.add_task(description, total=None)
            state["p"].update(state["task"], completed=done, total=total)

        yield update


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def retriangulation_table(stats: dict[str, Any], timings: dict[str, float]) -> Table:
    t = Table(title="radsfm retriangulate", show_header=True, header_style="bold")
    t.add_column("")
    t.add_column("before", justify="right")
    t.add_column("after", justify="right")
    b, a = stats["reprojection_error_before_px"], stats["reprojection_error_after_px"]
    for k in ("mean", "median", "p90", "p99", "max"):
        t.add_row(f"reprojection error {k} (px)", _fmt(b[k]), _fmt(a[k]))
    t.add_row("points", _fmt(stats["tracks_in"]), _fmt(stats["points_out"]))
    t.add_row("observations", _fmt(stats["observations_in"]), _fmt(stats["observations_kept"]))
    t.add_section()
    failed = ", ".join(f"{k} {v}" for k, v in stats["tracks_failed_by_reason"].items() if v)
    t.add_row("failed tracks", "", f"{stats['tracks_failed']}" + (f" ({failed})" if failed else ""))
    t.add_row("detached observations", "", _fmt(stats["observations_detached"]))
    itd = stats["itd"]
    if itd["calls"]:
        hist = itd["iteration_histogram"]
        total = sum(hist.values())
        mean_it = sum(int(k) * v for k, v in hist.items()) / max(total, 1)
        t.add_row("ITD solves / mean iterations", "", f"{itd['calls']} / {mean_it:.2f}")
        t.add_row("ITD not converged", "", _fmt(itd["not_converged"]))
    t.add_row("time (s)", "", f"{sum(v for k, v in timings.items() if k != 'total_s'):.2f}")
    return t

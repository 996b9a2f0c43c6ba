"""The shared command runner: folder in, folder out (hloc style), for every radsfm command.

``run_command`` does what each command needs around its library function, in one place:

1. OUTPUT checked before any work (not INPUT, not inside it, ``--overwrite`` for an existing one);
2. when the command draws plots, a child process forked to draw them off the critical path
   (``report.plot_process``: it imports matplotlib while the model is read and solved, and draws
   while the model is written), or else matplotlib imported on a background thread;
3. INPUT read (``read_model``), the command's ``solve(model)`` run;
4. ``report.json`` built (version, command line, resolved config, seed, statistics, timings);
5. the model, plots and report written into a temporary folder beside OUTPUT and renamed into
   place (``atomic_output_dir``): a failed run leaves nothing behind, INPUT is never touched.

A command supplies ``solve(model) -> result`` (the result has ``stats`` and ``timings``) and
``write(out_dir, result, model_format, report)``, which writes the model files and its extras
(plots, PLY) and may add entries to the report.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, TypeVar

from radsfm.io.colmap import Model, read_model
from radsfm.io.output import atomic_output_dir, check_output
from radsfm.report.json_report import build_report, write_report


class CommandResult(Protocol):
    stats: dict[str, Any]
    timings: dict[str, float]


R = TypeVar("R", bound=CommandResult)


def run_command(
    command: str,
    input_path: str | Path,
    output_path: str | Path,
    solve: Callable[[Model], R],
    write: Callable[[Path, R, str, dict[str, Any]], None],
    *,
    config: dict[str, Any],
    seed: int | None,
    overwrite: bool = False,
    plots: bool = False,
    extra: dict[str, Any] | None = None,
    points: bool = True,
) -> tuple[R, dict[str, Any]]:
    """Runs one command from INPUT to OUTPUT (see the module docstring); returns the result and
    the report. ``config`` is the resolved configuration written to the report; ``points``: see
    ``read_model`` (False: a binary INPUT is read as its skeleton and arrays). Raises
    ModelError / ConfigError on bad input, before anything is written."""
    input_path, output_path = Path(input_path), Path(output_path)
    check_output(input_path, output_path, overwrite)
    if not plots and "radsfm.report.plot_process" not in sys.modules:
        # no plot process to start, and none prestarted to end (the entry point's would have
        # imported the module): its fork machinery is not even imported
        return _run(command, input_path, output_path, solve, write, config, seed, overwrite,
                    extra, None, points)  # fmt: skip
    from radsfm.report.plot_process import plots_off_critical_path

    with plots_off_critical_path(plots) as plotter:
        return _run(command, input_path, output_path, solve, write, config, seed, overwrite,
                    extra, plotter, points)  # fmt: skip


def _run(command, input_path, output_path, solve, write, config, seed, overwrite, extra, plotter,
         points):  # fmt: skip
    t0 = time.perf_counter()
    model = read_model(input_path, points=points)
    t_read = time.perf_counter() - t0
    result = solve(model)
    result.timings = {"read_model_s": t_read, **result.timings}
    report = build_report(
        command,
        config,
        seed,
        result.stats,
        result.timings,
        extra={
            "input": str(input_path),
            "output": str(output_path),
            "input_format": model.format,
            **(extra or {}),
        },
    )
    with atomic_output_dir(output_path, overwrite) as tmp:
        if plotter is not None:
            plotter.ready()
        write(tmp, result, model.format, report)
        if plotter is not None:  # the plots complete before OUTPUT is renamed into place
            result.timings.update(plotter.finish())
        result.timings["total_s"] = time.perf_counter() - t0
        report["timings_s"] = dict(result.timings)
        write_report(tmp / "report.json", report)
    return result, report

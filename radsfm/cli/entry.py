"""The ``radsfm`` console script: forks the plotting child (``report.plot_process.prestart``)
before the CLI's imports when the command line will draw plots, then runs ``radsfm.cli.main``.

On a small model the command's wall time is mostly start-up (the CLI's imports, ~0.5 s) and
matplotlib (its import, ~0.9 s, and the drawing): forking first lets the child import matplotlib
while this process imports numpy, pycolmap and the core and does the work. Only the command name
and a few flags are looked at here; anything else is click's to parse.
"""

from __future__ import annotations

import sys

# Commands whose default is to draw plots with matplotlib (``--set [section.]plots=false`` turns
# them off). Not retriangulate: its plots are drawn with Pillow (report.raster), in milliseconds.
PLOTTING_COMMANDS = ("localize", "known-rotation", "refine")


def will_plot(argv: list[str]) -> bool:
    """A guess from the command line; a wrong one costs only the child's start (a child the
    command does not use is ended by ``plots_off_critical_path`` or at exit)."""
    if not argv or argv[0] not in PLOTTING_COMMANDS:
        return False
    return not any(a in ("-h", "--help") or a.endswith("plots=false") for a in argv[1:])


def ignore_late_signals() -> None:
    """Once ``radsfm.cli.main`` has ended (the outputs complete, or cleaned up), SIGTERM and
    SIGINT are ignored for the interpreter's teardown, which can take a moment after a large
    model. Python restores the default disposition of the signals it handles while it finalises,
    so a signal then killed the process with no line (exit -15; seen in the signal test on a fast
    machine, after "wrote OUTPUT"); it leaves an ignored one alone. The exit code stays the
    command's. Here, not in ``radsfm.cli.main``: that one is also called in process (tests), and
    an ignored SIGINT would be inherited by every child process started afterwards."""
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)


def main() -> None:
    if will_plot(sys.argv[1:]):
        from radsfm.report import plot_process

        plot_process.prestart()
    from radsfm.cli import main as cli_main

    try:
        cli_main()
    finally:
        ignore_late_signals()

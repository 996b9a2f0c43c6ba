"""The ``radsfm`` command line: a click group with one module per subcommand.

Subcommands only parse, load the config, call the library, and render; errors in the input become a
one-line message and a non-zero exit, never a traceback (set RADSFM_DEBUG=1 to see one).
"""

from __future__ import annotations

import os
import sys
from typing import Any

# The heavy work runs on radsfm's own C++ threads; numpy's BLAS threads would only spin beside them
# (a user's explicit setting wins).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# COLMAP's and Ceres's glog output below ERROR (e.g. Ceres's "Linear solver failure" warnings
# from bundle adjustment of poorly constrained cameras, which radsfm reports in its own terms)
# stays off the terminal unless debugging; glog reads this when pycolmap loads.
if not os.environ.get("RADSFM_DEBUG"):
    os.environ.setdefault("GLOG_minloglevel", "2")

import click  # noqa: E402

# Subcommand -> module (each defines ``command``), imported when the command is looked up: a run
# imports its own command's module only (the others cost a short command's start-up ~20-40 ms),
# ``--help`` all of them.
COMMANDS = {
    "retriangulate": "radsfm.cli.retriangulate",
    "localize": "radsfm.cli.localize",
    "known-rotation": "radsfm.cli.known_rotation",
    "refine": "radsfm.cli.refine",
    "batch": "radsfm.cli.batch",
    "demo": "radsfm.cli.demo",
    "bench": "radsfm.cli.bench",
}


class _LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use (``COMMANDS``)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(set(COMMANDS) | set(self.commands))

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in self.commands and cmd_name in COMMANDS:
            import importlib

            self.add_command(importlib.import_module(COMMANDS[cmd_name]).command, cmd_name)
        return self.commands.get(cmd_name)


def _print_version(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    """``--version``: radsfm's version and whether its C++ core loads (both looked up only
    when asked: the version from the installed metadata, the core by importing it)."""
    if not value or ctx.resilient_parsing:
        return
    from radsfm import __version__

    try:
        from radsfm import _core

        core = f"(C++ core {getattr(_core, '__version__', '?')} loaded)"
    except ImportError as e:  # pragma: no cover - a broken install
        core = f"(C++ core FAILED to load: {e})"
    click.echo(f"radsfm {__version__} {core}")
    ctx.exit()


@click.group(
    cls=_LazyGroup,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
)
@click.option(
    "--version",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_print_version,
    help="Show the version and exit.",
)
def cli() -> None:
    """radsfm: refine COLMAP sparse models taken with wide-angle, fisheye and phone cameras.

    \b
    Commands:
      retriangulate  re-triangulate every track with ITD, optimal in the distorted image
      localize       pose, focal length and distortion of images from their 2D-3D matches
      known-rotation L-infinity positions and points from known rotations, then full cameras
      refine         localize, retriangulate and bundle-adjust in rounds: a better model
      batch          the commands on every model under a folder, one summary (local or Dask)
      demo           synthesise a GoPro-like model and re-triangulate it
      bench          benchmarks against the papers' figures and COLMAP
    """


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``finally`` (the temporary OUTPUT
    folder's cleanup among them) runs, as for Ctrl-C."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def _install_signal_handlers() -> None:
    """radsfm's own SIGTERM handler. pycolmap installs glog's failure-signal handler when it is
    imported, which prints a stack dump and re-raises the signal, so that no cleanup runs;
    pycolmap is imported first and its handler replaced. SIGINT stays Python's (KeyboardInterrupt,
    which click turns into Abort)."""
    import signal

    import pycolmap  # noqa: F401  (installs glog's handlers, replaced below)

    signal.signal(signal.SIGTERM, _on_sigterm)


def _what_was_written() -> str:
    """For an interrupt: nothing, or the OUTPUT completed before it arrived."""
    from radsfm.io.output import COMMITTED

    if not COMMITTED:
        return "nothing was written"
    return f"{COMMITTED[-1]} had been written completely before the signal"


def main() -> None:
    """The ``radsfm`` entry point: one line and a non-zero exit for every failure (1: bad input or
    options, 2: usage, 70: internal error, 130: Ctrl-C, 143: SIGTERM); nothing is left behind
    by an interrupted run (see ``radsfm.io.colmap.atomic_output_dir``)."""
    _install_signal_handlers()
    try:
        cli.main(standalone_mode=False)
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)
    except click.ClickException as e:
        e.show()
        sys.exit(e.exit_code)
    except (click.exceptions.Abort, KeyboardInterrupt):
        click.echo(f"Interrupted; {_what_was_written()}.", err=True)
        sys.exit(130)
    except Terminated:
        click.echo(f"Terminated; {_what_was_written()}.", err=True)
        sys.exit(143)
    except SystemExit:
        raise
    except Exception as e:  # an internal error: one line unless debugging
        if os.environ.get("RADSFM_DEBUG"):
            raise
        click.echo(
            f"Error: internal error ({type(e).__name__}: {e}); "
            "set RADSFM_DEBUG=1 for the traceback",
            err=True,
        )
        sys.exit(70)

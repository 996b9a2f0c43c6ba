"""The ``radsfm`` command line: a click group with one module per subcommand.

Subcommands only parse, load the config, call the library, and render; errors in the input become a
one-line message and a non-zero exit, never a traceback (set RADSFM_DEBUG=1 to see one).
"""

from __future__ import annotations

import os
import sys

# The heavy work runs on radsfm's own C++ threads; numpy's BLAS threads would only spin beside them
# (a user's explicit setting wins).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# COLMAP's and Ceres's glog output below ERROR (e.g. Ceres's "Linear solver failure" warnings
# from bundle adjustment of poorly constrained cameras, which radsfm reports in its own terms)
# stays off the terminal unless debugging; glog reads this when pycolmap loads.
if not os.environ.get("RADSFM_DEBUG"):
    os.environ.setdefault("GLOG_minloglevel", "2")

import click  # noqa: E402

from radsfm import __version__  # noqa: E402


def _core_version() -> str:
    try:
        from radsfm import _core

        return f"radsfm {__version__} (C++ core {_core.__version__} loaded)"
    except ImportError as e:  # pragma: no cover - a broken install
        return f"radsfm {__version__} (C++ core FAILED to load: {e})"


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, message=_core_version())
def cli() -> None:
    """radsfm: refine COLMAP sparse models taken with wide-angle, fisheye and phone cameras.

    \b
    Commands:
      retriangulate  re-triangulate every track with ITD, optimal in the distorted image
      localize       pose, focal length and distortion of images from their 2D-3D matches
      known-rotation L-infinity positions and points from known rotations, then full cameras
      batch          the commands on every model under a folder, one summary (local or Dask)
      demo           synthesise a GoPro-like model and re-triangulate it
      bench          benchmarks against the papers' figures and COLMAP
    """


def _register() -> None:
    from radsfm.cli import batch, bench, demo, known_rotation, localize, retriangulate

    cli.add_command(retriangulate.command)
    cli.add_command(localize.command)
    cli.add_command(known_rotation.command)
    cli.add_command(batch.command)
    cli.add_command(demo.command)
    cli.add_command(bench.command)


_register()


def main() -> None:
    try:
        cli.main(standalone_mode=True)
    except SystemExit:
        raise
    except KeyboardInterrupt:
        click.echo("Interrupted; nothing was written.", err=True)
        sys.exit(130)
    except Exception as e:  # an internal error: one line unless debugging
        if os.environ.get("RADSFM_DEBUG"):
            raise
        click.echo(
            f"Error: internal error ({type(e).__name__}: {e}); "
            "set RADSFM_DEBUG=1 for the traceback",
            err=True,
        )
        sys.exit(70)

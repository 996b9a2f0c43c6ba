"""``radsfm batch ROOT OUT``."""

from __future__ import annotations

import click

from radsfm.cli.common import (  # noqa: F401  (engine_overrides: importable from here too)
    config_options,
    engine_options,
    engine_overrides,
    user_errors,
)
from radsfm.config import BATCH_COMMANDS


def _commands(ctx, param, value):
    if value is None:
        return None
    names = [c.strip() for c in value.split(",") if c.strip()]
    bad = [c for c in names if c not in BATCH_COMMANDS]
    if bad or not names:
        raise click.BadParameter(
            f"expected a comma-separated list of {', '.join(BATCH_COMMANDS)}, got {value!r}"
        )
    return names


def summary_table(rows):
    from rich.table import Table

    from radsfm.batch import _fmt

    t = Table(title="radsfm batch", show_header=True, header_style="bold")
    t.add_column("dataset", overflow="fold")
    t.add_column("command", no_wrap=True)
    t.add_column("status")
    t.add_column("images", justify="right")
    t.add_column("points", justify="right")
    t.add_column("mean error (px)", justify="right")
    t.add_column("time (s)", justify="right")
    for r in rows:
        ok = r["status"] == "ok"
        t.add_row(
            r["dataset"],
            r["command"],
            "ok" if ok else "[red]failed[/]",
            f"{_fmt(r['images_before'])} -> {_fmt(r['images_after'])}" if ok else "",
            f"{_fmt(r['points_before'])} -> {_fmt(r['points_after'])}" if ok else "",
            f"{_fmt(r['error_before_px'])} -> {_fmt(r['error_after_px'])}" if ok else "",
            _fmt(r["time_s"], 3),
        )
    return t


@click.command("batch")
@click.argument("root", metavar="ROOT", type=click.Path(path_type=str))
@click.argument("out", metavar="OUT", type=click.Path(path_type=str))
@click.option(
    "--commands",
    callback=_commands,
    default=None,
    metavar="LIST",
    help="Comma-separated commands run on every model: retriangulate,localize,known-rotation,"
    "refine [default: batch.commands].",
)
@engine_options(
    "local: worker processes on this machine (in this process with --workers 1); dask: a "
    "Dask cluster (--address, or a LocalCluster started for the run) [default: local].",
    workers_help="Runs at a time (local processes / LocalCluster workers) [default: one per core].",
)
@config_options
@click.option("--overwrite", is_flag=True, help="Replace the runs' output folders if they exist.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar or table.")
@user_errors
def command(root, out, commands, engine, address, workers, config_file, set_, overwrite, quiet):
    """Run commands on every COLMAP model under ROOT and summarise them in OUT.

    Every folder below ROOT holding cameras.bin or cameras.txt is a model (an incomplete or
    corrupt one is reported as failed). Each command writes OUT/<model path under ROOT>/<command>/
    as it does alone (model, report.json, plots/), with the options of its section of --config /
    --set (e.g. --set retriangulate.max_error=2; bare keys are of the batch section). A failing
    run does not stop the others. OUT/summary.csv, OUT/summary.md and OUT/summary.png gather the
    report.json files (images, points and mean reprojection error before / after, time);
    OUT/batch.json holds the resolved config, the seeds and every run. The exit code is 1 when
    any run failed (they are listed). ROOT is never modified.

    With --engine dask on several machines, ROOT and OUT must be on a shared file system and the
    workers need radsfm installed.
    """
    from radsfm.batch import batch
    from radsfm.cli.common import flag_overrides
    from radsfm.cli.render import console, progress_bar
    from radsfm.config import load_config

    overrides = list(set_) + flag_overrides(workers=workers)
    if commands is not None:
        overrides.append("commands=[" + ", ".join(f"'{c}'" for c in commands) + "]")
    overrides += engine_overrides(engine, address)
    cfg = load_config(config_file, overrides, section="batch")
    if quiet:
        result = batch(root, out, cfg, overwrite)
    else:
        with progress_bar("running") as progress:
            result = batch(root, out, cfg, overwrite, progress=progress)
        console.print(summary_table(result.rows))
        console.print(f"wrote {', '.join(result.files.values())}")
    if result.failed:
        lines = [f"{len(result.failed)} of {len(result.runs)} run(s) failed:"]
        lines += [f"  {r['dataset']} {r['command']}: {r['error']}" for r in result.failed]
        raise click.ClickException("\n".join(lines))

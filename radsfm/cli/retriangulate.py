"""``radsfm retriangulate INPUT OUTPUT``."""

from __future__ import annotations

import click

from radsfm.cli.common import (
    config_options,
    engine_options,
    engine_overrides,
    flag_overrides,
    user_errors,
)
from radsfm.config import TRIANGULATION_METHODS, RetriangulateConfig

_D = RetriangulateConfig()  # the defaults the help texts quote


@click.command("retriangulate")
@click.argument("input_path", metavar="INPUT", type=click.Path(path_type=str))
@click.argument("output_path", metavar="OUTPUT", type=click.Path(path_type=str))
@click.option(
    "--method",
    type=click.Choice(TRIANGULATION_METHODS),
    default=None,
    help="Two-view hypotheses: itd (optimal in the distorted image, default), "
    "lindstrom (optimal after undistortion, COLMAP-like), dlt (linear).",
)
@click.option(
    "--max-error",
    type=float,
    default=None,
    metavar="PX",
    help=f"Inlier threshold on the distorted reprojection error [default: {_D.max_error:g}].",
)
@click.option(
    "--min-tri-angle",
    type=float,
    default=None,
    metavar="DEG",
    help=f"Minimum triangulation angle [default: {_D.min_tri_angle:g}].",
)
@click.option(
    "--no-refine",
    is_flag=True,
    default=False,
    help="Keep the best pairwise ITD point (no multi-view refinement).",
)
@click.option(
    "--threads", type=int, default=None, metavar="N", help="Worker threads [default: all cores]."
)
@click.option(
    "--seed", type=int, default=None, help=f"Seed of the pair sampling [default: {_D.seed}]."
)
@engine_options(
    "local: this process (or --workers N local processes); dask: a Dask cluster "
    "(--address, or a LocalCluster of --workers processes started for the run). Results are "
    "identical [default: local]."
)
@click.option(
    "--chunks",
    type=int,
    default=None,
    metavar="N",
    help="Tasks the tracks are split into for --engine (balanced by observations) "
    "[default: 2 per worker].",
)
@config_options
@click.option("--overwrite", is_flag=True, help="Replace OUTPUT if it exists.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar or table.")
@user_errors
def command(
    input_path,
    output_path,
    method,
    max_error,
    min_tri_angle,
    no_refine,
    threads,
    seed,
    engine,
    address,
    workers,
    chunks,
    config_file,
    set_,
    overwrite,
    quiet,
):
    """Re-triangulate every track of a COLMAP model with ITD, in the distorted image.

    INPUT is a COLMAP sparse model folder (cameras, images, points3D as .bin or .txt; COLMAP 3.x or
    4.x). OUTPUT is a new folder holding the updated model in the same format, report.json,
    plots/*.png and points.ply (coloured by reprojection error). INPUT is never modified.

    Per track: two-view ITD hypotheses over pairs of views, MSAC scoring on every observation by the
    distorted reprojection error, Levenberg-Marquardt refinement of the inliers; outlier
    observations are detached and failed tracks deleted (both counted in the report).
    """
    from radsfm.config import load_config, to_dict
    from radsfm.retriangulate import main

    overrides = list(set_) + flag_overrides(
        method=method,
        max_error=max_error,
        min_tri_angle=min_tri_angle,
        refine=False if no_refine else None,
        threads=threads,
        seed=seed,
        workers=workers,
        chunks=chunks,
    )
    overrides += engine_overrides(engine, address)
    cfg = load_config(config_file, overrides, section="retriangulate")
    if quiet:
        result, report = main(
            input_path, output_path, cfg.retriangulate, overwrite, full_config=to_dict(cfg)
        )
    else:
        from radsfm.cli.render import console, progress_bar, retriangulation_table  # rich

        with progress_bar("re-triangulating tracks") as progress:
            result, report = main(
                input_path,
                output_path,
                cfg.retriangulate,
                overwrite,
                progress=progress,
                full_config=to_dict(cfg),
            )
        console.print(retriangulation_table(result.stats, result.timings))
        for w in result.stats["warnings"]:
            console.print(f"[yellow]warning:[/] {w}")
        console.print(f"wrote {output_path} (model, report.json, plots/, points.ply)")

"""``radsfm bench NAME``: benchmarks that print figures (never timed assertions)."""

from __future__ import annotations

import click

from radsfm.cli.common import user_errors

BENCHMARKS = ("retriangulate", "localize")


@click.command("bench")
@click.argument("name", type=click.Choice(BENCHMARKS))
@click.option("--quick", is_flag=True, help="Smaller problem sizes (a smoke run).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--json",
    "json_out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write the figures as JSON.",
)
@user_errors
def command(name, quick, seed, json_out):
    """Run a benchmark and print its figures side by side with the peers and the paper.

    \b
    retriangulate  ns/point of ITD-Newton, ITD-quartic, generic ITD, Lindstrom, DLT (one thread);
                   fraction of points within 1e-6 of the two-view optimum; IT/ITD 3D-error ratio
                   for the 20% of points nearest the border (paper 000 Fig. 2); end to end CLI on a
                   large synthetic model against COLMAP's way on the same input.
    localize       us/call of 1D radial P5P and each upgrade solver against paper 001 Table 2;
                   per-image LO-RANSAC localisation (500 matches, 30% outliers, strong distortion)
                   against pycolmap.estimate_and_refine_absolute_pose on the same matches; the real
                   fisheye chessboard (localised / 24) against COLMAP's way.
    """
    import json

    from radsfm.cli.render import console

    if name == "retriangulate":
        from radsfm.bench.retriangulate import run

        figures = run(quick=quick, seed=seed, console=console)
    elif name == "localize":
        from radsfm.bench.localize import run

        figures = run(quick=quick, seed=seed, console=console)
    if json_out:
        with open(json_out, "w") as f:
            json.dump(figures, f, indent=2)

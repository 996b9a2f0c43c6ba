"""``radsfm bench NAME``: benchmarks that print figures (never timed assertions)."""

from __future__ import annotations

import click

from radsfm.cli.common import user_errors

BENCHMARKS = (
    "retriangulate",
    "localize",
    "localize-shared",
    "known-rotation",
    "refine",
    "papers",
)


@click.command("bench")
@click.argument("name", type=click.Choice(BENCHMARKS))
@click.option("--quick", is_flag=True, help="Smaller problem sizes (a smoke run).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--data",
    "data_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Folder of the real datasets [default: $RADSFM_SHARED_DATA, else ../shared/data].",
)
@click.option(
    "--json",
    "json_out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write the figures as JSON.",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    default="papers-report",
    show_default=True,
    help="papers: folder of report.md, report.json and plots/ (created; files overwritten).",
)
@user_errors
def command(name, quick, seed, data_dir, json_out, out_dir):
    """Run a benchmark and print its figures side by side with the peers and the paper.

    \b
    retriangulate  ns/point of ITD-Newton, ITD-quartic, generic ITD, Lindstrom, DLT (one thread);
                   fraction of points within 1e-6 of the two-view optimum; IT/ITD 3D-error ratio
                   for the 20% of points nearest the border (paper 000 Fig. 2); end to end CLI on a
                   large synthetic model against COLMAP's way on the same input.
    localize       us/call of 1D radial P5P and each upgrade solver against paper 001 Table 2;
                   per-image LO-RANSAC localisation (500 and 7000 matches, 30% outliers, strong
                   distortion, every model incl. D(3,3))
                   against pycolmap.estimate_and_refine_absolute_pose on the same matches; the real
                   fisheye chessboard (localised / 24) against COLMAP's way.
    localize-shared  one camera shared by many images (localize --cameras shared / per-image):
                   synthetic RADIAL and OPENCV_FISHEYE models handed out with a 30% wrong focal
                   against a Ceres bundle adjustment from the true poses (COLMAP's way); the real
                   fisheye chessboard against its joint OpenCV calibration.
    known-rotation paper 002 Table 1 (L-infinity, inliers, registered 3D-RMS all/inliers; radial
                   vs pinhole with distortion (18) injected) on synthetic and real geometry;
                   LP and wall time against the number of observations.
    refine         a ~150 deg fisheye room walk handed out as SIMPLE_RADIAL at 1.4 x f with
                   poses and points off: radsfm refine (auto model) against COLMAP's bundle
                   adjustment with the handed-out model and with OPENCV_FISHEYE chosen by hand.
    papers         the papers' real-data tables reproduced on the chessboard sets of
                   ../shared/data, ours beside the papers': paper 000 Tables 2-5 (ITD vs IT),
                   paper 001 Tables 4-5 (rational models from a checkerboard); writes
                   OUT/report.md with plots (needs OpenCV: pip install radsfm[data]).
    """
    import json

    from radsfm.cli.render import console

    if name == "retriangulate":
        from radsfm.bench.retriangulate import run

        figures = run(quick=quick, seed=seed, console=console)
    elif name == "localize":
        from radsfm.bench.localize import run

        figures = run(quick=quick, seed=seed, console=console, data=data_dir)
    elif name == "localize-shared":
        from radsfm.bench.localize_shared import run

        figures = run(quick=quick, seed=seed, console=console, data=data_dir)
    elif name == "refine":
        from radsfm.bench.refine import run

        figures = run(quick=quick, seed=seed, console=console, data=data_dir)
    elif name == "known-rotation":
        from radsfm.bench.known_rotation import run

        figures = run(quick=quick, seed=seed, console=console, data=data_dir)
    elif name == "papers":
        figures = _papers(out_dir, quick, seed, console, data_dir)
    if json_out:
        with open(json_out, "w") as f:
            json.dump(figures, f, indent=2)


def _papers(out_dir, quick, seed, console, data_dir=None) -> dict:
    import json

    from rich.table import Table

    from radsfm.bench.papers import run_papers
    from radsfm.bench.papers.common import opencv_missing

    missing = opencv_missing()
    if missing:
        console.print(
            f"[bold yellow]OpenCV is missing[/bold yellow]: {missing}. The chessboard "
            "sections are skipped (the report says so)."
        )
    from radsfm.datasets.root import data_root

    root = data_root(data_dir)
    rep = run_papers(
        out_dir,
        quick=quick,
        seed=seed,
        data_root=root,
        progress=lambda title: console.print(f"[bold]running[/bold] {title} ..."),
    )
    for sec in rep.sections:
        console.rule(sec.title)
        for line in sec.skipped:
            console.print(f"[yellow]skipped:[/yellow] {line}")
        for tab in sec.tables:
            t = Table(title=tab.title, caption=tab.note or None)
            for c in tab.columns:
                t.add_column(c, justify="right", no_wrap=False)
            for row in tab.rows:
                t.add_row(*row, style="dim" if row[0].startswith("paper") else None)
            console.print(t, width=max(console.width, 180))
        for note in sec.notes:
            console.print(note.replace("*", ""))
        console.print(f"({sec.time_s:.1f} s)")
    console.print(f"report: {rep.out_dir / 'report.md'} ({rep.time_s:.1f} s)")
    if not any(sec.tables for sec in rep.sections):
        raise click.ClickException(
            f"no section could run (real data looked for in {root}; give --data DIR or set "
            "RADSFM_SHARED_DATA): see the skipped lines above"
        )
    return json.loads((rep.out_dir / "report.json").read_text())

"""``radsfm demo [OUTPUT]``."""

from __future__ import annotations

import click

from radsfm.cli.common import config_options, user_errors


@click.command("demo")
@click.argument("output_path", metavar="OUTPUT", default="radsfm-demo", required=False)
@click.option(
    "--camera-model",
    default=None,
    help="COLMAP camera model of the synthetic camera [default: SIMPLE_DIVISION].",
)
@click.option("--no-colmap", is_flag=True, help="Skip the comparison with COLMAP's way.")
@config_options
@click.option("--overwrite", is_flag=True, help="Replace OUTPUT if it exists.")
@user_errors
def command(output_path, camera_model, no_colmap, config_file, set_, overwrite):
    """Synthesise a GoPro-like model and re-triangulate it (in well under a minute).

    Writes OUTPUT/input (the noisy synthetic COLMAP model: 1 px noise, 5% error on the distortion,
    noisy points, 2% outliers) and OUTPUT/retriangulated (radsfm's result with report.json, plots/
    and points.ply), then prints the 3D error against the ground truth for the input, radsfm and
    COLMAP's way (estimate_triangulation + point-only bundle adjustment).
    """
    from rich.table import Table

    from radsfm.cli.render import console, progress_bar
    from radsfm.config import load_config
    from radsfm.demo import run_demo

    overrides = list(set_) + ([f"demo.camera_model={camera_model}"] if camera_model else [])
    cfg = load_config(config_file, overrides, section="demo")
    with progress_bar("re-triangulating tracks") as progress:
        res = run_demo(
            output_path,
            cfg.demo,
            cfg.retriangulate,
            overwrite,
            compare_colmap=not no_colmap,
            progress=progress,
        )
    t = Table(title=f"radsfm demo: synthetic {cfg.demo.camera_model} model vs ground truth")
    for col in (
        "",
        "points",
        "observations",
        "median 3D error",
        "mean 3D error",
        "mean reproj. (px)",
        "time (s)",
    ):
        t.add_column(col, justify="right" if col else "left")
    for name, r in res.rows.items():
        t.add_row(
            name,
            str(r["points"]),
            str(r["observations"]),
            f"{r['median_3d_error']:.4g}",
            f"{r['mean_3d_error']:.4g}",
            f"{r['mean_reproj_px']:.3f}",
            "-" if r["seconds"] is None else f"{r['seconds']:.2f}",
        )
    console.print(t)
    console.print(f"input model: {res.input_model}\nradsfm output: {res.output_model}")

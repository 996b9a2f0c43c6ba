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
    """Synthesise a GoPro-like model and run the three commands on it (in about a minute).

    Writes OUTPUT/input (the noisy synthetic COLMAP model: 1 px noise, 5% error on the distortion,
    noisy points, 2% outliers) and OUTPUT/retriangulated (radsfm's result with report.json, plots/
    and points.ply), then prints the 3D error against the ground truth for the input, radsfm and
    COLMAP's way (estimate_triangulation + point-only bundle adjustment; its model in
    OUTPUT/colmap_retriangulated), each timed from reading to writing. Then OUTPUT/localized:
    every image localised from its 2D-3D matches with unknown pose, focal length and distortion;
    and OUTPUT/known_rotation: positions and points of a smaller scene solved from its rotations
    alone (its input, with garbage positions, in OUTPUT/known_rotation_input). Skip those with
    --set demo.localize=false / demo.known_rotation=false.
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
    if res.common is not None:
        c = res.common
        names = [n for n in c if n != "points"]
        console.print(
            f"on the {c['points']} points both keep: median 3D error "
            + " vs ".join(f"{n} {c[n]['median_3d_error']:.4g}" for n in names)
            + "; mean "
            + " vs ".join(f"{c[n]['mean_3d_error']:.4g}" for n in names)
        )
    if res.localize is not None:
        lo = res.localize
        console.print(
            f"localize: {lo['localized']}/{lo['images']} images localised from their 2D-3D "
            f"matches (pose, focal, distortion unknown): median rotation error "
            f"{_fmt(lo['median_rotation_error_deg'])} deg, position error "
            f"{_fmt(lo['median_position_error'])}, focal error "
            f"{_fmt(lo['median_focal_error_pct'])}% ({lo['seconds']:.1f} s)"
        )
    if res.known_rotation is not None:
        kr = res.known_rotation
        console.print(
            f"known-rotation: {kr['images']} images, {kr['points']} points from garbage "
            f"positions: L-inf radial error {_fmt(kr['linf_radial_error_px'])} px, "
            f"{kr['upgraded_cameras']} cameras upgraded, mean reprojection "
            f"{_fmt(kr['mean_reproj_px'])} px, median 3D error {_fmt(kr['median_3d_error'])} "
            f"after a similarity ({kr['seconds']:.1f} s)"
        )
    console.print(f"input model: {res.input_model}\nradsfm output: {res.output_model}")
    if res.localize is not None or res.known_rotation is not None:
        console.print(
            f"also: {res.input_model.parent / 'localized'}, "
            f"{res.input_model.parent / 'known_rotation'}"
        )


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.3g}"

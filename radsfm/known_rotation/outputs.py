"""``radsfm known-rotation`` folder in, folder out: the model, points.ply, plots and report."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from radsfm.config import KnownRotationConfig, to_dict
from radsfm.errors import ConfigError, ModelError
from radsfm.io.colmap import write_model
from radsfm.io.run import run_command
from radsfm.known_rotation.pipeline import KnownRotationSfMResult, known_rotation_sfm
from radsfm.report.ply import error_colors, write_ply


def write_outputs(
    out_dir: Path,
    result: KnownRotationSfMResult,
    model_format: str,
    config: KnownRotationConfig,
    report: dict[str, Any] | None = None,
) -> None:
    """Model files + points.ply + plots/*.png into ``out_dir`` (report.json: ``run_command``)."""
    out_dir = Path(out_dir)
    t = time.perf_counter()
    write_model(result.reconstruction, out_dir, model_format)
    assert result.point_xyz is not None and result.point_errors is not None
    write_ply(
        out_dir / "points.ply",
        result.point_xyz,
        error_colors(result.point_errors, config.max_error),
    )
    result.timings["write_model_s"] = time.perf_counter() - t
    if config.plots:
        t = time.perf_counter()
        (out_dir / "plots").mkdir(exist_ok=True)
        from radsfm.report import plots  # matplotlib: only when drawing

        plots.plot_bisection(out_dir / "plots" / "bisection.png", result.lp.components)
        series = [
            ("LP radial residual", result.radial_residuals),
            ("reprojection before BA", result.errors_before_ba),
            ("reprojection after BA", result.errors_after_ba),
        ]
        plots.plot_residual_series(out_dir / "plots" / "residuals.png", series, config.max_error)
        result.timings["plots_s"] = time.perf_counter() - t


def main(
    input_path: str | Path,
    output_path: str | Path,
    config: KnownRotationConfig = KnownRotationConfig(),  # noqa: B008
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    full_config: dict[str, Any] | None = None,
) -> tuple[KnownRotationSfMResult, dict[str, Any]]:
    """Folder in, folder out: reads INPUT, writes OUTPUT atomically (model, report.json, plots/,
    points.ply), returns the result and the report. Raises ModelError/ConfigError on bad input;
    never touches INPUT and writes nothing on failure."""
    config.check()

    def solve(model):
        try:
            return known_rotation_sfm(model, config, progress=progress)
        except (ValueError, RuntimeError) as e:
            if isinstance(e, (ModelError, ConfigError)):
                raise
            raise ModelError(f"known-rotation failed: {type(e).__name__}: {e}") from None

    def write(out_dir, result, model_format, report):
        write_outputs(out_dir, result, model_format, config, report)

    return run_command(
        "known-rotation",
        input_path,
        output_path,
        solve,
        write,
        config=full_config if full_config is not None else {"known_rotation": to_dict(config)},
        seed=config.seed,
        overwrite=overwrite,
        plots=False,  # its two plots are drawn after the solve; no preload (as before)
    )

"""``radsfm refine`` folder in, folder out: the model, report.json and plots."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from radsfm.config import Config, to_dict
from radsfm.io.colmap import write_model
from radsfm.io.run import run_command
from radsfm.refine.pipeline import RefineResult, refine

# Lens plots for the cameras with the most images (every camera's curves are in report.json).
MAX_LENS_PLOTS = 12


def write_outputs(out_dir: Path, result: RefineResult, model_format: str, config: Config) -> None:
    eb, ea = result.errors_before, result.errors_after
    if config.refine.plots and eb is not None and ea is not None:
        # first: a plot process (report.plot_process) draws them while the model is written
        from radsfm.report import plots  # matplotlib: only when drawing
        from radsfm.report.plot_process import draw

        t = time.perf_counter()
        (out_dir / "plots").mkdir(exist_ok=True)
        draw(
            plots.plot_residual_histogram,
            out_dir / "plots" / "residuals.png",
            eb[np.isfinite(eb)],
            ea[np.isfinite(ea)],
            config.refine.max_error,
            "input -> refined, the input's observations",
        )
        if result.stats.get("error_vs_radius"):
            draw(
                plots.plot_error_vs_radius,
                out_dir / "plots" / "error_vs_radius.png",
                result.stats["error_vs_radius"],
            )
        curves = sorted(result.stats.get("lens_curves", []), key=lambda c: -c["images"])
        for rec in curves[:MAX_LENS_PLOTS]:
            draw(
                plots.plot_lens_curves,
                out_dir / "plots" / f"lens_camera{rec['camera_id']}.png",
                rec,
            )
        result.timings["plots_s"] = time.perf_counter() - t
    t = time.perf_counter()
    write_model(result.reconstruction, out_dir, model_format)
    result.timings["write_model_s"] = time.perf_counter() - t


def main(
    input_path: str | Path,
    output_path: str | Path,
    config: Config = Config(),  # noqa: B008 (frozen)
    overwrite: bool = False,
    progress: Callable[[str], None] | None = None,
    full_config: dict[str, Any] | None = None,
) -> tuple[RefineResult, dict[str, Any]]:
    """Folder in, folder out: reads INPUT, refines it, writes OUTPUT atomically; never touches
    INPUT. Raises ModelError / ConfigError on bad input."""
    config.check()

    def solve(model):
        return refine(model, config, progress=progress)

    def write(out_dir, result, model_format, report):
        write_outputs(out_dir, result, model_format, config)

    return run_command(
        "refine",
        input_path,
        output_path,
        solve,
        write,
        config=full_config
        if full_config is not None
        else {
            "refine": to_dict(config.refine),
            "localize": to_dict(config.localize),
            "retriangulate": to_dict(config.retriangulate),
        },
        seed=config.refine.seed,
        overwrite=overwrite,
        plots=config.refine.plots,
    )

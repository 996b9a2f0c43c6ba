"""``radsfm localize`` folder in, folder out: the model, plots and report of a localisation."""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from radsfm.config import LocalizeConfig, to_dict
from radsfm.io.colmap import write_model
from radsfm.io.run import run_command
from radsfm.localize.pipeline import LocalizationResult, localize, select_images


def _plot_name(image_id: int, name: str) -> str:
    stem = os.path.splitext(name)[0]
    return f"image{image_id}_" + re.sub(r"[^A-Za-z0-9._-]+", "_", stem)[:80]


def plotted_images(result: LocalizationResult, max_images: int) -> list[int]:
    """Image ids that get per-image plots: all of them if ``max_images`` <= 0 or there are no
    more; else the images not localised, then those with the largest median error after
    (where a user looks first), in image id order."""
    ids = sorted(result.images)
    if max_images <= 0 or len(ids) <= max_images:
        return ids

    def badness(image_id: int) -> tuple[int, float]:
        r = result.images[image_id]
        e = np.asarray(r.errors_after, dtype=float)
        e = e[np.isfinite(e)]
        return (1 if r.record["localized"] else 0, -float(np.median(e)) if e.size else 0.0)

    return sorted(sorted(ids, key=badness)[:max_images])


def write_outputs(
    out_dir: Path,
    result: LocalizationResult,
    model_format: str,
    config: LocalizeConfig,
    report: dict[str, Any],
) -> None:
    """Model files + plots/*.png into ``out_dir`` (report.json: ``run_command``); what the plots
    cover goes into ``report["plots"]``."""
    out_dir = Path(out_dir)
    if config.plots:  # first: a plot process draws them while the model is written
        from radsfm.report import plots  # matplotlib: only when drawing
        from radsfm.report.plot_process import draw

        t = time.perf_counter()
        (out_dir / "plots").mkdir(exist_ok=True)
        plotted = plotted_images(result, config.plots_max_images)
        report["plots"] = {
            "per_image": len(plotted),
            "images": len(result.images),
            "plots_max_images": config.plots_max_images,
        }
        if result.images:
            imgs = list(result.images.values())
            draw(
                plots.plot_residual_histogram,
                out_dir / "plots" / "all_images_residuals.png",
                np.concatenate([r.errors_before for r in imgs]),
                np.concatenate([r.errors_after for r in imgs]),
                config.max_error,
                f"all {len(imgs)} images",
            )
        for image_id in plotted:
            r = result.images[image_id]
            base = out_dir / "plots" / _plot_name(image_id, r.record["name"])
            title = r.record["name"]
            if r.curves:
                draw(
                    plots.plot_distortion_curve,
                    base.with_name(base.name + "_distortion.png"),
                    r.curves,
                    title,
                )
            draw(
                plots.plot_residual_histogram,
                base.with_name(base.name + "_residuals.png"),
                r.errors_before,
                r.errors_after,
                config.max_error,
                title + ("" if r.record["localized"] else " (not localised)"),
            )
        result.timings["plots_s"] = time.perf_counter() - t
    t = time.perf_counter()
    write_model(result.reconstruction, out_dir, model_format)
    result.timings["write_model_s"] = time.perf_counter() - t


def main(
    input_path: str | Path,
    output_path: str | Path,
    config: LocalizeConfig = LocalizeConfig(),  # noqa: B008
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    full_config: dict[str, Any] | None = None,
    images: list[str] | tuple[str, ...] | None = None,
) -> tuple[LocalizationResult, dict[str, Any]]:
    """Folder in, folder out: reads INPUT, localises the images (by name; default all registered)
    on ``config.engine``, writes OUTPUT atomically, returns the result and the report. Raises
    ModelError/ConfigError on bad input; never touches INPUT."""
    config.check()

    def solve(model):
        return localize(model, config, select_images(model, images), progress=progress)

    def write(out_dir, result, model_format, report):
        write_outputs(out_dir, result, model_format, config, report)

    return run_command(
        "localize",
        input_path,
        output_path,
        solve,
        write,
        config=full_config if full_config is not None else {"localize": to_dict(config)},
        seed=config.seed,
        overwrite=overwrite,
        plots=config.plots,
        extra={"images_requested": list(images) if images else None},
    )

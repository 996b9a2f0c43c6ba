"""``localize`` over an engine: one task per image (its 2D-3D arrays, its camera and the config).

Images are independent and each image's RANSAC is seeded by (seed, image id), so the result is the
same as ``radsfm.localize.localize`` in one process. The per-image work is
``radsfm.localize.localize_task``; ``radsfm.localize.localize`` gathers, ships (through its
``map_images`` hook, here the executor's ``map_unordered``) and assembles; this module only adds
the engine to the statistics and the engine start-up to the timings.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from radsfm import localize as single
from radsfm.config import LocalizeConfig
from radsfm.engine import Executor, distributes, make_executor
from radsfm.io.colmap import Model
from radsfm.localize import LocalizationResult, localize_task  # noqa: F401  (the per-image task)


def localize_over(
    executor: Executor,
    model: Model,
    config: LocalizeConfig = LocalizeConfig(),  # noqa: B008
    image_ids: list[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> LocalizationResult:
    """``radsfm.localize.localize`` with the images as tasks of ``executor``; same result."""
    result = single.localize(
        model, config, image_ids, progress=progress, map_images=executor.map_unordered
    )
    result.stats["engine"] = executor.describe()
    return result


def localize(
    model: Model,
    config: LocalizeConfig = LocalizeConfig(),  # noqa: B008
    image_ids: list[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> LocalizationResult:
    """``radsfm.localize.localize``, on ``config.engine`` when it distributes (else the same)."""
    if not distributes(config.engine, config.workers):
        return single.localize(model, config, image_ids, progress=progress)
    config.check()
    t = time.perf_counter()
    with make_executor(config.engine, config.address, config.workers) as ex:
        t_start = time.perf_counter() - t
        result = localize_over(ex, model, config, image_ids, progress)
    result.timings = {"engine_start_s": t_start, **result.timings}
    return result


def main(
    input_path,
    output_path,
    config: LocalizeConfig = LocalizeConfig(),  # noqa: B008
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    full_config: dict[str, Any] | None = None,
    images: list[str] | tuple[str, ...] | None = None,
) -> tuple[LocalizationResult, dict[str, Any]]:
    """``radsfm.localize.main`` (folder in, folder out, atomic) on ``config.engine``."""
    from pathlib import Path

    from radsfm.config import to_dict
    from radsfm.io.colmap import atomic_output_dir, check_output, read_model
    from radsfm.report.json_report import build_report, write_report

    if not distributes(config.engine, config.workers):
        return single.main(
            input_path, output_path, config, overwrite, progress, full_config, images
        )
    input_path, output_path = Path(input_path), Path(output_path)
    config.check()
    check_output(input_path, output_path, overwrite)
    t0 = time.perf_counter()
    model = read_model(input_path)
    t_read = time.perf_counter() - t0
    image_ids = single.select_images(model, images)
    result = localize(model, config, image_ids, progress=progress)
    result.timings = {"read_model_s": t_read, **result.timings}
    report = build_report(
        "localize",
        full_config if full_config is not None else {"localize": to_dict(config)},
        config.seed,
        result.stats,
        result.timings,
        extra={
            "input": str(input_path),
            "output": str(output_path),
            "input_format": model.format,
            "images_requested": list(images) if images else None,
        },
    )
    with atomic_output_dir(output_path, overwrite) as tmp:
        single.write_outputs(tmp, result, model.format, config, report)
        result.timings["total_s"] = time.perf_counter() - t0
        report["timings_s"] = dict(result.timings)
        write_report(tmp / "report.json", report)
    return result, report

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
    return single.main(
        input_path, output_path, config, overwrite, progress, full_config, images, run=localize
    )

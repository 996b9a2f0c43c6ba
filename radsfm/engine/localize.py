"""``localize`` over an engine: one task per image (its 2D-3D arrays, its camera and the config).

Images are independent and each image's RANSAC is seeded by (seed, image id), so the result is the
same as ``radsfm.localize.localize`` in one process. The per-image work is
``radsfm.localize.localize_image``; this module only gathers each image's matches (as ``localize``
does), ships them, and assembles the result the way ``localize`` does.

TODO(localize.py): ``localize()`` could take the map over images as a parameter (``map_images``);
the assembly below would then go (it mirrors ``localize``'s, and tests/test_engine.py checks that
the two agree).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pycolmap

from radsfm.config import LocalizeConfig
from radsfm.engine import Executor, distributes, make_executor
from radsfm.io.colmap import Model, ModelError, check_model, extract_arrays
from radsfm.localize import (
    ImageLocalization,
    LocalizationResult,
    apply_localizations,
    localize_image,
)
from radsfm.report.stats import error_stats


def localize_task(item: tuple[Any, ...], config: LocalizeConfig) -> ImageLocalization:
    """One image: ``item = (image_id, name, camera, pose (3, 4), points2D (N, 2), points3D)``."""
    return localize_image(*item, config)


def localize_over(
    executor: Executor,
    model: Model,
    config: LocalizeConfig = LocalizeConfig(),  # noqa: B008
    image_ids: list[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> LocalizationResult:
    """``radsfm.localize.localize`` with the images as tasks of ``executor``; same result."""
    config.check()
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    src = model.reconstruction
    if src.num_points3D() == 0:
        raise ModelError("the model has no 3D points: there are no 2D-3D matches to localise from")
    warnings = check_model(src)
    views, tracks = extract_arrays(model)
    timings["extract_s"] = time.perf_counter() - t0

    reg = {int(i): k for k, i in enumerate(views.image_ids)}
    if image_ids is None:
        selected = [int(i) for i in views.image_ids]
    else:
        missing = [int(i) for i in image_ids if int(i) not in reg]
        if missing:
            raise ModelError(f"image id(s) {missing} are not registered images of the model")
        selected = list(dict.fromkeys(int(i) for i in image_ids))

    owner = np.repeat(np.arange(tracks.num_tracks), tracks.track_lengths)
    order = np.argsort(tracks.obs_image_index, kind="stable")
    counts = np.bincount(tracks.obs_image_index, minlength=len(views.image_ids))
    starts = np.concatenate([[0], np.cumsum(counts)])
    items = []
    for image_id in selected:
        k = reg[image_id]
        sel = order[starts[k] : starts[k + 1]]
        im = src.images[image_id]
        items.append(
            (
                image_id,
                im.name,
                src.cameras[int(im.camera_id)],
                np.hstack([views.R[k], views.t[k][:, None]]),
                tracks.obs_xy[sel],
                tracks.xyz[owner[sel]],
            )
        )

    t1 = time.perf_counter()
    results: dict[int, ImageLocalization] = {}
    total = len(selected)
    if progress:
        progress(0, total)
    for done, (i, res) in enumerate(
        executor.map_unordered(localize_task, items, config=config), start=1
    ):
        results[selected[i]] = res
        if progress:
            progress(done, total)
    results = {i: results[i] for i in selected}
    timings["localize_s"] = time.perf_counter() - t1

    t2 = time.perf_counter()
    rec = pycolmap.Reconstruction(src)
    updates = {i: (r.camera, r.cam_from_world) for i, r in results.items() if r.record["localized"]}
    new_ids = apply_localizations(rec, updates)
    for i, r in results.items():
        r.record["camera_id_out"] = new_ids.get(i, r.record["camera_id_in"])
    rec.update_point_3d_errors()
    timings["apply_s"] = time.perf_counter() - t2

    records = [results[i].record for i in selected]
    failed: dict[str, int] = {}
    chosen: dict[str, int] = {}
    for r in records:
        if r["localized"]:
            chosen[r["distortion"]] = chosen.get(r["distortion"], 0) + 1
        else:
            key = str(r["reason"]).split(" ")[0].rstrip(":")
            failed[key] = failed.get(key, 0) + 1
    loc = [results[i] for i in selected if results[i].record["localized"]]
    stats: dict[str, Any] = {
        "images_registered": int(len(views.image_ids)),
        "images_selected": int(total),
        "images_localized": int(len(loc)),
        "images_failed": int(total - len(loc)),
        "images_failed_by_reason": failed,
        "distortion_chosen": chosen,
        "images_degenerate": int(sum(1 for r in records if r.get("degenerate"))),
        "degenerate_images": [r["name"] for r in records if r.get("degenerate")],
        "reprojection_error_before_px": error_stats(
            np.concatenate([r.errors_before for r in results.values()]) if results else np.zeros(0)
        ),
        "reprojection_error_after_inliers_px": error_stats(
            np.concatenate([r.errors_after for r in loc]) if loc else np.zeros(0)
        ),
        "warnings": warnings,
        "images": records,
        "engine": executor.describe(),
    }
    return LocalizationResult(rec, stats, results, timings)


def localize(
    model: Model,
    config: LocalizeConfig = LocalizeConfig(),  # noqa: B008
    image_ids: list[int] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> LocalizationResult:
    """``radsfm.localize.localize``, on ``config.engine`` when it distributes (else the same)."""
    from radsfm import localize as single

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

    from radsfm import localize as single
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

"""Re-triangulation of every track of a COLMAP model with ITD (paper 000), in the distorted image.

``retriangulate(model, config)`` is the library entry point (the CLI only parses, loads, writes and
renders). Per track the C++ core draws two-view hypotheses (ITD, or Lindstrom / DLT for
comparison), scores them by MSAC on the distorted reprojection error, refines the inliers by
Levenberg-Marquardt in the distorted image and reports which observations are outliers; see
``radsfm/csrc/triangulation/track_triangulator.h``. Failed tracks are deleted and counted by reason,
outlier observations are detached from their point.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap

from radsfm import _core
from radsfm.config import RetriangulateConfig, to_dict
from radsfm.engine import Executor, command_executor, distributes
from radsfm.io.bulk_write import write_retriangulated_binary
from radsfm.io.colmap import (
    Model,
    ModelError,
    TrackArrays,
    ViewArrays,
    apply_points,
    check_model,
    extract_arrays,
    write_model,
)
from radsfm.io.run import run_command
from radsfm.report.ply import error_colors, write_ply
from radsfm.report.stats import error_stats, error_vs_radius, histogram_summary

# Track status codes of the core's track triangulator -> names (one C++ table).
TRACK_STATUS = dict(enumerate(_core.track_status_names()))
CHUNK_TRACKS = 20_000


@dataclass
class RetriangulationResult:
    source: Model  # the input (never modified)
    stats: dict[str, Any]  # JSON-able summary (also the core of report.json)
    views: ViewArrays
    tracks: TrackArrays
    xyz: np.ndarray  # (T, 3) new positions (NaN for failed tracks)
    status: np.ndarray  # (T,) TRACK_STATUS codes
    keep_obs: np.ndarray  # (M,) observation kept on its point
    errors_before: np.ndarray  # (M,) px, input points
    errors_after: np.ndarray  # (M,) px, new points (NaN where not kept)
    radius: np.ndarray  # (M,) distance from the principal point / half image diagonal
    timings: dict[str, float] = field(default_factory=dict)
    _reconstruction: pycolmap.Reconstruction | None = None

    @property
    def reconstruction(self) -> pycolmap.Reconstruction:
        """The updated model as a pycolmap.Reconstruction (a copy of the input with the new
        points; built on first use: the CLI writes a binary model from the arrays instead)."""
        if self._reconstruction is None:
            t = time.perf_counter()
            rec = pycolmap.Reconstruction(self.source.reconstruction)
            apply_points(rec, self.tracks, self.xyz, self.status == 0, self.keep_obs)
            self._reconstruction = rec
            self.timings["apply_s"] = time.perf_counter() - t
        return self._reconstruction

    def point_errors(self) -> np.ndarray:
        """(T,) mean reprojection error of each point over its kept observations (px)."""
        owner = np.repeat(np.arange(self.tracks.num_tracks), self.tracks.track_lengths)
        err = np.where(self.keep_obs, self.errors_after, 0.0)
        sums = np.bincount(owner, weights=err, minlength=self.tracks.num_tracks)
        cnt = np.bincount(owner, weights=self.keep_obs.astype(float), minlength=len(sums))
        return sums / np.maximum(cnt, 1)


def core_options(cfg: RetriangulateConfig) -> _core.TrackTriangulationOptions:
    o = _core.TrackTriangulationOptions()
    o.method = cfg.method
    o.max_error_px = cfg.max_error
    o.min_tri_angle_deg = cfg.min_tri_angle
    o.refine = cfg.refine
    o.max_pairs = cfg.max_pairs
    o.lo_candidates = cfg.lo_candidates
    o.lo_iterations = cfg.lo_iterations
    o.min_pairs = cfg.min_pairs
    o.confidence = cfg.confidence
    o.prefer_inliers = cfg.select == "inliers"
    o.refine_max_iterations = cfg.refine_max_iterations
    o.seed = cfg.seed
    o.num_threads = cfg.threads
    itd = _core.ITDOptions()
    itd.lambda_solver = cfg.itd.lambda_solver
    itd.eps1, itd.eps2 = cfg.itd.eps1, cfg.itd.eps2
    itd.max_iterations = cfg.itd.max_iterations
    o.itd = itd
    o.check()
    return o


def observation_radius(
    views: ViewArrays, tracks: TrackArrays, rec: pycolmap.Reconstruction
) -> np.ndarray:
    """Distance of each observation from its camera's principal point, over the half diagonal."""
    # per image (a handful), then one pass in the core: |(x - cx, y - cy)| / half diagonal
    n = len(views.image_camera)
    cx, cy, inv_half_diag = np.zeros(n), np.zeros(n), np.zeros(n)
    for k, c in enumerate(views.camera_ids):
        cam = rec.cameras[int(c)]
        on = views.image_camera == k
        cx[on], cy[on] = cam.principal_point_x, cam.principal_point_y
        inv_half_diag[on] = 1.0 / (0.5 * np.hypot(cam.width, cam.height))
    return _core.radius_from_principal_point(
        np.ascontiguousarray(tracks.obs_image_index, dtype=np.int32),
        np.ascontiguousarray(tracks.obs_xy, dtype=np.float64),
        cx,
        cy,
        inv_half_diag,
    )


def triangulate_chunk(
    chunk: tuple[np.ndarray, np.ndarray, np.ndarray, int],
    views: ViewArrays,
    config: RetriangulateConfig,
) -> dict[str, Any]:
    """Tracks ``first, first + 1, ...`` of a model, as a pure function of arrays (a task of
    ``--engine``): ``chunk = (offsets, obs_image_index, obs_xy, first)`` with the chunk's own CSR
    ``offsets`` (from 0). The core seeds each track's pair sampling by (seed, track index), so the
    chunk is put at its place in the model by ``first`` empty tracks before it: the result is
    bit-identical to the single-process run. Returns the core's dict for the chunk."""
    offsets, obs_image_index, obs_xy, first = chunk
    padded = np.zeros(first + len(offsets), np.int64)
    padded[first:] = offsets
    return views.core().triangulate_tracks(
        padded, obs_image_index, obs_xy, first, first + len(offsets) - 1, core_options(config)
    )


def chunk_bounds(offsets: np.ndarray, chunks: int) -> np.ndarray:
    """Track boundaries of ``chunks`` contiguous chunks with about the same observation count."""
    T, M = len(offsets) - 1, int(offsets[-1])
    b = np.searchsorted(offsets, np.linspace(0, M, chunks + 1)[1:-1], side="left")
    return np.unique(np.concatenate([[0], np.clip(b, 0, T), [T]])).astype(np.int64)


def _run_chunks(views, tracks, config, executor):
    """(first, last, core dict) per chunk of tracks, over ``executor`` (or in this process)."""
    T = tracks.num_tracks
    if executor is None:
        opts = core_options(config)
        core_views = views.core()
        for b in range(0, T, CHUNK_TRACKS):
            e = min(T, b + CHUNK_TRACKS)
            out = core_views.triangulate_tracks(
                tracks.offsets, tracks.obs_image_index, tracks.obs_xy, b, e, opts
            )
            yield b, e, out
        return
    n = config.chunks or 2 * executor.workers
    bounds = chunk_bounds(tracks.offsets, max(1, min(n, T)))
    items = []
    for b, e in zip(bounds[:-1], bounds[1:], strict=True):
        o0, o1 = int(tracks.offsets[b]), int(tracks.offsets[e])
        items.append(
            (
                tracks.offsets[b : e + 1] - o0,
                tracks.obs_image_index[o0:o1],
                tracks.obs_xy[o0:o1],
                int(b),
            )
        )
    threads = config.threads or executor.threads_per_task
    task_config = dataclasses.replace(config, threads=threads)
    for i, out in executor.map_unordered(triangulate_chunk, items, views=views, config=task_config):
        yield int(bounds[i]), int(bounds[i + 1]), out


def retriangulate(
    model: Model,
    config: RetriangulateConfig = RetriangulateConfig(),  # noqa: B008
    progress: Callable[[int, int], None] | None = None,
    executor: Executor | None = None,
) -> RetriangulationResult:
    """Re-triangulates every track of ``model``; returns the new model and statistics.

    ``progress(done, total)`` is called as tracks complete. Raises ModelError on unusable input.
    The tracks are triangulated in this process, or in chunks (``config.chunks``) on
    ``executor`` (``radsfm.engine``; made from ``config.engine`` / ``address`` / ``workers`` when
    None and they ask for it); the result is the same.
    """
    config.check()
    if executor is None and distributes(config.engine, config.workers):
        with command_executor(config.engine, config.address, config.workers) as (ex, t_start):
            result = retriangulate(model, config, progress, ex)
        result.timings = {"engine_start_s": t_start, **result.timings}
        return result
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    warnings = check_model(model)
    views, tracks = extract_arrays(model)
    timings["extract_s"] = time.perf_counter() - t0

    lengths = tracks.track_lengths
    short = np.flatnonzero(lengths < 2)
    if len(short) and not config.drop_short_tracks:
        raise ModelError(
            f"{len(short)} 3D point(s) have fewer than 2 observations (e.g. point3D "
            f"{int(tracks.point3D_ids[short[0]])}) and cannot be triangulated; pass "
            "--set drop_short_tracks=true to delete them"
        )
    if len(short):
        warnings.append(f"deleted {len(short)} point(s) with fewer than 2 observations")

    core_options(config)  # the core's own check of the options, before any work
    core_views = views.core()
    t1 = time.perf_counter()
    errors_before = core_views.reprojection_errors(
        tracks.offsets,
        tracks.obs_image_index,
        tracks.obs_xy,
        np.ascontiguousarray(tracks.xyz),
        config.threads,
    )
    timings["errors_before_s"] = time.perf_counter() - t1

    T, M = tracks.num_tracks, len(tracks.obs_xy)
    xyz = np.full((T, 3), np.nan)
    status = np.zeros(T, np.int8)
    inlier = np.zeros(M, bool)
    errors_new = np.full(M, np.nan)
    hist = np.zeros(config.itd.max_iterations + 1, np.int64)
    counters = {
        k: 0
        for k in (
            "itd_calls",
            "itd_not_converged",
            "itd_failed",
            "hypotheses",
            "rejected_cheirality",
            "rejected_angle",
            "scored",
            "lo_runs",
            "final_refinements",
            "lm_runs",
            "lm_evaluations",
        )
    }
    t2 = time.perf_counter()
    if progress:
        progress(0, T)
    done = n_chunks = 0
    for b, e, out in _run_chunks(views, tracks, config, executor):
        o0, o1 = tracks.offsets[b], tracks.offsets[e]
        xyz[b:e] = out["xyz"]
        status[b:e] = out["status"]
        inlier[o0:o1] = out["inlier"].astype(bool)
        errors_new[o0:o1] = out["error"]
        hist += np.asarray(out["itd_iteration_histogram"], np.int64)
        for k in counters:
            counters[k] += int(out[k])
        done += e - b
        if progress:
            progress(done, T)
        n_chunks += 1
    timings["triangulate_s"] = time.perf_counter() - t2

    keep_point = status == 0
    owner = np.repeat(np.arange(T), lengths)
    keep_obs = inlier & keep_point[owner]
    errors_after = np.where(keep_obs, errors_new, np.nan)

    if not keep_point.any():
        warnings.append(
            f"no track could be re-triangulated ({T} failed, by reason in "
            "tracks_failed_by_reason): the written model has no 3D points"
        )
    elif keep_point.mean() < 0.5:
        warnings.append(
            f"{int(T - keep_point.sum())} of {T} tracks failed (see tracks_failed_by_reason)"
        )
    radius = observation_radius(views, tracks, model.cameras_and_poses)
    failed = {name: int(np.sum(status == code)) for code, name in TRACK_STATUS.items() if code}
    stats: dict[str, Any] = {
        "tracks_in": int(T),
        "points_out": int(keep_point.sum()),
        "tracks_failed": int(T - keep_point.sum()),
        "tracks_failed_by_reason": failed,
        "observations_in": int(M),
        "observations_kept": int(keep_obs.sum()),
        "observations_detached": int(np.sum(~keep_obs & keep_point[owner])),
        "observations_removed_with_failed_tracks": int(np.sum(~keep_point[owner])),
        "images_registered": int(len(views.image_ids)),
        "cameras": {
            int(c): model.cameras_and_poses.cameras[int(c)].model_name for c in views.camera_ids
        },
        "reprojection_error_before_px": error_stats(errors_before),
        "reprojection_error_before_kept_px": error_stats(errors_before, keep_obs),
        "reprojection_error_after_px": error_stats(errors_after, keep_obs),
        "error_vs_radius": error_vs_radius(radius, errors_before, errors_after, keep_obs),
        "itd": {
            "iteration_histogram": {int(k): int(v) for k, v in enumerate(hist) if v},
            "calls": counters["itd_calls"],
            "not_converged": counters["itd_not_converged"],
            "failed": counters["itd_failed"],
        },
        "hypotheses": counters["hypotheses"],
        "hypotheses_rejected_cheirality": counters["rejected_cheirality"],
        "hypotheses_rejected_angle": counters["rejected_angle"],
        # the core's work per track (issue 12): ITD solves, hypotheses, scoring passes, local
        # optimisations, final refinements, LM solves and their cost + Jacobian evaluations
        "work_per_track": {
            k: counters[k] / max(T, 1)
            for k in ("itd_calls", "hypotheses", "scored", "lo_runs", "final_refinements")
            + ("lm_runs", "lm_evaluations")
        },
        "warnings": warnings,
        "engine": (executor.describe() if executor else {"engine": "local", "workers": 1})
        | {"chunks": n_chunks},
    }
    return RetriangulationResult(
        model,
        stats,
        views,
        tracks,
        xyz,
        status,
        keep_obs,
        errors_before,
        errors_after,
        radius,
        timings,
    )


def write_outputs(
    out_dir,
    result: RetriangulationResult,
    model_format: str,
    config: RetriangulateConfig,
) -> None:
    """Model files + plots/*.png + points.ply into ``out_dir`` (report.json: ``run_command``).
    (Writing the files on a second thread while this one draws the plots gained ~10% of the
    two: the drawing holds the GIL, and the writer's numpy steps wait for it.)"""
    out_dir = Path(out_dir)
    if config.plots:
        _draw_plots(out_dir, result, config)
    _write_model_and_ply(out_dir, result, model_format, config)


def _draw_plots(out_dir: Path, result: RetriangulationResult, config: RetriangulateConfig) -> None:
    """plots/*.png, Pillow-drawn (report.raster): a few ms each, from the errors' summaries."""
    from radsfm.report import retriangulation_plots as rplots

    t = time.perf_counter()
    (out_dir / "plots").mkdir(exist_ok=True)
    st = result.stats
    rplots.plot_error_histogram_summaries(
        out_dir / "plots" / "error_histogram.png",
        histogram_summary(
            result.errors_before, config.max_error, st["reprojection_error_before_px"]["median"]
        ),
        histogram_summary(
            result.errors_after,
            config.max_error,
            st["reprojection_error_after_px"]["median"],
            mask=result.keep_obs,
        ),
        config.max_error,
    )
    rplots.plot_error_vs_radius(out_dir / "plots" / "error_vs_radius.png", st["error_vs_radius"])
    if st["itd"]["iteration_histogram"]:
        rplots.plot_iteration_histogram(
            out_dir / "plots" / "itd_iterations.png",
            st["itd"]["iteration_histogram"],
            config.itd.max_iterations,
        )
    result.timings["plots_s"] = time.perf_counter() - t


def _write_model_and_ply(
    out_dir: Path, result: RetriangulationResult, model_format: str, config: RetriangulateConfig
) -> None:
    t = time.perf_counter()
    src = result.source
    mean_err = result.point_errors()  # the points' errors, for points3D.bin and the PLY
    if (
        model_format == "bin"
        and result._reconstruction is None
        and src.path is not None
        and src.format == "bin"
        and src.binary_arrays is not None
    ):
        # the input's own files and arrays: cameras, rigs and frames copied, images.bin relinked,
        # points3D.bin from the arrays (no pycolmap model built; io.bulk_write)
        images, points = src.binary_arrays
        write_retriangulated_binary(
            Path(src.path), out_dir, images, points, result.status == 0, result.keep_obs,
            result.xyz, mean_err,
        )  # fmt: skip
    else:
        write_model(result.reconstruction, out_dir, model_format)
    result.timings["write_model_s"] = time.perf_counter() - t
    if config.ply:
        t = time.perf_counter()
        keep = result.status == 0
        write_ply(
            out_dir / "points.ply", result.xyz[keep], error_colors(mean_err[keep], config.max_error)
        )
        result.timings["write_ply_s"] = time.perf_counter() - t


def main(
    input_path: str | Path,
    output_path: str | Path,
    config: RetriangulateConfig = RetriangulateConfig(),  # noqa: B008
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    full_config: dict[str, Any] | None = None,
) -> tuple[RetriangulationResult, dict[str, Any]]:
    """Folder in, folder out (hloc style): reads INPUT, writes OUTPUT atomically, returns the
    result and the report. Raises ModelError/ConfigError on bad input; never touches INPUT."""
    config.check()

    def solve(model: Model) -> RetriangulationResult:
        return retriangulate(model, config, progress=progress)

    def write(out_dir: Path, result: RetriangulationResult, fmt: str, report: dict) -> None:
        write_outputs(out_dir, result, fmt, config)

    return run_command(
        "retriangulate",
        input_path,
        output_path,
        solve,
        write,
        config=full_config if full_config is not None else {"retriangulate": to_dict(config)},
        seed=config.seed,
        overwrite=overwrite,
        plots=False,  # no plot process: the plots are drawn with Pillow in write_outputs
        points=False,  # the points come from the core's arrays: pycolmap reads the skeleton only
    )

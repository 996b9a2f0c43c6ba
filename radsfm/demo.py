"""The built-in example: a synthetic GoPro-like model (paper 000, Sec. 3: 3000 x 3000 px, f = 1300,
division k = -0.3, depths 2-20, 1 px noise, 5% error on k) re-triangulated by radsfm and by COLMAP's
way, both scored against the ground truth."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from radsfm.config import DemoConfig, RetriangulateConfig


@dataclass
class DemoResult:
    input_model: Path
    output_model: Path
    rows: dict[str, dict[str, Any]]  # method -> metrics


def point_errors(rec, points_true: dict[int, np.ndarray]) -> np.ndarray:
    """3D error of every point of ``rec`` that has a ground truth."""
    ids = [pid for pid in rec.points3D.keys() if pid in points_true]
    if not ids:
        return np.zeros(0)
    est = np.array([rec.points3D[pid].xyz for pid in ids])
    gt = np.array([points_true[pid] for pid in ids])
    return np.linalg.norm(est - gt, axis=1)


def _metrics(rec, gt, seconds: float | None) -> dict[str, Any]:
    e = point_errors(rec, gt)
    return {
        "points": rec.num_points3D(),
        "observations": rec.compute_num_observations(),
        "median_3d_error": float(np.median(e)) if e.size else None,
        "mean_3d_error": float(np.mean(e)) if e.size else None,
        "mean_reproj_px": float(rec.compute_mean_reprojection_error()),
        "seconds": seconds,
    }


def run_demo(
    out_dir: str | Path,
    demo: DemoConfig = DemoConfig(),  # noqa: B008
    config: RetriangulateConfig = RetriangulateConfig(),  # noqa: B008
    overwrite: bool = False,
    compare_colmap: bool = True,
    progress=None,
) -> DemoResult:
    import pycolmap

    from radsfm import retriangulate
    from radsfm.io.colmap import ModelError, atomic_output_dir
    from radsfm.synthetic import SyntheticOptions, make_synthetic_model

    demo.check()
    config.check()
    out_dir = Path(out_dir)
    if out_dir.exists() and not overwrite:
        raise ModelError(f"{out_dir} exists; pass --overwrite to replace it")
    synth = make_synthetic_model(
        SyntheticOptions(
            num_images=demo.num_images,
            num_points=demo.num_points,
            camera_model=demo.camera_model,
            noise_px=demo.noise_px,
            distortion_error=demo.distortion_error,
            point_init_noise=demo.point_init_noise,
            outlier_ratio=demo.outlier_ratio,
            seed=demo.seed,
        )
    )
    gt = synth.points3D_true
    rows: dict[str, dict[str, Any]] = {"input": _metrics(synth.reconstruction, gt, None)}
    # Everything is built in a temporary folder and renamed into place at the end.
    with atomic_output_dir(out_dir, overwrite) as tmp:
        (tmp / "input").mkdir()
        synth.reconstruction.write_binary(str(tmp / "input"))
        t = time.perf_counter()
        result, _ = retriangulate.main(
            tmp / "input", tmp / "retriangulated", config, progress=progress
        )
        rows["radsfm (ITD)"] = _metrics(result.reconstruction, gt, time.perf_counter() - t)
        if compare_colmap:
            from radsfm.baselines.colmap_triangulation import colmap_retriangulate

            t = time.perf_counter()
            rec = pycolmap.Reconstruction(str(tmp / "input"))
            crec, _ = colmap_retriangulate(
                rec, max_error_px=config.max_error, min_tri_angle_deg=config.min_tri_angle
            )
            rows["COLMAP (DLT + BA)"] = _metrics(crec, gt, time.perf_counter() - t)
    input_model, output_model = out_dir / "input", out_dir / "retriangulated"
    return DemoResult(input_model, output_model, rows)

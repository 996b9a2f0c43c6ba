"""The built-in example: a synthetic GoPro-like model (paper 000, Sec. 3: 3000 x 3000 px, f = 1300,
division k = -0.3, depths 2-20, 1 px noise, 5% error on k) re-triangulated by radsfm and by COLMAP's
way, both scored against the ground truth; then every image of the re-triangulated model localised
from its 2D-3D matches (pose, focal length and distortion estimated; scored against the true poses
and focal length), and known-rotation run on a smaller scene of the same camera whose positions and
points are garbage (rotations kept; scored by the 3D error after a similarity)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from radsfm import known_rotation, localize, retriangulate
from radsfm.baselines.colmap_triangulation import colmap_retriangulate
from radsfm.config import DemoConfig, KnownRotationConfig, LocalizeConfig, RetriangulateConfig
from radsfm.errors import ModelError
from radsfm.geometry import rotation_angle_deg, umeyama
from radsfm.io.output import atomic_output_dir
from radsfm.synthetic import SyntheticOptions, make_synthetic_model


@dataclass
class DemoResult:
    input_model: Path
    output_model: Path
    rows: dict[str, dict[str, Any]]  # method -> metrics
    localize: dict[str, Any] | None = None  # metrics of the localisation
    known_rotation: dict[str, Any] | None = None  # metrics of known-rotation
    # 3D errors on the points radsfm and COLMAP both keep (with the COLMAP comparison): each
    # method's own points differ by the few hard tracks one keeps and the other deletes, whose
    # large errors move the means of the table's rows
    common: dict[str, Any] | None = None


def point_errors(rec, points_true: dict[int, np.ndarray]) -> np.ndarray:
    """3D error of every point of ``rec`` that has a ground truth."""
    ids = [pid for pid in rec.points3D.keys() if pid in points_true]
    if not ids:
        return np.zeros(0)
    est = np.array([rec.points3D[pid].xyz for pid in ids])
    gt = np.array([points_true[pid] for pid in ids])
    return np.linalg.norm(est - gt, axis=1)


def common_point_errors(recs: dict[str, Any], points_true: dict[int, np.ndarray]) -> dict:
    """Median and mean 3D error of each model in ``recs`` (name -> reconstruction) on the points
    with a ground truth that every one of them keeps."""
    ids = set(points_true)
    for rec in recs.values():
        ids &= set(rec.points3D.keys())
    order = sorted(ids)
    out: dict[str, Any] = {"points": len(order)}
    gt = np.array([points_true[p] for p in order]).reshape(-1, 3)
    for name, rec in recs.items():
        est = np.array([rec.points3D[p].xyz for p in order]).reshape(-1, 3)
        e = np.linalg.norm(est - gt, axis=1)
        out[name] = {
            "median_3d_error": float(np.median(e)) if e.size else None,
            "mean_3d_error": float(np.mean(e)) if e.size else None,
        }
    return out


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
    common = None
    # Everything is built in a temporary folder and renamed into place at the end.
    with atomic_output_dir(out_dir, overwrite) as tmp:
        (tmp / "input").mkdir()
        synth.reconstruction.write_binary(str(tmp / "input"))
        t = time.perf_counter()
        result, _ = retriangulate.main(
            tmp / "input", tmp / "retriangulated", config, progress=progress
        )
        seconds = time.perf_counter() - t  # read, solve, write, report, plots, PLY
        rows["radsfm (ITD)"] = _metrics(result.reconstruction, gt, seconds)
        if compare_colmap:  # the same on COLMAP's side: read, solve, write
            t = time.perf_counter()
            rec = pycolmap.Reconstruction(str(tmp / "input"))
            crec, _ = colmap_retriangulate(
                rec, max_error_px=config.max_error, min_tri_angle_deg=config.min_tri_angle
            )
            (tmp / "colmap_retriangulated").mkdir()
            crec.write_binary(str(tmp / "colmap_retriangulated"))
            rows["COLMAP (DLT + BA)"] = _metrics(crec, gt, time.perf_counter() - t)
            common = common_point_errors(
                {"radsfm (ITD)": result.reconstruction, "COLMAP (DLT + BA)": crec}, gt
            )
        loc = _demo_localize(tmp, synth, demo) if demo.localize else None
        kr = _demo_known_rotation(tmp, demo) if demo.known_rotation else None
    input_model, output_model = out_dir / "input", out_dir / "retriangulated"
    return DemoResult(input_model, output_model, rows, loc, kr, common)


def _demo_localize(tmp: Path, synth, demo: DemoConfig) -> dict[str, Any]:
    """Localise every image of the re-triangulated model; errors against the true poses."""
    t = time.perf_counter()
    cfg = LocalizeConfig(seed=demo.seed)
    result, _ = localize.main(tmp / "retriangulated", tmp / "localized", cfg)
    seconds = time.perf_counter() - t
    f_true = float(next(iter(synth.true_cameras.values())).mean_focal_length())
    rot, pos, foc = [], [], []
    for iid, im in result.images.items():
        if not im.record.get("localized") or im.cam_from_world is None:
            continue
        est = result.reconstruction.images[iid]
        P, T = est.cam_from_world(), synth.cams_from_world[iid]
        rot.append(rotation_angle_deg(P.rotation.matrix(), T.rotation.matrix()))
        c_est = -P.rotation.matrix().T @ np.asarray(P.translation)
        c_true = -T.rotation.matrix().T @ np.asarray(T.translation)
        pos.append(float(np.linalg.norm(c_est - c_true)))
        foc.append(abs(float(est.camera.mean_focal_length()) / f_true - 1) * 100)
    return {
        "images": len(result.images),
        "localized": len(rot),
        "median_rotation_error_deg": float(np.median(rot)) if rot else None,
        "median_position_error": float(np.median(pos)) if pos else None,
        "median_focal_error_pct": float(np.median(foc)) if foc else None,
        "seconds": seconds,
    }


def _demo_known_rotation(tmp: Path, demo: DemoConfig) -> dict[str, Any]:
    """Known-rotation on a smaller scene of the demo camera: true rotations, garbage positions and
    points in the input; 3D error of the output points after a similarity to the truth."""
    import pycolmap

    synth = make_synthetic_model(
        SyntheticOptions(
            num_images=demo.num_images,
            num_points=demo.known_rotation_points,
            camera_model=demo.camera_model,
            noise_px=min(demo.noise_px, 0.5),
            distortion_error=1.0,
            seed=demo.seed + 1,
        )
    )
    rec = synth.reconstruction
    rng = np.random.default_rng(demo.seed)
    for fr in rec.frames.values():  # garbage positions and points: only rotations are used
        fr.rig_from_world = pycolmap.Rigid3d(fr.rig_from_world.rotation, rng.normal(size=3) * 5)
    for p in rec.points3D.values():
        p.xyz = rng.normal(size=3) * 5
    (tmp / "known_rotation_input").mkdir()
    rec.write_binary(str(tmp / "known_rotation_input"))
    t = time.perf_counter()
    result, _ = known_rotation.main(
        tmp / "known_rotation_input", tmp / "known_rotation", KnownRotationConfig(seed=demo.seed)
    )
    seconds = time.perf_counter() - t
    out = result.reconstruction
    ids = [p for p in out.points3D if p in synth.points3D_true]
    est = np.array([out.points3D[p].xyz for p in ids])
    ref = np.array([synth.points3D_true[p] for p in ids])
    s, Q, d = umeyama(est, ref)
    err = np.linalg.norm(s * est @ Q.T + d - ref, axis=1)
    st = result.stats
    return {
        "images": len(rec.images),
        "points": len(ids),
        "linf_radial_error_px": st["linf_radial_error_px"],
        "upgraded_cameras": st.get("upgraded_cameras"),
        "mean_reproj_px": (st.get("reprojection_error_after_ba_px") or {}).get("mean"),
        "median_3d_error": float(np.median(err)) if len(err) else None,
        "seconds": seconds,
    }

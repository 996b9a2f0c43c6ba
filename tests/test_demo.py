"""``radsfm.demo.run_demo``: the three commands on the generated example, against the truth."""

from __future__ import annotations

import dataclasses

from radsfm.config import DemoConfig
from radsfm.demo import run_demo


def test_demo_runs_all_three_commands_against_the_truth(tmp_path):
    demo = dataclasses.replace(
        DemoConfig(), num_points=400, num_images=6, known_rotation_points=200
    )
    res = run_demo(tmp_path / "demo", demo, compare_colmap=False)
    assert res.rows["radsfm (ITD)"]["points"] >= 0.9 * res.rows["input"]["points"]
    lo = res.localize
    assert lo["localized"] == lo["images"] == 6
    assert lo["median_rotation_error_deg"] < 0.5 and lo["median_focal_error_pct"] < 2.0
    kr = res.known_rotation
    assert kr["upgraded_cameras"] == 6 and kr["points"] > 150
    assert kr["mean_reproj_px"] < 1.5  # 0.5 px noise
    assert kr["median_3d_error"] < 0.05  # scene depths 2-20
    for sub in ("retriangulated", "localized", "known_rotation"):
        assert (tmp_path / "demo" / sub / "report.json").is_file()


def test_demo_compares_with_colmap_on_the_points_both_keep(tmp_path):
    """The demo's common-point errors, recomputed from the two written models and the truth."""
    import numpy as np
    import pycolmap

    from radsfm.synthetic import SyntheticOptions, make_synthetic_model

    demo = dataclasses.replace(
        DemoConfig(), num_points=300, num_images=6, localize=False, known_rotation=False
    )
    res = run_demo(tmp_path / "demo", demo, compare_colmap=True)
    ours = pycolmap.Reconstruction(str(tmp_path / "demo" / "retriangulated"))
    colmap = pycolmap.Reconstruction(str(tmp_path / "demo" / "colmap_retriangulated"))
    truth = make_synthetic_model(
        SyntheticOptions(
            num_images=demo.num_images, num_points=demo.num_points,
            camera_model=demo.camera_model, noise_px=demo.noise_px,
            distortion_error=demo.distortion_error, point_init_noise=demo.point_init_noise,
            outlier_ratio=demo.outlier_ratio, seed=demo.seed,
        )
    ).points3D_true  # fmt: skip
    both = sorted(set(ours.points3D.keys()) & set(colmap.points3D.keys()))
    assert res.common is not None and res.common["points"] == len(both) > 0.8 * demo.num_points
    for name, rec in (("radsfm (ITD)", ours), ("COLMAP (DLT + BA)", colmap)):
        e = [np.linalg.norm(rec.points3D[p].xyz - truth[p]) for p in both]
        assert np.isclose(res.common[name]["median_3d_error"], np.median(e), rtol=1e-6)
        assert np.isclose(res.common[name]["mean_3d_error"], np.mean(e), rtol=1e-6)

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

"""Smoke test of `radsfm bench localize` (radsfm/bench/localize.py) on tiny sizes: the structure of
the returned figures, and, on noise-free data, that our localisation is accurate (no timing
assertions)."""

import json

import pytest

from radsfm.bench import localize as bench

TINY = {
    "solver_instances": 2,
    "solver_iterations": 20,
    "images_per_model": 2,
    "matches": 150,
    "noise_px": 0.0,
    "models": ("D20", "U01"),
    "grid": (16, 9),
    "chessboard": False,
}


@pytest.fixture(scope="module")
def figures():
    pytest.importorskip("rich")
    return bench.run(quick=True, seed=3, sizes_override=TINY)


def test_structure_and_json(figures):
    json.dumps(figures)  # JSON-able as returned
    assert figures["quick"] is True and figures["seed"] == 3
    assert figures["sizes"]["matches"] == 150
    solvers = figures["solvers"]
    assert set(solvers) == set(bench.SOLVERS)
    assert set(bench.IMPLEMENTED_SOLVERS) == set(bench.SOLVERS)
    assert solvers["d20"]["paper_univariate_us"] == 5.3
    assert solvers["d33"]["paper_univariate_us"] == 64.0 and solvers["d33"]["paper_pep_us"] == 111.2
    for name in bench.IMPLEMENTED_SOLVERS:
        v = solvers[name]
        assert v["implemented"] and v["us_median"] > 0 and v["solutions_per_call"] >= 1
        assert v["exact_fraction"] == 1.0  # noise-free minimal instances: the truth is among them
    loc = figures["localization"]
    assert set(loc) == {"D20", "U01"}
    for code, v in loc.items():
        assert v["colmap_camera_model"] == bench.COLMAP_MODEL[code][0]
        for method in ("radsfm", "colmap"):
            s = v[method]
            assert s["images"] == 2
            for key in ("median_time_s", "median_rotation_error_deg", "median_focal_error_rel",
                        "median_grid_error_px", "median_inlier_recall", "success_rate",
                        "correct_rate"):  # fmt: skip
                assert key in s
        assert v["speedup_colmap_over_radsfm"] > 0
    assert figures["chessboard"]["skipped"] is True


def test_noise_free_accuracy(figures):
    for code, v in figures["localization"].items():
        s = v["radsfm"]
        assert s["success_rate"] == 1.0 and s["correct_rate"] == 1.0, code
        assert s["median_rotation_error_deg"] < 1e-3, code
        assert s["median_focal_error_rel"] < 1e-4, code
        assert s["median_grid_error_px"] < 1e-2, code
        assert s["median_inlier_recall"] == 1.0, code


def test_cli_registers_localize():
    from radsfm.cli.bench import BENCHMARKS

    assert "localize" in BENCHMARKS

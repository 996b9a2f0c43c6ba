"""radsfm batch: model discovery, runs on a REAL Dask LocalCluster (started once for the module)
and in this process, the summary files against each run's report.json, failed runs recorded and
a non-zero exit, user errors as one line, the data-scripts/batch.sh shell."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pycolmap
import pytest
from click.testing import CliRunner

from radsfm.batch import SUMMARY_COLUMNS, batch, find_models
from radsfm.cli import cli
from radsfm.config import load_config
from radsfm.engine import InProcessExecutor
from radsfm.retriangulate import main as retriangulate_main
from radsfm.synthetic import SyntheticOptions, make_synthetic_model

distributed = pytest.importorskip("distributed")

REPO = Path(__file__).resolve().parents[1]
DATASETS = ("a/sparse/0", "b_txt", "broken")


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """Two small synthetic models (binary in a COLMAP layout, text) and a broken one; plus a
    folder that is no model and a hidden one that is skipped."""
    root = tmp_path_factory.mktemp("batch") / "root"
    for name, seed, model, fmt in (("a/sparse/0", 3, "SIMPLE_RADIAL", "bin"),
                                   ("b_txt", 4, "RADIAL", "txt")):  # fmt: skip
        rec = make_synthetic_model(
            SyntheticOptions(num_points=150, num_images=5, seed=seed, camera_model=model)
        ).reconstruction
        (root / name).mkdir(parents=True)
        getattr(rec, "write_binary" if fmt == "bin" else "write_text")(str(root / name))
    broken = root / "broken"
    shutil.copytree(root / "a" / "sparse" / "0", broken)
    data = (broken / "points3D.bin").read_bytes()
    (broken / "points3D.bin").write_bytes(data[: len(data) // 2])  # truncated
    (root / "notes").mkdir()
    (root / "notes" / "readme.txt").write_text("not a model")
    shutil.copytree(root / "b_txt", root / ".hidden")
    return root


def _tree(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _num(s: str):
    return None if s == "" else float(s)


def test_find_models(root):
    assert [p.relative_to(root).as_posix() for p in find_models(root)] == list(DATASETS)


def test_batch_cli_on_dask_cluster(cluster, root, tmp_path):
    before = _tree(root)
    out = tmp_path / "out"
    r = CliRunner().invoke(
        cli,
        ["batch", str(root), str(out), "--commands", "retriangulate,localize,known-rotation",
         "--address", cluster, "--set", "localize.plots=false", "--set",
         "known_rotation.plots=false"],
    )  # fmt: skip
    assert r.exit_code == 1, r.output
    assert "Traceback" not in r.output
    assert "3 of 9 run(s) failed" in r.output
    for cmd in ("retriangulate", "localize", "known-rotation"):
        assert f"broken {cmd}: " in r.output
    assert _tree(root) == before  # ROOT untouched

    # Outputs mirror ROOT, one folder per command, as the commands write them alone.
    for ds in ("a/sparse/0", "b_txt"):
        for cmd in ("retriangulate", "localize", "known-rotation"):
            assert (out / ds / cmd / "report.json").is_file()
        assert (out / ds / "retriangulate" / "plots" / "error_histogram.png").is_file()
    assert (out / "b_txt" / "retriangulate" / "points3D.txt").is_file()  # the input's format
    assert not (out / "broken").exists()  # nothing half-written
    assert not list(out.rglob(".*radsfm-tmp*"))

    rows = _csv_rows(out / "summary.csv")
    assert tuple(rows[0].keys()) == SUMMARY_COLUMNS
    assert [(x["dataset"], x["command"]) for x in rows] == [
        (ds, cmd) for ds in DATASETS for cmd in ("retriangulate", "localize", "known-rotation")
    ]
    md = (out / "summary.md").read_text()
    for x in rows:
        if x["dataset"] == "broken":
            assert x["status"] == "failed" and "corrupt" in x["error"] and x["output"] == ""
            continue
        assert x["status"] == "ok" and x["error"] == ""
        rep = json.loads((Path(x["output"]) / "report.json").read_text())
        s = rep["stats"]
        assert _num(x["time_s"]) == pytest.approx(rep["timings_s"]["total_s"])
        assert int(x["seed"]) == rep["seed"] == 0
        if x["command"] == "retriangulate":
            want = (s["images_registered"], s["images_registered"], s["tracks_in"],
                    s["points_out"], s["reprojection_error_before_px"]["mean"],
                    s["reprojection_error_after_px"]["mean"])  # fmt: skip
        elif x["command"] == "localize":
            want = (s["images_selected"], s["images_localized"], None, None,
                    s["reprojection_error_before_px"]["mean"],
                    s["reprojection_error_after_inliers_px"]["mean"])  # fmt: skip
        else:
            want = (s["num_cameras"], s["cameras_summary"]["upgraded"], s["num_points_input"],
                    s["points_written"], s["reprojection_error_before_ba_px"]["mean"],
                    s["reprojection_error_after_ba_px"]["mean"])  # fmt: skip
        got = tuple(
            _num(x[k])
            for k in ("images_before", "images_after", "points_before", "points_after",
                      "error_before_px", "error_after_px")
        )  # fmt: skip
        assert got == pytest.approx(want)
        assert s["reprojection_error_before_px" if x["command"] != "known-rotation"
                 else "reprojection_error_before_ba_px"]["mean"] > 0  # fmt: skip
        # The markdown table has the same row.
        line = f"| {x['dataset']} | {x['command']} | ok | "
        assert line in md
        assert f"{float(x['error_after_px']):.4g}" in md.split(line)[1].splitlines()[0]
    assert "## Failed runs" in md and md.count("`broken`") == 3
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    b = json.loads((out / "batch.json").read_text())
    assert b["command"] == "batch" and b["stats"]["failed"] == 3 and b["stats"]["ok"] == 6
    assert b["stats"]["seeds"] == {"retriangulate": 0, "localize": 0, "known-rotation": 0}
    assert b["stats"]["engine"]["engine"] == "dask" and b["stats"]["engine"]["workers"] == 2
    assert b["config"]["batch"]["address"] == cluster
    rep = json.loads((out / "b_txt" / "localize" / "report.json").read_text())
    assert rep["command_line"] == b["command_line"]  # the batch's, not the worker's
    assert rep["config"]["localize"]["engine"] == "local"  # no engine inside a run

    # A second run needs --overwrite (nothing is replaced without it).
    r2 = CliRunner().invoke(cli, ["batch", str(root), str(out), "--commands", "retriangulate"])
    assert r2.exit_code == 1 and "pass --overwrite" in r2.output
    assert len(r2.output.strip().splitlines()) == 1


def test_batch_in_process_equals_single_command(root, tmp_path):
    """--workers 1: in this process; the batch's retriangulation is the command's own."""
    sets = ["commands=['retriangulate']", "retriangulate.plots=false", "retriangulate.ply=false"]
    cfg = load_config(None, [*sets, "plots=false"], section="batch")
    res = batch(root, tmp_path / "out", cfg, executor=InProcessExecutor())
    assert [r["status"] for r in res.runs] == ["ok", "ok", "failed"]
    assert [r["dataset"] for r in res.failed] == ["broken"]
    assert "png" not in res.files and Path(res.files["md"]).is_file()
    _, rep = retriangulate_main(root / "a" / "sparse" / "0", tmp_path / "alone", cfg.retriangulate)
    a = pycolmap.Reconstruction(str(tmp_path / "out" / "a" / "sparse" / "0" / "retriangulate"))
    b = pycolmap.Reconstruction(str(tmp_path / "alone"))
    assert set(a.points3D.keys()) == set(b.points3D.keys())
    for pid, p in a.points3D.items():
        np.testing.assert_array_equal(p.xyz, b.points3D[pid].xyz)
    assert res.rows[0]["points_after"] == rep["stats"]["points_out"]

    # The same through the CLI with --workers 1 and --overwrite (quiet).
    r = CliRunner().invoke(
        cli,
        ["batch", str(root), str(tmp_path / "out"), "--commands", "retriangulate",
         "--workers", "1", "--overwrite", "-q", "--set", "retriangulate.plots=false"],
    )  # fmt: skip
    assert r.exit_code == 1 and "1 of 3 run(s) failed" in r.output
    assert "broken retriangulate:" in r.output


def test_batch_user_errors(root, tmp_path):
    runner = CliRunner()

    def run(*args, code=1):
        r = runner.invoke(cli, ["batch", *args])
        assert r.exit_code == code, r.output
        assert "Traceback" not in r.output
        return r.output

    out = str(tmp_path / "out")
    assert "does not exist" in run(str(tmp_path / "missing"), out)
    (tmp_path / "empty").mkdir()
    assert "no COLMAP model folder" in run(str(tmp_path / "empty"), out)
    assert "OUT must be outside ROOT" in run(str(root), str(root / "out"))
    assert "OUT must be outside ROOT" in run(str(root), str(root))
    assert "expected a comma-separated list" in run(str(root), out, "--commands", "foo", code=2)
    assert "batch.workers must be >= 0" in run(str(root), out, "--workers", "-1")
    assert "batch.address is for engine dask" in run(
        str(root), out, "--engine", "local", "--address", "tcp://127.0.0.1:1"
    )
    assert "unknown config key 'batch.nope'" in run(str(root), out, "--set", "nope=1")
    assert not Path(out).exists()


def test_batch_sh(root, tmp_path):
    script = REPO / "data-scripts" / "batch.sh"
    usage = subprocess.run(["bash", str(script)], capture_output=True, text=True)
    assert usage.returncode == 2 and "usage:" in usage.stderr
    r = subprocess.run(
        ["bash", str(script), str(root), str(tmp_path / "out"), "--commands", "retriangulate",
         "--workers", "1", "-q", "--set", "retriangulate.plots=false"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 1, r.stderr
    assert "1 of 3 run(s) failed" in r.stderr and "Traceback" not in r.stderr
    assert (tmp_path / "out" / "summary.csv").is_file()


def test_batch_runs_refine_like_the_command(root, tmp_path):
    """refine in a batch: the whole config goes to it (its steps' sections too) and its summary
    row reads the input / output figures of its report."""
    from radsfm.refine.outputs import main as refine_main

    sets = ["commands=['refine']", "refine.plots=false", "refine.rounds=1", "plots=false"]
    cfg = load_config(None, sets, section="batch")
    res = batch(root, tmp_path / "out", cfg, executor=InProcessExecutor())
    assert [r["status"] for r in res.runs] == ["ok", "ok", "failed"]
    _, rep = refine_main(root / "a" / "sparse" / "0", tmp_path / "alone", cfg)
    row = res.rows[0]
    assert (
        row["command"] == "refine"
        and row["images_after"] == rep["stats"]["output"]["images_registered"]
    )
    assert row["error_after_px"] == pytest.approx(
        rep["stats"]["output"]["reprojection_error_px"]["mean"]
    )

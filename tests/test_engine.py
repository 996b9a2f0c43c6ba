"""radsfm.engine on a REAL Dask LocalCluster (2 worker processes, started once for the module) and
on local processes: ordered maps, and retriangulate / localize over the engine giving exactly the
single-process results (points, poses, cameras, report counts); CLI options and errors."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from radsfm import _core
from radsfm.cli import cli
from radsfm.config import ConfigError, LocalizeConfig, RetriangulateConfig, load_config
from radsfm.engine import EngineError, InProcessExecutor, make_executor
from radsfm.io.colmap import Model
from radsfm.localize import localize
from radsfm.retriangulate import chunk_bounds, retriangulate
from radsfm.synthetic import SyntheticOptions, make_synthetic_model

distributed = pytest.importorskip("distributed")

# Long tracks with few pairs: the pair sampling (seeded per track) is exercised, and outliers.
RETRI = dict(max_pairs=4, min_pairs=2)


@pytest.fixture(scope="module")
def retri_model():
    s = make_synthetic_model(
        SyntheticOptions(num_points=800, num_images=6, seed=5, outlier_ratio=0.05, noise_px=1.0)
    )
    return s.reconstruction


@pytest.fixture(scope="module")
def retri_single(retri_model):
    """The single-process reference run."""
    return retriangulate(Model.from_reconstruction(retri_model), RetriangulateConfig(**RETRI))


@pytest.fixture(scope="module")
def loc_model():
    s = make_synthetic_model(
        SyntheticOptions(
            num_points=300,
            num_images=5,
            seed=3,
            shared_camera=False,
            noise_px=0.5,
            camera_model="RADIAL",
            outlier_ratio=0.05,
        )
    )
    return s.reconstruction


@pytest.fixture(scope="module")
def loc_single(loc_model):
    """The single-process reference run."""
    return localize(Model.from_reconstruction(loc_model), LocalizeConfig())


def _square(x, offset=0):
    return x * x + offset


def _fail_on_three(x):
    if x == 3:
        raise ValueError("three")
    return x


def _without(stats, *keys):
    return {k: v for k, v in stats.items() if k not in keys}


def _assert_same_retriangulation(a, b):
    assert np.array_equal(a.xyz, b.xyz, equal_nan=True)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.keep_obs, b.keep_obs)
    assert np.array_equal(a.errors_after, b.errors_after, equal_nan=True)
    assert _without(a.stats, "engine") == _without(b.stats, "engine")
    ra, rb = a.reconstruction, b.reconstruction
    assert sorted(ra.points3D.keys()) == sorted(rb.points3D.keys())
    for pid, p in ra.points3D.items():
        np.testing.assert_array_equal(p.xyz, rb.points3D[pid].xyz)
        assert p.track.length() == rb.points3D[pid].track.length()


def _strip_times(obj):
    if isinstance(obj, dict):
        return {k: _strip_times(v) for k, v in obj.items() if not k.endswith("time_s")}
    if isinstance(obj, list):
        return [_strip_times(v) for v in obj]
    return obj


def _assert_same_localization(a, b):
    assert _strip_times(_without(a.stats, "engine")) == _strip_times(_without(b.stats, "engine"))
    ra, rb = a.reconstruction, b.reconstruction
    assert sorted(ra.images.keys()) == sorted(rb.images.keys())
    for i, im in ra.images.items():
        np.testing.assert_array_equal(
            im.cam_from_world().matrix(), rb.images[i].cam_from_world().matrix()
        )
        ca, cb = ra.cameras[im.camera_id], rb.cameras[rb.images[i].camera_id]
        assert ca.model_name == cb.model_name
        np.testing.assert_array_equal(ca.params, cb.params)


# --- the executors ------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["inprocess", "dask"])  # local processes: see below
def test_map_keeps_order_and_shares(kind, cluster):
    ex = make_executor("local", "", 1) if kind == "inprocess" else make_executor("dask", cluster)
    with ex:
        items = list(range(9))
        assert list(ex.map(_square, items, offset=1)) == [x * x + 1 for x in items]
        got = dict(ex.map_unordered(_square, items))
        assert got == {i: x * x for i, x in enumerate(items)}
        if kind != "inprocess":
            assert ex.workers == 2
        with pytest.raises(ValueError, match="three"):
            list(ex.map(_fail_on_three, items))
        assert ex.describe()["engine"] == ("dask" if kind == "dask" else "local")


def test_chunk_bounds_balance_observations():
    offsets = np.concatenate([[0], np.cumsum([2, 2, 50, 2, 2, 2, 2, 40])])
    b = chunk_bounds(offsets, 3)
    assert b[0] == 0 and b[-1] == 8 and np.all(np.diff(b) > 0)
    assert len(chunk_bounds(offsets, 100)) <= 9  # never an empty chunk
    np.testing.assert_array_equal(chunk_bounds(offsets, 1), [0, 8])


# --- identical results ----------------------------------------------------------------------------


def test_retriangulate_dask_equals_single_process(cluster, retri_model, retri_single):
    single = retri_single
    assert single.stats["tracks_failed"] > 0 or single.stats["observations_detached"] > 0
    for chunks in (0, 7):  # 0: 2 per worker
        cfg = RetriangulateConfig(**RETRI, engine="dask", address=cluster, chunks=chunks)
        dist = retriangulate(Model.from_reconstruction(retri_model), cfg)
        assert dist.stats["engine"]["engine"] == "dask"
        assert dist.stats["engine"]["chunks"] == (chunks or 4)
        _assert_same_retriangulation(single, dist)
    # The same chunks in this process (no pickling) are identical too; a different seed is not
    # (the comparison can see a difference).
    inproc = retriangulate(
        Model.from_reconstruction(retri_model),
        RetriangulateConfig(**RETRI, chunks=5),
        executor=InProcessExecutor(),
    )
    _assert_same_retriangulation(single, inproc)
    other = retriangulate(
        Model.from_reconstruction(retri_model), RetriangulateConfig(**RETRI, seed=9)
    )
    assert not np.array_equal(single.xyz, other.xyz, equal_nan=True)


def test_retriangulate_own_local_cluster_and_local_processes(retri_model, retri_single):
    single = retri_single
    own = retriangulate(  # no address: a LocalCluster of 2 processes started for the run
        Model.from_reconstruction(retri_model),
        RetriangulateConfig(**RETRI, engine="dask", workers=2, chunks=3),
    )
    assert own.stats["engine"]["local_cluster"] is True and own.stats["engine"]["workers"] == 2
    _assert_same_retriangulation(single, own)
    procs = retriangulate(
        Model.from_reconstruction(retri_model), RetriangulateConfig(**RETRI, workers=2, chunks=3)
    )
    assert procs.stats["engine"]["engine"] == "local" and procs.stats["engine"]["workers"] == 2
    _assert_same_retriangulation(single, procs)


@pytest.mark.skipif(not hasattr(_core, "localize_radial"), reason="no localize_radial in the core")
def test_localize_dask_equals_single_process(cluster, loc_model, loc_single):
    single = loc_single
    assert single.stats["images_localized"] >= 4
    dist = localize(
        Model.from_reconstruction(loc_model), LocalizeConfig(engine="dask", address=cluster)
    )
    assert dist.stats["engine"]["engine"] == "dask"
    _assert_same_localization(single, dist)
    # A subset of images, in this process's engine path too.
    ids = sorted(loc_model.images.keys())[:2]
    sub_single = localize(Model.from_reconstruction(loc_model), LocalizeConfig(), ids)
    sub_dist = localize(
        Model.from_reconstruction(loc_model), LocalizeConfig(engine="dask", address=cluster), ids
    )
    _assert_same_localization(sub_single, sub_dist)


# --- the CLI --------------------------------------------------------------------------------------


def _points(path: Path):
    import pycolmap

    rec = pycolmap.Reconstruction(str(path))
    return {pid: (p.xyz.copy(), p.track.length()) for pid, p in rec.points3D.items()}


def test_cli_retriangulate_and_localize_engine_dask(
    cluster, retri_model, loc_model, loc_single, tmp_path, write_model, tree_hashes
):
    inp = write_model(retri_model, tmp_path / "in")
    before = tree_hashes(inp)
    runner = CliRunner()
    opts = ["--set", "max_pairs=4", "--set", "min_pairs=2", "-q"]
    r1 = runner.invoke(cli, ["retriangulate", str(inp), str(tmp_path / "one"), *opts])
    assert r1.exit_code == 0, r1.output
    r2 = runner.invoke(
        cli,
        ["retriangulate", str(inp), str(tmp_path / "dask"), "--address", cluster,
         "--chunks", "3", *opts],
    )  # fmt: skip
    assert r2.exit_code == 0, r2.output
    p1, p2 = _points(tmp_path / "one"), _points(tmp_path / "dask")
    assert p1.keys() == p2.keys()
    for pid, (xyz, n) in p1.items():
        np.testing.assert_array_equal(xyz, p2[pid][0])
        assert n == p2[pid][1]
    rep1 = json.loads((tmp_path / "one" / "report.json").read_text())
    rep2 = json.loads((tmp_path / "dask" / "report.json").read_text())
    assert rep2["config"]["retriangulate"]["engine"] == "dask"
    assert rep2["config"]["retriangulate"]["chunks"] == 3 and rep2["seed"] == rep1["seed"] == 0
    assert _without(rep1["stats"], "engine") == _without(rep2["stats"], "engine")
    assert (tmp_path / "dask" / "plots" / "error_histogram.png").is_file()

    if hasattr(_core, "localize_radial"):
        loc_in = write_model(loc_model, tmp_path / "loc_in")
        args = ["localize", str(loc_in), str(tmp_path / "loc"), "--engine", "dask", "--address",
                cluster, "-q", "--set", "plots=false"]  # fmt: skip
        r3 = runner.invoke(cli, args)
        assert r3.exit_code == 0, r3.output
        rep3 = json.loads((tmp_path / "loc" / "report.json").read_text())
        assert rep3["stats"]["engine"]["engine"] == "dask"
        ref = json.loads(json.dumps(loc_single.stats, default=float))  # as report.json has it
        for k in ("images_localized", "images_failed_by_reason", "distortion_chosen"):
            assert rep3["stats"][k] == ref[k]
        for a, b in zip(rep3["stats"]["images"], ref["images"], strict=True):
            assert a["localized"] == b["localized"] and a.get("f") == b.get("f")
            assert a.get("inliers") == b.get("inliers")
    assert tree_hashes(inp) == before


def test_engine_errors_are_one_line(tmp_path, small_model_dir, monkeypatch):
    inp = small_model_dir()
    runner = CliRunner()

    def run(*args):
        r = runner.invoke(cli, [*args], catch_exceptions=False)
        assert r.exit_code != 0
        assert "Traceback" not in r.output
        return r.output

    out = run("retriangulate", str(inp), str(tmp_path / "o"), "--set", "engine=ray")
    assert "retriangulate.engine must be one of local, dask" in out
    out = run("localize", str(inp), str(tmp_path / "o"), "--set", "address=tcp://x:1")
    assert "localize.address is for engine dask" in out
    out = run("retriangulate", str(inp), str(tmp_path / "o"), "--chunks", "-1")
    assert "retriangulate.chunks must be >= 0" in out
    with pytest.raises(ConfigError, match="workers must be >= 0"):
        load_config(None, ["workers=-2"], section="localize")

    import radsfm.engine

    monkeypatch.setattr(radsfm.engine, "CONNECT_TIMEOUT", "1s")
    out = run("retriangulate", str(inp), str(tmp_path / "o"), "--address", "tcp://127.0.0.1:9")
    assert "cannot connect to the Dask scheduler at tcp://127.0.0.1:9" in out
    assert len(out.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()

    monkeypatch.setitem(sys.modules, "distributed", None)  # as if Dask were not installed
    with pytest.raises(EngineError, match=r"pip install radsfm\[distributed\]"):
        make_executor("dask")
    out = run("retriangulate", str(inp), str(tmp_path / "o"), "--engine", "dask")
    assert "pip install radsfm[distributed]" in out and len(out.strip().splitlines()) == 1

"""The ``radsfm`` command line through click's CliRunner: help, version, successful runs and every
user-error path (non-zero exit, one-line message naming the problem, no traceback, nothing left on
disk)."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pycolmap
import pytest
from click.testing import CliRunner, Result

from radsfm.cli import cli

NO_PLOTS = ("--set", "plots=false")
REPORT_ERROR_KEYS = ("mean", "median", "p90", "p99", "max")


def invoke(*args: str | Path) -> Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


def assert_user_error(result: Result, *words: str) -> str:
    """Non-zero exit through SystemExit, no traceback, exactly one line 'Error: ...' naming the
    problem (every word of ``words``, case-insensitive). Returns the message line."""
    out = result.output
    assert result.exit_code != 0, out
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert "Traceback" not in out
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1, out
    assert lines[0].startswith("Error: "), out
    for w in words:
        assert w.lower() in lines[0].lower(), (w, lines[0])
    return lines[0]


def assert_nothing_written(out: Path) -> None:
    assert not out.exists(), f"{out} was created by a failed run"
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.radsfm-")]
    assert leftovers == [], leftovers


def read_ply_vertex_count(path: Path) -> int:
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[0] == "ply" and header[1] == "format binary_little_endian 1.0"
    n = int(next(line for line in header if line.startswith("element vertex")).split()[-1])
    assert len(data) - end == n * (3 * 4 + 3), "PLY body size does not match the vertex count"
    return n


# --- help and version ---------------------------------------------------------------------------


def test_group_help_lists_subcommands():
    r = invoke("--help")
    assert r.exit_code == 0, r.output
    assert "Usage:" in r.output
    for name in ("retriangulate", "demo", "bench"):
        assert name in r.output


@pytest.mark.parametrize(
    "sub, words",
    [
        (
            "retriangulate",
            [
                "INPUT",
                "OUTPUT",
                "--method",
                "--max-error",
                "--set",
                "--config",
                "--overwrite",
                "--threads",
            ],
        ),
        ("demo", ["OUTPUT", "--camera-model", "--set", "--overwrite"]),
        ("bench", ["retriangulate", "--quick", "--seed", "--json"]),
    ],
)
def test_subcommand_help(sub, words):
    for flag in ("--help", "-h"):
        r = invoke(sub, flag)
        assert r.exit_code == 0, r.output
        assert f"Usage: cli {sub}" in r.output
        for w in words:
            assert w in r.output, (sub, w)


@pytest.mark.parametrize("debug", [False, True])
def test_colmap_glog_warnings_quiet_unless_debugging(debug):
    # In a fresh interpreter: the CLI module sets glog's level before pycolmap loads, so COLMAP /
    # Ceres warnings (e.g. Ceres's linear solver failures in BA) stay off stderr; RADSFM_DEBUG=1
    # keeps them.
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("GLOG_minloglevel", "RADSFM_DEBUG")}
    if debug:
        env["RADSFM_DEBUG"] = "1"
    code = "import radsfm.cli, pycolmap; pycolmap.logging.warning('radsfm-glog-probe')"
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert ("radsfm-glog-probe" in r.stderr) == debug


def test_version_reports_core_loaded():
    import radsfm
    from radsfm import _core

    r = invoke("--version")
    assert r.exit_code == 0, r.output
    assert radsfm.__version__ in r.output
    assert f"C++ core {_core.__version__} loaded" in r.output
    assert "FAILED" not in r.output


# --- successful runs ----------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["bin", "txt"])
def test_retriangulate_success(tmp_path, small_model_dir, tree_hashes, fmt):
    inp = small_model_dir(fmt)
    before = tree_hashes(inp)
    n_in = pycolmap.Reconstruction(str(inp)).num_points3D()
    out = tmp_path / "out"
    args = ["retriangulate", inp, out, "--seed", "7", "--threads", "2"]
    r = invoke(*args, *(["-q"] if fmt == "txt" else []))
    assert r.exit_code == 0, r.output
    assert r.exception is None
    assert "Traceback" not in r.output
    if fmt == "bin":  # the summary table and the final line (not with -q)
        assert "radsfm retriangulate" in r.output and f"wrote {out}" in r.output
    else:
        assert r.output.strip() == ""

    # The input is byte-identical, the output has the input's format and opens with pycolmap.
    assert tree_hashes(inp) == before
    other = "txt" if fmt == "bin" else "bin"
    for name in ("cameras", "images", "points3D", "rigs", "frames"):
        assert (out / f"{name}.{fmt}").is_file()
        assert not (out / f"{name}.{other}").exists()
    rec = pycolmap.Reconstruction(str(out))
    assert rec.num_reg_images() == 5

    report = json.loads((out / "report.json").read_text())
    for key in ("radsfm_version", "command_line", "config", "seed", "timings_s", "stats"):
        assert key in report, key
    assert report["seed"] == 7
    assert report["config"]["retriangulate"]["seed"] == 7
    assert report["config"]["retriangulate"]["threads"] == 2
    assert report["input_format"] == fmt
    assert all(isinstance(v, float) and v >= 0 for v in report["timings_s"].values())
    assert "total_s" in report["timings_s"]
    s = report["stats"]
    assert s["tracks_in"] == n_in
    assert 0 < s["points_out"] <= s["tracks_in"]
    assert s["points_out"] == rec.num_points3D()
    assert s["observations_kept"] == rec.compute_num_observations()
    assert s["observations_detached"] >= 0
    assert s["observations_kept"] + s["observations_detached"] <= s["observations_in"]
    for which in ("before", "after"):
        e = s[f"reprojection_error_{which}_px"]
        for k in REPORT_ERROR_KEYS:
            assert isinstance(e[k], float) and np.isfinite(e[k]), (which, k)
        assert e["median"] <= e["p90"] <= e["p99"] <= e["max"]
    # Re-triangulation fixes the 5% distortion error: every kept error is below the threshold.
    assert s["reprojection_error_after_px"]["max"] <= 4.0
    assert s["reprojection_error_after_px"]["median"] < s["reprojection_error_before_px"]["median"]
    assert isinstance(s["error_vs_radius"], list) and s["error_vs_radius"]
    assert sum(b["observations"] for b in s["error_vs_radius"]) == s["observations_in"]
    itd = s["itd"]
    assert itd["calls"] > 0 and itd["not_converged"] >= 0
    assert sum(itd["iteration_histogram"].values()) > 0

    pngs = sorted((out / "plots").glob("*.png"))
    assert pngs, "no plots written"
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert read_ply_vertex_count(out / "points.ply") == rec.num_points3D()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_retriangulate_overwrite_replaces_output(tmp_path, small_model_dir):
    inp = small_model_dir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("old content")
    r = invoke("retriangulate", inp, out, *NO_PLOTS)
    assert_user_error(r, "exists", "--overwrite")
    assert (out / "old.txt").read_text() == "old content"
    assert sorted(p.name for p in out.iterdir()) == ["old.txt"]

    r = invoke("retriangulate", inp, out, "--overwrite", "-q", *NO_PLOTS)
    assert r.exit_code == 0, r.output
    assert not (out / "old.txt").exists()
    assert not (out / "plots").exists()  # plots=false
    assert (out / "report.json").is_file() and (out / "points3D.bin").is_file()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def _with_short_track(rec: pycolmap.Reconstruction) -> int:
    """Moves one observation of a long track to a new point of track length 1; returns its id."""
    pid = next(p for p, pt in rec.points3D.items() if pt.track.length() >= 3)
    el = rec.points3D[pid].track.elements[0]
    image_id, idx = int(el.image_id), int(el.point2D_idx)  # copy: el is a view into the track
    rec.delete_observation(image_id, idx)
    track = pycolmap.Track()
    track.add_element(image_id, idx)
    return rec.add_point3D(rec.points3D[pid].xyz + 0.01, track)


def test_short_track_error_and_drop(tmp_path, make_rec, write_model):
    rec = make_rec()
    short_id = _with_short_track(rec)
    inp = write_model(rec, tmp_path / "input")
    out = tmp_path / "out"
    r = invoke("retriangulate", inp, out)
    assert_user_error(r, "fewer than 2 observations", f"point3D {short_id}", "drop_short_tracks")
    assert_nothing_written(out)

    r = invoke("retriangulate", inp, out, "--set", "drop_short_tracks=true", *NO_PLOTS)
    assert r.exit_code == 0, r.output
    assert "warning: deleted 1 point(s) with fewer than 2 observations" in r.output
    report = json.loads((out / "report.json").read_text())
    assert report["stats"]["warnings"] == ["deleted 1 point(s) with fewer than 2 observations"]
    assert report["stats"]["tracks_failed_by_reason"]["too_short"] == 1
    assert report["config"]["retriangulate"]["drop_short_tracks"] is True
    assert not pycolmap.Reconstruction(str(out)).exists_point3D(short_id)


# --- error paths --------------------------------------------------------------------------------
# Each builder makes the bad input below tmp and returns (INPUT, extra args, words of the message).


def _bin_model(tmp: Path, rec: pycolmap.Reconstruction) -> Path:
    d = tmp / "input"
    d.mkdir()
    rec.write_binary(str(d))
    return d


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _missing(tmp, rec):
    return tmp / "nope", [], ["does not exist", "nope"]


def _a_file(tmp, rec):
    (tmp / "afile").write_text("not a model")
    return tmp / "afile", [], ["not a folder"]


def _empty_folder(tmp, rec):
    (tmp / "empty").mkdir()
    return tmp / "empty", [], ["not a COLMAP model folder"]


def _no_points3D(tmp, rec):
    d = _bin_model(tmp, rec)
    (d / "points3D.bin").unlink()
    return d, [], ["incomplete", "missing points3D.bin"]


def _no_frames(tmp, rec):
    d = _bin_model(tmp, rec)
    (d / "frames.bin").unlink()  # rigs.bin without frames.bin: neither 3.x nor 4.x
    return d, [], ["incomplete", "missing frames.bin"]


def _truncated_images(tmp, rec):
    d = _bin_model(tmp, rec)
    _truncate(d / "images.bin")
    return d, [], ["images.bin", "truncated"]


def _truncated_points(tmp, rec):
    d = _bin_model(tmp, rec)
    _truncate(d / "points3D.bin")
    return d, [], ["points3D.bin", "truncated"]


def _garbage_cameras(tmp, rec):
    d = _bin_model(tmp, rec)
    (d / "cameras.bin").write_bytes(np.random.default_rng(0).bytes(100))
    return d, [], ["cameras.bin", "corrupt"]


def _truncated_cameras(tmp, rec):
    d = _bin_model(tmp, rec)
    _truncate(d / "cameras.bin")
    return d, [], ["cameras.bin", "truncated"]


def _unsupported(model_name):
    def build(tmp, rec):
        cam = rec.cameras[1]
        other = pycolmap.Camera.create_from_model_name(1, model_name, 1300.0, cam.width, cam.height)
        cam.model, cam.params = other.model, other.params
        return _bin_model(tmp, rec), [], ["unsupported camera model", model_name, "camera 1"]

    return build


def _nan_params(tmp, rec):
    cam = rec.cameras[1]
    p = np.array(cam.params)
    p[0] = np.nan
    cam.params = p
    return _bin_model(tmp, rec), [], ["camera 1", "non-finite"]


def _observed_in_unposed_image(tmp, rec):
    # pycolmap 4.2.1 allows an image in a frame without pose to observe a 3D point in memory, but
    # writes only registered frames and images: on disk the track then refers to a missing image.
    frame = pycolmap.Frame()
    frame.rig_id, frame.frame_id = 1, 99
    image = pycolmap.Image(
        name="unposed.png", keypoints=np.array([[10.0, 20.0]]), camera_id=1, image_id=99
    )
    image.frame_id = 99
    frame.add_data_id(image.data_id)
    rec.add_frame(frame)
    rec.add_image(image)
    assert not rec.images[99].has_pose
    rec.add_observation(next(iter(rec.points3D.keys())), pycolmap.TrackElement(99, 0))
    return _bin_model(tmp, rec), [], ["image", "99", "not in the model"]


def _frame_of_image_missing(tmp, rec):
    # images.bin and tracks of the full model, frames.bin of the model with frame 5 deregistered:
    # image 5 (observing points) has no frame, hence no pose.
    d = _bin_model(tmp, rec)
    dereg = pycolmap.Reconstruction(rec)
    dereg.deregister_frame(5)
    other = tmp / "dereg"
    other.mkdir()
    dereg.write_binary(str(other))
    shutil.copy(other / "frames.bin", d / "frames.bin")
    return d, [], ["does not exist"]


def _bad_set_key(tmp, rec):
    return _bin_model(tmp, rec), ["--set", "nope=1"], ["unknown config key", "retriangulate.nope"]


def _bad_set_nested_key(tmp, rec):
    return (
        _bin_model(tmp, rec),
        ["--set", "itd.nope=1"],
        ["unknown config key", "retriangulate.itd.nope"],
    )


def _bad_set_float(tmp, rec):
    return (
        _bin_model(tmp, rec),
        ["--set", "max_error=abc"],
        ["retriangulate.max_error", "must be a number"],
    )


def _bad_set_int(tmp, rec):
    return (
        _bin_model(tmp, rec),
        ["--set", "threads=1.5"],
        ["retriangulate.threads", "must be an integer"],
    )


def _bad_set_bool(tmp, rec):
    return (_bin_model(tmp, rec), ["--set", "refine=3"], ["retriangulate.refine", "true or false"])


def _bad_set_syntax(tmp, rec):
    return _bin_model(tmp, rec), ["--set", "max_error"], ["key=value", "max_error"]


def _config_missing(tmp, rec):
    return (
        _bin_model(tmp, rec),
        ["--config", tmp / "missing.yaml"],
        ["cannot read config file", "missing.yaml"],
    )


def _config_invalid_yaml(tmp, rec):
    (tmp / "bad.yaml").write_text("retriangulate: [1, 2\n  max_error: 3\n")
    return (
        _bin_model(tmp, rec),
        ["--config", tmp / "bad.yaml"],
        ["bad.yaml", "not valid YAML", "line"],
    )


def _config_unknown_key(tmp, rec):
    (tmp / "unknown.yaml").write_text("retriangulate:\n  max_eror: 3.0\n")
    return (
        _bin_model(tmp, rec),
        ["--config", tmp / "unknown.yaml"],
        ["unknown config key", "retriangulate.max_eror"],
    )


def _config_not_a_mapping(tmp, rec):
    (tmp / "list.yaml").write_text("- 1\n- 2\n")
    return _bin_model(tmp, rec), ["--config", tmp / "list.yaml"], ["must be a mapping"]


def _negative_max_error(tmp, rec):
    return _bin_model(tmp, rec), ["--max-error", "-1"], ["max_error", "> 0"]


def _nan_max_error(tmp, rec):
    return _bin_model(tmp, rec), ["--max-error", "nan"], ["max_error", "finite"]


def _negative_threads(tmp, rec):
    return _bin_model(tmp, rec), ["--threads", "-2"], ["threads", ">= 0"]


ERROR_CASES = {
    "missing input": _missing,
    "input is a file": _a_file,
    "folder without model files": _empty_folder,
    "missing points3D.bin": _no_points3D,
    "rigs without frames": _no_frames,
    "truncated images.bin": _truncated_images,
    "truncated points3D.bin": _truncated_points,
    "garbage cameras.bin": _garbage_cameras,
    "truncated cameras.bin": _truncated_cameras,
    "EQUIRECTANGULAR camera": _unsupported("EQUIRECTANGULAR"),
    "EUCM camera": _unsupported("EUCM"),
    "NaN camera params": _nan_params,
    "observation in an image without pose": _observed_in_unposed_image,
    "image without frame": _frame_of_image_missing,
    "--set unknown key": _bad_set_key,
    "--set unknown nested key": _bad_set_nested_key,
    "--set float type": _bad_set_float,
    "--set int type": _bad_set_int,
    "--set bool type": _bad_set_bool,
    "--set without =": _bad_set_syntax,
    "--config missing file": _config_missing,
    "--config invalid YAML": _config_invalid_yaml,
    "--config unknown key": _config_unknown_key,
    "--config not a mapping": _config_not_a_mapping,
    "--max-error -1": _negative_max_error,
    "--max-error nan": _nan_max_error,
    "--threads -2": _negative_threads,
}


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_retriangulate_errors(tmp_path, make_rec, tree_hashes, case):
    inp, extra, words = ERROR_CASES[case](tmp_path, make_rec())
    before = tree_hashes(inp) if inp.is_dir() else None
    out = tmp_path / "out"
    r = invoke("retriangulate", inp, out, *extra)
    assert_user_error(r, *words)
    assert_nothing_written(out)
    if before is not None:
        assert tree_hashes(inp) == before


@pytest.mark.parametrize("spelling", ["same", "trailing slash", "dot slash", "dot dot", "dot"])
def test_output_equal_to_input(tmp_path, small_model_dir, tree_hashes, monkeypatch, spelling):
    inp = small_model_dir()
    monkeypatch.chdir(tmp_path)
    before = tree_hashes(inp)
    out = {
        "same": str(inp),
        "trailing slash": f"{inp}/",
        "dot slash": f"./{inp.name}",
        "dot dot": f"{inp}/../{inp.name}",
        "dot": f"{inp.name}/.",
    }[spelling]
    r = invoke("retriangulate", inp.name, out, "--overwrite")
    assert_user_error(r, "OUTPUT must differ from INPUT")
    assert tree_hashes(inp) == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_output_inside_input_and_input_inside_output(tmp_path, small_model_dir, tree_hashes):
    inp = small_model_dir(name="parent/input")
    before = tree_hashes(inp)
    assert_user_error(invoke("retriangulate", inp, inp / "out"), "inside the INPUT")
    assert not (inp / "out").exists()
    assert_user_error(
        invoke("retriangulate", inp, tmp_path / "parent", "--overwrite"),
        "must not contain the INPUT",
    )
    assert tree_hashes(inp) == before


def test_failure_while_writing_leaves_nothing(tmp_path, small_model_dir, monkeypatch):
    """A disk error in the middle of writing the outputs: one-line error, no partial folder."""
    import radsfm.retriangulate as rt

    def failing(out_dir, *args, **kw):
        (Path(out_dir) / "partial.bin").write_bytes(b"x")
        raise OSError(28, "No space left on device", str(out_dir))

    monkeypatch.setattr(rt, "write_outputs", failing)
    inp = small_model_dir()
    out = tmp_path / "out"
    r = invoke("retriangulate", inp, out, "-q", *NO_PLOTS)
    assert_user_error(r, "No space left on device")
    assert_nothing_written(out)


def test_config_file_and_set_precedence_reach_the_report(tmp_path, small_model_dir):
    """--config < --set < explicit flags, as resolved in report.json."""
    inp = small_model_dir()
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(
        "retriangulate:\n  max_error: 3.0\n  max_pairs: 5\n  plots: false\n"
        "  itd:\n    max_iterations: 7\n"
    )
    out = tmp_path / "out"
    r = invoke(
        "retriangulate",
        inp,
        out,
        "-q",
        "--config",
        cfg,
        "--set",
        "max_pairs=6",
        "--set",
        "retriangulate.itd.eps1=1e-12",
        "--set",
        "max_error=2.5",
        "--max-error",
        "3.5",
    )
    assert r.exit_code == 0, r.output
    c = json.loads((out / "report.json").read_text())["config"]["retriangulate"]
    assert c["max_error"] == 3.5 and c["max_pairs"] == 6 and c["plots"] is False
    assert c["itd"] == {**c["itd"], "max_iterations": 7, "eps1": 1e-12}
    assert not (out / "plots").exists()


def test_no_traceback_on_internal_error(tmp_path, small_model_dir, monkeypatch, capsys):
    """radsfm.cli.main (the console script) turns unexpected exceptions into one line, exit 70."""
    import radsfm.retriangulate as rt
    from radsfm.cli import main

    def boom(*a, **k):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(rt, "retriangulate", boom)
    monkeypatch.delenv("RADSFM_DEBUG", raising=False)
    monkeypatch.setattr(
        "sys.argv", ["radsfm", "retriangulate", str(small_model_dir()), str(tmp_path / "out"), "-q"]
    )
    with pytest.raises(SystemExit) as e:
        main()
    assert e.value.code == 70
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.strip().splitlines() == [
        "Error: internal error (ZeroDivisionError: boom); set RADSFM_DEBUG=1 for the traceback"
    ]
    assert_nothing_written(tmp_path / "out")


@pytest.mark.skipif(os.name != "posix", reason="permissions")
def test_input_files_read_only_are_fine(tmp_path, small_model_dir):
    """INPUT is only read: a read-only model (like ../shared/data) works."""
    inp = small_model_dir()
    for p in inp.iterdir():
        p.chmod(0o444)
    inp.chmod(0o555)
    try:
        r = invoke("retriangulate", inp, tmp_path / "out", "-q", *NO_PLOTS)
        assert r.exit_code == 0, r.output
    finally:
        inp.chmod(0o755)


def test_demo_rejects_unknown_camera_model(tmp_path):
    out = tmp_path / "demo"
    r = invoke("demo", out, "--camera-model", "FOO", "--no-colmap")
    assert_user_error(r, "demo.camera_model", "FOO")
    assert_nothing_written(out)


def test_demo_runs_small_and_writes_both_models(tmp_path):
    out = tmp_path / "demo"
    r = invoke("demo", out, "--set", "demo.num_points=300", "--set", "demo.num_images=4")
    assert r.exit_code == 0, r.output
    assert "COLMAP" in r.output and "radsfm" in r.output
    inp = pycolmap.Reconstruction(str(out / "input"))
    res = pycolmap.Reconstruction(str(out / "retriangulated"))
    assert inp.num_points3D() == 300 or inp.num_points3D() > 250
    assert 0.9 * inp.num_points3D() <= res.num_points3D() <= inp.num_points3D()
    assert (out / "retriangulated" / "report.json").is_file()
    # A second run refuses to replace it without --overwrite, and keeps the old content.
    r = invoke("demo", out, "--set", "demo.num_points=300", "--set", "demo.num_images=4")
    assert r.exit_code != 0 and "--overwrite" in r.output
    assert (out / "retriangulated" / "report.json").is_file()
    assert not [p for p in tmp_path.iterdir() if "radsfm-tmp" in p.name]

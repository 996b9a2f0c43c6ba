"""Reliability (issue 16): broken models and options give one line and a non-zero exit, and no
fault or interrupt leaves anything but the old or the new OUTPUT behind.

Each case reproduces a finding of the adversarial round first (a model or option that used to end
in an internal error, or a fault that used to leave a temporary folder), then checks the fix."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pycolmap
import pytest
from click.testing import CliRunner

import radsfm.io.output as io_output
from radsfm.cli import cli
from radsfm.config import ConfigError, load_config
from radsfm.io.colmap import ModelError, read_model
from radsfm.io.output import atomic_output_dir

from .conftest import _small_reconstruction, _tree_hashes, _write_model

COMMANDS = ("retriangulate", "localize", "known-rotation")


def invoke(*args) -> object:
    return CliRunner().invoke(cli, [str(a) for a in args])


def one_line_error(result, *words: str) -> str:
    out = result.output
    assert result.exit_code != 0, out
    assert "Traceback" not in out and "internal error" not in out, out
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("Error: "), out
    for w in words:
        assert w.lower() in lines[0].lower(), (w, lines[0])
    return lines[0]


def leftovers(parent: Path, name: str) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith(f".{name}.radsfm-"))


# --- broken models ----------------------------------------------------------------------------


def _broken(tmp_path: Path, kind: str) -> Path:
    rec = _small_reconstruction()
    fmt = "bin"
    if kind == "duplicate_observation":
        pt = rec.points3D[next(iter(rec.points3D))]
        el = pt.track.elements[0]
        pt.track.add_element(el.image_id, el.point2D_idx)
    elif kind == "observation_in_two_tracks":
        a, b = list(rec.points3D)[:2]
        el = rec.points3D[a].track.elements[0]
        rec.points3D[b].track.add_element(el.image_id, el.point2D_idx)
    elif kind == "huge_image":
        cam = rec.cameras[1]
        cam.width = 2**40
        rec.cameras[1] = cam
    elif kind == "empty_image":
        cam = rec.cameras[1]
        cam.width = 0
        rec.cameras[1] = cam
    elif kind == "duplicate_name":
        ids = sorted(rec.images)
        rec.images[ids[1]].name = rec.images[ids[0]].name
    elif kind in ("non_unit_quaternion", "zero_quaternion"):
        fmt = "txt"
    elif kind == "non_finite_point":
        rec.points3D[next(iter(rec.points3D))].xyz = np.array([np.nan, 0.0, 1.0])
    path = _write_model(rec, tmp_path / kind, fmt)
    if fmt == "txt":  # scale (or zero) the quaternion of the second frame in frames.txt
        lines = (path / "frames.txt").read_text().splitlines()
        data = [k for k, line in enumerate(lines) if line and not line.startswith("#")]
        f = lines[data[1]].split()
        q = np.array([float(v) for v in f[2:6]]) * (6.7 if kind == "non_unit_quaternion" else 0)
        f[2:6] = [repr(float(v)) for v in q]
        lines[data[1]] = " ".join(f)
        (path / "frames.txt").write_text("\n".join(lines) + "\n")
    return path


BROKEN = {
    "duplicate_observation": ("twice",),
    "observation_in_two_tracks": ("both list",),
    "huge_image": ("image size", "largest supported"),
    "empty_image": ("image size",),
    "duplicate_name": ("same name",),
    "non_unit_quaternion": ("quaternion", "norm 6.7"),
    "zero_quaternion": ("quaternion", "norm 0"),
    "non_finite_point": ("non-finite",),
}


@pytest.mark.parametrize("kind", sorted(BROKEN))
def test_broken_model_is_refused_by_read_model(tmp_path, kind):
    path = _broken(tmp_path, kind)
    with pytest.raises(ModelError) as e:
        read_model(path)
    msg = str(e.value)
    assert str(path) in msg  # names the file
    for w in BROKEN[kind]:
        assert w in msg, msg


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize("kind", ["duplicate_observation", "huge_image", "non_unit_quaternion"])
def test_broken_model_one_line_error_in_every_command(tmp_path, command, kind):
    path = _broken(tmp_path, kind)
    before = _tree_hashes(path)
    out = tmp_path / "out"
    one_line_error(invoke(command, path, out, "-q"), *BROKEN[kind])
    assert not out.exists() and not leftovers(tmp_path, "out")
    assert _tree_hashes(path) == before


def test_in_memory_model_is_validated_too():
    from radsfm.config import RetriangulateConfig
    from radsfm.io.colmap import Model
    from radsfm.retriangulate import retriangulate

    rec = _small_reconstruction()
    pt = rec.points3D[next(iter(rec.points3D))]
    el = pt.track.elements[0]
    pt.track.add_element(el.image_id, el.point2D_idx)
    with pytest.raises(ModelError, match="twice"):
        retriangulate(Model.from_reconstruction(rec), RetriangulateConfig(plots=False))


# --- options at their limits ------------------------------------------------------------------


@pytest.mark.parametrize(
    "override, words",
    [
        ("max_error=inf", ("max_error", "finite")),
        ("max_error=1e300", ("max_error", "at most")),
        ("threads=99999999999", ("threads",)),
        ("seed=18446744073709551616", ("seed",)),
        ("max_iterations=100000000000000000000", ("max_iterations",)),
        ("fit_grid=100000", ("fit_grid", "at most 1000")),
        ("refine_max_iterations=9999999999", ("refine_max_iterations",)),
    ],
)
def test_option_limits_are_the_same_everywhere(override, words):
    key = override.split("=")[0]
    sections = [s for s in ("retriangulate", "localize", "known_rotation") if _has(s, key)]
    assert sections
    messages = []
    for section in sections:
        with pytest.raises(ConfigError) as e:
            load_config(None, [f"{section}.{override}"])
        messages.append(str(e.value).replace(section, "SECTION"))
        for w in words:
            assert w in str(e.value)
    assert len(set(messages)) == 1, messages  # the same limit, the same message


def _has(section: str, key: str) -> bool:
    from radsfm.config import Config

    return hasattr(getattr(Config(), section), key)


def test_cli_flags_at_their_limits_one_line(tmp_path):
    model = _write_model(_small_reconstruction(), tmp_path / "m")
    for args in (
        ("retriangulate", "--threads", "99999999999"),
        ("retriangulate", "--seed", str(2**64)),
        ("localize", "--max-error", "1e300"),
        ("retriangulate", "--max-error", "inf"),
    ):
        one_line_error(
            invoke(args[0], model, tmp_path / "o", *args[1:], "-q"), args[1][2:].replace("-", "_")
        )
        assert not (tmp_path / "o").exists()


def test_yaml_duplicate_key_empty_section_and_model_lists(tmp_path):
    dup = tmp_path / "dup.yaml"
    dup.write_text("retriangulate:\n  max_error: 2\n  max_error: 3\n")
    with pytest.raises(ConfigError, match="twice"):
        load_config(dup)
    empty = tmp_path / "empty.yaml"
    empty.write_text("localize:\n  # max_error: 3\nretriangulate:\n  max_error: 2\n")
    assert load_config(empty).retriangulate.max_error == 2.0
    c = load_config(None, ["localize.candidates=[D(1,0),U(0,1)]"])
    assert c.localize.candidates == ["D(1,0)", "U(0,1)"]
    c = load_config(None, ["localize.candidates=[D10, U01]"])
    assert c.localize.candidates == ["D10", "U01"]


def test_distortion_in_core_spelling_on_the_command_line(tmp_path):
    model = _write_model(_small_reconstruction(), tmp_path / "m")
    r = invoke("localize", model, tmp_path / "o", "--distortion", "D20", "-q")
    assert r.exit_code == 0, r.output
    one_line_error(invoke("localize", model, tmp_path / "o2", "--distortion", "D99"), "D99")


# --- OUTPUT checked before the work -----------------------------------------------------------


def test_output_problems_found_before_any_work(tmp_path, monkeypatch):
    model = _write_model(_small_reconstruction(), tmp_path / "m")
    (tmp_path / "afile").write_text("x")
    import radsfm.retriangulate as rt

    def no_work(*a, **k):  # the checks must come first: the solve is never reached
        raise AssertionError("solved before the OUTPUT check")

    monkeypatch.setattr(rt, "retriangulate", no_work)
    one_line_error(invoke("retriangulate", model, tmp_path / "afile" / "sub" / "out"), "is a file")
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    one_line_error(invoke("retriangulate", model, "."), "current folder")


# --- faults while writing ---------------------------------------------------------------------


def _old_output(tmp_path: Path) -> tuple[Path, dict]:
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("the previous run")
    return out, _tree_hashes(out)


def test_failed_final_rename_keeps_the_old_output_and_leaves_nothing(tmp_path, monkeypatch):
    out, old = _old_output(tmp_path)
    real = os.replace

    def replace(src, dst):
        if ".radsfm-tmp-" in str(src):
            raise OSError(30, "Read-only file system")
        return real(src, dst)

    monkeypatch.setattr(io_output.os, "replace", replace)
    with pytest.raises(ModelError, match="cannot write OUTPUT"):
        with atomic_output_dir(out, overwrite=True) as tmp:
            (tmp / "new.txt").write_text("new")
    assert _tree_hashes(out) == old
    assert leftovers(tmp_path, "out") == []


def test_interrupt_during_the_swap_leaves_the_new_output_only(tmp_path, monkeypatch):
    """SIGINT arriving while the old OUTPUT is being removed: held back until the swap is done,
    so OUTPUT is the new one, complete, and the old one is gone."""
    out, _ = _old_output(tmp_path)
    real_rmtree = shutil.rmtree

    def rmtree(path, *a, **k):
        if ".radsfm-old-" in str(path):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        return real_rmtree(path, *a, **k)

    monkeypatch.setattr(io_output.shutil, "rmtree", rmtree)
    # Python's own SIGINT handler, as in a terminal: a process started in the background by a
    # non-interactive shell inherits SIGINT ignored (nothing to hold back, nothing raised).
    saved = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with atomic_output_dir(out, overwrite=True) as tmp:
                (tmp / "new.txt").write_text("new")
    finally:
        signal.signal(signal.SIGINT, saved)
    assert sorted(p.name for p in out.iterdir()) == ["new.txt"]
    assert leftovers(tmp_path, "out") == []


def test_write_error_leaves_nothing(tmp_path, monkeypatch):
    model = _write_model(_small_reconstruction(), tmp_path / "m")
    import radsfm.retriangulate as rt

    def full_disk(*a, **k):
        raise OSError(28, "No space left on device", "points3D.bin")

    monkeypatch.setattr(rt, "write_model", full_disk)  # the pycolmap writer and the bulk one
    monkeypatch.setattr(rt, "write_retriangulated_binary", full_disk)
    one_line_error(invoke("retriangulate", model, tmp_path / "out", "-q"), "no space left")
    assert not (tmp_path / "out").exists() and leftovers(tmp_path, "out") == []


@pytest.fixture(scope="module")
def signal_model(tmp_path_factory):
    """A model whose retriangulation runs for a second or more after the imports (512k
    observations, one thread)."""
    return _write_model(
        _small_reconstruction(num_points=60000, num_images=10), tmp_path_factory.mktemp("sig") / "m"
    )


def _retriangulate_args(model: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "radsfm.cli", "retriangulate", str(model), str(out),
            "--threads", "1"]  # fmt: skip


@pytest.fixture(scope="module")
def signal_delay(signal_model, tmp_path_factory) -> float:
    """When to signal: 40% of the way from the CLI's imports (its handlers are installed then)
    to the end of the run, from one timed run of each on this machine. (A fixed 2.5 s came
    after the end of the run on a fast machine.)"""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import radsfm.cli, pycolmap"], check=True)
    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = tmp_path_factory.mktemp("sig_timing") / "out"
    subprocess.run(_retriangulate_args(signal_model, out), check=True, capture_output=True)
    t_run = time.perf_counter() - t0
    return t_import + 0.4 * max(t_run - t_import, 0.0)


@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "Terminated"),
                                             (signal.SIGINT, 130, "Interrupted")])  # fmt: skip
@pytest.mark.parametrize("overwrite", [False, True])
def test_signal_during_a_run_exits_cleanly(
    tmp_path, signal_model, signal_delay, sig, code, word, overwrite
):
    """A real process interrupted while it solves: one line, exit 130 / 143, OUTPUT untouched
    (absent, or the old one with --overwrite), nothing beside it; no glog stack dump. Should the
    signal come after OUTPUT was renamed into place, the line says it was written, and it is the
    complete new model."""
    out = tmp_path / "out"
    old = None
    if overwrite:
        out, old = _old_output(tmp_path)
    args = _retriangulate_args(signal_model, out)
    if overwrite:
        args.append("--overwrite")
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(signal_delay)  # past the imports, inside the read / solve
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=120)
    if proc.returncode == 0:  # it ended first: its teardown ignores signals (cli.entry)
        pytest.skip("the run finished before the signal (a very fast machine)")
    assert proc.returncode == code, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert lines[-1].startswith(word) and "Traceback" not in stderr and "SIGTERM" not in stderr
    assert leftovers(tmp_path, "out") == []
    if "written completely" in lines[-1]:  # the signal came after the rename: the new OUTPUT
        assert pycolmap.Reconstruction(str(out)).num_points3D() > 0
        assert (out / "report.json").is_file()
    elif overwrite:
        assert lines[-1].endswith("nothing was written.")
        assert _tree_hashes(out) == old
    else:
        assert lines[-1].endswith("nothing was written.")
        assert not out.exists()


def test_a_signal_after_the_output_is_in_place_says_so(tmp_path, monkeypatch):
    """The interrupt line names an OUTPUT renamed into place before the signal."""
    from radsfm import cli as cli_module
    from radsfm.io import output

    monkeypatch.setattr(output, "COMMITTED", [])
    assert cli_module._what_was_written() == "nothing was written"
    with atomic_output_dir(tmp_path / "o") as tmp:
        (tmp / "x").write_text("1")
    assert output.COMMITTED == [tmp_path / "o"]
    assert "had been written completely" in cli_module._what_was_written()


# --- no silent nonsense in the output ---------------------------------------------------------


def test_retriangulate_warns_when_every_track_fails(tmp_path):
    """Zero baseline: every camera at the same centre, so no track spans the minimum angle."""
    rec = _small_reconstruction()
    for frame in rec.frames.values():
        R = frame.rig_from_world.rotation
        frame.rig_from_world = pycolmap.Rigid3d(R, -(R.matrix() @ np.array([0.0, 0.0, -5.0])))
    model = _write_model(rec, tmp_path / "m")
    out = tmp_path / "out"
    r = invoke("retriangulate", model, out, "-q")
    assert r.exit_code == 0, r.output
    report = json.loads((out / "report.json").read_text())
    assert report["stats"]["points_out"] == 0 == pycolmap.Reconstruction(str(out)).num_points3D()
    assert any("no track could be re-triangulated" in w for w in report["stats"]["warnings"])


def test_known_rotation_parallel_axes_are_named(tmp_path):
    """Every camera with the same rotation (parallel optical axes): 1D radial cameras do not
    determine the depths; the one-line error says why instead of a bare LP failure."""
    from radsfm.known_rotation.degeneracy import PARALLEL_AXES_DEG, axis_spread_deg

    rec = _small_reconstruction()
    for frame in rec.frames.values():
        frame.rig_from_world = pycolmap.Rigid3d(
            pycolmap.Rotation3d(), frame.rig_from_world.translation
        )
    model = _write_model(rec, tmp_path / "m")
    one_line_error(
        invoke("known-rotation", model, tmp_path / "out", "-q"), "optical axes are parallel"
    )
    R = np.repeat(np.eye(3)[None], 2, axis=0)
    assert axis_spread_deg(R) == 0.0 < PARALLEL_AXES_DEG
    c, s = np.cos(0.3), np.sin(0.3)
    R[1] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    assert axis_spread_deg(R) == pytest.approx(np.degrees(0.3), rel=1e-6)  # two axes 0.3 rad apart


def _reobserve_from(rec: pycolmap.Reconstruction, centre: np.ndarray, noise_px: float = 0.5):
    """Every camera moved to ``centre`` (rotations kept) and every observation re-made from the
    true points with noise: a zero-baseline capture (a panorama)."""
    rng = np.random.default_rng(0)
    for frame in rec.frames.values():
        R = frame.rig_from_world.rotation
        frame.rig_from_world = pycolmap.Rigid3d(R, -(R.matrix() @ centre))
    for im in rec.images.values():
        P = im.cam_from_world().matrix()
        for p2 in im.points2D:
            if p2.has_point3D():
                Xc = P[:, :3] @ rec.points3D[p2.point3D_id].xyz + P[:, 3]
                p2.xy = im.camera.img_from_cam(Xc[None])[0] + rng.normal(scale=noise_px, size=2)
    return rec


def test_known_rotation_zero_baseline_is_named(tmp_path):
    """All centres equal: 1D radial cameras do not determine the depths along the rays from the
    common centre; the finding was a silent output. Now the report and terminal say so."""
    rec = _small_reconstruction(num_images=8)
    centre = np.mean([im.projection_center() for im in rec.images.values()], axis=0)
    model = _write_model(_reobserve_from(rec, centre), tmp_path / "m")
    out = tmp_path / "out"
    r = invoke("known-rotation", model, out)
    assert r.exit_code == 0, r.output
    warns = json.loads((out / "report.json").read_text())["stats"]["warnings"]
    hit = [w for w in warns if "passes within" in w and "not determined" in w]
    assert hit and "zero baseline" in " ".join(r.output.split()), (warns, r.output)
    # and the same scene with its own baseline is not warned (the rule is not always on)
    out2 = tmp_path / "out2"
    assert (
        invoke(
            "known-rotation",
            _write_model(_small_reconstruction(num_images=8), tmp_path / "m2"),
            out2,
            "-q",
        ).exit_code
        == 0
    )
    warns2 = json.loads((out2 / "report.json").read_text())["stats"]["warnings"]
    assert not [w for w in warns2 if "passes within" in w]


def test_localize_names_points_seen_once_and_deletes_them_on_request(tmp_path):
    """pycolmap deletes a point on the detach that leaves it one observation, so the model is
    edited as text: three tracks cut to their first element, the images' links cleared."""
    rec = _small_reconstruction()
    short = sorted(rec.points3D)[:3]
    model = _write_model(rec, tmp_path / "m", "txt")
    cut: set[tuple[int, int]] = set()
    lines = (model / "points3D.txt").read_text().splitlines()
    for k, line in enumerate(lines):
        f = line.split()
        if f and not line.startswith("#") and int(f[0]) in short:
            track = f[8:]
            cut |= {(int(track[j]), int(track[j + 1])) for j in range(2, len(track), 2)}
            lines[k] = " ".join(f[:8] + track[:2])
    (model / "points3D.txt").write_text("\n".join(lines) + "\n")
    lines = (model / "images.txt").read_text().splitlines()
    data = [k for k, line in enumerate(lines) if line and not line.startswith("#")]
    for a, b in zip(data[::2], data[1::2], strict=True):
        iid, f = int(lines[a].split()[0]), lines[b].split()
        for j in range(len(f) // 3):
            if (iid, j) in cut:
                f[3 * j + 2] = "-1"
        lines[b] = " ".join(f)
    (model / "images.txt").write_text("\n".join(lines) + "\n")
    assert (
        sum(p.track.length() < 2 for p in pycolmap.Reconstruction(str(model)).points3D.values())
        == 3
    )
    for drop, kept in (("false", True), ("true", False)):
        out = tmp_path / f"out_{drop}"
        r = invoke(
            "localize",
            model,
            out,
            "-q",
            "--distortion",
            "U(0,1)",
            "--set",
            f"drop_short_tracks={drop}",
        )
        assert r.exit_code == 0, r.output
        warns = json.loads((out / "report.json").read_text())["stats"]["warnings"]
        assert any("3 point(s)" in w and "fewer than 2 observations" in w for w in warns), warns
        written = pycolmap.Reconstruction(str(out))
        assert all((pid in written.points3D) == kept for pid in short)
        assert written.num_points3D() == rec.num_points3D() - (0 if kept else 3)


def test_known_rotation_start_that_drops_images_does_not_win_by_its_lower_cost():
    """Found on hloc-sacre-coeur once undetermined images are left out: the LP start lost 4 of
    10 images and won on its cost over the 6 left (335 vs 621)."""
    from radsfm.known_rotation.pipeline import choose_start

    costs = {"radial_ba": 621.1, "lp": 335.0}
    assert choose_start(costs, {"radial_ba": 10, "lp": 6}) == "radial_ba"
    assert choose_start(costs, {"radial_ba": 10, "lp": 10}) == "lp"
    assert choose_start({"radial_ba": 1.0, "lp": 5.0}, {"radial_ba": 9, "lp": 10}) == "lp"


def test_axes_common_point_against_constructed_axes():
    from radsfm.known_rotation.degeneracy import axes_common_point

    rng = np.random.default_rng(3)
    C = np.array([1.0, -2.0, 3.0])
    R = np.array([pycolmap.Rotation3d(q / np.linalg.norm(q)).matrix()
                  for q in rng.normal(size=(6, 4))])  # fmt: skip
    t = -np.einsum("ikl,l->ik", R[:, :2, :], C)  # every axis through C
    X = C + rng.normal(scale=10.0, size=(50, 3))
    got, ratio = axes_common_point(R, t, X)
    assert np.allclose(got, C, atol=1e-9) and ratio < 1e-12
    t[2] += [5.0, 0.0]  # one axis 5 away from C, points ~17 away: a ratio of ~0.3
    _, ratio = axes_common_point(R, t, X)
    assert 0.1 < ratio < 1.0
    assert axes_common_point(np.repeat(R[:1], 3, axis=0), t[:3], X) is None  # parallel axes


def test_known_rotation_leaves_out_what_the_data_do_not_determine(tmp_path):
    """An image with 4 observations (too few to upgrade) and one with none: the finding was a
    written pose with t3 = 0 (or the input's pose in another frame) held constant in the final
    BA, where it can make the first evaluation fail. Now both are left out (unregistered), the
    report names them, and the written counts are the report's."""
    rec = _small_reconstruction(num_images=8)
    ids = sorted(rec.images)
    for iid, keep in ((ids[3], 4), (ids[5], 0)):
        seen = [k for k, p in enumerate(rec.images[iid].points2D) if p.has_point3D()]
        for k in seen[keep:]:
            rec.delete_observation(iid, k)
    model = _write_model(rec, tmp_path / "m")
    out = tmp_path / "out"
    r = invoke("known-rotation", model, out, "-q")
    assert r.exit_code == 0, r.output
    stats = json.loads((out / "report.json").read_text())["stats"]
    written = pycolmap.Reconstruction(str(out))
    assert sorted(written.images) == sorted(set(ids) - {ids[3], ids[5]})
    records = {c["image_id"]: c for c in stats["cameras"]}
    assert not records[ids[3]]["registered"] and "too_few" in records[ids[3]]["reason"]
    assert not records[ids[5]]["registered"] and not records[ids[5]]["solved"]
    assert all(records[i]["registered"] for i in written.images)
    assert any("left out of the output" in w for w in stats["warnings"])
    assert stats["points_written"] == written.num_points3D()
    assert stats["observations_written"] == sum(p.track.length() for p in written.points3D.values())
    truth = _small_reconstruction(num_images=8)
    for iid, im in written.images.items():  # the others are solved as before
        f_true = truth.cameras[truth.images[iid].camera_id].mean_focal_length()
        assert abs(written.cameras[im.camera_id].mean_focal_length() / f_true - 1) < 0.02


@pytest.mark.parametrize("command", COMMANDS)
def test_report_counts_equal_the_written_model(tmp_path, command):
    model = _write_model(_small_reconstruction(outlier_ratio=0.05), tmp_path / "m")
    out = tmp_path / "out"
    r = invoke(command, model, out, "-q")
    assert r.exit_code == 0, r.output
    stats = json.loads((out / "report.json").read_text())["stats"]
    written = pycolmap.Reconstruction(str(out))
    key = {"retriangulate": "points_out", "known-rotation": "points_written"}.get(command)
    if key is not None:
        assert stats[key] == written.num_points3D()
    if command == "known-rotation":
        obs = sum(p.track.length() for p in written.points3D.values())
        assert stats["observations_written"] == obs
    if command == "retriangulate":
        obs = sum(p.track.length() for p in written.points3D.values())
        assert stats["observations_kept"] == obs
    for cam in written.cameras.values():  # never a camera with a non-positive or NaN focal
        assert np.all(np.isfinite(cam.params)) and cam.mean_focal_length() > 0


def test_bundle_adjustment_guard_undoes_a_worse_adjustment_and_rejects_wild_focals():
    from radsfm.config import KnownRotationConfig
    from radsfm.known_rotation.bundle_adjust import guard_bundle_adjustment

    before = _small_reconstruction()
    ids = sorted(before.images)
    records = [{"image_id": i} for i in ids]
    worse = pycolmap.Reconstruction(before)
    rng = np.random.default_rng(0)
    for p in worse.points3D.values():
        p.xyz = p.xyz + rng.normal(scale=0.5, size=3)
    warnings: list[str] = []
    ba = {"usable": True}
    kept = guard_bundle_adjustment(
        worse, pycolmap.Reconstruction(before), ids, records, KnownRotationConfig(), ba, warnings
    )
    assert ba["kept"].startswith("before") and warnings
    assert np.allclose(
        kept.points3D[next(iter(kept.points3D))].xyz,
        before.points3D[next(iter(before.points3D))].xyz,
    )
    # Same points, one camera with an absurd focal length: that camera goes back, the rest stays.
    wild = pycolmap.Reconstruction(before)
    cam_id = wild.images[ids[0]].camera_id
    cam = wild.cameras[cam_id]
    params = np.array(cam.params)
    params[list(cam.focal_length_idxs())] = 1e9
    cam.params = params
    wild.cameras[cam_id] = cam
    warnings = []
    ba = {"usable": True}
    kept = guard_bundle_adjustment(
        wild, pycolmap.Reconstruction(before), ids, records, KnownRotationConfig(), ba, warnings
    )
    assert ba["kept"] == "after"
    assert kept.cameras[cam_id].mean_focal_length() == before.cameras[cam_id].mean_focal_length()
    assert records[0]["ba_rejected_focal_px"] == pytest.approx(1e9)
    # and Ceres' unusable flag alone undoes it
    ba = {"usable": False}
    guard_bundle_adjustment(
        pycolmap.Reconstruction(before), before, ids, records, KnownRotationConfig(), ba, []
    )
    assert "unusable" in ba["kept"]


def test_bench_papers_without_data_exits_non_zero(tmp_path):
    r = invoke("bench", "papers", "--quick", "--data", tmp_path / "none", "--out", tmp_path / "r")
    assert r.exit_code != 0
    assert "no section could run" in r.output and str(tmp_path / "none") in r.output


@pytest.mark.parametrize("command", (*COMMANDS, "refine"))
def test_a_path_that_is_not_utf8_is_one_line(tmp_path, command):
    """Found: a multi-line TypeError from the binding (the core's and pycolmap's readers take
    UTF-8 paths). Now one line naming the path's bytes, for INPUT and for OUTPUT."""
    good = _write_model(_small_reconstruction(), tmp_path / "m")
    bad = Path(os.fsdecode(bytes(tmp_path) + b"/bad\xffdir"))
    shutil.copytree(good, bad)
    one_line_error(invoke(command, bad, tmp_path / "out", "-q"), "INPUT path", "bad\\xffdir")
    one_line_error(invoke(command, good, Path(os.fsdecode(bytes(tmp_path) + b"/o\xff")), "-q"),
                   "OUTPUT path", "utf-8")  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["m", os.fsdecode(b"bad\xffdir")])


@pytest.mark.skipif(os.name != "posix", reason="signals")
def test_a_signal_after_the_command_leaves_its_exit_code(tmp_path):
    """The console script's teardown ignores SIGTERM and SIGINT (``cli.entry``): a signal that
    arrives after the command ended (here: sent by an exit hook, as one arriving while the
    interpreter frees a large model) neither kills the process nor prints a traceback."""
    code = (
        "import atexit, os, signal, sys\n"
        "atexit.register(lambda: (os.kill(os.getpid(), signal.SIGTERM),"
        " os.kill(os.getpid(), signal.SIGINT)))\n"
        "sys.argv = ['radsfm', '--version']\n"
        "from radsfm.cli.entry import main\n"
        "main()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "Terminated" not in proc.stderr, proc.stderr
    assert proc.stdout.strip()

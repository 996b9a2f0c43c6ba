"""Plots drawn by a forked child (radsfm.report.plot_process): the same files as drawn in
process, failures drawn again by the parent, nothing left running after an error."""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from radsfm.report import plot_process, plots

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork on this platform")

PARENT = os.getpid()
FRESH = "RADSFM_TEST_FRESH_PROCESS"


_FRESH_TESTS: list[str] = []
_fresh_results: dict[str, str] = {}


def in_fresh_process(test):
    """Runs ``test`` here when a fork is allowed (no other threads), else in a new pytest
    process (earlier tests of a full run, e.g. dask's, leave threads behind), whose outcome is
    this test's. The first such test runs all of them there at once (one interpreter start)."""
    _FRESH_TESTS.append(test.__name__)

    @functools.wraps(test)
    def run(*args, **kwargs):
        if os.environ.get(FRESH) or plot_process.PlotProcess.available():
            assert plot_process.PlotProcess.available(), "threads in a fresh test process"
            return test(*args, **kwargs)
        if test.__name__ not in _fresh_results:
            r = subprocess.run(
                [sys.executable, "-m", "pytest", "-q", "-rA", "-p", "no:cacheprovider",
                 __file__, "-k", " or ".join(_FRESH_TESTS)],
                capture_output=True, text=True, env={**os.environ, FRESH: "1"}, timeout=900,
            )  # fmt: skip
            for name in _FRESH_TESTS:
                ok = f"PASSED {Path(__file__).name}::{name}" in r.stdout.replace("tests/", "")
                _fresh_results[name] = "" if ok else r.stdout[-3000:] + r.stderr[-2000:]
        assert not _fresh_results[test.__name__], _fresh_results[test.__name__]

    return run


def write_pid(path: Path) -> None:
    """A job that records which process ran it."""
    path.write_text(str(os.getpid()))


def fails_in_child(path: Path) -> None:
    if os.getpid() != PARENT:
        raise RuntimeError("only the parent can draw this")
    path.write_text(str(os.getpid()))


def always_fails(path: Path) -> None:
    raise ValueError(f"cannot draw {path.name}")


def _histograms(out: Path) -> None:
    """Two of the matplotlib plots the commands draw through the plot process (refine's error
    against radius, a lens curve)."""
    rows = [
        {"radius_from": r, "radius_to": r + 0.1, "median_before_px": 1.0 + 5 * r,
         "median_after_px": 0.5, "mean_before_px": 1.5 + 5 * r, "mean_after_px": 0.7}
        for r in np.arange(0.0, 1.0, 0.1)
    ]  # fmt: skip
    plot_process.draw(plots.plot_error_vs_radius, out / "h.png", rows)
    r_u = np.linspace(0.0, 1.2, 50)
    curves = {"r_u": r_u, "input": 420 * r_u, "output": 420 * np.arctan(r_u)}
    plot_process.draw(plots.plot_distortion_curve, out / "i.png", curves, "camera 1")


def slow_job(path: Path) -> None:
    """Appends this process' id to ``path`` (a job drawn twice would show twice)."""
    time.sleep(0.15)
    with open(path, "a") as f:
        f.write(f"{os.getpid()}\n")


@in_fresh_process
def test_the_child_draws_what_the_parent_would(tmp_path, monkeypatch):
    monkeypatch.setattr(plot_process, "SHARE", False)
    (tmp_path / "child").mkdir()
    (tmp_path / "here").mkdir()
    with plot_process.plots_off_critical_path(True) as proc:
        assert isinstance(proc, plot_process.PlotProcess)
        _histograms(tmp_path / "child")
        plot_process.draw(write_pid, tmp_path / "child" / "pid.txt")
        timings = proc.finish()
    assert timings["plots_s"] > 0 and timings["plots_wait_s"] >= 0
    assert int((tmp_path / "child" / "pid.txt").read_text()) == proc.pid != PARENT
    _histograms(tmp_path / "here")  # no active process: drawn here
    for name in ("h.png", "i.png"):
        a, b = (tmp_path / "child" / name).read_bytes(), (tmp_path / "here" / name).read_bytes()
        assert a[:8] == b"\x89PNG\r\n\x1a\n" and a == b  # same renderer, same bytes


@in_fresh_process
def test_a_job_the_child_cannot_draw_is_drawn_by_the_parent(tmp_path, monkeypatch):
    monkeypatch.setattr(plot_process, "SHARE", False)
    with plot_process.plots_off_critical_path(True) as proc:
        plot_process.draw(fails_in_child, tmp_path / "a.txt")
        plot_process.draw(write_pid, tmp_path / "b.txt")
        proc.finish()
    assert int((tmp_path / "a.txt").read_text()) == PARENT
    assert int((tmp_path / "b.txt").read_text()) != PARENT
    # a job that fails everywhere raises in the parent, as it would without the child
    with pytest.raises(ValueError, match="cannot draw c.txt"):
        with plot_process.plots_off_critical_path(True) as proc:
            plot_process.draw(always_fails, tmp_path / "c.txt")
            proc.finish()
    with pytest.raises(ChildProcessError):
        os.waitpid(proc.pid, 0)  # reaped: no zombie left


@in_fresh_process
def test_parent_and_child_share_many_jobs_each_drawn_once(tmp_path):
    n = 16
    with plot_process.plots_off_critical_path(True) as proc:
        for k in range(n):
            plot_process.draw(slow_job, tmp_path / f"{k}.txt")
        timings = proc.finish()
    owners = [(tmp_path / f"{k}.txt").read_text().split() for k in range(n)]
    assert all(len(o) == 1 for o in owners)  # every job drawn exactly once
    by_parent = [int(o[0]) == PARENT for o in owners]
    assert any(by_parent) and not all(by_parent)  # both drew
    first = by_parent.index(True)
    assert all(by_parent[first:])  # the child from the start, the parent from the end
    assert timings["plots_s"] >= n * 0.15  # the drawing time of both processes


@in_fresh_process
def test_an_error_abandons_the_child(tmp_path):
    with pytest.raises(KeyError):
        with plot_process.plots_off_critical_path(True) as proc:
            raise KeyError("solve failed")
    with pytest.raises(ChildProcessError):
        os.waitpid(proc.pid, 0)
    assert plot_process._active is None


def test_without_fork_plots_are_drawn_in_process(tmp_path, monkeypatch):
    monkeypatch.setenv("RADSFM_PLOT_PROCESS", "0")
    with plot_process.plots_off_critical_path(True) as handle:
        assert not isinstance(handle, plot_process.PlotProcess)
        handle.ready()
        plot_process.draw(write_pid, tmp_path / "pid.txt")
        assert handle.finish() == {}
    assert int((tmp_path / "pid.txt").read_text()) == PARENT


def test_retriangulate_draws_its_plots_in_process_without_a_child(tmp_path, small_model_dir):
    """retriangulate's plots are Pillow-drawn (report.raster) in the command's own process: no
    plot process is forked or waited for, and the three PNGs are in the output."""
    from radsfm.retriangulate import main

    _, report = main(small_model_dir(), tmp_path / "out")
    names = sorted(p.name for p in (tmp_path / "out" / "plots").iterdir())
    assert names == ["error_histogram.png", "error_vs_radius.png", "itd_iterations.png"]
    for p in (tmp_path / "out" / "plots").iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 1000
    assert report["timings_s"]["plots_s"] > 0
    assert "plots_wait_s" not in report["timings_s"]  # no child
    assert plot_process._active is None and plot_process._prestarted is None


def hangs_in_child(path: Path) -> None:
    if os.getpid() != PARENT:
        time.sleep(600)
    path.write_text(str(os.getpid()))


@in_fresh_process
def test_a_child_that_hangs_is_killed_and_its_jobs_drawn_here(tmp_path, monkeypatch):
    monkeypatch.setattr(plot_process, "SHARE", False)
    monkeypatch.setattr(plot_process, "CHILD_TIMEOUT_S", 1.0)
    monkeypatch.setattr(plot_process, "JOB_TIMEOUT_S", 0.0)
    with plot_process.plots_off_critical_path(True) as proc:
        plot_process.draw(hangs_in_child, tmp_path / "a.txt")
        t = time.perf_counter()
        proc.finish()
    assert int((tmp_path / "a.txt").read_text()) == PARENT
    assert time.perf_counter() - t < 60  # not the child's 600 s
    with pytest.raises(ChildProcessError):
        os.waitpid(proc.pid, 0)


@in_fresh_process
def test_rich_progress_bars_do_not_prevent_the_fork():
    """The CLI's progress bar runs a refresh thread; a fork is still safe (the child never uses
    the console), another thread is not."""
    import threading

    from rich.progress import Progress

    with Progress(auto_refresh=True, transient=True) as bar:
        bar.add_task("x", total=1)
        assert threading.active_count() == 2
        assert plot_process.PlotProcess.available()
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert not plot_process.PlotProcess.available()
    finally:
        stop.set()
        other.join()


def test_the_entry_point_prestarts_the_child_only_for_plotting_commands():
    from radsfm.cli.entry import will_plot

    assert will_plot(["localize", "in", "out"])
    assert will_plot(["localize", "in", "out", "--set", "max_error=3"])
    assert will_plot(["refine", "in", "out"]) and will_plot(["known-rotation", "in", "out"])
    assert not will_plot(["localize", "in", "out", "--set", "plots=false"])
    assert not will_plot(["refine", "in", "out", "--set", "refine.plots=false"])
    assert not will_plot(["localize", "--help"])
    # retriangulate draws with Pillow in its own process (report.raster): no child
    assert not will_plot(["retriangulate", "in", "out"])
    assert not will_plot(["demo", "out"]) and not will_plot([])


def test_the_command_line_draws_with_the_prestarted_child(tmp_path, small_model_dir):
    """``python -m radsfm.cli`` (the console script's path) for a matplotlib-plotting command
    (localize, one image's plots): the prestarted child draws the plots; with plots off in a
    config file (the command line said nothing, so the child was started) the command ends it
    and nothing is drawn. retriangulate draws in process, plots on or off alike."""
    import json

    inp = small_model_dir()
    loc = [sys.executable, "-m", "radsfm.cli", "localize", str(inp)]
    one = ["--set", "plots_max_images=1"]
    subprocess.run([*loc, str(tmp_path / "a"), "-q", *one], check=True, timeout=300)
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert "plots_wait_s" in report["timings_s"]  # drawn by a child
    assert len(list((tmp_path / "a" / "plots").glob("*.png"))) == 3
    cfg = tmp_path / "noplots.yaml"
    cfg.write_text("localize:\n  plots: false\nretriangulate:\n  plots: false\n")
    r = subprocess.run([*loc, str(tmp_path / "c"), "-q", "--config", str(cfg)], timeout=300)
    assert r.returncode == 0 and not (tmp_path / "c" / "plots").exists()
    tri = [sys.executable, "-m", "radsfm.cli", "retriangulate", str(inp)]
    subprocess.run([*tri, str(tmp_path / "d"), "-q"], check=True, timeout=300)
    report = json.loads((tmp_path / "d" / "report.json").read_text())
    assert "plots_wait_s" not in report["timings_s"]  # drawn in process
    assert len(list((tmp_path / "d" / "plots").glob("*.png"))) == 3
    for extra in (["--set", "plots=false"], ["--config", str(cfg)]):
        out = tmp_path / f"e{len(extra[1])}"
        r = subprocess.run([*tri, str(out), "-q", *extra], timeout=300)
        assert r.returncode == 0 and not (out / "plots").exists()
        assert (out / "points3D.bin").is_file()

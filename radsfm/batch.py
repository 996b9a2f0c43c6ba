"""Batch runs: the chosen commands on every COLMAP model under a folder, then one summary.

``batch(root, out, config)`` finds every model folder below ``root`` (a folder holding
``cameras.bin`` or ``cameras.txt``; an incomplete or corrupt one is run too and reported as
failed), runs each command of ``config.batch.commands`` on it through the command's own
folder-in / folder-out ``main`` (each into ``OUT/<relative model path>/<command>/``, atomically,
with its report.json and plots), continues past a failing run and records its one-line error, and
collects the report.json files into ``OUT/summary.csv``, ``OUT/summary.md``, ``OUT/summary.png``
and ``OUT/batch.json`` (resolved config, seeds, engine, every run). The runs are tasks of a
``radsfm.engine`` executor (local processes or Dask); with Dask on several machines, ROOT and OUT
must be on a file system the workers share.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import sys
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from radsfm import known_rotation, localize, retriangulate
from radsfm.config import Config, ConfigError, to_dict
from radsfm.engine import Executor, make_executor
from radsfm.errors import ModelError
from radsfm.io.output import same_path
from radsfm.refine import outputs as refine_outputs
from radsfm.report.json_report import build_report, write_report

# Batch command -> (its folder-in, folder-out main, its config section).
COMMANDS: dict[str, tuple[Callable[..., Any], str]] = {
    "retriangulate": (retriangulate.main, "retriangulate"),
    "localize": (localize.main, "localize"),
    "known-rotation": (known_rotation.main, "known_rotation"),
    "refine": (refine_outputs.main, ""),  # "": the whole config (its steps' sections too)
}

SUMMARY_COLUMNS = (
    "dataset",
    "command",
    "status",
    "images_before",
    "images_after",
    "points_before",
    "points_after",
    "error_before_px",
    "error_after_px",
    "time_s",
    "seed",
    "output",
    "error",
)
# What "before" and "after" are, per command (the report.json keys the summary reads).
FIGURES = {
    "retriangulate": "images: registered; points: tracks in / points out; error: mean "
    "reprojection error of the input points / of the kept observations",
    "localize": "images: selected / localised; points: (unchanged); error: mean reprojection "
    "error of the input poses on every match / of the new cameras on their inliers",
    "known-rotation": "images: cameras / upgraded; points: input / written; error: mean "
    "reprojection error after the upgrade, before / after the bundle adjustment",
    "refine": "images: registered in / out; points: in / out; error: mean reprojection error of "
    "the input's observations in the input / in the output (kept ones)",
}


@dataclass
class BatchResult:
    runs: list[dict[str, Any]]  # one record per (model, command): status, error, output, ...
    rows: list[dict[str, Any]]  # the summary rows (SUMMARY_COLUMNS), from the report.json files
    files: dict[str, str] = field(default_factory=dict)  # summary files written
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.runs if r["status"] != "ok"]


def find_models(root: str | Path) -> list[Path]:
    """Every folder below ``root`` (itself included) holding cameras.bin or cameras.txt, sorted;
    hidden folders (radsfm's temporary outputs among them) are skipped, links not followed."""
    root = Path(root)
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        if "cameras.bin" in filenames or "cameras.txt" in filenames:
            found.append(Path(dirpath))
    return sorted(found, key=lambda p: p.relative_to(root).parts)


def dataset_name(root: Path, model: Path) -> str:
    rel = model.relative_to(root).as_posix()
    return root.resolve().name if rel == "." else rel


def plan_runs(root: Path, out: Path, commands: list[str]) -> list[dict[str, str]]:
    runs = []
    for model in find_models(root):
        rel = model.relative_to(root)
        for command in commands:
            runs.append(
                {
                    "dataset": dataset_name(root, model),
                    "command": command,
                    "input": str(model),
                    "output": str(out / rel / command),
                }
            )
    return runs


def _run_config(config: Config, threads: int) -> Config:
    """The per-run config: commands run in their worker, on ``threads`` C++ threads."""
    r, loc = config.retriangulate, config.localize
    return dataclasses.replace(
        config,
        retriangulate=dataclasses.replace(
            r, engine="local", address="", workers=0, chunks=0, threads=r.threads or threads
        ),
        localize=dataclasses.replace(
            loc, engine="local", address="", workers=0, threads=loc.threads or threads
        ),
    )


def run_one(
    run: dict[str, str],
    config: Config,
    threads: int = 0,
    overwrite: bool = False,
    command_line: list[str] | None = None,
) -> dict[str, Any]:
    """One command on one model (a task of the executor); never raises: failures are recorded
    (``status`` 'failed', one-line ``error``, and for internal errors the ``traceback``)."""
    cfg = _run_config(config, threads)
    full = to_dict(cfg)
    command, inp, out = run["command"], run["input"], run["output"]
    rec: dict[str, Any] = {**run, "status": "ok", "error": None}
    # The report's command_line is the batch's, not the worker process's.
    argv, sys.argv = sys.argv, list(command_line or sys.argv)
    t0 = time.perf_counter()
    try:
        if command not in COMMANDS:
            raise ConfigError(f"unknown batch command {command!r}")
        main, section = COMMANDS[command]
        main(inp, out, getattr(cfg, section) if section else cfg, overwrite, full_config=full)
    except (ModelError, ConfigError) as e:
        rec.update(status="failed", error=str(e))
    except OSError as e:
        rec.update(status="failed", error=f"{e.strerror or e}: {e.filename or ''}".strip())
    except Exception as e:  # an internal error: recorded, the batch goes on
        rec.update(
            status="failed",
            error=f"internal error ({type(e).__name__}: {e})",
            traceback=traceback.format_exc(),
        )
    finally:
        sys.argv = argv
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def _mean(stats: dict[str, Any], key: str) -> float | None:
    v = stats.get(key)
    return v.get("mean") if isinstance(v, dict) else None


def summary_row(run: dict[str, Any], report: dict[str, Any] | None) -> dict[str, Any]:
    """The summary row of a run: its figures read from its report.json (None if it failed)."""
    row: dict[str, Any] = {c: None for c in SUMMARY_COLUMNS}
    row.update(
        dataset=run["dataset"],
        command=run["command"],
        status=run["status"],
        output=run["output"] if run["status"] == "ok" else None,
        error=run["error"],
        time_s=run.get("wall_s"),
    )
    if report is None:
        return row
    s = report.get("stats", {})
    row["seed"] = report.get("seed")
    row["time_s"] = report.get("timings_s", {}).get("total_s", row["time_s"])
    cmd = run["command"]
    if cmd == "retriangulate":
        row.update(
            images_before=s.get("images_registered"),
            images_after=s.get("images_registered"),
            points_before=s.get("tracks_in"),
            points_after=s.get("points_out"),
            error_before_px=_mean(s, "reprojection_error_before_px"),
            error_after_px=_mean(s, "reprojection_error_after_px"),
        )
    elif cmd == "localize":
        row.update(
            images_before=s.get("images_selected"),
            images_after=s.get("images_localized"),
            error_before_px=_mean(s, "reprojection_error_before_px"),
            error_after_px=_mean(s, "reprojection_error_after_inliers_px"),
        )
    elif cmd == "known-rotation":
        cams = s.get("cameras_summary", {})
        row.update(
            images_before=s.get("num_cameras"),
            images_after=cams.get("solved") if s.get("no_upgrade") else cams.get("upgraded"),
            points_before=s.get("num_points_input"),
            points_after=s.get("points_written"),
            error_before_px=_mean(s, "reprojection_error_before_ba_px"),
            error_after_px=_mean(s, "reprojection_error_after_ba_px"),
        )
    elif cmd == "refine":
        a, b = s.get("input", {}), s.get("output", {})
        row.update(
            images_before=a.get("images_registered"),
            images_after=b.get("images_registered"),
            points_before=a.get("points"),
            points_after=b.get("points"),
            error_before_px=_mean(a, "reprojection_error_px"),
            error_after_px=_mean(b, "reprojection_error_px"),
        )
    return row


def collect(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Summary rows of ``runs``, each successful one read from its OUTPUT/report.json."""
    rows = []
    for run in runs:
        report = None
        if run["status"] == "ok":
            path = Path(run["output"]) / "report.json"
            try:
                report = json.loads(path.read_text())
            except (OSError, ValueError) as e:
                run.update(status="failed", error=f"cannot read {path}: {e}")
        rows.append(summary_row(run, report))
    return rows


def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def summary_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r[k] is None else r[k]) for k in SUMMARY_COLUMNS})
    return buf.getvalue()


def summary_markdown(rows: list[dict[str, Any]], title: str = "radsfm batch") -> str:
    def cell(v: Any) -> str:
        return _fmt(v).replace("|", "\\|").replace("\n", " ")

    n_ok = sum(r["status"] == "ok" for r in rows)
    lines = [
        f"# {title}",
        "",
        f"{len(rows)} run(s): {n_ok} ok, {len(rows) - n_ok} failed.",
        "",
        "| dataset | command | status | images before | images after | points before | "
        "points after | mean error before (px) | mean error after (px) | time (s) |",
        "|---|---|---|--:|--:|--:|--:|--:|--:|--:|",
    ]
    for r in rows:
        lines.append(
            "| "
            + " | ".join(
                cell(r[k])
                for k in (
                    "dataset",
                    "command",
                    "status",
                    "images_before",
                    "images_after",
                    "points_before",
                    "points_after",
                    "error_before_px",
                    "error_after_px",
                )
            )
            + f" | {_fmt(r['time_s'], 3)} |"
        )
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        lines += ["", "## Failed runs", ""]
        lines += [f"* `{r['dataset']}` {r['command']}: {r['error']}" for r in failed]
    lines += ["", "## Figures", ""]
    lines += [f"* {cmd}: {what}" for cmd, what in FIGURES.items()]
    return "\n".join(lines) + "\n"


def _write_atomic(path: Path, text: str | None = None, plot: Callable[[Path], None] | None = None):
    tmp = path.with_name(f".{path.name}.radsfm-tmp-{uuid.uuid4().hex[:8]}{path.suffix}")
    try:
        if plot is not None:
            plot(tmp)
        else:
            tmp.write_text(text or "")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def check_paths(root: Path, out: Path) -> None:
    if not root.exists():
        raise ModelError(f"ROOT {root} does not exist")
    if not root.is_dir():
        raise ModelError(f"ROOT {root} is not a folder")
    if out.exists() and not out.is_dir():
        raise ModelError(f"OUT {out} exists and is not a folder")
    r, o = root.resolve(), out.resolve()
    if same_path(root, out) or r in o.parents or o in r.parents:
        raise ModelError("OUT must be outside ROOT (and not contain it): radsfm never writes "
                         "among its input models")  # fmt: skip


def batch(
    root: str | Path,
    out: str | Path,
    config: Config | None = None,
    overwrite: bool = False,
    executor: Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> BatchResult:
    """Runs ``config.batch.commands`` on every model under ``root`` into ``out`` and writes the
    summary; returns every run's record (failed runs included, never raised). Raises
    ModelError/ConfigError on unusable ROOT / OUT / config, before running anything."""
    config = config or Config()
    config.check()
    root, out = Path(root), Path(out)
    check_paths(root, out)
    runs = plan_runs(root, out, list(config.batch.commands))
    if not runs:
        raise ModelError(f"no COLMAP model folder (cameras.bin or cameras.txt) under {root}")
    existing = [r["output"] for r in runs if Path(r["output"]).exists()]
    if existing and not overwrite:
        raise ModelError(
            f"{len(existing)} output folder(s) exist (e.g. {existing[0]}); pass --overwrite to "
            "replace them"
        )
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    own = executor is None
    if own:
        b = config.batch
        executor = make_executor(b.engine, b.address, b.workers)
    assert executor is not None
    try:
        records: list[dict[str, Any] | None] = [None] * len(runs)
        if progress:
            progress(0, len(runs))
        tasks = executor.map_unordered(
            run_one,
            runs,
            config=config,
            threads=executor.threads_per_task,
            overwrite=overwrite,
            command_line=list(sys.argv),
        )
        for done, (i, rec) in enumerate(tasks, start=1):
            records[i] = rec
            if progress:
                progress(done, len(runs))
        engine = executor.describe()
    finally:
        if own:
            executor.close()
    done_runs = [r for r in records if r is not None]
    timings = {"runs_s": time.perf_counter() - t0}
    rows = collect(done_runs)
    result = BatchResult(done_runs, rows, timings=timings)

    t1 = time.perf_counter()
    files = {"csv": out / "summary.csv", "md": out / "summary.md", "json": out / "batch.json"}
    _write_atomic(files["csv"], summary_csv(rows))
    _write_atomic(files["md"], summary_markdown(rows))
    if config.batch.plots:
        from radsfm.report import plots  # matplotlib: only when drawing

        files["png"] = out / "summary.png"
        _write_atomic(files["png"], plot=lambda p: plots.plot_batch_summary(p, rows))
    timings["summary_s"] = time.perf_counter() - t1
    timings["total_s"] = time.perf_counter() - t0
    seeds = {
        "retriangulate": config.retriangulate.seed,
        "localize": config.localize.seed,
        "known-rotation": config.known_rotation.seed,
        "refine": config.refine.seed,
    }
    stats = {
        "runs": len(done_runs),
        "ok": len(done_runs) - len(result.failed),
        "failed": len(result.failed),
        "models": len({r["input"] for r in runs}),
        "seeds": {c: seeds[c] for c in config.batch.commands},
        "engine": engine,
        "figures": FIGURES,
        "records": done_runs,
    }
    report = build_report(
        "batch", to_dict(config), None, stats, timings, extra={"root": str(root), "out": str(out)}
    )
    tmp_report = out / f".batch.json.radsfm-tmp-{uuid.uuid4().hex[:8]}"
    try:
        write_report(tmp_report, report)
        os.replace(tmp_report, files["json"])
    finally:
        tmp_report.unlink(missing_ok=True)
    result.files = {k: str(v) for k, v in files.items()}
    return result

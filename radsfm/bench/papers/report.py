"""The paper-reproduction report: a registry of sections and the writer of ``report.md``.

``SECTIONS`` is a list of :class:`Section` (key, title, ``run(ctx) -> SectionResult``); another
paper is added by appending one entry, e.g. ``SECTIONS.append(Section("paper002", "...",
paper002.section))``. ``run_papers`` runs the selected sections in order, writes
``OUT/report.md`` (markdown tables, plots from ``OUT/plots/``), ``OUT/report.json`` (the figures)
and returns the results; it never prints.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from radsfm.bench.papers import paper000, paper001, paper002
from radsfm.bench.papers.common import Context, SectionResult, jsonable, opencv_missing


@dataclass(frozen=True)
class Section:
    key: str  # e.g. "paper000" (``--only`` selects by key)
    title: str
    run: Callable[[Context], SectionResult]


SECTIONS: list[Section] = [
    Section(
        "paper000", "ITD vs IT on real chessboard pairs (paper 000 Tables 2-5)", paper000.section
    ),
    Section(
        "paper001",
        "checkerboard calibration with the rational models (paper 001 Tables 4-5)",
        paper001.section,
    ),
    Section(
        "paper002",
        "known-rotation L-infinity, radial vs pinhole (paper 002 Table 1)",
        paper002.section,
    ),
]


@dataclass
class PapersReport:
    out_dir: Path
    sections: list[SectionResult]
    markdown: str
    time_s: float
    warnings: list[str]


def _failed(section: Section, e: Exception) -> SectionResult:
    return SectionResult(
        key=section.key,
        title=section.title,
        skipped=[f"the section failed: {type(e).__name__}: {e}"],
    )


def to_markdown(results: Sequence[SectionResult], quick: bool, seed: int, warnings) -> str:
    from radsfm import __version__

    head = [
        "# radsfm: the papers' tables reproduced on real data",
        "",
        f"radsfm {__version__}, `radsfm bench papers{' --quick' if quick else ''}`, seed {seed}"
        f"{' (quick: fewer pairs / photos / samples)' if quick else ''}. Our figures are set "
        "beside the papers' (rows or columns marked *paper*); the papers' data (GoPro "
        "checkerboards) are not available, so the comparison is of trends, orderings and rates, "
        "not of absolute values.",
        "",
    ]
    head += [f"> {w}" for w in warnings] + ([""] if warnings else [])
    return "\n".join(head + [r.markdown() + "\n" for r in results])


def run_papers(
    out_dir: str | Path,
    quick: bool = False,
    seed: int = 0,
    only: Sequence[str] | None = None,
    data_root: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> PapersReport:
    """Runs the sections (all, or the keys in ``only``) and writes the report into ``out_dir``
    (created). ``progress(title)`` is called before each section."""
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    (out_dir / "plots").mkdir(parents=True, exist_ok=True)
    ctx = Context(out_dir=out_dir, quick=quick, seed=seed)
    if data_root is not None:
        ctx.data_root = Path(data_root)
    unknown = sorted(set(only or ()) - {s.key for s in SECTIONS})
    if unknown:
        raise ValueError(
            f"unknown section(s) {', '.join(unknown)}; known: {', '.join(s.key for s in SECTIONS)}"
        )
    warnings = []
    missing = opencv_missing()
    if missing:
        warnings.append(f"OpenCV is missing: the chessboard sections are skipped ({missing})")
    results = []
    for s in SECTIONS:
        if only and s.key not in only:
            continue
        if progress:
            progress(s.title)
        t = time.perf_counter()
        try:
            r = s.run(ctx)
        except Exception as e:  # one section's failure must not lose the others
            r = _failed(s, e)
        r.time_s = r.time_s or time.perf_counter() - t
        results.append(r)
    md = to_markdown(results, quick, seed, warnings)
    (out_dir / "report.md").write_text(md)
    total = time.perf_counter() - t0
    report: dict[str, Any] = {
        "command": " ".join(sys.argv),
        "quick": quick,
        "seed": seed,
        "time_s": total,
        "warnings": warnings,
        "sections": {
            r.key: {
                "title": r.title,
                "skipped": r.skipped,
                "time_s": r.time_s,
                "plots": r.plots,
                "figures": r.figures,
            }
            for r in results
        },
    }
    (out_dir / "report.json").write_text(json.dumps(jsonable(report), indent=2))
    return PapersReport(out_dir, results, md, total, warnings)

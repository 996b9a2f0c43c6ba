"""report.json: version, command line, resolved config, seed, timings and statistics."""

from __future__ import annotations

import json
import math
import platform
import sys
from pathlib import Path
from typing import Any

import radsfm


def _clean(obj: Any) -> Any:
    """JSON-safe: NaN/inf become null, numpy scalars become Python numbers."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, (str, bytes)):
        try:
            obj = obj.item()
        except (ValueError, TypeError):
            return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def build_report(
    command: str,
    config: dict[str, Any],
    seed: int | None,
    stats: dict[str, Any],
    timings: dict[str, float],
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    report: dict[str, Any] = {
        "radsfm_version": radsfm.__version__,
        "command": command,
        "command_line": list(sys.argv),
        "python": platform.python_version(),
        "config": config,
        "seed": seed,
        "timings_s": timings,
        "stats": stats,
    }
    if extra:
        report.update(extra)
    return _clean(report)


def write_report(path: Path, report: dict[str, Any]) -> None:
    path.write_text(json.dumps(_clean(report), indent=2, sort_keys=False, allow_nan=False) + "\n")

"""radsfm: refinement of COLMAP sparse models taken with wide-angle, fisheye and phone cameras."""

from __future__ import annotations


def _installed_version() -> str:
    """The version of the installed distribution (written once, in pyproject.toml). Every
    installer names the metadata folder ``radsfm-<version>.dist-info`` (PEP 427 / 660), so the
    first such folder on ``sys.path`` (importlib.metadata's search order) gives it without
    importing importlib.metadata (its email / zipfile imports cost a short command ~30-60 ms);
    that module only as the fallback."""
    import os
    import sys

    prefix, suffix = "radsfm-", ".dist-info"
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:  # a zip, a missing folder
            continue
        found = sorted(n for n in names if n.startswith(prefix) and n.endswith(suffix))
        if found:
            return found[0][len(prefix) : -len(suffix)]
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("radsfm")
    except PackageNotFoundError:  # pragma: no cover - a source tree without an install
        return "0+unknown"


def __getattr__(name: str) -> str:
    """``radsfm.__version__``, looked up on first use (report.json, ``--version``)."""
    if name == "__version__":
        v = _installed_version()
        globals()["__version__"] = v
        return v
    raise AttributeError(f"module 'radsfm' has no attribute {name!r}")

"""radsfm: refinement of COLMAP sparse models taken with wide-angle, fisheye and phone cameras."""

from __future__ import annotations

# The system zlib, loaded before anything can load pycolmap. pycolmap's extension links its own
# zlib statically and exports its symbols; a zlib user loaded after it (Pillow's PNG encoder, via
# the system libz) then mixes the two implementations and corrupts the heap ("corrupted size vs.
# prev_size" in ImagingZipEncode, found by the fresh-install CI run of `radsfm demo`: any PNG
# saved after `import pycolmap, radsfm._core`). Python's zlib module links the system libz, so
# importing it first makes every later user bind to that one.
import zlib  # noqa: F401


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

"""radsfm: refinement of COLMAP sparse models taken with wide-angle, fisheye and phone cameras."""

from __future__ import annotations

import sys as _sys

# The system zlib, loaded before anything can load pycolmap. pycolmap's extension links its own
# zlib statically and exports part of its symbols; a system libz loaded after it binds its
# internal calls to that copy, and every later compression (Python's zlib, Pillow's PNG encoder)
# mixes the two and corrupts the heap ("corrupted size vs. prev_size" in ImagingZipEncode, found by
# the fresh-install CI run of `radsfm demo`; `import pycolmap; zlib.compress(...)` aborts in a
# fresh venv). The system libz binds its symbols when it is loaded, so importing Python's zlib
# module first protects the whole process. A script that imported pycolmap before zlib (the
# order of sys.modules is the import order) is past help: ZLIB_INTERPOSED says so, radsfm then
# writes its PNGs without zlib (report.png) and warns once.
_loaded = list(_sys.modules)
ZLIB_INTERPOSED = "pycolmap._core" in _sys.modules and (
    "zlib" not in _sys.modules or _loaded.index("zlib") > _loaded.index("pycolmap._core")
)
del _loaded
import zlib  # noqa: E402, F401

if ZLIB_INTERPOSED:
    import warnings as _warnings

    _warnings.warn(
        "pycolmap was imported before radsfm (and before Python's zlib): pycolmap's extension "
        "exports its static zlib, which breaks zlib compression in this process (gzip, PNG "
        "encoders may corrupt memory). radsfm writes its PNGs uncompressed; import radsfm, or "
        "zlib, before pycolmap to avoid this.",
        RuntimeWarning,
        stacklevel=2,
    )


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

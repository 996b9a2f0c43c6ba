"""Where the shared real datasets are: one rule for every command, benchmark and test.

``data_root(explicit)``: the folder given (``--data DIR``), else the environment variable
``RADSFM_SHARED_DATA``, else ``../shared/data`` from the current folder, else ``../shared/data``
beside the source tree (an editable install). Absent folders are returned as they are: the caller
reports what it could not read (and a benchmark that could run nothing exits non-zero).
"""

from __future__ import annotations

import os
from pathlib import Path

ENV = "RADSFM_SHARED_DATA"


def data_root(explicit: str | Path | None = None) -> Path:
    if explicit:
        return Path(explicit)
    if os.environ.get(ENV):
        return Path(os.environ[ENV])
    here = Path("../shared/data")
    if here.is_dir():
        return here
    beside_source = Path(__file__).resolve().parents[2].parent / "shared" / "data"
    return beside_source if beside_source.is_dir() else here

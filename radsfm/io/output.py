"""OUTPUT folders written atomically: checked before the work, filled in a temporary folder
beside them, swapped into place with the interrupts held back; nothing else is ever left."""

from __future__ import annotations

import contextlib
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from radsfm.errors import ModelError


def same_path(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (b.exists() and a.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def check_utf8_path(path: Path, what: str) -> None:
    """COLMAP's readers and writers (and the core's) take UTF-8 paths; a path with other bytes
    (decoded by Python with surrogate escapes) gets a one-line error instead of a binding's
    argument dump."""
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        shown = os.fsencode(str(path)).decode("utf-8", "backslashreplace")  # its bytes, \xNN
        raise ModelError(
            f"{what} path {shown} is not valid UTF-8, which COLMAP's model files need: rename it"
        ) from None


def check_output(input_path: Path, output: Path, overwrite: bool) -> None:
    """OUTPUT can be written, checked before any work: not INPUT, not inside it or around it, a
    new folder (or an existing one with ``overwrite``), and a path whose first existing ancestor
    is a writable folder."""
    check_utf8_path(input_path, "INPUT")
    check_utf8_path(output, "OUTPUT")
    if same_path(input_path, output):
        raise ModelError("OUTPUT must differ from INPUT: radsfm never overwrites its input model")
    inp = input_path.resolve()
    out = output.resolve()
    if inp in out.parents:
        raise ModelError("OUTPUT must not be inside the INPUT model folder")
    if out in inp.parents:
        raise ModelError("OUTPUT must not contain the INPUT model folder")
    if out == Path.cwd().resolve() or output.name in ("", ".", ".."):
        raise ModelError(
            f"OUTPUT {output} must name a folder to create (not the current folder or its parent)"
        )
    if output.exists() and not overwrite:
        raise ModelError(f"OUTPUT {output} exists; pass --overwrite to replace it")
    if output.exists() and not output.is_dir():
        raise ModelError(f"OUTPUT {output} exists and is not a folder")
    ancestor = out.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ModelError(f"OUTPUT {output} cannot be created: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ModelError(f"OUTPUT {output} cannot be created: no permission to write in {ancestor}")


# The OUTPUT folders this process has renamed into place, complete (an interrupt that arrives
# later, e.g. during the swap or the final summary, must not be reported as "nothing written").
COMMITTED: list[Path] = []


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """SIGINT / SIGTERM held back while the block runs and delivered after it (their handlers
    are swapped for ones that only record the signal; Python runs handlers in the main thread,
    whichever thread the kernel picked): the swap of an old and a new OUTPUT is never
    interrupted half-way."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    saved: dict[Any, Any] = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        saved[sig] = signal.getsignal(sig)
        if callable(saved[sig]) or saved[sig] == signal.default_int_handler:
            signal.signal(sig, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)
        for signum in pending[:1]:
            handler = saved[signum]
            if callable(handler):
                handler(signum, None)


@contextlib.contextmanager
def atomic_output_dir(output: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Yields a temporary folder beside ``output``; on success it replaces ``output`` by rename.

    On any failure or interrupt (an exception out of the block, a failed rename) the temporary
    folder is removed and ``output`` is left as it was: the old OUTPUT or none, never a partial
    one, and nothing hidden beside it. With ``overwrite`` the old OUTPUT is moved aside, the new
    one renamed into place, and the old one removed, with SIGINT / SIGTERM held back meanwhile."""
    output = Path(output)
    parent = output.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = parent / f".{output.name}.radsfm-tmp-{uuid.uuid4().hex[:8]}"
        tmp.mkdir()
    except OSError as e:
        raise ModelError(f"cannot create OUTPUT {output}: {e.strerror or e}") from None
    try:
        yield tmp
        with _signals_deferred():
            _swap_into_place(tmp, output, parent, overwrite)
            COMMITTED.append(output)  # before a deferred signal is delivered
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _swap_into_place(tmp: Path, output: Path, parent: Path, overwrite: bool) -> None:
    if output.exists() or output.is_symlink():
        if not overwrite:
            raise ModelError(f"OUTPUT {output} appeared while running; not replaced")
        old = parent / f".{output.name}.radsfm-old-{uuid.uuid4().hex[:8]}"
        try:
            os.replace(output, old)
        except OSError as e:
            raise ModelError(f"cannot replace OUTPUT {output}: {e.strerror or e}") from None
        try:
            os.replace(tmp, output)
        except OSError as e:
            os.replace(old, output)  # put the old OUTPUT back
            raise ModelError(f"cannot write OUTPUT {output}: {e.strerror or e}") from None
        if old.is_symlink():  # OUTPUT was a symlink: rmtree refuses links (and would leave it)
            old.unlink()
        else:
            shutil.rmtree(old, ignore_errors=True)
    else:
        try:
            os.replace(tmp, output)
        except OSError as e:
            raise ModelError(f"cannot write OUTPUT {output}: {e.strerror or e}") from None

"""Plots drawn by a forked child process, off the command's critical path.

matplotlib costs a command ~0.6-0.9 s to import and ~0.2-0.5 s per plot, all of it Python holding
the GIL: on a small model that is most of the wall time, and on a large one it adds to the model's
write. ``run_command`` therefore forks a child at its start (``PlotProcess.start``): the child
imports matplotlib while the parent reads and solves, then draws the plots the parent sends it
(``draw``) while the parent writes the model, PLY and report. The parent waits for it
(``PlotProcess.finish``) before the output folder is renamed into place, so OUTPUT is complete when
the command returns.

Where a child cannot be used, plots are drawn in this process exactly as before (``draw`` with no
active process calls the function): no ``os.fork`` or not Linux (Windows; macOS, where a
fork after system frameworks are loaded is unsafe), other threads running in this
process (a fork copies only the calling thread, so a lock another thread holds could never be
released in the child: e.g. inside a dask worker), or ``RADSFM_PLOT_PROCESS=0``. A job the child
could not draw (it raised, or the child died) is drawn again here, so its exception surfaces as it
would have without the child.

Sharing: each job has a slot in a small shared-memory array (pending / taken by the child / taken
by the parent), claimed under a lock shared across the fork. The child draws in order; once the
parent has written everything else (``finish``), it claims the pending jobs from the end and draws
them too, when enough are left to repay its own matplotlib import (``SHARE_MIN_PENDING``). Many
per-image plots (``radsfm localize``) are then drawn on two cores.

Protocol: one pipe each way. Parent -> child: length-prefixed pickles of (function, args); EOF
ends the jobs. Child -> parent: one pickle with the seconds spent drawing and the indices of the
failed jobs. The child ends with ``os._exit`` (no atexit handlers, no flush of the parent's
buffers) and dies on SIGINT / SIGTERM like the parent; if the parent goes away, EOF ends it.
"""

from __future__ import annotations

import os
import pickle
import queue
import signal
import struct
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

_HEADER = struct.Struct("<Q")
_active: PlotProcess | None = None
MAX_SHARED_JOBS = 4096  # jobs beyond are drawn by the child only
SHARE = True  # the parent draws pending jobs too (see the module docstring)
SHARE_MIN_PENDING = 4  # the parent helps when this many are pending (or matplotlib is loaded)
_PENDING, _CHILD, _PARENT = 0, 1, 2
# Threads a fork may leave behind: rich's progress-bar refresh thread. The child never uses
# what it could hold (the console: the child's stdout and stderr go to /dev/null).
BENIGN_THREADS = ("_RefreshThread",)
CHILD_TIMEOUT_S = 60.0  # the parent waits at most this (+ JOB_TIMEOUT_S a job), then draws
JOB_TIMEOUT_S = 10.0


def _claim(slots, lock, k: int, who: int) -> bool:
    if k >= len(slots):
        return who == _CHILD
    with lock:
        if slots[k] != _PENDING:
            return False
        slots[k] = who
        return True


def _read_exact(fd: int, n: int) -> bytes | None:
    chunks, got = [], 0
    while got < n:
        b = os.read(fd, min(n - got, 1 << 20))
        if not b:
            return None
        chunks.append(b)
        got += len(b)
    return b"".join(chunks)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _receive(jobs_fd: int, inbox: queue.SimpleQueue) -> None:
    """The child's reader thread: every job into ``inbox`` as it arrives, then None at EOF. The
    pipe is drained at once, so the parent's writes never wait for a plot to be drawn."""
    try:
        while True:
            head = _read_exact(jobs_fd, _HEADER.size)
            body = None if head is None else _read_exact(jobs_fd, _HEADER.unpack(head)[0])
            if body is None:
                break
            inbox.put(body)
    finally:
        inbox.put(None)


def _child(jobs_fd: int, result_fd: int, slots, lock) -> None:
    """The child's whole life: import matplotlib, draw what arrives until EOF, report, exit."""
    status = 0
    try:
        import warnings

        sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (until os._exit)
        warnings.simplefilter("ignore")
        inbox: queue.SimpleQueue = queue.SimpleQueue()
        threading.Thread(target=_receive, args=(jobs_fd, inbox), daemon=True).start()
        from radsfm.report import plots

        plots._plt()
        drawn: list[int] = []
        seconds = 0.0
        index = 0
        while True:
            body = inbox.get()
            if body is None:
                break
            if _claim(slots, lock, index, _CHILD):
                t = time.perf_counter()
                try:
                    fn, args = pickle.loads(body)
                    fn(*args)
                    drawn.append(index)
                except Exception:  # drawn again by the parent, where the exception surfaces
                    pass
                seconds += time.perf_counter() - t
            index += 1
        _write_all(result_fd, pickle.dumps({"seconds": seconds, "drawn": drawn}))
    except BaseException:
        status = 1
    finally:
        os._exit(status)


class PlotProcess:
    """A forked plotting child (see the module docstring)."""

    def __init__(self, pid: int, jobs_fd: int, result_fd: int, slots, lock) -> None:
        self.pid = pid
        self._slots, self._lock = slots, lock
        self._jobs_fd: int | None = jobs_fd
        self._result_fd = result_fd
        self._sent: list[tuple[Callable[..., Any], tuple[Any, ...]]] = []
        self._finished = False
        self._inline: list[int] = []  # drawn here by send (the child was gone)

    @staticmethod
    def available() -> bool:
        return (
            hasattr(os, "fork")
            and sys.platform.startswith("linux")  # macOS: fork after its frameworks load is unsafe
            and os.environ.get("RADSFM_PLOT_PROCESS", "1") != "0"
            and all(
                t is threading.main_thread() or type(t).__name__ in BENIGN_THREADS
                for t in threading.enumerate()
            )
        )

    @classmethod
    def start(cls) -> PlotProcess | None:
        """Forks the child, or returns None where one cannot be used."""
        if not cls.available():
            return None
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        slots = ctx.RawArray("b", MAX_SHARED_JOBS)  # shared memory, zero = pending
        lock = ctx.Lock()
        jobs_r, jobs_w = os.pipe()
        result_r, result_w = os.pipe()
        # SIGINT / SIGTERM blocked across the fork: the child must never run the parent's
        # handlers (they raise, and an exception in the child would unwind through the
        # parent's stack in the child); it sets the default actions, then unblocks.
        stop = {signal.SIGINT, signal.SIGTERM}
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, stop)
        try:
            pid = os.fork()
        except OSError:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
            for fd in (jobs_r, jobs_w, result_r, result_w):
                os.close(fd)
            return None
        if pid == 0:  # the child: never returns
            try:
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
                os.close(jobs_w)
                os.close(result_r)
                _child(jobs_r, result_w, slots, lock)
            finally:
                os._exit(1)
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        os.close(jobs_r)
        os.close(result_w)
        return cls(pid, jobs_w, result_r, slots, lock)

    def send(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self._sent.append((fn, args))
        if self._jobs_fd is None:
            self._inline.append(len(self._sent) - 1)
            fn(*args)
            return
        try:
            body = pickle.dumps((fn, args), protocol=pickle.HIGHEST_PROTOCOL)
            _write_all(self._jobs_fd, _HEADER.pack(len(body)) + body)
        except (OSError, pickle.PicklingError, TypeError, AttributeError):
            self._close_jobs()  # the child is gone or the job cannot travel: draw it here
            self._inline.append(len(self._sent) - 1)
            fn(*args)

    def _close_jobs(self) -> None:
        if self._jobs_fd is not None:
            os.close(self._jobs_fd)
            self._jobs_fd = None

    def ready(self) -> None:
        """Nothing to wait for: the child imports matplotlib."""

    def finish(self) -> dict[str, Any]:
        """Ends the jobs, waits for the child, draws here what it could not; returns
        {"plots_s": drawing time, "plots_wait_s": the parent's wait} (the report's timings)."""
        self._finished = True
        alive = self._jobs_fd is not None
        self._close_jobs()
        t = time.perf_counter()
        mine = self._share() if alive else []
        shared = time.perf_counter() - t
        raw = self._read_result(CHILD_TIMEOUT_S + JOB_TIMEOUT_S * len(self._sent))
        wait = time.perf_counter() - t
        try:
            res = pickle.loads(raw) if raw else None
        except Exception:
            res = None
        seconds = float(res["seconds"]) if res is not None else 0.0
        done = set(res["drawn"] if res is not None else ()) | set(mine) | set(self._inline)
        t = time.perf_counter()
        for k, (fn, args) in enumerate(self._sent):  # what the child could not draw
            if k not in done:
                fn(*args)
        here = time.perf_counter() - t
        return {
            "plots_s": seconds + shared + here,  # drawing, in both processes
            "plots_wait_s": wait + here,  # what the plots added to the command's wall time
        }

    def _read_result(self, timeout: float) -> bytes:
        """The child's report; b"" if it died or did not answer within ``timeout`` seconds (then
        it is killed, and the parent draws what it did not report)."""
        import select

        raw = b""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            ready = select.select([self._result_fd], [], [], max(left, 0.0))[0] if left > 0 else []
            if not ready:
                raw = b""
                try:
                    os.kill(self.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                break
            b = os.read(self._result_fd, 1 << 16)
            if not b:
                break
            raw += b
        os.close(self._result_fd)
        os.waitpid(self.pid, 0)
        return raw

    def _share(self) -> list[int]:
        """Draws pending jobs from the end while the child works from the start (see the
        module docstring); returns the indices drawn here."""
        n = min(len(self._sent), MAX_SHARED_JOBS)
        pending = sum(self._slots[k] == _PENDING for k in range(n))
        if not SHARE or (pending < SHARE_MIN_PENDING and "matplotlib.pyplot" not in sys.modules):
            return []
        mine = []
        for k in range(n - 1, -1, -1):
            if not _claim(self._slots, self._lock, k, _PARENT):
                break  # the child has reached the jobs from here down
            fn, args = self._sent[k]
            fn(*args)
            mine.append(k)
        return mine

    def abandon(self) -> None:
        """On an error: the child ends at EOF without drawing anything more."""
        if self._finished:
            return
        self._finished = True
        self._close_jobs()
        try:
            os.kill(self.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            os.close(self._result_fd)
        except OSError:
            pass
        try:
            os.waitpid(self.pid, 0)
        except ChildProcessError:
            pass


_prestarted: PlotProcess | None = None


def prestart() -> None:
    """Forks the plotting child now, before the caller's own imports (the ``radsfm`` entry
    point calls this first for a command that will draw): matplotlib's import in the child then
    overlaps the interpreter's start-up too. The next ``plots_off_critical_path`` takes it; one
    that draws nothing ends it; if none comes, it ends at this process's exit (EOF)."""
    global _prestarted
    if _prestarted is None:
        _prestarted = PlotProcess.start()


def draw(fn: Callable[..., Any], *args: Any) -> None:
    """Draws ``fn(*args)`` (a module-level plotting function and picklable arguments) in the
    active plot process, or here and now when there is none."""
    if _active is None:
        fn(*args)
    else:
        _active.send(fn, args)


class _InProcess:
    """The fallback: plots drawn here (``draw`` calls them), matplotlib imported meanwhile on a
    background thread."""

    def __init__(self) -> None:
        from radsfm.report.plots import preload_in_background

        self._thread = preload_in_background()

    def ready(self) -> None:
        self._thread.join()

    def finish(self) -> dict[str, Any]:
        return {}


@contextmanager
def plots_off_critical_path(enabled: bool) -> Iterator[PlotProcess | _InProcess | None]:
    """While active, ``draw`` sends plots to a forked child started here; where one cannot be
    used, a background thread imports matplotlib and ``draw`` draws in this process. The caller
    calls ``finish()`` (timings for the report) on what is yielded before its output is complete;
    on an exception the child is abandoned. Yields None when ``enabled`` is false."""
    global _active, _prestarted
    early, _prestarted = _prestarted, None
    if early is not None and not enabled:
        early.abandon()
    proc = (early or PlotProcess.start()) if enabled else None
    handle: PlotProcess | _InProcess | None = proc
    if enabled and proc is None:
        handle = _InProcess()
    previous, _active = _active, proc
    try:
        yield handle
    except BaseException:
        if proc is not None:
            proc.abandon()
        raise
    finally:
        _active = previous

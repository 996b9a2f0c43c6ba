"""Where independent tasks run: this process, local worker processes, or a Dask cluster.

One interface for the batch runs and for large single models::

    with make_executor("dask", "tcp://host:8786") as ex:      # or ("local", workers=4)
        for result in ex.map(fn, items, config=cfg):            # in the order of ``items``
            ...

``fn(item, **shared)`` must be a module-level function (it is pickled by reference) and its
arguments and result picklable: numpy arrays, dataclasses of them, configs, pycolmap cameras and
poses. ``shared`` keyword arguments are sent once per worker (Dask: scattered with broadcast), the
items one per task. Results never depend on where a task runs: every random choice in radsfm is
seeded per track / per image, not per thread or worker.

Engines:

* ``local`` with ``workers == 1``: in this process, one task after the other (the C++ core still
  uses its threads), or on a thread pool of this process (``ThreadExecutor``, for per-image work
  whose C++ calls release the GIL);
* ``local`` with ``workers == N > 1`` (0: one per core): a ``ProcessPoolExecutor`` of spawned
  processes;
* ``dask``: the workers of a running Dask scheduler (``address``, e.g. ``tcp://host:8786``), or,
  without an address, a ``distributed.LocalCluster`` of ``workers`` processes (0: one per core)
  started for the run and closed after it. Dask (the ``distributed`` package, pure Python) is
  imported only here; without it the error names ``pip install radsfm[distributed]``.
"""

from __future__ import annotations

import contextlib
import functools
import os
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from radsfm.errors import ConfigError, EngineError

ENGINES = ("local", "dask")
INSTALL_HINT = "pip install radsfm[distributed]"
CONNECT_TIMEOUT = "10s"  # to reach a Dask scheduler at --address


def cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class Executor:
    """Base: ``map`` (results in input order) and ``map_unordered`` ((index, result) as they
    complete). ``workers`` is the number of task slots, ``threads_per_task`` the C++ threads a
    task should use so that the slots do not oversubscribe the cores (0: all cores)."""

    name = "local"
    workers = 1
    threads_per_task = 0
    address = ""

    def map(self, fn: Callable[..., Any], items: Iterable[Any], **shared: Any) -> Iterator[Any]:
        results: dict[int, Any] = {}
        items = list(items)
        nxt = 0
        for i, r in self.map_unordered(fn, items, **shared):
            results[i] = r
            while nxt in results:
                yield results.pop(nxt)
                nxt += 1

    def map_unordered(
        self, fn: Callable[..., Any], items: Iterable[Any], **shared: Any
    ) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        return {
            "engine": self.name,
            "address": self.address or None,
            "workers": self.workers,
            "threads_per_task": self.threads_per_task,
        }

    def close(self) -> None:
        pass

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InProcessExecutor(Executor):
    """Tasks run here, one after the other."""

    def map_unordered(self, fn, items, **shared):
        for i, item in enumerate(items):
            yield i, fn(item, **shared)


class ThreadExecutor(Executor):
    """Tasks on a pool of ``threads`` threads of this process (0: one per core); for tasks whose
    work is in C++ calls that release the GIL."""

    def __init__(self, threads: int = 0):
        self.workers = threads or cpu_count()
        self.threads_per_task = 1

    def map_unordered(self, fn, items, **shared):
        from concurrent.futures import ThreadPoolExecutor

        items = list(items)
        call = functools.partial(fn, **shared) if shared else fn
        with ThreadPoolExecutor(max_workers=max(1, min(self.workers, len(items) or 1))) as pool:
            yield from enumerate(pool.map(call, items))

    def describe(self) -> dict[str, Any]:
        return super().describe() | {"engine": "local", "threads": self.workers}


class ProcessExecutor(Executor):
    """A pool of spawned local processes (spawn: safe beside the C++ and progress-bar threads)."""

    def __init__(self, workers: int):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.workers = workers
        self.threads_per_task = max(1, cpu_count() // workers)
        self._pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))

    def map_unordered(self, fn, items, **shared):
        from concurrent.futures import as_completed

        call = functools.partial(fn, **shared) if shared else fn
        futures = {self._pool.submit(call, item): i for i, item in enumerate(items)}
        try:
            for f in as_completed(futures):
                yield futures[f], f.result()
        finally:
            for f in futures:
                f.cancel()

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor(Executor):
    """The workers of a Dask scheduler at ``address``, or of a LocalCluster started here."""

    name = "dask"

    def __init__(self, address: str, workers: int):
        try:
            import distributed
        except ImportError:
            raise EngineError(
                f"--engine dask needs Dask's distributed package: {INSTALL_HINT}"
            ) from None
        import logging

        self._cluster = None
        if address:
            try:
                self._client = distributed.Client(
                    address, timeout=CONNECT_TIMEOUT, set_as_default=False
                )
            except (OSError, ValueError, TypeError) as e:
                msg = str(e).splitlines()[0] if str(e) else type(e).__name__
                raise EngineError(
                    f"cannot connect to the Dask scheduler at {address}: {msg}"
                ) from None
            try:
                info = self._client.scheduler_info(n_workers=-1)  # every worker (newer Dask)
            except TypeError:
                info = self._client.scheduler_info()
            slots = sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values())
            if slots == 0:
                self._client.close()
                raise EngineError(f"the Dask scheduler at {address} has no workers")
            self.workers, self.threads_per_task, self.address = slots, 0, address
        else:
            n = workers or cpu_count()
            self._cluster = distributed.LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",
                silence_logs=logging.ERROR,
            )
            self._client = distributed.Client(self._cluster, set_as_default=False)
            self.workers, self.threads_per_task = n, max(1, cpu_count() // n)
            self.address = ""

    def map_unordered(self, fn, items, **shared):
        import distributed

        client = self._client
        items = list(items)
        if not items:
            return
        # Data goes straight to the workers (not through the task graph); shared data once each.
        kw = {k: client.scatter(v, broadcast=True, hash=False) for k, v in shared.items()}
        data = client.scatter(items, hash=False)
        futures = client.map(fn, data, pure=False, **kw)
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for f in distributed.as_completed(futures, loop=client.loop):
                yield index[f.key], f.result()
        finally:
            client.cancel(futures + data + list(kw.values()))

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d["local_cluster"] = self._cluster is not None
        return d

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def check_engine(engine: str, address: str, workers: int, where: str) -> None:
    """ConfigError naming ``where``.engine / .address / .workers when they are invalid."""
    if engine not in ENGINES:
        raise ConfigError(f"{where}.engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if address and engine != "dask":
        raise ConfigError(f"{where}.address is for engine dask (got engine {engine!r})")
    if address and "://" not in address and ":" not in address:
        raise ConfigError(
            f"{where}.address must be a Dask scheduler address like tcp://host:8786, "
            f"got {address!r}"
        )
    if not isinstance(workers, int) or workers < 0:
        raise ConfigError(f"{where}.workers must be >= 0 (0: one per core)")


def make_executor(engine: str = "local", address: str = "", workers: int = 1) -> Executor:
    """The executor of ``engine`` (see the module docstring); use it as a context manager."""
    check_engine(engine, address, workers, "engine")
    if engine == "dask":
        return DaskExecutor(address, workers)
    n = workers or cpu_count()
    return InProcessExecutor() if n == 1 else ProcessExecutor(n)


@contextlib.contextmanager
def command_executor(
    engine: str, address: str, workers: int, threads: int = 0, in_process: str = "serial"
) -> Iterator[tuple[Executor | None, float]]:
    """The executor of one command's config (``engine``, ``address``, ``workers``) and the seconds
    it took to start: ``make_executor`` when the config distributes, else this process:
    ``in_process = "serial"`` gives None (the caller runs its own multi-threaded C++ loop),
    ``"threads"`` a ``ThreadExecutor`` of ``threads``. Closed on exit."""
    if not distributes(engine, workers):
        yield (ThreadExecutor(threads) if in_process == "threads" else None), 0.0
        return
    t = time.perf_counter()
    with make_executor(engine, address, workers) as ex:
        yield ex, time.perf_counter() - t


def distributes(engine: str, workers: int) -> bool:
    """Whether a single command (retriangulate, localize) leaves this process: engine dask, or
    engine local with workers > 1 (workers 0 or 1 keep the in-process, multi-threaded path)."""
    return engine == "dask" or workers > 1

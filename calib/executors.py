"""``map`` adapters: one ``executor.map(fn, items) -> list`` interface for every backend.

The same adapters parallelise the walkers of an emcee ensemble (``calib.sampling``
splits each batch of walkers into chunks and maps the log-posterior over them) and
studies that run many independent calibrations.

* :class:`SerialExecutor` -- in-process ``map`` (the reference).
* :class:`PoolExecutor` -- a ``multiprocessing`` pool (owned or borrowed).
* :class:`LazyPoolExecutor` -- an owned ``spawn`` pool started at its first parallel map,
  workers ignoring SIGINT (the command line's ``--workers``).
* :class:`FuturesExecutor` -- any ``concurrent.futures.Executor`` (threads or processes).
* :class:`DaskExecutor` -- a Dask ``distributed.Client``: ``client.map`` + ``gather``.

Every adapter also has ``imap_unordered(fn, items)``: an iterator of ``(index, result)``
pairs in completion order, for long studies that report (and save) each result as it
finishes instead of waiting for the slowest item.

:func:`as_executor` adapts whatever the user passes (``None``, one of the above, a pool,
a futures executor, a Dask client, or any object with ``map``). Results always come back
as a list in the order of ``items``; ``fn`` and the items must be picklable for process
and Dask backends (``LogPosterior`` is). Dask is imported lazily (extra ``isocal[dask]``).
"""

from __future__ import annotations

import abc
import concurrent.futures as cf
import multiprocessing
import multiprocessing.pool
import os

from sim.errors import ParameterError

__all__ = [
    "Executor",
    "SerialExecutor",
    "PoolExecutor",
    "LazyPoolExecutor",
    "worker_count",
    "FuturesExecutor",
    "DaskExecutor",
    "as_executor",
]


class Executor(abc.ABC):
    """A ``map`` that returns a list in input order; a context manager that closes what
    it owns (never what it borrowed)."""

    #: number of parallel workers (used to chunk batches of walkers)
    n_workers: int = 1

    @abc.abstractmethod
    def map(self, fn, items) -> list:
        """``[fn(x) for x in items]``, possibly in parallel, in input order."""

    def imap_unordered(self, fn, items):
        """Yield ``(i, fn(items[i]))`` as each finishes (completion order; every ``i``
        once). This default waits for the whole ``map``; backends that can report
        earlier override it. An exception of ``fn`` is raised when its result is due."""
        yield from enumerate(self.map(fn, items))

    def close(self) -> None:
        """Release owned resources (no-op for borrowed pools/clients)."""
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __getstate__(self):
        raise TypeError(f"{type(self).__name__} holds live workers and cannot be pickled")


class SerialExecutor(Executor):
    """In-process, sequential ``map``."""

    n_workers = 1

    def map(self, fn, items) -> list:
        return [fn(x) for x in items]

    def imap_unordered(self, fn, items):
        for i, x in enumerate(items):
            yield i, fn(x)

    def __getstate__(self):
        return {}


class PoolExecutor(Executor):
    """A ``multiprocessing`` pool.

    Args:
        pool: an existing ``multiprocessing.pool.Pool`` (borrowed: not closed here), or
            ``None`` to create one with ``processes`` workers (owned).
        processes: number of worker processes of an owned pool (default ``os.cpu_count()``).
        context: start method of an owned pool (``"spawn"`` default: safe with threads,
            numba and HDF5).
    """

    def __init__(self, pool=None, processes: int | None = None, context: str = "spawn"):
        if pool is not None and not isinstance(pool, multiprocessing.pool.Pool):
            raise ParameterError("pool", "a multiprocessing.pool.Pool or None",
                                 type(pool).__name__)
        self._owned = pool is None
        if pool is None:
            processes = int(processes or os.cpu_count() or 1)
            if processes < 1:
                raise ParameterError("processes", "at least 1 worker process", processes)
            pool = multiprocessing.get_context(context).Pool(processes)
        self.pool = pool
        self.n_workers = int(getattr(pool, "_processes", processes or 1))

    def map(self, fn, items) -> list:
        return list(self.pool.map(fn, list(items)))

    def imap_unordered(self, fn, items):
        # chunksize 1: each item is reported as soon as it is done
        yield from self.pool.imap_unordered(_Indexed(fn), enumerate(items), chunksize=1)

    def close(self) -> None:
        if self._owned:
            self.pool.close()
            self.pool.join()


def _ignore_sigint() -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def worker_count(n, name: str = "workers") -> int:
    """``n`` worker processes (None: ``os.cpu_count()``), checked: an integer >= 1."""
    if n is None:
        return int(os.cpu_count() or 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError(name, "an integer >= 1 (worker processes)", n)
    return n


class LazyPoolExecutor(Executor):
    """A ``spawn`` process pool of ``processes`` workers started at its first use (a run
    that never maps two items in parallel pays no process start-up), whose workers
    ignore SIGINT: Ctrl-C reaches the parent only, which reports once and calls
    :meth:`terminate`. Each worker runs one BLAS / OpenMP / numba thread
    (:attr:`THREAD_ENV`, unless the user set them). Owned: closed by :meth:`close`."""

    def __init__(self, processes: int | None = None):
        self.n_workers = worker_count(processes, "processes")
        self.pool = None

    #: thread-pool sizes of the worker processes (unless set by the user): one process
    #: per core already, so a multi-threaded BLAS / numba in each would oversubscribe
    #: the cores (measured on 2 cores under load: a 655,360 x 18 Gram product costs 2 s
    #: of CPU with OpenBLAS's threads spinning, 0.05 s with one thread)
    THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                  "NUMBA_NUM_THREADS")

    def _pool(self):
        if self.pool is None:
            set_here = [k for k in self.THREAD_ENV if k not in os.environ]
            for k in set_here:  # inherited by the spawned workers only
                os.environ[k] = "1"
            try:
                self.pool = multiprocessing.get_context("spawn").Pool(
                    self.n_workers, initializer=_ignore_sigint)
            finally:
                for k in set_here:
                    del os.environ[k]
        return self.pool

    def map(self, fn, items) -> list:
        items = list(items)
        if self.n_workers == 1 or len(items) < 2:
            return [fn(x) for x in items]
        return list(self._pool().map(fn, items, chunksize=1))

    def imap_unordered(self, fn, items):
        items = list(items)
        if self.n_workers == 1 or len(items) < 2:
            yield from ((i, fn(x)) for i, x in enumerate(items))
            return
        yield from self._pool().imap_unordered(_Indexed(fn), enumerate(items), chunksize=1)

    def warm(self, fn, arg=None) -> None:
        """Start the workers now and run ``fn(arg)`` once per worker in the background
        (imports, numba compilation), so that they are ready when the first parallel
        map comes; its result and errors are ignored. No-op with one worker."""
        if self.n_workers > 1:
            self._pool().map_async(fn, [arg] * self.n_workers, chunksize=1)

    def terminate(self) -> None:
        """Stop the workers at once (after an interrupt)."""
        if self.pool is not None:
            self.pool.terminate()
            self.pool.join()
            self.pool = None

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
            self.pool.join()
            self.pool = None


class FuturesExecutor(Executor):
    """A ``concurrent.futures`` executor.

    Args:
        executor: an existing ``concurrent.futures.Executor`` (borrowed), or ``None`` to
            create one (owned) of ``kind`` ``"process"`` or ``"thread"``.
        max_workers: workers of an owned executor.
    """

    def __init__(self, executor=None, kind: str = "process", max_workers: int | None = None):
        if executor is not None and not isinstance(executor, cf.Executor):
            raise ParameterError("executor", "a concurrent.futures.Executor or None",
                                 type(executor).__name__)
        self._owned = executor is None
        if executor is None:
            if kind == "process":
                executor = cf.ProcessPoolExecutor(
                    max_workers, mp_context=multiprocessing.get_context("spawn"))
            elif kind == "thread":
                executor = cf.ThreadPoolExecutor(max_workers)
            else:
                raise ParameterError("kind", "'process' or 'thread'", kind)
        self.executor = executor
        self.n_workers = int(getattr(executor, "_max_workers", max_workers or 1) or 1)

    def map(self, fn, items) -> list:
        return list(self.executor.map(fn, list(items)))

    def imap_unordered(self, fn, items):
        index = {self.executor.submit(fn, x): i for i, x in enumerate(items)}
        try:
            for fut in cf.as_completed(index):
                yield index[fut], fut.result()
        finally:  # a caller that stops early (or an error) leaves no queued work behind
            for fut in index:
                fut.cancel()

    def close(self) -> None:
        if self._owned:
            self.executor.shutdown(wait=True)


class DaskExecutor(Executor):
    """A Dask ``distributed.Client``: ``client.map(fn, items, pure=False)`` then
    ``client.gather`` (tasks are not de-duplicated, so stochastic ``fn`` stay correct).

    Args:
        client: a connected ``distributed.Client`` (borrowed, never closed here).
    """

    def __init__(self, client):
        if not (hasattr(client, "map") and hasattr(client, "gather")):
            raise ParameterError("client", "a dask distributed.Client (with map and gather)",
                                 type(client).__name__)
        self.client = client
        try:
            n = len(client.scheduler_info().get("workers", {}))
        except Exception:  # noqa: BLE001 - a remote scheduler may not answer; 1 is safe
            n = 1
        self.n_workers = max(1, n)

    def map(self, fn, items) -> list:
        items = list(items)
        if not items:
            return []
        futures = self.client.map(fn, items, pure=False)
        return list(self.client.gather(futures))

    def imap_unordered(self, fn, items):
        from distributed import as_completed

        items = list(items)
        if not items:
            return
        futures = self.client.map(fn, items, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}  # pure=False: unique keys
        try:
            for fut in as_completed(futures):
                yield index[fut.key], fut.result()
        finally:
            self.client.cancel(futures)


class _Indexed:
    """Picklable ``(i, x) -> (i, fn(x))``: tags pool results with their item's index."""

    def __init__(self, fn):
        self.fn = fn

    def __call__(self, pair):
        i, x = pair
        return i, self.fn(x)


class _MapAdapter(Executor):
    """Any object with a ``map(fn, iterable)`` method (borrowed)."""

    def __init__(self, obj):
        self.obj = obj
        self.n_workers = int(getattr(obj, "n_workers", getattr(obj, "_processes", 1)) or 1)

    def map(self, fn, items) -> list:
        return list(self.obj.map(fn, list(items)))


def as_executor(obj=None) -> Executor:
    """Adapt ``obj`` to an :class:`Executor`.

    ``None`` -> serial; an :class:`Executor` -> itself; a ``multiprocessing`` pool ->
    :class:`PoolExecutor`; a ``concurrent.futures.Executor`` -> :class:`FuturesExecutor`;
    a Dask ``Client`` (has ``gather`` and ``submit``) -> :class:`DaskExecutor`; any other
    object with ``map`` -> a thin adapter. Adapted objects are borrowed (not closed).
    """
    if obj is None:
        return SerialExecutor()
    if isinstance(obj, Executor):
        return obj
    if isinstance(obj, multiprocessing.pool.Pool):
        return PoolExecutor(obj)
    if isinstance(obj, cf.Executor):
        return FuturesExecutor(obj)
    if hasattr(obj, "gather") and hasattr(obj, "submit") and hasattr(obj, "map"):
        return DaskExecutor(obj)
    if callable(getattr(obj, "map", None)):
        return _MapAdapter(obj)
    raise ParameterError("executor", "None, a calib.executors.Executor, a multiprocessing "
                         "Pool, a concurrent.futures executor, a dask Client or an object "
                         "with map(fn, items)", type(obj).__name__)

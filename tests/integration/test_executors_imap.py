"""``Executor.imap_unordered``: every backend yields each item's result exactly once,
tagged with its index, as soon as it finishes (a long study saves each cell then)."""

import multiprocessing
import time

import pytest

from calib.executors import FuturesExecutor, PoolExecutor, SerialExecutor, as_executor


class Delay:
    """Picklable: sleep ``x`` seconds, return ``x * 10`` (or raise on a negative ``x``)."""

    def __call__(self, x):
        if x < 0:
            raise ValueError(f"negative delay {x}")
        time.sleep(x)
        return x * 10


#: one slow item first: with two workers the fast ones must overtake it
ITEMS = [1.5, 0.0, 0.01, 0.02]


def _check_unordered(ex, slow_last=True):
    got = list(ex.imap_unordered(Delay(), ITEMS))
    assert sorted(i for i, _ in got) == list(range(len(ITEMS)))  # each index once
    assert {i: r for i, r in got} == dict(enumerate(SerialExecutor().map(Delay(), ITEMS)))
    # a fast item is reported before the slow one (index 0) is done
    assert got[0][0] != 0
    if slow_last:  # pools hand out one item at a time: all fast items overtake it
        assert got[-1][0] == 0


def test_serial_imap_is_lazy_and_in_order():
    calls = []

    def fn(x):
        calls.append(x)
        return x + 1

    it = SerialExecutor().imap_unordered(fn, [1, 2, 3])
    assert next(it) == (0, 2) and calls == [1]  # nothing computed ahead of the consumer
    assert list(it) == [(1, 3), (2, 4)]


def test_thread_executor_yields_in_completion_order():
    with FuturesExecutor(kind="thread", max_workers=2) as ex:
        _check_unordered(ex)


def test_process_pool_yields_in_completion_order():
    with PoolExecutor(processes=2) as ex:
        _check_unordered(ex)
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:  # a borrowed pool, adapted
        _check_unordered(as_executor(pool))


def test_errors_surface_from_the_iterator():
    for ex in (SerialExecutor(), FuturesExecutor(kind="thread", max_workers=2)):
        with ex, pytest.raises(ValueError, match="negative delay"):
            list(ex.imap_unordered(Delay(), [0.0, -1.0]))


def test_map_adapter_falls_back_to_map():
    class Mapper:
        def map(self, fn, items):
            return [fn(x) for x in items]

    assert list(as_executor(Mapper()).imap_unordered(Delay(), [0.0, 0.01])) == \
        [(0, 0.0), (1, 0.1)]


def test_dask_client_yields_in_completion_order():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        # Dask may queue a fast item behind the slow one on the same worker
        _check_unordered(as_executor(client), slow_last=False)
        assert list(as_executor(client).imap_unordered(Delay(), [])) == []

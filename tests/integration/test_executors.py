"""Executor adapters: every backend gives the serial results, in order, for the sampler's
walker chunks and for independent calibrations mapped over seeds."""

import concurrent.futures as cf
import multiprocessing

import numpy as np
import pytest

from calib.executors import (
    DaskExecutor,
    FuturesExecutor,
    PoolExecutor,
    SerialExecutor,
    as_executor,
)
from calib.likelihood import GaussianLinearLikelihood
from calib.posterior import LogPosterior
from calib.sampling import find_map, sample
from calib.space import ParameterSpace
from sim.effects.base import Prior
from sim.errors import ParameterError

SIG = 0.3


def _log_post(seed=1):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 15)
    X = np.c_[np.ones_like(t), t]
    y = X @ np.array([1.0, 2.0]) + SIG * rng.standard_normal(t.size)
    sp = ParameterSpace([("b0", Prior("normal", (0.0, 10.0))),
                         ("b1", Prior("normal", (0.0, 10.0)))])
    return LogPosterior(sp, GaussianLinearLikelihood(X, y, SIG))


class Calibrate:
    """One independent calibration of a study: data seed -> posterior mean of b1."""

    def __call__(self, seed):
        res = sample(_log_post(seed), n_walkers=8, n_ensembles=1, n_steps=150, seed=seed,
                     n_starts=2)
        return float(res.get_chain(discard=50)[..., 1].mean())


def _closed_form_b1(seed):
    lik = _log_post(seed).likelihood
    prec = lik.X.T @ lik.X / SIG**2 + np.eye(2) / 100.0
    return float(np.linalg.solve(prec, lik.X.T @ lik.y / SIG**2)[1])


KW = dict(n_walkers=8, n_ensembles=2, n_steps=40, seed=5, init="prior")


def _chain(executor, n_chunks=None):
    lp = _log_post()
    res = sample(lp, executor=executor, n_chunks=n_chunks, **KW)
    return res.get_chain(discard=0), res.counts.n_evals


def test_thread_and_process_executors_match_serial():
    ref, n_ref = _chain(SerialExecutor())
    with FuturesExecutor(kind="thread", max_workers=2) as ex:
        got, n = _chain(ex, n_chunks=3)
    assert np.array_equal(got, ref) and n == n_ref  # counts gathered from chunks
    with cf.ThreadPoolExecutor(2) as tp:  # borrowed executor, adapted
        assert np.array_equal(_chain(tp)[0], ref)
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        ex = as_executor(pool)
        assert isinstance(ex, PoolExecutor) and ex.n_workers == 2
        assert np.array_equal(_chain(ex)[0], ref)
        studies = ex.map(Calibrate(), [1, 2])
    assert studies == SerialExecutor().map(Calibrate(), [1, 2])
    # each independent calibration recovers its own data set's posterior mean of the
    # slope (posterior sd ~0.27; ~100 effective draws -> MC error ~0.03)
    assert np.allclose(studies, [_closed_form_b1(s) for s in (1, 2)], atol=0.12)


def test_find_map_starts_over_an_executor_match_serial():
    lp = _log_post()
    a = find_map(lp, rng=3, n_starts=4)
    with FuturesExecutor(kind="thread", max_workers=2) as ex:
        b = find_map(lp, rng=3, n_starts=4, executor=ex)
    assert np.array_equal(a.theta, b.theta) and np.array_equal(a.starts, b.starts)


def test_dask_client_matches_serial():
    distributed = pytest.importorskip("distributed")
    ref, _ = _chain(None)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        ex = as_executor(client)
        assert isinstance(ex, DaskExecutor) and ex.n_workers == 2
        assert np.array_equal(_chain(ex)[0], ref)
        assert ex.map(Calibrate(), [4, 5]) == [Calibrate()(4), Calibrate()(5)]


def test_as_executor_rejects_objects_without_map():
    with pytest.raises(ParameterError, match="executor"):
        as_executor(42)
    with pytest.raises(ParameterError, match="pool"):
        sample(_log_post(), executor=SerialExecutor(), pool=SerialExecutor(), **KW)

"""Log-posterior evaluation of :func:`calib.sampling.sample` over an executor (private):
chunks of walkers mapped over ``calib.executors``, counts accumulated in the main
process, and the choice of one in-process call when a batch is too cheap to ship."""

from __future__ import annotations

import math

import numpy as np

__all__: list[str] = []

#: a lock-step batch faster than this (s) in-process is not split over the executor
_MIN_CHUNK_S = 0.01


class _EvalChunk:
    def __init__(self, log_post):
        self.log_post = log_post

    def __call__(self, theta):
        return self.log_post.evaluate(theta)


class _EmceeLogProb:
    """emcee ``vectorize=True`` callable: chunk walkers over the executor, count in the
    main process, return per-walker (log_prob, loglik) pairs (or bare log_probs)."""

    def __init__(self, log_post, executor, n_chunks, blobs):
        self.log_post, self.executor, self.blobs = log_post, executor, blobs
        self.n_chunks = max(1, int(n_chunks))
        self.fn = _EvalChunk(log_post)

    def __call__(self, p):
        chunks = [c for c in np.array_split(np.asarray(p), self.n_chunks) if len(c)]
        res = self.executor.map(self.fn, chunks)
        lp = np.concatenate([r[0] for r in res])
        for r in res:
            self.log_post.counts.add(r[2])
        if not self.blobs:
            return lp
        ll = np.concatenate([r[1] for r in res])
        return list(zip(lp, ll, strict=True))


class _BatchEval:
    """Lock-step engine evaluator: (n, n_free) -> (log_prob (n,), loglik (n, n_obs)).
    One direct call when serial; else ``n_chunks`` chunks mapped over the executor.
    Counts are accumulated in the main process."""

    def __init__(self, log_post, executor, n_chunks):
        self.log_post, self.executor, self.n_chunks = log_post, executor, int(n_chunks)
        self.fn = _EvalChunk(log_post)

    def __call__(self, p):
        if self.n_chunks == 1:
            lp, ll, c = self.log_post.evaluate(p)
            self.log_post.counts.add(c)
            return lp, ll
        chunks = [c for c in np.array_split(p, self.n_chunks) if len(c)]
        res = self.executor.map(self.fn, chunks)
        for r in res:
            self.log_post.counts.add(r[2])
        return (np.concatenate([r[0] for r in res]),
                np.concatenate([r[1] for r in res]))


def _cheaper_chunking(lp, n_chunks, walkers, repeats=3) -> int:
    """1 or ``n_chunks``: 1 when one in-process evaluation of a lock-step batch (every
    ensemble's half-ensemble; best of ``repeats``, uncounted) takes less than
    ``_MIN_CHUNK_S``: then pickling the posterior to the workers and back costs more
    than the model (and a fresh pool's first task costs seconds). Changes the speed
    only, never the numbers."""
    import time
    h = walkers[0].coords.shape[0] // 2
    batch = np.concatenate([w.coords[:h] for w in walkers])
    t_one = math.inf
    for _ in range(int(repeats)):
        t0 = time.perf_counter()
        lp.evaluate(batch)
        t_one = min(t_one, time.perf_counter() - t0)
    return 1 if t_one < _MIN_CHUNK_S else int(n_chunks)

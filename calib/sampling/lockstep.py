"""Lock-step engine of :func:`calib.sampling.sample` (private).

emcee's red-blue moves (``RedBlueMove.propose``: stretch, DE, DE-snooker, walk, ...)
replayed for ``n_ensembles`` independent ensembles with each ensemble's own legacy
``RandomState`` (the same draws in the same order as ``emcee.EnsembleSampler``, so the
chains equal emcee's bit for bit), but with the proposals of ALL ensembles of one
half-step evaluated in ONE vectorised log-posterior call, and the emcee backends written
once per block instead of once per step.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterable

import emcee
import numpy as np

from ..outputs import ensure_room
from .indep import IndependenceT

__all__: list[str] = []


def _fast_moves(moves):
    """(moves, cumulative weights) normalised exactly as ``emcee.EnsembleSampler`` does,
    or None when a move is not a plain red-blue move (those run through emcee itself)."""
    if moves is None:
        ms, w = [emcee.moves.StretchMove()], [1.0]
    elif isinstance(moves, Iterable):
        try:
            ms, w = zip(*moves, strict=True)
        except TypeError:
            ms, w = list(moves), np.ones(len(moves))
    else:
        ms, w = [moves], [1.0]
    for m in ms:
        if isinstance(m, IndependenceT):  # the engine runs it with each ensemble's own q
            continue
        if not (isinstance(m, emcee.moves.RedBlueMove)
                and type(m).propose is emcee.moves.RedBlueMove.propose):
            return None
    w = np.atleast_1d(w).astype(float)
    w /= np.sum(w)
    cdf = w.cumsum()
    cdf /= cdf[-1]
    return list(ms), cdf


class _Walkers:
    """State of one ensemble in the lock-step engine (coords, log_prob, loglik, RNG, and
    the ensemble's own :class:`IndependenceT` proposal ``indep`` when one is used)."""

    indep = None

    def __init__(self, coords, log_prob, loglik, random_state):
        self.coords = np.array(coords, dtype=float)
        self.log_prob = np.array(log_prob, dtype=float)
        self.loglik = None if loglik is None else np.array(loglik, dtype=float)
        self.rs = np.random.RandomState()
        self.rs.set_state(random_state)

    def snapshot(self):
        return (self.coords.copy(), self.log_prob.copy(),
                None if self.loglik is None else self.loglik.copy(), self.rs.get_state())

    def restore(self, snap):
        self.coords, self.log_prob, self.loglik = snap[:3]
        self.rs.set_state(snap[3])


def _lockstep(backends, walkers, starts, stop, evaluate, moves_cdf, store_blobs):
    """Advance ensemble e from ``starts[e]`` to ``stop`` steps (:func:`_run_block`) and
    write the block to the emcee backends."""
    _commit(backends, walkers, _run_block(walkers, starts, stop, evaluate, moves_cdf,
                                          store_blobs))


def _commit(backends, walkers, block):
    with _sigint_deferred():  # Ctrl-C: every ensemble's block written, or none
        for e, (k, x, lp, ll, acc) in enumerate(block):
            if k > 0:
                _append(backends[e], x, lp, ll, acc, walkers[e].rs.get_state())


def _run_block(walkers, starts, stop, evaluate, moves_cdf, store_blobs):
    """Advance ensemble e from ``starts[e]`` to ``stop`` steps with emcee's red-blue
    algorithm (``RedBlueMove.propose``, same random draws in the same order per ensemble,
    so the chains equal emcee's bit for bit) while evaluating the proposals of ALL
    ensembles of one half-step in ONE call of ``evaluate`` ((n, n_free) -> (log_prob (n,),
    loglik (n, n_obs))). Updates ``walkers`` in place; returns per ensemble
    (k, chain (k, nw, nd), log_prob (k, nw), loglik (k, nw, n_obs) or None, accepted (nw,))
    for :func:`_commit`."""
    moves, cdf = moves_cdf
    n_e = len(walkers)
    nw, nd = walkers[0].coords.shape
    starts = [min(int(s), stop) for s in starts]
    m0 = moves[0]
    if (len(moves) == 1 and type(m0) is emcee.moves.StretchMove and m0.nsplits == 2
            and len(set(starts)) == 1):
        return _stretch_block(walkers, stop - starts[0], evaluate, float(m0.a),
                              bool(m0.randomize_split), store_blobs)
    lo = min(starts)
    n_blk = stop - lo
    buf_x = [np.empty((stop - s, nw, nd)) for s in starts]
    buf_lp = [np.empty((stop - s, nw)) for s in starts]
    buf_ll = [np.empty((stop - s,) + w.loglik.shape) if store_blobs else None
              for s, w in zip(starts, walkers, strict=True)]
    acc_tot = [np.zeros(nw) for _ in range(n_e)]
    arange = np.arange(nw)
    for g in range(lo, lo + n_blk):
        active = [e for e in range(n_e) if g >= starts[e]]
        plan = {}
        for e in active:
            w = walkers[e]
            m = moves[int(cdf.searchsorted(w.rs.random_sample(), side="right"))]
            if isinstance(m, IndependenceT):  # all walkers in one "split", own q
                plan[e] = (w.indep, None, np.zeros(nw, dtype=bool), 1)
                continue
            m.setup(w.coords)
            inds = arange % m.nsplits
            if m.randomize_split:
                w.rs.shuffle(inds)
            plan[e] = (m, inds, np.zeros(nw, dtype=bool), m.nsplits)
        for split in range(max(plan[e][3] for e in active)):
            todo = [e for e in active if split < plan[e][3]]
            qs, fs, masks = [], [], []
            for e in todo:
                w, (m, inds, _, ns) = walkers[e], plan[e]
                if inds is None:  # MHMove.propose: q, factors from the same stream
                    S1 = np.ones(nw, dtype=bool)
                    q, f = m.get_proposal(w.coords, w.rs)
                else:
                    S1 = inds == split
                    sets = [w.coords[inds == j] for j in range(ns)]
                    q, f = m.get_proposal(sets[split], sets[:split] + sets[split + 1:],
                                          w.rs)
                qs.append(q)
                fs.append(f)
                masks.append(S1)
            lp_all, ll_all = evaluate(np.concatenate(qs))
            o = 0
            for e, q, f, S1 in zip(todo, qs, fs, masks, strict=True):
                w, acc = walkers[e], plan[e][2]
                k = q.shape[0]
                nlp = lp_all[o:o + k]
                u = w.rs.rand(k)
                if plan[e][1] is None:  # emcee's MHMove expression order
                    a = np.log(u) < nlp - w.log_prob[S1] + f
                else:
                    a = f + nlp - w.log_prob[S1] > np.log(u)
                acc[S1] = a
                m1 = S1 & acc
                w.coords[m1] = q[a]
                w.log_prob[m1] = nlp[a]
                if store_blobs:
                    w.loglik[m1] = ll_all[o:o + k][a]
                o += k
        for e in active:
            i = g - starts[e]
            w = walkers[e]
            buf_x[e][i] = w.coords
            buf_lp[e][i] = w.log_prob
            if store_blobs:
                buf_ll[e][i] = w.loglik
            acc_tot[e] += plan[e][2]
    return [(stop - starts[e], buf_x[e], buf_lp[e], buf_ll[e], acc_tot[e])
            for e in range(n_e)]


def _stretch_block(walkers, n, evaluate, a, randomize, store_blobs):
    """:func:`_run_block` for the default move (stretch, 2 splits, all ensembles at the
    same iteration): the same per-ensemble random draws in the same order as
    ``StretchMove`` + ``RedBlueMove.propose``, the array work done for all ensembles at
    once (shapes (n_ensembles, n_walkers / 2, n_free))."""
    n_e = len(walkers)
    nw, nd = walkers[0].coords.shape
    h = nw // 2
    X = np.stack([w.coords for w in walkers])
    LP = np.stack([w.log_prob for w in walkers])
    LL = np.stack([w.loglik for w in walkers]) if store_blobs else None
    rss = [w.rs for w in walkers]
    bx = np.empty((n_e, n, nw, nd))
    blp = np.empty((n_e, n, nw))
    bll = np.empty((n_e, n) + LL.shape[1:]) if store_blobs else None
    acc_tot = np.zeros((n_e, nw))
    base = np.arange(nw) % 2
    ar = np.arange(n_e)[:, None]
    idx = np.empty((n_e, 2, h), dtype=np.intp)
    zz = np.empty((n_e, h))
    rint = np.empty((n_e, h), dtype=np.intp)
    u = np.empty((n_e, h))
    for i in range(n):
        for e, rs in enumerate(rss):
            rs.random_sample()  # emcee's choice of the (only) move
            inds = base.copy()
            if randomize:
                rs.shuffle(inds)
            idx[e, 0] = np.flatnonzero(inds == 0)
            idx[e, 1] = np.flatnonzero(inds == 1)
        acc = np.zeros((n_e, nw), dtype=bool)
        for split in (0, 1):
            si, ci = idx[:, split], idx[:, 1 - split]
            for e, rs in enumerate(rss):
                zz[e] = ((a - 1.0) * rs.rand(h) + 1) ** 2.0 / a
                rint[e] = rs.randint(h, size=(h,))
            s_ = X[ar, si]
            c_ = X[ar, np.take_along_axis(ci, rint, axis=1)]
            q = c_ - (c_ - s_) * zz[..., None]
            f = (nd - 1.0) * np.log(zz)
            nlp, nll = evaluate(q.reshape(-1, nd))
            nlp = nlp.reshape(n_e, h)
            for e, rs in enumerate(rss):
                u[e] = rs.rand(h)
            ok = f + nlp - LP[ar, si] > np.log(u)
            r_, c2 = np.nonzero(ok)
            t_ = si[r_, c2]
            X[r_, t_] = q[r_, c2]
            LP[r_, t_] = nlp[r_, c2]
            if store_blobs:
                LL[r_, t_] = nll.reshape((n_e, h) + LL.shape[2:])[r_, c2]
            acc[r_, t_] = True
        bx[:, i] = X
        blp[:, i] = LP
        if store_blobs:
            bll[:, i] = LL
        acc_tot += acc
    for e, w in enumerate(walkers):
        w.coords, w.log_prob = X[e].copy(), LP[e].copy()
        if store_blobs:
            w.loglik = LL[e].copy()
    return [(n, bx[e], blp[e], None if bll is None else bll[e], acc_tot[e])
            for e in range(n_e)]


def _append(be, x, lp, ll, acc, rstate):
    """Write k steps (x (k, nw, nd), lp (k, nw), ll (k, nw, n_obs) or None) to an emcee
    backend, exactly as k calls of ``save_step`` would (memory: geometric growth)."""
    k = x.shape[0]
    it = int(be.iteration)
    blobs = None
    if ll is not None:
        blobs = np.empty(x.shape[1], dtype=np.dtype([("loglik", np.float64, ll.shape[2:])]))
    if isinstance(be, emcee.backends.HDFBackend):
        # room first: HDF5 crashes closing a file whose write failed (calib.outputs)
        ensure_room(be.filename, x.nbytes + lp.nbytes + (0 if ll is None else ll.nbytes)
                    + 8 * acc.size)
        be.grow(k, blobs)
        with be.open("a") as f:
            g = f[be.name]
            g["chain"][it:it + k] = x
            g["log_prob"][it:it + k] = lp
            if ll is not None:
                b = np.empty((k, x.shape[1]), dtype=g["blobs"].dtype)
                b["loglik"] = ll
                g["blobs"][it:it + k] = b
            g["accepted"][:] += acc
            for i, v in enumerate(rstate):
                g.attrs[f"random_state_{i}"] = v
            g.attrs["iteration"] = it + k
        return
    if len(be.chain) < it + k:
        be.grow(max(it + k, 2 * it) - it, blobs)
    be.chain[it:it + k] = x
    be.log_prob[it:it + k] = lp
    if ll is not None:
        be.blobs["loglik"][it:it + k] = ll
    be.accepted += acc
    be.random_state = rstate
    be.iteration = it + k


@contextlib.contextmanager
def _sigint_deferred():
    """Hold SIGINT while the block is written (main thread only), then raise the
    KeyboardInterrupt it asked for: the checkpoint holds whole blocks."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got = []
    old = signal.signal(signal.SIGINT, lambda *_: got.append(1))
    if old is None:  # a handler installed outside Python
        old = signal.default_int_handler
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if got:
        raise KeyboardInterrupt

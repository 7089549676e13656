"""MAP search and ensemble MCMC (emcee) with independent ensembles, adaptive length and
checkpoint/resume.

Design (see also ``calib.diagnostics``):

* ``n_ensembles`` *independent* emcee ensembles of ``n_walkers`` each run in lock-step.
  Walkers of one ensemble are coupled by the stretch move, so they are not independent
  chains (arviz #2156); R-hat is computed across ensembles.
* Length: every ``check_every`` steps the integrated autocorrelation time tau (max over
  ensembles and parameters) is estimated on the window the result will keep, i.e. after
  a burn-in of ``burn_tau`` times the tau of the previous check (at most half the chain).
  The run stops when that burn-in is >= ``burn_tau`` tau, the kept chain is
  ``min_tau_multiple`` tau long, tau changed by less than ``tau_rtol`` since the last
  check and R-hat across ensembles < ``rhat_max``; or at ``max_steps`` (not converged).
  ``calib.diagnostics.check`` then sees exactly the tau the rule used.
  With ``n_steps`` the length is fixed instead.
* Randomness: ``seed`` (int, Generator or None) is adapted in ONE place
  (:func:`_seed_root`) to a ``SeedSequence``: child 0 drives initialisation (MAP starts,
  balls), child 1 + e seeds the legacy ``RandomState`` of ensemble e that emcee needs.
* Engine: for emcee's red-blue moves (stretch — the default —, DE, DE-snooker, walk,
  any ``RedBlueMove`` that does not override ``propose``) the ensembles are advanced by a
  lock-step loop (:func:`_lockstep`) that replays ``RedBlueMove.propose`` with each
  ensemble's own random stream (same draws, same order: the chains equal emcee's bit for
  bit) but evaluates the proposals of ALL ensembles of a half-step in ONE vectorised
  log-posterior call and writes the backends once per ``check_every`` block. It also runs
  :class:`IndependenceT` (``moves="t-mixture"``; ``calib.sampling.indep``: independence
  Metropolis with a t proposal fitted per ensemble, tau ~3 instead of the stretch move's
  ~10 n_free). Other moves run through ``emcee.EnsembleSampler`` itself.
* Checkpoints: with ``backend_path`` every block of ``check_every`` steps of every
  ensemble is written to one HDF5 file (``emcee.backends.HDFBackend``, group
  ``ensemble_<e>``), including emcee's random state (a run killed inside a block loses
  that block only). Calling :func:`sample` again with the same file resumes each ensemble from its
  last stored step with its stored random state; checks happen at the same iterations,
  so an interrupted + resumed run equals the uninterrupted run bit for bit.
* Parallelism: each batch of walkers (all ensembles' half-ensembles) is split into
  ``n_chunks`` chunks mapped over the executor (``calib.executors``), so results do not
  depend on it; with one chunk (serial default) the log posterior is called directly.

Layout (one responsibility per module; every name is importable from here):
``calib.sampling.start`` (seeds and streams, MAP, balls, ``init``),
``calib.sampling.evaluate`` (log-posterior batches over the executor),
``calib.sampling.convergence`` (tau, burn-in window, stopping rule),
``calib.sampling.backend`` (HDF5 checkpoint attributes, resume check),
``calib.sampling.lockstep`` (the engine); this module: :func:`sample` and :class:`SamplingResult`.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field

import emcee
import numpy as np

from sim.errors import ParameterError

from ..executors import as_executor
from ..posterior import EvalCounts, LogPosterior
from ..reparam import TransformedPosterior
from ..space import ParameterSpace
from .backend import _CONFIG_ATTR as _CONFIG_ATTR
from .backend import _COUNTS_ATTR, _HISTORY_ATTR, _open_checkpoint, _write_attrs
from .backend import _read_attrs as _read_attrs
from .convergence import _converged, _nanmax, _tau, _window
from .convergence import _integrated_time as _integrated_time
from .convergence import _model_chain as _model_chain
from .evaluate import _MIN_CHUNK_S as _MIN_CHUNK_S
from .evaluate import _BatchEval, _cheaper_chunking, _EmceeLogProb
from .evaluate import _EvalChunk as _EvalChunk
from .indep import IndependenceT, laplace_t, t_mixture

# ``x as x``: names that moved to the split-off modules and that other code (tests,
# benchmarks) imports from ``calib.sampling``, re-exported.
from .lockstep import _commit, _fast_moves, _lockstep, _run_block, _Walkers
from .start import _BIG as _BIG
from .start import _SERIAL_MAP_S as _SERIAL_MAP_S
from .start import (
    MapResult,
    SamplingError,
    _initial_positions,
    _seed_root,
    _streams,
    find_map,
    initial_ball,
)
from .start import _Optimise as _Optimise

__all__ = ["IndependenceT", "SamplingError", "MapResult", "SamplingResult", "find_map",
           "indep_template", "initial_ball", "laplace_t", "sample", "t_mixture"]


# --------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------
@dataclass
class SamplingResult:
    """Chains of ``n_ensembles`` independent ensembles (emcee backends) and run metadata.

    Attributes:
        names, units: free parameter names and SI units (columns of the chain).
        backends: one emcee backend per ensemble (in memory or HDF5 groups).
        burn: steps discarded as burn-in by default in the getters.
        n_steps: steps per walker stored (all ensembles).
        converged: the stopping rule was met (False: stopped at max_steps / n_steps).
        tau: (n_ensembles, n_free) autocorrelation times (steps) at the last check.
        tau_history: [(iteration, tau_max)] at every check.
        counts: :class:`calib.posterior.EvalCounts` over the whole run (incl. resumed).
        transform: the sampling coordinates (None: theta itself); the getters undo it.
        rhat: (n_free,) R-hat across ensembles on the kept window when the stopping rule
            computed it at the final check (converged runs), else None.
        seed_entropy: the root SeedSequence entropy; re-running with it reproduces the run.
        map: the :class:`MapResult` used for initialisation (None otherwise).
        backend_path: the HDF5 checkpoint file or None.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    backends: list
    burn: int
    n_steps: int
    converged: bool
    tau: np.ndarray
    tau_history: list = field(default_factory=list)
    counts: EvalCounts = field(default_factory=EvalCounts)
    seed_entropy: int | None = None
    map: MapResult | None = None
    backend_path: str | None = None
    has_blobs: bool = True
    transform: object = None
    rhat: object = None

    @property
    def n_ensembles(self) -> int:
        return len(self.backends)

    @property
    def n_walkers(self) -> int:
        return int(self.backends[0].shape[0])

    def _d(self, discard):
        return self.burn if discard is None else int(discard)

    def get_chain(self, discard: int | None = None, thin: int = 1) -> np.ndarray:
        """(n_ensembles, n_draws, n_walkers, n_free) after discarding ``discard`` (default
        ``burn``) steps and keeping every ``thin``-th, in the model's coordinates
        (``names``; a sampling ``transform`` is undone)."""
        x = np.stack([b.get_chain(discard=self._d(discard), thin=thin)
                      for b in self.backends])
        return x if self.transform is None else self.transform.to_model(x)[0]

    def get_log_prob(self, discard: int | None = None, thin: int = 1) -> np.ndarray:
        """(n_ensembles, n_draws, n_walkers) log posterior density of the stored states
        in the model's coordinates (the sampling transform's log-Jacobian removed)."""
        lp = np.stack([b.get_log_prob(discard=self._d(discard), thin=thin)
                       for b in self.backends])
        if self.transform is None:
            return lp
        z = np.stack([b.get_chain(discard=self._d(discard), thin=thin)
                      for b in self.backends])
        return lp - self.transform.to_model(z)[1]

    def get_loglik(self, discard: int | None = None, thin: int = 1) -> np.ndarray | None:
        """(n_ensembles, n_draws, n_walkers, n_obs) pointwise log-likelihood blobs."""
        if not self.has_blobs:
            return None
        return np.stack([b.get_blobs(discard=self._d(discard), thin=thin)["loglik"]
                         for b in self.backends])

    def flat_samples(self, discard: int | None = None, thin: int = 1) -> np.ndarray:
        """(n_samples, n_free) all kept states of all walkers and ensembles."""
        return self.get_chain(discard, thin).reshape(-1, len(self.names))

    @property
    def acceptance_fraction(self) -> np.ndarray:
        """(n_ensembles, n_walkers) fraction of accepted proposals over the whole run."""
        return np.stack([b.accepted / float(b.iteration) for b in self.backends])


# --------------------------------------------------------------------------------------
# The sampler
# --------------------------------------------------------------------------------------
def sample(log_post: LogPosterior, space: ParameterSpace | None = None, *,
           n_walkers: int | None = None, n_ensembles: int = 4, n_steps: int | None = None,
           min_tau_multiple: float = 50.0, check_every: int = 100, max_steps: int = 20000,
           burn: int | None = None, burn_tau: float = 3.0, tau_rtol: float = 0.05,
           rhat_max: float | None = 1.01, init="map", ball_scale: float = 1e-3,
           n_starts: int = 8, backend_path: str | os.PathLike | None = None, seed=None,
           executor=None, pool=None, n_chunks: int | None = None, moves=None,
           store_blobs: bool = True, progress: bool = False,
           transform=None) -> SamplingResult:
    """Sample the posterior with ``n_ensembles`` independent emcee ensembles.

    Args:
        log_post: the :class:`LogPosterior` (picklable for process/Dask executors).
        space: its parameter space (default ``log_post.space``).
        n_walkers: walkers per ensemble (default max(32, 4 n_free), even, >= 2 n_free).
        n_ensembles: independent ensembles (>= 2 for a meaningful R-hat).
        n_steps: fixed number of steps (disables the adaptive stopping rule).
        min_tau_multiple: required kept length in units of tau (adaptive rule).
        check_every: steps between convergence checks (and checkpoints of counters).
        max_steps: hard cap on steps per walker (adaptive rule).
        burn: burn-in steps; default ``ceil(burn_tau * tau)`` (capped at half the chain).
        burn_tau: burn-in in units of tau when ``burn`` is None.
        tau_rtol: required relative stability of tau between checks.
        rhat_max: R-hat (across ensembles) threshold of the stopping rule (None: off).
        init: ``"map"`` (tight ball of relative size ``ball_scale`` times each prior's
            standard deviation around the multi-start MAP), ``"prior"`` (independent
            prior draws: over-dispersed, best for R-hat), or an array
            (n_ensembles, n_walkers, n_free) of start positions.
        ball_scale: ball size for ``init="map"`` relative to the prior standard deviation.
        n_starts: MAP starts.
        backend_path: HDF5 checkpoint file; an existing compatible file is resumed.
        seed: int, Generator or None (recorded as ``seed_entropy``).
        executor, pool: anything :func:`calib.executors.as_executor` takes (``pool`` is an
            alias kept for emcee users).
        n_chunks: chunks per walker batch (default: the executor's worker count, or 1
            when the lock-step engine measures one in-process evaluation of a batch below
            ``_MIN_CHUNK_S`` = 10 ms: pickling and IPC would cost more than the model;
            same chains either way).
        moves: emcee moves (default stretch move), or ``"t-mixture"``
            (:func:`t_mixture`: :class:`IndependenceT` 0.8 + stretch 0.2). An
            :class:`IndependenceT` in the list gets one proposal per ensemble, fitted to the
            start positions and refitted at checks from the ensemble's stored chain
            (``calib.sampling.indep``); the kept window (burn-in) starts at or after the
            last refit, so the counted chain has a fixed kernel. The proposals are stored
            in the HDF5 file (exact resume).
        store_blobs: store pointwise log-likelihoods as blobs (memory: n_obs per state).
        progress: print one status line per check to stderr.
        transform: sampling coordinates (e.g. :class:`calib.reparam.PowerLawPivots`,
            ``to_model(z) -> (theta, log|J|)``, ``to_sampling(theta)``): the walkers move
            in z with the density of z (log-Jacobian added), so the posterior of theta is
            unchanged; ``init``, the stopping rule (tau, R-hat) and the result's getters
            are in theta. The HDF5 file stores z. None: sample theta itself.

    Returns:
        :class:`SamplingResult`.

    Raises:
        ParameterError: invalid settings; DatasetFormatError: incompatible checkpoint file;
        SamplingError: no valid initial walkers.
    """
    space = space or log_post.space
    nd = space.n_free
    if n_walkers is None:
        n_walkers = max(32, 4 * nd)
        n_walkers += n_walkers % 2
    n_walkers, n_ensembles = int(n_walkers), int(n_ensembles)
    # the stretch move alone needs >= n_free + 1 walkers to leave their span (2 n_free:
    # emcee's advice); with an independence move in the mix every walker is its own
    # irreducible chain, so walkers only buy draws per step: 4 (two per half) suffice
    w_min = 4 if indep_template(moves if not isinstance(moves, str) else None) is not None \
        or moves == "t-mixture" else 2 * nd
    if n_walkers < w_min or n_walkers % 2:
        raise ParameterError("n_walkers", f"an even number >= {w_min}"
                             + ("" if w_min == 4 else f" (2 n_free = {2 * nd})"), n_walkers)
    if n_ensembles < 1:
        raise ParameterError("n_ensembles", "at least 1 ensemble", n_ensembles)
    if int(check_every) < 1:
        raise ParameterError("check_every", "a positive number of steps", check_every)
    if n_steps is not None and int(n_steps) < 1:
        raise ParameterError("n_steps", "a positive number of steps or None", n_steps)
    if executor is not None and pool is not None:
        raise ParameterError("pool", "either executor or pool, not both")
    ex = as_executor(executor if executor is not None else pool)
    check_every = int(check_every)
    if isinstance(moves, str):
        if moves != "t-mixture":
            raise ParameterError("moves", "emcee moves or 't-mixture'", moves)
        moves = t_mixture()
    indep = indep_template(moves)
    if indep is not None:
        indep.check_every = check_every
    target = int(n_steps) if n_steps is not None else int(max_steps)

    cfg = {"n_walkers": n_walkers, "n_ensembles": n_ensembles, "names": list(space.names),
           "check_every": check_every, "store_blobs": bool(store_blobs),
           "n_obs": log_post.n_obs}
    if transform is not None:
        cfg["coordinates"] = transform.describe()
    if indep is not None:
        cfg["proposal"] = indep.describe()
    lp_z = log_post if transform is None else TransformedPosterior(log_post, transform)
    root = _seed_root(seed)
    counts0 = EvalCounts()
    history: list = []
    path = None if backend_path is None else os.fspath(backend_path)
    if path is not None:
        root, counts0, history = _open_checkpoint(path, cfg, seed, root)
    init_rng, rstates = _streams(root, n_ensembles)

    n_chunks_arg = n_chunks
    n_chunks = max(1, int(n_chunks or ex.n_workers))
    fast = _fast_moves(moves)
    if indep is not None and fast is None:
        raise ParameterError("moves", "IndependenceT mixed with emcee red-blue moves only "
                             "(the lock-step engine runs it)", moves)
    counts_start = EvalCounts(**vars(log_post.counts))
    backends, samplers = [], []
    for e in range(n_ensembles):
        be = (emcee.backends.HDFBackend(path, name=f"ensemble_{e}") if path is not None
              else emcee.backends.Backend())
        if fast is None:  # moves the lock-step engine does not know: emcee itself
            samplers.append(emcee.EnsembleSampler(
                n_walkers, nd, _EmceeLogProb(lp_z, ex, n_chunks, store_blobs),
                vectorize=True, moves=moves, backend=be,
                blobs_dtype=log_post.blobs_dtype if store_blobs else None))
            be = samplers[-1].backend
        elif not be.initialized:  # as emcee.EnsembleSampler does
            be.reset(n_walkers, nd)
        backends.append(be)

    map_res = None
    fresh = [e for e, be in enumerate(backends) if be.iteration == 0]
    if fresh:
        starts, map_res = _initial_positions(init, log_post, space, n_walkers, n_ensembles,
                                             ball_scale, n_starts, init_rng, ex)
        if transform is not None:
            starts = transform.to_sampling(starts)
    states = {}
    for e in fresh:
        lp, ll, _ = lp_z.evaluate(starts[e])
        if not np.all(np.isfinite(lp)):
            raise SamplingError(f"ensemble {e}: {np.sum(~np.isfinite(lp))} initial walkers "
                                f"have a non-finite log posterior", partial=starts[e])
        if indep is None and not emcee.ensemble.walkers_independent(starts[e]):
            raise ValueError("Initial state has a large condition number. Make sure that "
                             "your walkers are linearly independent for the best "
                             "performance")
        blobs = None
        if store_blobs:
            blobs = np.empty(n_walkers, dtype=log_post.blobs_dtype)
            blobs["loglik"] = ll
        states[e] = emcee.State(starts[e], log_prob=lp, blobs=blobs,
                                random_state=rstates[e])
    walkers = None
    if fast is not None:
        walkers = []
        for e in range(n_ensembles):
            st = states[e] if e in states else backends[e].get_last_sample()
            ll = st.blobs["loglik"] if store_blobs else None
            walkers.append(_Walkers(st.coords, st.log_prob, ll, st.random_state))
        if indep is not None:
            for e, w in enumerate(walkers):
                w.indep = _proposal_for(indep, e, path, states, starts if fresh else None)
        if n_chunks_arg is None and n_chunks > 1:
            n_chunks = _cheaper_chunking(lp_z, n_chunks, walkers)
        evaluate = _BatchEval(lp_z, ex, n_chunks)

    def advance(e, to):
        s = samplers[e]
        k = to - s.backend.iteration
        if k > 0:
            resumed = e not in states
            s.run_mcmc(states.pop(e, None), k, skip_initial_state_check=resumed,
                       progress=False)

    def check(cur, hist):
        """The convergence check at ``cur`` (reads the backends only: thread-safe)."""
        hist = [h for h in hist if h[0] < cur]
        b = _window(cur, hist, burn, burn_tau)
        # the kept window must not contain steps of an earlier proposal (fixed kernel)
        if walkers is not None and walkers[0].indep is not None:
            b = max([b] + [w.indep.floor(cur) for w in walkers])
        tau = np.array([_tau(be, b, transform) for be in backends])
        tmax = _nanmax(tau)
        conv = False
        if n_steps is None:
            conv = _converged(backends, cur, b, tmax, hist, min_tau_multiple,
                              burn is not None, burn_tau, tau_rtol, rhat_max, transform,
                              out=last)
        return hist, b, tau, tmax, conv

    tau, converged, b = np.full((n_ensembles, nd), np.nan), False, 0
    last: dict = {}  # R-hat of the final check's window, for calib.diagnostics.check
    cur = int(min(be.iteration for be in backends))
    pool_ = None
    try:
        while True:
            iters = {int(be.iteration) for be in backends}
            if indep is not None and len(iters) == 1 and cur > 0 and cur % check_every == 0:
                _refit(walkers, backends, cur, path)
            if len(iters) == 1 and cur > 0 and (cur % check_every == 0 or cur == target):
                nxt = min(target, (cur // check_every + 1) * check_every)
                counts_chk = EvalCounts(**vars(log_post.counts))
                block = None
                if fast is not None and cur < target:
                    # speculative: sample the next block on this thread while the check
                    # (FFTs, R-hat ranks: numpy releases the GIL) runs on the other core;
                    # the block is committed only if the check says "go on"
                    if pool_ is None:
                        from concurrent.futures import ThreadPoolExecutor
                        pool_ = ThreadPoolExecutor(1)
                    fut = pool_.submit(check, cur, history)
                    snap = [w.snapshot() for w in walkers]
                    block = _run_block(walkers, [cur] * n_ensembles, nxt, evaluate, fast,
                                       store_blobs)
                    history, b, tau, tmax, converged = fut.result()
                else:
                    history, b, tau, tmax, converged = check(cur, history)
                history.append((cur, tmax))
                if path is not None:
                    tot = EvalCounts(**vars(counts0))
                    tot.add(_diff(counts_chk, counts_start))
                    _write_attrs(path, **{_COUNTS_ATTR: {k: int(v)
                                                          for k, v in vars(tot).items()},
                                          _HISTORY_ATTR: history})
                if progress:
                    acc = np.mean([be.accepted / float(be.iteration) for be in backends])
                    print(f"[isocal] step {cur}: burn={b} tau_max={tmax:.1f} "
                          f"N/tau={(cur - b) / tmax:.1f} acceptance={acc:.2f} "
                          f"converged={converged}", file=sys.stderr)
                if converged or cur >= target:
                    if block is not None:  # undo the speculative block
                        for w, sn in zip(walkers, snap, strict=True):
                            w.restore(sn)
                        log_post.counts = counts_chk
                    break
                if block is not None:
                    _commit(backends, walkers, block)
                    cur = nxt
                    continue
            nxt = min(target, (cur // check_every + 1) * check_every)
            if fast is None:
                for e in range(n_ensembles):
                    advance(e, nxt)
            else:
                its = [int(be.iteration) for be in backends]
                if min(its) < nxt:
                    _lockstep(backends, walkers, its, nxt, evaluate, fast, store_blobs)
            cur = nxt
    finally:
        if pool_ is not None:
            pool_.shutdown()

    if n_steps is not None:
        converged = False
    burn_final = b
    counts = EvalCounts(**vars(counts0))
    counts.add(_diff(log_post.counts, counts_start))
    return SamplingResult(
        names=space.names, units=space.units, backends=backends,
        burn=burn_final, n_steps=cur, converged=converged, tau=tau, tau_history=history,
        counts=counts, seed_entropy=int(root.entropy), map=map_res, backend_path=path,
        has_blobs=bool(store_blobs), transform=transform,
        rhat=last.get("rhat") if converged else None)


def indep_template(moves):
    """The :class:`IndependenceT` of a moves argument (at most one), or None."""
    if moves is None or isinstance(moves, emcee.moves.Move):
        ms = [moves]
    else:
        ms = [m[0] if isinstance(m, tuple) else m for m in moves]
    found = [m for m in ms if isinstance(m, IndependenceT)]
    if len(found) > 1:
        raise ParameterError("moves", "at most one IndependenceT move", len(found))
    return found[0] if found else None


def _proposal_attr(e: int) -> str:
    return f"isocal_proposal_{e}"


def _proposal_for(template, e, path, states, starts):
    """Ensemble e's proposal: stored in the checkpoint (resume), else the template's
    fixed one, else fitted to the start positions of all ensembles (inflated: the starts
    are narrower than the posterior)."""
    m = template.clone()
    if path is not None and e not in states:
        st = _read_attrs(path, _proposal_attr(e))[0]
        if st is not None:
            m.load(st)
            return m
    if m.mean is None:
        if starts is None:
            raise SamplingError(f"ensemble {e}: the checkpoint holds no proposal to resume")
        # all ensembles' starts pooled: a few walkers cannot estimate a covariance; the
        # start is common anyway (each ensemble's own chain refits it from then on)
        m.fit(starts, fitted_at=0, inflate=template.init_inflate)
    if path is not None:
        _write_attrs(path, **{_proposal_attr(e): m.state()})
    return m


def _refit(walkers, backends, cur, path):
    """Refit each ensemble's proposal on its stored chain [cur / 2, cur) (walkers'
    coordinates) unless the checkpoint already holds the fit at ``cur``."""
    for e, w in enumerate(walkers):
        if w.indep.due(cur):
            w.indep.refit(backends[e].get_chain(discard=cur // 2), cur)
            if path is not None:  # also a "settled" decision: a resume must not redo it
                _write_attrs(path, **{_proposal_attr(e): w.indep.state()})


def _diff(a: EvalCounts, b: EvalCounts) -> EvalCounts:
    return EvalCounts(**{k: getattr(a, k) - getattr(b, k) for k in vars(a)})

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
  log-posterior call and writes the backends once per ``check_every`` block. Other moves
  run through ``emcee.EnsembleSampler`` itself.
* Checkpoints: with ``backend_path`` every block of ``check_every`` steps of every
  ensemble is written to one HDF5 file (``emcee.backends.HDFBackend``, group
  ``ensemble_<e>``), including emcee's random state (a run killed inside a block loses
  that block only). Calling :func:`sample` again with the same file resumes each ensemble from its
  last stored step with its stored random state; checks happen at the same iterations,
  so an interrupted + resumed run equals the uninterrupted run bit for bit.
* Parallelism: each batch of walkers (all ensembles' half-ensembles) is split into
  ``n_chunks`` chunks mapped over the executor (``calib.executors``), so results do not
  depend on it; with one chunk (serial default) the log posterior is called directly.
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass, field

import emcee
import h5py
import numpy as np
from scipy import optimize

from sim.errors import DatasetFormatError, IsocalError, ParameterError

from ._lockstep import _commit, _fast_moves, _lockstep, _run_block, _Walkers
from .executors import as_executor
from .posterior import EvalCounts, LogPosterior
from .reparam import TransformedPosterior
from .space import ParameterSpace

__all__ = ["SamplingError", "MapResult", "SamplingResult", "find_map", "initial_ball",
           "sample"]

_BIG = 1e300
#: MAP starts stay in-process when they would take less than this in total (s)
_SERIAL_MAP_S = 2.0
#: a lock-step batch faster than this (s) in-process is not split over the executor
_MIN_CHUNK_S = 0.01
_CONFIG_ATTR = "isocal_config"
_COUNTS_ATTR = "isocal_counts"
_HISTORY_ATTR = "isocal_tau_history"


class SamplingError(IsocalError, RuntimeError):
    """Sampling cannot start or continue (e.g. no finite initial walker); ``.partial``
    holds whatever was computed."""

    def __init__(self, message: str, partial: object = None):
        self.partial = partial
        super().__init__(message)


def _seed_root(seed) -> np.random.SeedSequence:
    """The one adapter of user randomness: int/None/SeedSequence/Generator -> SeedSequence."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, np.random.Generator):
        return np.random.SeedSequence(int(seed.integers(0, 2**63 - 1)))
    if seed is None or isinstance(seed, (int, np.integer)):
        return np.random.SeedSequence(None if seed is None else int(seed))
    raise ParameterError("seed", "an int, a numpy Generator, a SeedSequence or None", seed)


def _streams(root: np.random.SeedSequence, n_ensembles: int):
    kids = root.spawn(n_ensembles + 1)
    init = np.random.Generator(np.random.PCG64(kids[0]))
    states = [np.random.RandomState(np.random.MT19937(k)).get_state() for k in kids[1:]]
    return init, states


# --------------------------------------------------------------------------------------
# MAP
# --------------------------------------------------------------------------------------
@dataclass
class MapResult:
    """Best of a multi-start optimisation. theta (n_free,) SI; log_prob its log posterior;
    starts (n_starts, n_free) and values (n_starts,) the local optima found."""

    theta: np.ndarray
    log_prob: float
    starts: np.ndarray
    values: np.ndarray


class _NegLogPostZ:
    """-log p(theta(z) | y) in the unconstrained space (picklable; +BIG where -inf)."""

    def __init__(self, log_post: LogPosterior):
        self.log_post = log_post

    def __call__(self, z):
        theta = self.log_post.space.from_unconstrained(np.atleast_2d(z))
        lp = self.log_post.evaluate(theta)[0][0]
        return float(-lp) if np.isfinite(lp) else _BIG


class _Optimise:
    def __init__(self, log_post: LogPosterior):
        self.f = _NegLogPostZ(log_post)

    def __call__(self, z0):
        best = (np.asarray(z0, float), self.f(z0))
        for method in ("L-BFGS-B", "Nelder-Mead"):
            try:
                r = optimize.minimize(self.f, best[0], method=method,
                                      options={"maxiter": 2000})
            except (ValueError, FloatingPointError):
                continue
            if np.isfinite(r.fun) and r.fun <= best[1]:
                best = (np.asarray(r.x, float), float(r.fun))
            if r.success and best[1] < _BIG:
                break  # Nelder-Mead only rescues failed / wall-bound gradient runs
        return best


def find_map(log_post: LogPosterior, space: ParameterSpace | None = None, rng=None,
             n_starts: int = 8, executor=None) -> MapResult:
    """Maximum a posteriori point by multi-start optimisation from prior draws.

    Starts are the first ``n_starts`` of ``20 n_starts`` prior draws with a finite log
    posterior (invalid-region draws only fill up). Each start runs L-BFGS-B, and a
    Nelder-Mead rescue when L-BFGS-B fails, on z = to_unconstrained(theta), so bounds are
    respected and -inf regions are walls (+1e300). Starts are mapped over ``executor``
    (serial by default); with a parallel executor the first start runs in-process and
    the others are mapped only when they would take more than ``_SERIAL_MAP_S`` = 2 s
    serially (worker start-up costs seconds; the optima are the same either way).

    Args:
        log_post: the :class:`LogPosterior`.
        space: its parameter space (default ``log_post.space``).
        rng: seed / Generator for the prior draws.
        n_starts: number of starts (>= 1).
        executor: anything :func:`calib.executors.as_executor` accepts.

    Raises:
        SamplingError: no start reached a finite log posterior.
    """
    space = space or log_post.space
    if int(n_starts) < 1:
        raise ParameterError("n_starts", "at least 1 start", n_starts)
    rng = np.random.default_rng(rng)
    n_starts = int(n_starts)
    cand = space.sample_prior(20 * n_starts, rng)
    finite = np.isfinite(log_post.evaluate(cand)[0])
    pick = np.concatenate([np.flatnonzero(finite), np.flatnonzero(~finite)])[:n_starts]
    starts = space.to_unconstrained(cand[pick])
    ex = as_executor(executor)
    opt = _Optimise(log_post)
    if ex.n_workers > 1 and n_starts > 1:
        # a worker's first task pays its start-up (imports, numba compilation: seconds);
        # with a cheap model the whole search is faster in-process. Time the first
        # start here and map the others only if they are worth it (same optima).
        import time
        t0 = time.perf_counter()
        res = [opt(starts[0])]
        if (n_starts - 1) * (time.perf_counter() - t0) < _SERIAL_MAP_S:
            res += [opt(z0) for z0 in starts[1:]]
        else:
            res += ex.map(opt, list(starts[1:]))
    else:
        res = ex.map(opt, list(starts))
    z = np.array([r[0] for r in res])
    f = np.array([r[1] for r in res])
    if not np.any(f < _BIG):
        raise SamplingError("find_map: no start reached a finite log posterior",
                            partial=space.from_unconstrained(starts))
    i = int(np.argmin(f))
    thetas = space.from_unconstrained(z)
    return MapResult(theta=thetas[i], log_prob=-f[i], starts=thetas,
                     values=np.where(f < _BIG, -f, -np.inf))


def initial_ball(center, scale, n_walkers: int, rng=None, space: ParameterSpace | None = None,
                 log_post: LogPosterior | None = None, max_tries: int = 1000) -> np.ndarray:
    """A tight Gaussian ball of walkers around ``center``, all inside the support.

    Args:
        center: (n_free,) e.g. the MAP, SI.
        scale: standard deviation, scalar or (n_free,), SI units of each parameter.
        n_walkers: number of walkers.
        rng: seed / Generator.
        space: if given, draws outside the prior support are redrawn.
        log_post: if given, draws with a non-finite log posterior are redrawn.
        max_tries: redraw rounds before giving up.

    Returns:
        (n_walkers, n_free) positions.

    Raises:
        SamplingError: not enough valid walkers after ``max_tries`` rounds.
    """
    center = np.asarray(center, dtype=float).ravel()
    scale = np.broadcast_to(np.asarray(scale, dtype=float), center.shape)
    if not np.all(np.isfinite(scale) & (scale > 0)):
        raise ParameterError("scale", "finite ball standard deviations > 0", scale.tolist())
    rng = np.random.default_rng(rng)
    out = np.empty((int(n_walkers), center.size))
    todo = np.arange(int(n_walkers))
    for _ in range(int(max_tries)):
        out[todo] = center + scale * rng.standard_normal((todo.size, center.size))
        ok = np.ones(todo.size, bool)
        if space is not None:
            ok &= np.isfinite(space.log_prior(out[todo]))
        if log_post is not None and np.any(ok):
            ok[ok] = np.isfinite(log_post.evaluate(out[todo][ok])[0])
        todo = todo[~ok]
        if todo.size == 0:
            return out
    raise SamplingError(f"initial_ball: {todo.size} of {n_walkers} walkers outside the "
                        f"support after {max_tries} rounds; reduce scale", partial=out)


# --------------------------------------------------------------------------------------
# emcee glue
# --------------------------------------------------------------------------------------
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
def _model_chain(backend, discard: int, transform=None) -> np.ndarray:
    """A backend's chain after ``discard`` in the model's coordinates."""
    x = backend.get_chain(discard=discard)
    return x if transform is None else transform.to_model(x)[0]


def _tau(backend, discard: int, transform=None) -> np.ndarray:
    """(n_free,) integrated autocorrelation time (steps) of the chain after ``discard``
    (model coordinates: the parameters reported)."""
    x = _model_chain(backend, discard, transform)
    with np.errstate(invalid="ignore", divide="ignore"):  # frozen walkers: NaN, not a crash
        return _integrated_time(x, c=5.0)


def _integrated_time(x: np.ndarray, c: float = 5.0) -> np.ndarray:
    """``emcee.autocorr.integrated_time(x, c, tol=0, quiet=True)`` of x (n_steps,
    n_walkers, n_free) with one real FFT over all walkers and parameters instead of one
    complex FFT per walker and parameter (same estimator: walker-averaged normalised
    autocorrelation, Sokal's window c tau; emcee pads to 2 next_pow_two(n), any padding
    >= 2 n - 1 gives the same linear autocorrelation; ~2x faster at every check)."""
    from scipy import fft as sfft
    n_t = x.shape[0]
    n = sfft.next_fast_len(2 * n_t, real=True)  # any zero padding >= 2 n_t - 1 is exact
    y = np.ascontiguousarray(np.transpose(x - np.mean(x, axis=0), (1, 2, 0)))  # time last
    F = sfft.rfft(y, n=n, axis=-1)
    acf = sfft.irfft(F.real ** 2 + F.imag ** 2, n=n, axis=-1)[..., :n_t]
    acf /= acf[..., :1]
    taus = (2.0 * np.cumsum(np.mean(acf, axis=0), axis=-1) - 1.0).T  # (n_t, n_free)
    out = np.empty(x.shape[2])
    for d in range(x.shape[2]):
        m = np.arange(n_t) < c * taus[:, d]
        out[d] = taus[np.argmin(m) if np.any(m) else n_t - 1, d]
    return out


def _read_attrs(path, *keys):
    if not os.path.exists(path):
        return [None] * len(keys)
    with h5py.File(path, "r") as f:
        vals = [f.attrs.get(k) for k in keys]
    return [json.loads(v) if v is not None else None for v in vals]


def _write_attrs(path, **values):
    with h5py.File(path, "a") as f:
        for k, v in values.items():
            f.attrs[k] = json.dumps(v)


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
        moves: emcee moves (default stretch move).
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
    if n_walkers < 2 * nd or n_walkers % 2:
        raise ParameterError("n_walkers", f"an even number >= 2 n_free = {2 * nd}", n_walkers)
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
    target = int(n_steps) if n_steps is not None else int(max_steps)

    cfg = {"n_walkers": n_walkers, "n_ensembles": n_ensembles, "names": list(space.names),
           "check_every": check_every, "store_blobs": bool(store_blobs),
           "n_obs": log_post.n_obs}
    if transform is not None:
        cfg["coordinates"] = transform.describe()
    lp_z = log_post if transform is None else TransformedPosterior(log_post, transform)
    root = _seed_root(seed)
    counts0 = EvalCounts()
    history: list = []
    path = None if backend_path is None else os.fspath(backend_path)
    if path is not None:
        old, cnt, hist = _read_attrs(path, _CONFIG_ATTR, _COUNTS_ATTR, _HISTORY_ATTR)
        if old is not None:
            for k, v in cfg.items():
                if old.get(k) != v:
                    raise DatasetFormatError(path, f"{_CONFIG_ATTR}.{k}",
                                             f"{v!r} to resume this run", old.get(k))
            if seed is not None and int(old["seed_entropy"]) != int(root.entropy):
                raise ParameterError("seed", f"the seed of the run stored in {path} "
                                     f"(entropy {old['seed_entropy']}) or None")
            root = np.random.SeedSequence(int(old["seed_entropy"]))
            counts0 = EvalCounts(**cnt) if cnt else EvalCounts()
            history = [(int(h[0]), float(h[1])) for h in hist or []]
        else:
            _write_attrs(path, **{_CONFIG_ATTR: {**cfg, "seed_entropy": str(root.entropy)}})
    init_rng, rstates = _streams(root, n_ensembles)

    n_chunks_arg = n_chunks
    n_chunks = max(1, int(n_chunks or ex.n_workers))
    fast = _fast_moves(moves)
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
        if not emcee.ensemble.walkers_independent(starts[e]):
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


def _diff(a: EvalCounts, b: EvalCounts) -> EvalCounts:
    return EvalCounts(**{k: getattr(a, k) - getattr(b, k) for k in vars(a)})


def _nanmax(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.max(x[np.isfinite(x)])) if np.any(np.isfinite(x)) else float("nan")


def _window(cur, history, burn, burn_tau) -> int:
    """Burn-in (steps) for the check at ``cur``: the user's, else burn_tau x the tau of
    the previous check, capped at half the chain (the first check uses half)."""
    if burn is not None:
        return int(burn) if int(burn) < cur else cur // 2
    if history and math.isfinite(history[-1][1]):
        return int(min(cur // 2, math.ceil(burn_tau * history[-1][1])))
    return cur // 2


def _converged(backends, it, b, tmax, history, mult, user_burn, burn_tau, rtol,
               rhat_max, transform=None, out=None) -> bool:
    """The stopping rule; tau was measured on the window [b, it) the result will keep."""
    if not math.isfinite(tmax) or not history:
        return False
    if not user_burn and b < burn_tau * tmax:
        return False
    if it - b < mult * tmax:
        return False
    prev = history[-1][1]
    if not (math.isfinite(prev) and abs(tmax - prev) / tmax < rtol):
        return False
    if rhat_max is not None and len(backends) > 1:
        from .diagnostics import rhat_ensembles

        chain = np.stack([_model_chain(be, b, transform) for be in backends])
        rh = rhat_ensembles(chain)
        if out is not None:
            out["rhat"] = rh
        if not np.all(rh < rhat_max):
            return False
    return True


def _initial_positions(init, log_post, space, n_walkers, n_ensembles, ball_scale, n_starts,
                       rng, ex):
    nd = space.n_free
    if isinstance(init, str) and init == "map":
        m = find_map(log_post, space, rng, n_starts=n_starts, executor=ex)
        scale = ball_scale * np.array([p.std for p in space.priors])
        scale = np.where(scale > 0, scale, ball_scale * np.maximum(np.abs(m.theta), 1.0))
        return np.stack([initial_ball(m.theta, scale, n_walkers, rng, space, log_post)
                         for _ in range(n_ensembles)]), m
    if isinstance(init, str) and init == "prior":
        out = np.empty((n_ensembles, n_walkers, nd))
        for e in range(n_ensembles):
            pos = space.sample_prior(n_walkers, rng)
            for _ in range(1000):
                bad = ~np.isfinite(log_post.evaluate(pos)[0])
                if not bad.any():
                    break
                pos[bad] = space.sample_prior(int(bad.sum()), rng)
            else:
                raise SamplingError("init='prior': could not draw walkers with a finite "
                                    "log posterior", partial=pos)
            out[e] = pos
        return out, None
    arr = np.asarray(init, dtype=float)
    if arr.shape != (n_ensembles, n_walkers, nd):
        raise ParameterError("init", f"'map', 'prior' or an array of shape "
                             f"({n_ensembles}, {n_walkers}, {nd})", f"shape {arr.shape}")
    return arr.copy(), None

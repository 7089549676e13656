"""Start positions of :func:`calib.sampling.sample` (private; public names are re-exported
by ``calib.sampling``): the seed adapter and random streams, the multi-start MAP search,
Gaussian balls and the ``init`` options ("map", "prior", an array)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.errors import IsocalError, ParameterError

from ..executors import as_executor
from ..posterior import LogPosterior
from ..space import ParameterSpace

__all__ = ["SamplingError", "MapResult", "find_map", "initial_ball"]

_BIG = 1e300
#: MAP starts stay in-process when they would take less than this in total (s)
_SERIAL_MAP_S = 2.0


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


class _MapTarget:
    """log p(theta(u) | y) (no Jacobian: the MAP of theta) at u = z / scale, z the
    unconstrained coordinates and scale :class:`calib.laplace.TargetZ`'s (1 on log/logit
    axes, the prior's spread on unbounded ones): a batched target of
    :mod:`calib.laplace` (picklable)."""

    def __init__(self, log_post: LogPosterior):
        from ..laplace import TargetZ
        self.log_post = log_post
        self.scale = TargetZ(log_post).scale

    def __call__(self, u):
        theta = self.log_post.space.from_unconstrained(np.atleast_2d(u) * self.scale)
        return self.log_post.evaluate(theta)[0]


class _Optimise:
    """One start of :func:`find_map`: :func:`calib.laplace.optimise` (L-BFGS-B on
    batched central-difference gradients -- one vectorised call of 2n + 1 sets per
    gradient, so a simulator's batch runs its sets in parallel --, Nelder-Mead rescue),
    then Newton steps to the mode (:func:`calib.laplace.newton`; L-BFGS-B's relative
    stopping test leaves a long record's mode ~1 sd short on a thin ridge). Returns
    (z, -log p) in the unconstrained coordinates."""

    def __init__(self, log_post: LogPosterior):
        from ..laplace import BatchTarget
        self.m = _MapTarget(log_post)
        self.t = BatchTarget(self.m)

    def __call__(self, z0):
        from ..laplace import newton, optimise
        sc = self.m.scale
        u, f = optimise(self.t, np.asarray(z0, float) / sc)
        if f < _BIG:
            r = newton(self.t, u, fallback=False)
            if r.f < f:
                u, f = r.z, r.f
        return u * sc, (float(f) if f < _BIG else _BIG)


def find_map(log_post: LogPosterior, space: ParameterSpace | None = None, rng=None,
             n_starts: int = 8, executor=None, starts=None) -> MapResult:
    """Maximum a posteriori point by multi-start optimisation from prior draws.

    Starts are the first ``n_starts`` of ``20 n_starts`` prior draws with a finite log
    posterior (invalid-region draws only fill up). Each start runs L-BFGS-B on batched
    gradients, a Nelder-Mead rescue when L-BFGS-B fails, and Newton steps to the mode
    (:class:`_Optimise`), on z = to_unconstrained(theta) (scaled per axis), so bounds are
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
        starts: (k, n_free) start points (theta, inside the support) used instead of the
            prior draws (e.g. a cheaper likelihood's MAP); ``n_starts`` is then ignored.

    Raises:
        SamplingError: no start reached a finite log posterior.
    """
    space = space or log_post.space
    if int(n_starts) < 1:
        raise ParameterError("n_starts", "at least 1 start", n_starts)
    rng = np.random.default_rng(rng)
    if starts is not None:
        cand = np.atleast_2d(np.asarray(starts, float))
        if cand.shape[1] != space.n_free or not np.all(np.isfinite(space.log_prior(cand))):
            raise ParameterError("starts", f"(k, {space.n_free}) points inside the prior "
                                 "support", cand.shape)
        n_starts = cand.shape[0]
        starts = space.to_unconstrained(cand)
    else:
        n_starts = int(n_starts)
        # the prior medians first: default priors are centred on the data's own scales
        # (calib.likelihood.data_priors), so this is the start "from the data"
        med = np.array([float(p.ppf(np.array([0.5]))[0]) for p in space.priors])[None]
        cand = np.vstack([med, space.sample_prior(20 * n_starts - 1, rng)])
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
        med = ", ".join(f"{n} = {float(p.ppf(np.array([0.5]))[0]):.4g}"
                        for n, p in zip(space.names, space.priors, strict=True))
        raise SamplingError(
            f"find_map: no start reached a finite log posterior ({len(starts)} starts; "
            f"prior medians {med}): the model cannot be evaluated "
            "anywhere its priors put mass. Set what the data set does not fix: narrow "
            "or move the priors (model spec [free.NAME] prior/bounds, or --prior "
            "NAME=KIND:ARGS) around values you know, or fix a parameter ([fixed] NAME = "
            "value; on the m.d.o.f. rig e.g. zeta_beam, I2, k_r)",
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

"""Independence Metropolis move with a multivariate-t proposal for
:func:`calib.sampling.sample` (private module; the public name is re-exported there).

Why: the stretch move's integrated autocorrelation time on a d-dimensional near-Gaussian
posterior has a floor of ~10 d steps (measured ~40-50 on the 4-D Eq. 8 posteriors in the
sampling coordinates of ``calib.reparam``), so the 50-tau stopping rule needs ~2500 steps.
An independence proposal q fitted to the posterior (mean and covariance of the walkers in
the sampling coordinates, Student-t tails so that q covers the target's tails) accepts
most proposals and decorrelates in one accepted step: tau ~ 1 / acceptance.

Correctness: each walker is an ordinary Metropolis-Hastings chain, x' ~ q, accepted with
min(1, p(x') q(x) / p(x) q(x')), so the target is invariant for any fixed q. ``sample``
refits q only at convergence checks, from the chain stored before them, and the kept
window starts at or after the last refit: inside the window the kernel is fixed (detailed
balance holds; no adaptive-MCMC ergodicity argument is needed). Refits happen at the
checks at 1, 2, 4, 8, ... check intervals (the window [it / 2, it) doubles, so the fit's
noise halves each time): always at the first ``n_adapt``, then while the refit would move
q by more than ``refit_kl`` plus the divergence expected from sampling noise alone
(symmetrised Kullback-Leibler divergence between the old and new Gaussian fits). The
noise is measured, not assumed: the divergence between the fits of the window's two
halves, x 3/4 (fits of N/2 and N/2 states differ by ~4 c / N; the old fit (N/2 states,
the previous window) and the new (N) by ~3 c / N), at least the Gaussian value
d (d + 3) / N_eff (N_eff = states / tau). Measured because heavy tails and bounds make
the covariance of a posterior far noisier than the Gaussian formula (the modal-table
Eq. 8 posterior kept refitting to 1600 steps with the formula alone). The first refit
that would not move q is skipped and q is fixed for good.
Why refit at all: a q fitted to a still-expanding ensemble (tight start ball) is too
narrow, and an independence sampler with a too-narrow q sticks in the tails, so q must
follow the walkers until their spread has settled. Why stop for good: a noisy fit never
settles below any fixed KL, and every refit moves the start of the kept window. Mixed with the
stretch move (emcee's list of weighted moves, one move per step per ensemble) the chain
stays irreducible on targets q fits badly (multi-modal, heavy tails, curved).

Each ensemble has its own q (fitted from its own walkers), so the ensembles stay
independent and R-hat across them keeps its meaning.
"""

from __future__ import annotations

import math

import emcee
import numpy as np

from sim.errors import ParameterError

__all__ = ["IndependenceT", "laplace_t", "t_mixture"]


class IndependenceT(emcee.moves.MHMove):
    """Independence Metropolis-Hastings move, proposal multivariate t (location ``mean``,
    scale matrix ``scale**2 * cov``, ``df`` degrees of freedom), all walkers at once.

    Use it in :func:`calib.sampling.sample` as ``moves=[(IndependenceT(), 0.8),
    (emcee.moves.StretchMove(), 0.2)]`` (or ``moves="t-mixture"``): ``sample`` fits
    ``mean`` / ``cov`` per ensemble from the start positions (``cov`` x ``init_inflate``
    squared: the calibrate starts are half the local-Gaussian sd) and refits them from
    the stored chain window [it / 2, it) at checks (module doc). Given explicit ``mean``
    and ``cov`` it is also a plain emcee move with a fixed proposal.

    Args:
        mean: (n_free,) location in the walkers' coordinates, or None (fitted).
        cov: (n_free, n_free) covariance, or None (fitted).
        df: degrees of freedom of the t (> 2; smaller: heavier tails, lower acceptance).
        scale: proposal scale relative to the fitted sd (>= 1 keeps q wider than the target).
        n_adapt: refits at the first checks regardless of the change.
        refit_kl: afterwards, refit while the symmetrised KL divergence of the new fit
            from the current one exceeds this (0: refit at every check; the kept window
            then shrinks to the last check interval and the run cannot converge).
        max_refits: no refits after this many (the window must be able to grow).
        check_every: ``sample`` sets it (the interval of the doubling schedule).
        init_inflate: sd of the start positions' fit multiplied by this.
    """

    def __init__(self, mean=None, cov=None, df: float = 5.0, scale: float = 1.25,
                 n_adapt: int = 1, refit_kl: float = 0.1, max_refits: int = 20,
                 init_inflate: float = 2.0):
        if not (isinstance(df, int | float) and math.isfinite(df) and df > 2):
            raise ParameterError("df", "degrees of freedom > 2 (finite covariance)", df)
        if not (isinstance(scale, int | float) and math.isfinite(scale) and scale > 0):
            raise ParameterError("scale", "a positive proposal scale", scale)
        if not (isinstance(init_inflate, int | float) and init_inflate > 0):
            raise ParameterError("init_inflate", "a positive factor", init_inflate)
        if isinstance(n_adapt, bool) or int(n_adapt) != n_adapt or n_adapt < 0:
            raise ParameterError("n_adapt", "a non-negative number of refits", n_adapt)
        if not (isinstance(refit_kl, int | float) and refit_kl > 0):
            raise ParameterError("refit_kl", "a positive divergence", refit_kl)
        if isinstance(max_refits, bool) or int(max_refits) != max_refits or \
                max_refits < n_adapt:
            raise ParameterError("max_refits", f"an integer >= n_adapt = {n_adapt}",
                                 max_refits)
        self.df, self.scale = float(df), float(scale)
        self.n_adapt, self.refit_kl = int(n_adapt), float(refit_kl)
        self.max_refits = int(max_refits)
        self.n_refits = 0
        self.settled = False
        self.check_every = 1
        self.init_inflate = float(init_inflate)
        self.mean = self.chol = self.fitted_at = None
        self.fits: list[int] = []  # iterations of every fit (the kept window's floor)
        if mean is not None or cov is not None:
            if mean is None or cov is None:
                raise ParameterError("cov", "mean and cov given together (or neither)")
            self.set(mean, cov, fitted_at=0)
        super().__init__(self._propose, ndim=None)

    # ---- proposal -------------------------------------------------------------------
    def set(self, mean, cov, fitted_at: int):
        """Fix the proposal: location ``mean``, scale matrix ``scale**2 cov``."""
        mean = np.asarray(mean, dtype=float)
        cov = np.asarray(cov, dtype=float)
        d = mean.size
        if cov.shape != (d, d) or not np.all(np.isfinite(cov)) or \
                not np.all(np.isfinite(mean)):
            raise ParameterError("cov", f"a finite ({d}, {d}) covariance", cov.shape)
        # a ridge of 1e-10 of the diagonal: walkers on a line must not make L singular
        dg = np.diag(cov).copy()
        dg = np.where(dg > 0, dg, 1.0)
        c = 0.5 * (cov + cov.T) + 1e-10 * np.diag(dg)
        try:
            L = np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            w, V = np.linalg.eigh(c)
            L = np.linalg.cholesky((V * np.maximum(w, 1e-10 * dg.max())) @ V.T)
        self.mean, self.chol = mean, self.scale * L
        self.fitted_at = int(fitted_at)
        self.fits.append(self.fitted_at)

    def fit(self, x, fitted_at: int, inflate: float = 1.0):
        """Fit the proposal to samples x (..., n_free) (mean and covariance, pooled)."""
        self.set(*_moments(x, inflate), fitted_at)

    def due(self, it: int) -> bool:
        """A refit is considered at ``it``: 1, 2, 4, ... check intervals, not settled."""
        k, r = divmod(int(it), self.check_every)
        return (not self.settled and r == 0 and k > 0 and k & (k - 1) == 0
                and self.n_refits < self.max_refits and it > self.fitted_at)

    def refit(self, x, it: int) -> bool:
        """The check at iteration ``it`` with the chain window x: refit (True) or keep q
        (and settle: no further refits)."""
        mean, cov = _moments(x)
        if self.n_refits >= self.n_adapt and _sym_kl(
                self.mean, self.chol / self.scale, mean, cov) <= \
                self.refit_kl + _kl_noise(x):
            self.settled = True
            return False
        self.set(mean, cov, it)
        self.n_refits += 1
        return True

    def state(self) -> dict:
        """JSON-able proposal (exact: float repr round-trips) for the HDF5 checkpoint."""
        return {"mean": [float(v) for v in self.mean],
                "chol": [[float(v) for v in r] for r in self.chol],
                "fits": list(self.fits), "n_refits": self.n_refits,
                "settled": self.settled}

    def load(self, st: dict):
        self.mean = np.array(st["mean"], dtype=float)
        self.chol = np.array(st["chol"], dtype=float)
        self.fits = [int(v) for v in st["fits"]]
        self.fitted_at, self.n_refits = self.fits[-1], int(st["n_refits"])
        self.settled = bool(st["settled"])

    def floor(self, it: int) -> int:
        """The last fit before iteration ``it`` (the chain [floor, it) has one kernel)."""
        return max([0] + [f for f in self.fits if f < it])

    def log_q(self, x) -> np.ndarray:
        """Log density of the proposal at x (n, n_free) up to a constant."""
        y = np.linalg.solve(self.chol, (np.asarray(x) - self.mean).T)
        m = np.sum(y * y, axis=0)
        return -0.5 * (self.df + self.mean.size) * np.log1p(m / self.df)

    def _propose(self, coords, random):
        """(proposals (n, d), log q(x) - log q(x')) drawn with ``random`` (RandomState)."""
        if self.mean is None:
            raise ParameterError("IndependenceT", "a fitted proposal (mean and cov, or "
                                 "run it through calib.sampling.sample)")
        n, d = coords.shape
        z = random.standard_normal((n, d))
        w = random.chisquare(self.df, size=n)
        q = self.mean + (z @ self.chol.T) * np.sqrt(self.df / w)[:, None]
        return q, self.log_q(coords) - self.log_q(q)

    def clone(self) -> IndependenceT:
        """A copy with the same settings (one per ensemble)."""
        m = IndependenceT(df=self.df, scale=self.scale, n_adapt=self.n_adapt,
                          refit_kl=self.refit_kl, max_refits=self.max_refits,
                          init_inflate=self.init_inflate)
        if self.mean is not None:
            m.mean, m.chol, m.fitted_at = self.mean.copy(), self.chol.copy(), self.fitted_at
            m.fits = list(self.fits)
        m.check_every = self.check_every
        return m

    def describe(self) -> dict:
        """Settings a resumed run must match."""
        return {"kind": "independence-t", "df": self.df, "scale": self.scale,
                "n_adapt": self.n_adapt, "refit_kl": self.refit_kl,
                "max_refits": self.max_refits, "init_inflate": self.init_inflate}


def _moments(x, inflate: float = 1.0):
    x = np.asarray(x, dtype=float).reshape(-1, np.shape(x)[-1])
    d = x.shape[1]
    return x.mean(axis=0), np.cov(x, rowvar=False).reshape(d, d) * inflate ** 2


def _kl_noise(x) -> float:
    """Symmetrised KL between the old and the new fit expected from noise alone for the
    chain window x (n_steps, n_walkers, d) (module doc)."""
    from .convergence import _integrated_time

    x = np.asarray(x, dtype=float)
    d = x.shape[-1]
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.nanmax(_integrated_time(x)) if x.shape[0] > 1 else np.nan
    tau = tau if np.isfinite(tau) and tau >= 1.0 else 1.0
    n_eff = x.shape[0] * x.shape[1] / tau
    h = x.shape[0] // 2
    split = 0.0
    if h >= 2:
        m0, c0 = _moments(x[:h])
        m1, c1 = _moments(x[h:])
        try:
            split = 0.75 * _sym_kl(m0, np.linalg.cholesky(c0), m1, c1)
        except np.linalg.LinAlgError:
            split = math.inf
    return max(d * (d + 3) / n_eff, split)


def _sym_kl(m0, L0, m1, c1) -> float:
    """Symmetrised KL divergence between N(m0, L0 L0^T) and N(m1, c1)."""
    c0 = L0 @ L0.T
    d = m0.size
    try:
        i0, i1 = np.linalg.inv(c0), np.linalg.inv(c1)
    except np.linalg.LinAlgError:
        return math.inf
    dm = m1 - m0
    v = 0.5 * (np.trace(i0 @ c1) + np.trace(i1 @ c0) + dm @ (i0 + i1) @ dm) - d
    return float(v) if np.isfinite(v) else math.inf


def t_mixture(weight: float = 0.8, **kw):
    """The default mixture: ``IndependenceT(**kw)`` with ``weight``, stretch move the rest."""
    if not (isinstance(weight, int | float) and 0 < weight < 1):
        raise ParameterError("weight", "a weight in (0, 1)", weight)
    return [(IndependenceT(**kw), float(weight)), (emcee.moves.StretchMove(), 1 - weight)]


def laplace_t(log_post, z0, scale, *, n_ensembles: int, n_walkers: int, rng,
              weight: float = 0.8, df: float = 5.0, proposal_scale: float = 1.25,
              shrink: float = 0.5, executor=None):
    """A fixed Laplace-t mixture and start positions for it, in the walkers' coordinates.

    The mode and covariance of the log density of ``log_post`` (its ``evaluate(z)[0]``,
    batched, -inf outside the support: a :class:`calib.posterior.LogPosterior`, or a
    :class:`calib.reparam.TransformedPosterior` -- the density the walkers sample,
    transform Jacobian included; picklable for process executors) come from
    :func:`calib.laplace.laplace` started at ``z0`` with coordinate scales ``scale`` (~
    the posterior sd; Newton-polished mode, Hessian at 0.2 sd). The proposal is the t
    (``df``, ``proposal_scale``) at that Gaussian, fixed for the whole run (no refits:
    the kept window needs no refit floor and the burn-in is a few steps), mixed with the
    stretch move (``1 - weight``) for irreducibility where the Gaussian is poor. Starts:
    draws of the Gaussian with ``shrink`` x its sd (near stationarity), redrawn where
    the density is not finite.

    Why: on near-Gaussian posteriors with strongly correlated axes (the 32-s time-domain
    benchmark: alpha-gamma correlated to 1 - 1e-4) the walker-fitted proposal
    (:func:`t_mixture`) needs hundreds of steps of walkers before its fit is good; the
    Laplace fit is as good from the start once its mode is right (benchmark: acceptance
    0.57, tau 5, 300 steps in all).

    Returns:
        (moves, starts (n_ensembles, n_walkers, d), LaplaceResult), or None when the
        Hessian at the mode is not negative definite (no Gaussian to propose from).
    """
    from ..executors import as_executor
    from ..laplace import laplace

    ex = as_executor(executor)
    log_density = _Density(log_post)

    def f(z):
        z = np.atleast_2d(z)
        if ex.n_workers < 2 or z.shape[0] < 2:
            return np.asarray(log_density(z), float)
        # the finite-difference stencils batch over the executor too (as the sampler's)
        return np.concatenate(ex.map(log_density,
                                     np.array_split(z, min(ex.n_workers, z.shape[0]))))

    z0 = np.asarray(z0, float)
    scale = np.asarray(scale, float)
    # refine=1: the polish's last Newton step already set the Hessian step to 0.2 sd
    r = laplace(f, z0, scale, refine=1)
    if not r.converged:
        return None
    move = IndependenceT(r.x, r.cov, df=df, scale=proposal_scale, n_adapt=0, max_refits=0)
    L = move.chol * (float(shrink) / move.scale)  # chol = proposal_scale x chol(cov)
    rng = np.random.default_rng(rng)
    starts = np.empty((int(n_ensembles), int(n_walkers), z0.size))
    for e in range(int(n_ensembles)):
        todo = np.arange(int(n_walkers))
        for _ in range(100):
            z = r.x + rng.standard_normal((todo.size, z0.size)) @ L.T
            ok = np.isfinite(f(z))
            starts[e, todo[ok]] = z[ok]
            todo = todo[~ok]
            if todo.size == 0:
                break
        else:
            return None
    return [(move, float(weight)), (emcee.moves.StretchMove(), 1.0 - float(weight))], \
        starts, r


class _Density:
    """``log_post.evaluate(z)[0]`` as a picklable function (mapped over executors)."""

    def __init__(self, log_post):
        self.log_post = log_post

    def __call__(self, z):
        return self.log_post.evaluate(z)[0]

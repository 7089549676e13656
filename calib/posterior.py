"""The log-posterior a sampler calls: prior + likelihood, vectorised over walkers.

``LogPosterior`` is a plain picklable class (no lambdas, no closures), so it can be
shipped to process pools and Dask workers. It evaluates the likelihood only for
parameter sets inside the prior support, neutralises NaN/+inf log-likelihoods to
``-inf`` (a proposal there is rejected) and *counts* them, because a region where the
physics breaks down is a finding, not noise.

.. math::
    \\log p(\\theta \\mid y) = \\log p(\\theta) + \\sum_i \\log p(y_i \\mid \\theta) + C
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.errors import ParameterError

from .likelihood.base import Likelihood
from .space import ParameterSpace

__all__ = ["LogPosterior", "EvalCounts"]


@dataclass
class EvalCounts:
    """Counters of log-posterior evaluations (parameter sets, not calls).

    Attributes:
        n_evals: parameter sets evaluated.
        n_outside: sets outside the prior support (likelihood not called).
        n_invalid: sets the likelihood flagged invalid (a row of -inf).
        n_nan: sets whose log-likelihood had NaN or +inf (converted to -inf).
    """

    n_evals: int = 0
    n_outside: int = 0
    n_invalid: int = 0
    n_nan: int = 0

    def add(self, other: EvalCounts) -> None:
        """Accumulate ``other`` into self."""
        self.n_evals += other.n_evals
        self.n_outside += other.n_outside
        self.n_invalid += other.n_invalid
        self.n_nan += other.n_nan


class LogPosterior:
    """log p(theta | data) for a :class:`ParameterSpace` and a :class:`Likelihood`.

    Args:
        space: the free/fixed parameters; its names must cover ``likelihood.param_names``
            exactly (any order: a permutation maps ``space.order`` to the model's order).
        likelihood: the data model.
        temperature: likelihood exponent beta in (0, 1] (1: the posterior; < 1 for
            tempering studies).

    Attributes:
        counts: :class:`EvalCounts` accumulated by ``__call__`` in this process.
    """

    def __init__(self, space: ParameterSpace, likelihood: Likelihood, temperature: float = 1.0):
        if not isinstance(space, ParameterSpace):
            raise ParameterError("space", "a calib.space.ParameterSpace", type(space).__name__)
        if not isinstance(likelihood, Likelihood):
            raise ParameterError("likelihood", "a calib.likelihood.Likelihood",
                                 type(likelihood).__name__)
        need = tuple(likelihood.param_names)
        have = tuple(space.order)
        if sorted(need) != sorted(have):
            missing = [n for n in need if n not in have]
            extra = [n for n in have if n not in need]
            raise ParameterError(
                (missing or extra)[0],
                f"the parameter space to cover exactly the model parameters {need} "
                f"(missing: {missing}, not used by the model: {extra})")
        if not 0.0 < float(temperature) <= 1.0:
            raise ParameterError("temperature", "a likelihood exponent in (0, 1]", temperature)
        self.space = space
        self.likelihood = likelihood
        self.temperature = float(temperature)
        self._perm = np.array([have.index(n) for n in need], dtype=int)
        self.n_obs = int(likelihood.n_obs)
        self.counts = EvalCounts()

    @property
    def blobs_dtype(self) -> np.dtype:
        """Explicit emcee blob dtype: one record field ``loglik`` of shape (n_obs,)."""
        return np.dtype([("loglik", np.float64, (self.n_obs,))])

    def evaluate(self, theta) -> tuple[np.ndarray, np.ndarray, EvalCounts]:
        """Pure evaluation (no state change), safe to run in worker processes.

        Args:
            theta: (n_walkers, n_free) free parameters (columns ``space.names``), SI.

        Returns:
            log_prob (n_walkers,), pointwise log-likelihood (n_walkers, n_obs) (-inf rows
            outside the support or where invalid), and the :class:`EvalCounts` of this call.
        """
        theta = np.asarray(theta, dtype=float)
        if theta.ndim != 2 or theta.shape[1] != self.space.n_free:
            raise ParameterError("theta", f"shape (n_walkers, {self.space.n_free}) with "
                                 f"columns {self.space.names}", f"shape {theta.shape}")
        n = theta.shape[0]
        lp = self.space.log_prior(theta)
        lp = np.where(np.isnan(lp), -np.inf, lp)
        inside = np.isfinite(lp) & np.isfinite(theta).all(axis=1)
        n_in = int(np.count_nonzero(inside))
        c = EvalCounts(n_evals=n, n_outside=n - n_in)
        every = n_in == n  # the usual case: no copies of theta / ll
        if n_in:
            full = self.space.full_theta(theta if every else theta[inside])[:, self._perm]
            part = np.asarray(self.likelihood.log_likelihood_pointwise(full), dtype=float)
            if part.shape != (full.shape[0], self.n_obs):
                raise ParameterError(
                    f"{type(self.likelihood).__name__}.log_likelihood_pointwise",
                    f"an array of shape ({full.shape[0]}, {self.n_obs})",
                    f"shape {part.shape}")
            nan = np.isnan(part) | (part == np.inf)
            bad = nan.any(axis=1)
            c.n_nan = int(np.count_nonzero(bad))
            if c.n_nan:
                part = np.where(nan, -np.inf, part)
                part[bad] = -np.inf
            c.n_invalid = int(np.count_nonzero((part == -np.inf).any(axis=1) & ~bad))
            if every:
                ll = part
            else:
                ll = np.full((n, self.n_obs), -np.inf)
                ll[inside] = part
        else:
            ll = np.full((n, self.n_obs), -np.inf)
        with np.errstate(invalid="ignore"):
            total = np.sum(ll, axis=1)
            if self.temperature != 1.0:  # 1.0 * x == x exactly: skipped
                total = self.temperature * total
        out = np.where(inside, lp + total, -np.inf)
        out = np.where(np.isnan(out), -np.inf, out)
        return out, ll, c

    def full_theta(self, theta) -> np.ndarray:
        """(n, n_free) free parameters -> (n, P) rows in the likelihood's parameter order
        (fixed values filled in)."""
        return self.space.full_theta(np.atleast_2d(np.asarray(theta, float)))[:, self._perm]

    def __call__(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """(n_walkers, n_free) -> (log_prob (n_walkers,), blobs (n_walkers,) of
        :attr:`blobs_dtype`); updates :attr:`counts`."""
        lp, ll, c = self.evaluate(theta)
        self.counts.add(c)
        blobs = np.empty(lp.shape[0], dtype=self.blobs_dtype)
        blobs["loglik"] = ll
        return lp, blobs

    def __repr__(self) -> str:
        return f"LogPosterior({self.space!r}, {type(self.likelihood).__name__})"
